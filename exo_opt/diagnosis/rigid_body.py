"""The model doctor on a rigid-body plant: joint torques of any URDF open chain.

**Model.** The actuated joints ``joints`` of a URDF tree are kept, every other joint is
locked at its neutral position (``pin.buildReducedModel``), and the nominal joint torque is
the inverse dynamics with the URDF inertials (trusted, ``[settings] nominal = "trusted"``):

    τ_rb(t) = RNEA(q(t), q̇(t), q̈(t))                       [N·m, or N for a prismatic joint]

**Conditioning** (:class:`Conditioning`, what a user would otherwise hand-write): a
non-uniform time base is resampled linearly onto its median step; positions (and recorded
velocities) are low-pass filtered zero-phase (4th-order Butterworth, forward-backward) with
a cut-off chosen from the spectrum — ``cutoff_factor`` × the frequency below which 99 % of
the positions' power lies, within [``min_cutoff``, 0.4 × Nyquist] — unless ``cutoff`` is
given; velocities are differentiated from the filtered positions when not recorded, and
accelerations always from the filtered velocities; the rest band of each joint (below it
the direction of Coulomb friction is undefined) is 3 × the white noise of the filtered
velocity, σ_v·√(2 f_c Δt) with σ_v the raw velocity's (recorded, or differenced positions;
MAD of third differences), unless the problem states ``rest_velocity``; ``trim_periods`` / cut-off seconds are cut
from both ends (filter transients). With ``[settings] filter_torque = true`` the recorded
torques go through the same low-pass (parallel filtering): the model evaluated
on filtered kinematics then meets a torque without the content above the cut-off that it
cannot represent (the kinks a stick-slip or a controller puts into the torque at each
velocity reversal). The residual's noise is then filtered white noise: σ_f = g σ with σ the
raw channel's white noise (MAD of third differences) and g² = Σ h_k² the filter's
white-noise variance ratio (≈ 2 f_c Δt), correlated over 1/g² samples; the plant gives σ_f
as the channel's noise floor and 1/g² as its ``residual_spacing``, with which the workflow
counts the held-out χ² and the testability in independent samples.
``filter_torque = false`` (the default) keeps the raw torque, whose noise floor is the MAD of
its third differences. In both modes the residual's effective samples (BIC, score test) are
counted from its long-run variance at the sandwich's bandwidth, at most N/``residual_spacing``
(:meth:`JointPlant.effective_samples`). The fits' sandwich intervals are those of the
decimated fit the workflow solves (``Plant.scores_at_fitting_rows``): with the raw torque's
white noise a fit on every d-th row has d times the variance of a full-rate one, which is what
the full-rate scores reported (the open chain's raw-torque estimates came out a few per cent
off at 2.5–3.6 reported s.e.).

**Per joint.** Joint-level effects (stage ``joint_torque``, and the reused ``time_delay``)
change only their own joint's torque, so each tested joint is one :class:`JointPlant`
(inputs: its position; channel: its torque column) diagnosed by the generic workflow
(:mod:`exo_opt.diagnosis.search`): noise floor, locate, score screen, out-of-sample
acceptance, backward pass, confounders. The prediction of joint j with effects E is

    ŷ_j(t) = [τ_rb,j + Σ_{e∈E} τ_e(q̇_j, q̈_j)](t − T_d)

(T_d = 0 without ``time_delay``). Coulomb friction acts on the dynamics, so it reaches the
residual next to RNEA(q̈_f) through the same low-pass H as the acceleration estimate: as H[f],
f the whole friction sequence — F_c sign q̇ while the joint slides, and while it holds still
(a reversal against friction, or a stop before it slips on: the applied torque has to change
by up to 2 F_c before the joint moves again) the static torque that balances the rest of the
model within ±F_c, estimated from the raw recorded torque τ (``<joint>:raw_torque``):

    s_k = clip(τ_k − ŷ_others,k, −F_c, F_c)    at the rows k at rest,
    τ_c = F_c H[sign q̇ · 1_moving] + H[s · 1_rest]

(the first term is the conditioned direction column, unbiased where the plain sign leaves a
false viscous part; the second the static part through H's taps h, G s with G[i, k] = h_{i−k},
:meth:`JointPlant.leak_matrix`). The static part reaches the moving rows within the filter's
length of each stop: taken as zero there, the filtered prediction fell to 0 at each stop and
rose again at each release ahead of the data, and a false 0.7–1.3 ms delay passed every
evidence test beside stick–slip friction (tested on forward-simulated recordings). Rows at rest
thus say only that |static friction| ≤ F_c instead of pulling F_c toward 0 and a false viscous
part into the fit. Smooth part: a soft clip (:func:`soft_clip`), on blocks of rest rows as long
as the fitting rows' spacing. Rest is |H[q̇]| ≤ ``rest_velocity`` or |running median₅ of the
raw q̇| ≤ max(2 σ_v,raw, ``rest_velocity``) (the zero-phase filter rings around a stop, the
median does not). A joint whose torque channel carries no information — no
motion, quantized to a few levels, saturated, or flat while the model predicts variation —
is reported in ``untested`` with the reason and not diagnosed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from scipy import sparse

from exo_opt import effects as fx
from exo_opt.diagnosis.plant import Plant, effect_parameter_defaults
from exo_opt.signals import residuals as rs
from exo_opt.errors import ProblemError
from exo_opt.signals.conditioning import lowpass_impulse_response


# --------------------------------------------------------------------- conditioning
@dataclass(frozen=True)
class Conditioning:
    """Signal conditioning of a joint recording (see module docstring).

    cutoff: low-pass cut-off [Hz] (None: from the spectrum and its noise floor, see
    :meth:`choose_cutoff`); snr: power ratio over the noise floor that still counts as
    signal; min_cutoff [Hz]; trim_periods: border cut = trim_periods/cut-off [s].
    """

    cutoff: float | None = None
    snr: float = 100.0
    min_cutoff: float = 2.0
    trim_periods: float = 2.0

    def choose_cutoff(self, x: np.ndarray, dt: float) -> float:
        """Cut-off [Hz]: ``cutoff``, else the highest frequency at which the Welch spectrum
        of the signals ``x`` (N × joints; the signal that is differentiated: recorded
        velocities, else positions), summed over joints, exceeds ``snr`` × its noise floor
        (the median level over the upper half of the band, where white noise dominates),
        within [min_cutoff, 0.4 × Nyquist]."""
        from scipy.signal import welch

        nyq = 0.5 / dt
        if self.cutoff is not None:
            if not 0 < self.cutoff < nyq:
                raise ProblemError(f"cutoff {self.cutoff:g} Hz must lie in (0, {nyq:g}) Hz (the Nyquist frequency)")
            return float(self.cutoff)
        f, P = welch(x - x.mean(axis=0), fs=1.0 / dt, nperseg=min(1024, x.shape[0]), axis=0)
        P = P.sum(axis=1) if P.ndim > 1 else P
        floor = float(np.median(P[f >= 0.5 * nyq]))
        above = np.flatnonzero(P > self.snr * floor)
        fc = float(f[above[-1]]) if above.size else self.min_cutoff
        return float(np.clip(fc, min(self.min_cutoff, 0.4 * nyq), 0.4 * nyq))


def resample_uniform(t: np.ndarray, columns: dict, rtol: float = 1e-3) -> tuple[np.ndarray, dict, bool]:
    """(t_u, columns_u, resampled): linear interpolation onto t₀ + k·median(Δt) when the
    steps differ by more than rtol (unchanged otherwise)."""
    d = np.diff(t)
    dt = float(np.median(d))
    if np.all(np.abs(d - dt) <= rtol * dt):
        return t, columns, False
    tu = t[0] + dt * np.arange(int(np.floor((t[-1] - t[0]) / dt + 1e-9)) + 1)
    return tu, {k: np.interp(tu, t, v) for k, v in columns.items()}, True


# ---------------------------------------------------------------------- joint plant
def velocity_column(joint: str) -> str:
    return f"{joint}:velocity"


def acceleration_column(joint: str) -> str:
    return f"{joint}:acceleration"


def rigid_column(joint: str) -> str:
    return f"{joint}:rigid_body_torque"


def direction_column(joint: str, smooth: bool = False) -> str:
    return f"{joint}:coulomb_direction" + (":smooth" if smooth else "")


def rest_column(joint: str) -> str:
    return f"{joint}:at_rest"


def raw_torque_column(joint: str) -> str:
    return f"{joint}:raw_torque"


def soft_clip(x, limit):
    """Smooth clip of x to ±limit: limit·u/(1 + u⁸)^(1/8), u = x/limit (CasADi or numpy)."""
    u = x / limit
    return limit * u / (1 + u ** 8) ** 0.125


@dataclass
class JointPlant(Plant):
    """One joint's torque channel of a rigid-body model (plant contract, :mod:`.plant`).

    The conditioned recording carries, per joint, the columns ``<joint>:velocity`` [rad/s],
    ``<joint>:acceleration`` [rad/s²], ``<joint>:rigid_body_torque`` [N·m] (nominal RNEA) and
    ``<joint>:coulomb_direction`` (``:smooth``) [1] (the friction direction, see
    :meth:`~exo_opt.diagnosis.rigid_body_problem.RigidBodyProblem.condition`) and
    ``<joint>:at_rest`` [0/1] (the joint holds still), with a filtered torque channel also
    ``<joint>:raw_torque`` [N·m] (the recorded torque, for the static friction);
    the plant adds its effects' torques and delays the sum (module docstring).
    rest_velocity: |q̇| at or below it is rest [rad/s] (the direction of friction is then
    undefined: static friction takes the value in ±F_c that balances the rest of the model,
    :meth:`_static`); velocity_scale: v_s of the smooth Coulomb sign [rad/s] (None: rest_velocity/10);
    max_delay: largest delay the smooth part represents [s]; torque_noise: σ of the torque
    channel's white noise when it was low-pass filtered [N·m] (None: the workflow estimates
    it from the channel); residual_spacing: samples per independent residual sample (1/g²
    of that low-pass; 1 unfiltered), used for the held-out χ² and the testability;
    sample_count: how the residual's effective samples are counted (BIC, score test,
    :meth:`effective_samples`): "long_run" (from its Bartlett long-run variance at the
    sandwich's bandwidth, the default) or "ar1" (the AR(1) count at ``residual_spacing``).
    """

    joint: str
    position: str
    torque: str
    rest_velocity: float = 1e-3
    velocity_scale: float | None = None
    max_delay: float = 0.05
    unit: str = "N m"
    torque_noise: float | None = None
    residual_spacing: float = 1.0
    sample_count: str = "long_run"

    stages = ("timing", "joint_torque")
    noisy_inputs: list = field(default_factory=list)
    correlation_periods = 1.0  # Bartlett window of the fits' sandwich errors, in cut-off periods
    scores_at_fitting_rows = True  # intervals of the decimated fit itself (white raw-torque noise)

    def __post_init__(self):
        self.name = f"rigid_body:{self.joint}"
        self.channel_units = {self.torque: self.unit}
        self.signal_labels = {"input": f"{self.joint} position", "load": f"{self.joint} rigid-body torque"}

    @property
    def channel_noise(self):
        return None if self.torque_noise is None else {self.torque: float(self.torque_noise)}

    @property
    def inputs(self):
        return [self.position, velocity_column(self.joint), acceleration_column(self.joint), rigid_column(self.joint)]

    @property
    def channels(self):
        return [self.torque]

    def parameter_defaults(self, effects):
        out = effect_parameter_defaults(effects)
        timing = {f"{e.name}.{p.name}" for e in effects if e.stage == "timing" for p in e.parameters}
        for d in out:
            if d.name in timing:
                d.upper = min(d.upper, self.max_delay)
        return out

    def leak_kernel(self, rec) -> np.ndarray:
        """Taps h_{−K..K} of the conditioning low-pass H (cut-off from the recording's
        ``conditioning`` facts, :func:`~exo_opt.signals.conditioning.lowpass_impulse_response`);
        [1] without them (no filter)."""
        fc = (rec.meta or {}).get("conditioning", {}).get("cutoff_hz")
        if not fc or len(rec) < 2:
            return np.ones(1)
        dt = float(np.median(np.diff(rec.t)))
        return lowpass_impulse_response(1.0 / dt, float(fc))

    def rest_rows(self, rec) -> np.ndarray:
        """Rows where the joint holds still (``<joint>:at_rest``)."""
        if rest_column(self.joint) not in rec.columns:
            return np.zeros(0, dtype=int)
        return np.flatnonzero(np.asarray(rec[rest_column(self.joint)], dtype=float) > 0)

    def leak_matrix(self, rec, rest, idx=None) -> sparse.csr_matrix:
        """G (len(idx) × len(rest)), G[i, k] = h[idx_i − rest_k]: the conditioning low-pass
        applied to a series that is non-zero only at the rows ``rest`` (:meth:`leak_kernel`)."""
        h = self.leak_kernel(rec)
        K, n = h.size // 2, len(rec)
        off = np.arange(-K, K + 1)
        r = rest[:, None] + off[None, :]
        ok = (r >= 0) & (r < n)
        cols = np.broadcast_to(np.arange(rest.size)[:, None], r.shape)
        G = sparse.csr_matrix((np.broadcast_to(h, r.shape)[ok], (r[ok], cols[ok])), shape=(n, rest.size))
        return G if idx is None else G[np.asarray(idx, dtype=int)]

    def raw_torque(self, rec) -> np.ndarray:
        """The recorded torque before any low-pass (``<joint>:raw_torque``; the channel without it) [N·m]."""
        col = raw_torque_column(self.joint)
        return np.asarray(rec[col] if col in rec.columns else rec[self.torque], dtype=float)

    @staticmethod
    def rest_blocks(rest: np.ndarray, size: int) -> list[np.ndarray]:
        """The runs of consecutive rows in ``rest`` cut into blocks of at most ``size`` rows."""
        runs = np.split(rest, np.flatnonzero(np.diff(rest) > 1) + 1)
        return [b for r in runs if r.size for b in np.array_split(r, int(np.ceil(r.size / max(size, 1))))]

    def _static(self, rec, rest, fc, others_rest):
        """Static friction at the rows at rest [N·m], the torque that holds the joint still
        within ±F_c, from the raw recorded torque τ (:meth:`raw_torque`):
        s_k = clip(τ_k − ŷ_others,k, −F_c, F_c)."""
        return np.clip(self.raw_torque(rec)[rest] - others_rest, -abs(fc), abs(fc))

    def _torque(self, e, rec, idx, values=None, smooth=False):
        """Torque of effect ``e`` at rows ``idx`` [N·m] (smooth: CasADi, values symbolic).

        Coulomb friction enters through the conditioned direction column (the exact or smooth
        sign of the moving velocity, low-pass filtered like the acceleration estimate; the
        torque is linear in F_c); the other effects through their hooks on q̇, q̈."""
        wrap = ca.DM if smooth else np.asarray
        if e.name == "joint_coulomb_friction":
            d = rec[direction_column(self.joint, smooth)][idx]
            fc = values[0] if values is not None else e.values["torque"]
            return fc * wrap(d)
        qd = rec[velocity_column(self.joint)][idx]
        qdd = rec[acceleration_column(self.joint)][idx]
        return e.joint_torque(wrap(qd), wrap(qdd), values, smooth)

    def simulate(self, rec, effects, nominal=None):
        """Exact prediction of the torque channel: τ_rb + Σ τ_e (exact sign), then delayed."""
        from exo_opt.effects.time_delay import TimeDelay

        idx = slice(None)
        y = np.array(rec[rigid_column(self.joint)], dtype=float)
        coulomb = []
        for e in fx.by_stage(list(effects), "joint_torque"):
            if e.name == "joint_coulomb_friction":
                coulomb.append(e)
                continue
            y = y + self._torque(e, rec, idx)
        rest, others = self.rest_rows(rec), y
        for e in coulomb:
            y = y + self._torque(e, rec, idx)
            if rest.size:
                y = y + self.leak_matrix(rec, rest) @ self._static(rec, rest, e.values["torque"], others[rest])
        for e in fx.by_stage(list(effects), "timing"):
            y = TimeDelay.shift(rec.t, y, e.delay())
        return {self.torque: y}

    def smooth(self, rec, effects, rows=None):
        """θ -> ŷ at ``rows`` (smooth Coulomb sign; a delay interpolates the full-rate sum)."""
        from exo_opt.effects.time_delay import TimeDelay

        effects = list(effects)
        n = len(rec)
        rows = np.arange(n) if rows is None else np.asarray(rows, dtype=int)
        defaults = self.parameter_defaults(effects)
        th = ca.SX.sym("theta", len(defaults))
        slices, k = [], 0
        for e in effects:
            slices.append([th[k + i] for i in range(len(e.parameters))])
            k += len(e.parameters)
        rb_all = rec[rigid_column(self.joint)]

        def others_at(idx):
            y = ca.DM(rb_all[idx])
            for e, v in zip(effects, slices):
                if e.stage == "joint_torque" and e.name != "joint_coulomb_friction":
                    y = y + self._torque(e, rec, idx, v, smooth=True)
            return y

        coulomb = [v for e, v in zip(effects, slices) if e.name == "joint_coulomb_friction"]
        rest = self.rest_rows(rec) if coulomb else np.zeros(0, dtype=int)
        static, leak = [], None
        if rest.size:
            # static friction on blocks of rest rows as long as the fitting rows' spacing (the
            # block's mean raw torque against the model at its middle row; exact part: per row)
            step = int(np.median(np.diff(rows))) if rows.size > 1 else 1
            blocks = self.rest_blocks(rest, step)
            sizes = np.array([b.size for b in blocks])
            member = sparse.csr_matrix((np.ones(rest.size), (np.arange(rest.size), np.repeat(np.arange(sizes.size), sizes))),
                                       shape=(rest.size, sizes.size))
            leak = (self.leak_matrix(rec, rest) @ member).tocsr()
            tau = self.raw_torque(rec)
            tau_b = ca.DM(np.array([tau[b].mean() for b in blocks]))
            others_b = others_at(np.array([b[b.size // 2] for b in blocks]))
            static = [soft_clip(tau_b - others_b, v[0] + 1e-12) for v in coulomb]
        unit = fx.create("joint_coulomb_friction")

        def model_at(idx):
            y = others_at(idx)
            for k, v in enumerate(coulomb):
                y = y + self._torque(unit, rec, idx, v, smooth=True)
                if static:
                    y = y + ca.mtimes(ca.DM(leak[np.asarray(idx, dtype=int)].tocsc()), static[k])
            return y

        timing = [(e, v) for e, v in zip(effects, slices) if e.stage == "timing"]
        if not timing:
            y = model_at(rows)
        else:
            dt = float(np.median(np.diff(rec.t)))
            w = TimeDelay.lag_weights(timing[0][1][0], dt, self.max_delay)
            y = 0
            for j, wj in enumerate(w):
                y = y + wj * model_at(np.maximum(rows - j, 0))
        return ca.Function("joint_torque", [th], [y], ["theta"], [self.torque])

    def signals(self, rec):
        return {"input": rec[self.position], "rate": rec[velocity_column(self.joint)],
                "acceleration": rec[acceleration_column(self.joint)], "load": rec[rigid_column(self.joint)]}

    def effect_channels(self, effect):
        return [self.torque]

    def effective_samples(self, rec, residual, decimate=1):
        """Effective samples of the torque residual, counted as the fits' sandwich errors
        see it (``sample_count = "long_run"``): N_eff = N γ̂₀/Ω̂ with Ω̂ the Bartlett long-run
        variance at the sandwich's bandwidth L = :meth:`correlation_samples` (one period of
        the conditioning cut-off f_c; L/decimate on a decimated residual),
        :func:`~exo_opt.signals.residuals.long_run_effective_samples`.

        Why not the AR(1) count: the residual is white torque noise (raw, or low-passed at f_c
        with ``filter_torque``) plus model error of the filtered kinematics, band-limited to
        f_c or slower. A band-limited residual has ρ₁ → 1, and (1 − ρ₁)/(1 + ρ₁) collapses to
        a handful of samples although a signal of cut-off f_c over T seconds carries about
        2 f_c T independent values (for white noise low-passed at f_c the long-run count
        gives N g² ≈ 2 f_c T, g² = Σ h_k²). Slow model error adds at most (L + 1) γ₀ to Ω̂,
        so N_eff ≥ N/(L + 1) ≈ f_c T: one independent value per cut-off period, the
        resolution at which the conditioning lets the model represent the torque; a single
        long-run variance for BIC, score test and the sandwich keeps the three consistent.
        The count is capped at the residual's independent noise samples, N/m with m =
        ``residual_spacing`` (N unfiltered, N g² with ``filter_torque``): a one-period window
        sums only the main lobe of filtered white noise's spectrum at 0 and under-reads its
        long-run variance by about a fifth, and no residual counts more independent values
        than its noise has. Without conditioning facts (no cut-off) or with
        ``sample_count = "ar1"``: the AR(1) count at ``residual_spacing``
        (:meth:`Plant.effective_samples`)."""
        L = self.correlation_samples(rec) if self.sample_count == "long_run" else None
        if L is None:
            return super().effective_samples(rec, residual, decimate)
        dec = max(int(decimate), 1)
        lags = min(int(round(L / dec)), len(residual) // 4)  # the sandwich's cap, N/4
        noise = len(residual) * dec / max(self.residual_spacing, float(dec))  # independent noise samples
        return min(rs.long_run_effective_samples(residual, lags), max(noise, 1.0))

    def correlation_samples(self, rec):
        """⌈1/(f_c Δt)⌉ samples, one period of the conditioning cut-off f_c [Hz] (from the
        recording's ``conditioning`` facts; None without them). Velocities and accelerations
        are low-pass filtered at f_c, so their errors — and the torque residual they leave —
        are band-limited to f_c: the residual's autocorrelation swings through a positive
        and a negative lobe within about one period 1/f_c, and a Bartlett window of that
        length sums both (a shorter one keeps only the positive lobe and over-counts, a much
        longer one adds the slow, fitted-away structure and under-counts)."""
        fc = (rec.meta or {}).get("conditioning", {}).get("cutoff_hz")
        if not fc or len(rec) < 2:
            return None
        dt = float(np.median(np.diff(rec.t)))
        return int(np.ceil(self.correlation_periods / (float(fc) * dt)))
