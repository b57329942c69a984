"""Plants: the model under diagnosis, seen through one small contract.

A plant says which recorded columns drive it (``inputs``) and which it predicts
(``channels``), which effects it can host (``candidates``: every effect whose stage it
implements), and evaluates itself with any set of effects switched on, two ways:

* ``simulate(rec, effects, nominal)`` — exact numeric prediction of every channel (the
  effects' exact parts; used for residuals, held-out errors and the report);
* ``smooth(rec, effects, rows)`` — a CasADi SX Function θ -> (ŷ_1, …, ŷ_c) of the same chain
  with the effects' smooth parts at the recording rows ``rows`` (the fitting copy),
  θ = (free nominal parameters, effect parameters) in the order of
  ``parameter_defaults(effects)`` (used by the calibration engine for fits and score tests);
* ``fitting_rows(rec, decimate, effects)`` — which rows the fitting copy keeps for a given
  decimation (default uniform; plants with memory keep what their memory needs).

Noise: ``noisy_inputs`` lists the inputs recorded with sensor noise (e.g. IMU angles); their
noise, propagated through the model, is part of the residual's noise floor
(:func:`exo_opt.diagnosis.search.noise_floor`).

The diagnosis workflow (:mod:`exo_opt.diagnosis.search`) only talks to this contract, so a
new system needs a new plant, never new workflow code. ``signals(rec)`` returns the named
signals residual signatures are plotted against (``input`` position, ``rate``, ``load``).

:class:`SEAPlant` wraps :class:`exo_opt.actuators.simulation.SEAJointModel` (any model file with a
``bowden_sea`` actuator): input ``phi`` [rad], channels ``q`` [rad] and ``tau`` [N·m];
its nominal values are trusted (no free nominal parameters), so departures are effects.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from exo_opt import effects as fx
from exo_opt.calibration.parameters import ParameterDefault
from exo_opt.errors import UnknownName
from exo_opt.signals import residuals as rs

from exo_opt.signals.recording import Recording, read_csv as _read_csv


def read_csv(path, required: list[str]) -> Recording:
    """Read a recording (one CSV, or a list of CSV files merged on ``t``) and require the
    plant's columns."""
    rec = _read_csv(path)
    rec.require(["t"] + list(required))
    return rec


def effect_parameter_defaults(effects: list[fx.Effect]) -> list[ParameterDefault]:
    """θ components of the effects: ``effect.param`` with off value, bounds, prior σ [SI]."""
    return [ParameterDefault(f"{e.name}.{p.name}", p.off, p.lower, p.upper, p.prior_std, p.unit)
            for e in effects for p in e.parameters]


def canonical(names) -> list[str]:
    """Effect names in a fixed order (stage, then name), so a set always builds one model."""
    order = {s: k for k, s in enumerate(fx.STAGES)}
    return sorted(set(names), key=lambda n: (order.get(fx.effect_class(n).stage, 99), n))


class Plant:
    """Contract of a model under diagnosis (see module docstring)."""

    name: str = "plant"
    inputs: list[str] = []
    channels: list[str] = []
    channel_units: dict[str, str] = {}
    stages: tuple[str, ...] = ()
    noisy_inputs: list[str] = []
    signal_labels: dict[str, str] = {"input": "input position", "load": "nominal load"}

    @property
    def candidates(self) -> list[str]:
        """Effects this plant can host: every registered effect of a stage it implements."""
        return [n for n in fx.available() if fx.effect_class(n).stage in self.stages]

    def check_candidates(self, names: list[str], where: str = "") -> list[str]:
        valid = self.candidates
        for n in names:
            if n not in valid:
                raise UnknownName("candidate effect", n, valid, where=where or self.name)
        return list(names)

    # θ = nominal free parameters, then effect parameters
    def nominal_defaults(self) -> list[ParameterDefault]:
        return []

    def parameter_defaults(self, effects: list[fx.Effect]) -> list[ParameterDefault]:
        return self.nominal_defaults() + effect_parameter_defaults(effects)

    def simulate(self, rec: Recording, effects: list[fx.Effect], nominal: np.ndarray | None = None) -> dict:
        raise NotImplementedError

    def smooth(self, rec: Recording, effects: list[fx.Effect], rows: np.ndarray | None = None) -> ca.Function:
        raise NotImplementedError

    def smooth_inputs(self, rec: Recording, effects: list[fx.Effect], rows: np.ndarray) -> np.ndarray | None:
        """Optional: the recorded data the smooth chain reads at ``rows``, as a matrix U
        (inputs × rows). A plant that returns one also implements :meth:`smooth_template`,
        and its effect models are then built once per (effect set, shape of U) and reused for
        every recording (the fitter keeps them on the plant). None (default): the data are
        constants of :meth:`smooth`, built for each recording."""
        return None

    def smooth_template(self, effects: list[fx.Effect], dt: float, shape: tuple[int, int],
                        symbol: str = "SX") -> ca.Function:
        """CasADi Function (θ, U) -> (ŷ_1, …, ŷ_c): :meth:`smooth` with the input matrix of
        :meth:`smooth_inputs` (``shape``; samples every dt [s]) as an argument; an SX function,
        or with ``symbol`` "MX" the same graph with its scans and maps kept (for generated C)."""
        raise NotImplementedError

    def template_key(self) -> tuple:
        """Settings of the plant its :meth:`smooth_template` depends on beyond (effects, dt,
        shape): part of the key under which built effect models are reused."""
        return ()

    def __getstate__(self):
        state = dict(self.__dict__)
        state.pop("_shared_models", None)  # built effect models stay in their process
        state.pop("_recording_memo", None)
        return state

    def fitting_rows(self, rec: Recording, decimate: int, effects: list[fx.Effect]) -> np.ndarray:
        """Rows of the fitting copy: every ``decimate``-th row."""
        return np.arange(0, len(rec), max(1, int(decimate)))

    def fitting_window(self, effects: list[fx.Effect], values: dict[str, float], dt: float,
                       current: int | None = None) -> int | None:
        """Optional: the window of an effect set's fitting copy at parameter values ``values``
        ({component: value} [SI]; samples every dt [s]), for a plant whose fitting rows and
        smooth inputs depend on where a parameter sits (a delay's lags): an integer the plant's
        ``fitting_rows(..., window=)`` and ``smooth_inputs(..., window=)`` take. ``current``:
        the window a fit was solved in — returned when the values are inside it, else the
        window to solve in next. None (default): one copy serves every value."""
        return None

    def window_rows_bound(self, rec: Recording, decimate: int, effects: list[fx.Effect]) -> int | None:
        """With :meth:`fitting_window`: the most fitting rows any window of the set keeps (its
        copies are padded to that, so every window shares one built model)."""
        return None

    def signals(self, rec: Recording) -> dict[str, np.ndarray]:
        raise NotImplementedError

    channel_noise: dict[str, float] | None = None
    """Optional: the white-noise σ of recorded channels the plant knows better than the MAD
    of their third differences can tell [channel units] — e.g. a channel passed through a
    low-pass by the plant's conditioning, σ_f = g·σ_raw (:func:`exo_opt.diagnosis.search.noise_floor`)."""
    residual_spacing: float = 1.0
    """Samples one independent residual sample spans (1: white sensor noise); a channel
    low-pass filtered with white-noise variance ratio g² has 1/g². The workflow counts
    held-out χ² and testability with it, and the default :meth:`effective_samples`
    (BIC, scores, AR(1)-scaled standard errors)."""

    scores_at_fitting_rows: bool = False
    """How the fits' sandwich covariance counts the estimating equation
    (:meth:`~exo_opt.diagnosis.fitting.Fitter.scores`): False, the full-rate score
    contributions (the fit as if every row were used); True, those of the rows the fit used,
    each times the full-rate samples it stands for — the variance of the decimated estimator
    itself, larger than the full-rate one by up to the decimation when the residual is white."""

    input_units: dict[str, str] = {}
    unmeasured_noise = None
    """Optional: ``unmeasured_noise(sigma) -> {signal: σ}`` names signals the plant can predict
    but the recording lacks (what a further sensor would see) with the noise such a sensor
    would have [signal units]; then ``unmeasured_signals(rec, effects, nominal)`` returns them.
    Used to say which sensor would separate alternatives no experiment can."""

    def unmeasured_signals(self, rec: Recording, effects: list[fx.Effect], nominal=None) -> dict:
        raise NotImplementedError

    def correlation_samples(self, rec: Recording) -> int | None:
        """Lags [samples] over which the plant's own signal processing correlates the fit
        residual (e.g. a low-pass applied to the inputs), used as the Bartlett bandwidth of
        the fits' sandwich covariance (:meth:`~exo_opt.diagnosis.fitting.Fitter.bandwidth`);
        None: the plant does not know (raw inputs), the bandwidth comes from the data."""
        return None

    def effective_samples(self, rec: Recording, residual: np.ndarray, decimate: int = 1) -> float:
        """Effective number of independent samples in one channel's residual [samples]: the
        count the workflow uses for BIC (``Fit.n_eff``), the score test's inflation N/N_eff and
        the AR(1)-scaled standard errors. ``residual`` is sampled every ``decimate``-th row of
        ``rec``. Default: the AR(1) count at the plant's ``residual_spacing``,
        N_eff = (N/m)(1 − ρ_m)/(1 + ρ_m), m = residual_spacing/decimate
        (:func:`exo_opt.signals.residuals.effective_samples`); a plant whose signal processing
        sets the residual's correlation (e.g. a low-pass) may count from its long-run
        variance instead."""
        return rs.effective_samples(residual, self.residual_spacing / max(int(decimate), 1))

    def effect_channels(self, effect: fx.Effect) -> list[str]:
        """Channels an effect changes (measurement effects name theirs; others: all)."""
        ch = getattr(effect, "channel", None)
        return [ch] if ch in self.channels else list(self.channels)


@dataclass
class SEAPlant(Plant):
    """A Bowden-cable SEA driving a sprung joint (quasi-static, :mod:`exo_opt.actuators.simulation`).

    model: the :class:`~exo_opt.actuators.simulation.SEAJointModel`; columns: recording column of the
    motor angle, joint angle and torque; eps_phi / eps_q: smoothing widths of the play and
    stick/slip corners in the smooth part [rad] (0: the exact clamps, with the engaged side's
    derivative almost everywhere — the smooth chain then equals the exact simulation on the
    fitting rows, and softplus corners, which drift by ε·log 2 per sample wherever the
    input stands still, cannot bias the rows kept densely around turning points); newton_steps: unrolled spring-equilibrium
    steps; max_delay: largest delay the smooth part can represent [s] (a fit pinned there is
    implausible; the bench's latencies are a few ms); delay_window: W [samples] — a set with
    a delay is fitted on the rows and lags of delays k₀·dt … (k₀ + W)·dt around its current
    value (:meth:`fitting_window`) instead of all of 0 … max_delay (None: all); dequantize: drive the model with the
    transition-time reconstruction of an encoder-quantized motor angle (:meth:`motor_angle`;
    a recording not on a lattice is used as it is).
    """

    model: object
    columns: dict = field(default_factory=lambda: {"phi": "phi", "q": "q", "tau": "tau"})
    eps_phi: float = 0.0
    eps_q: float = 0.0
    newton_steps: int = 3
    max_delay: float = 0.03
    dequantize: bool = True
    delay_window: int | None = 6

    name = "sea_joint"

    @property
    def stages(self) -> tuple[str, ...]:
        return self.model.stages
    channel_units = {"q": "rad", "tau": "N m"}

    @classmethod
    def from_system(cls, system, actuator: str | None = None, **kw) -> "SEAPlant":
        from exo_opt.actuators.simulation import SEAJointModel

        return cls(SEAJointModel.from_system(system, actuator), **kw)

    @property
    def inputs(self) -> list[str]:
        return [self.columns["phi"]]

    @property
    def channels(self) -> list[str]:
        return [self.columns["q"], self.columns["tau"]]

    def effect_channels(self, effect):
        ch = getattr(effect, "channel", None)
        if ch in ("q", "tau"):
            return [self.columns[ch]]
        return list(self.channels)

    def simulate(self, rec, effects, nominal=None):
        from exo_opt.signals.excitation import Sampled

        t, phi = rec.t, self.motor_angle(rec)
        out = self.model.outputs(t, Sampled(t, phi), list(effects))
        return {self.columns["q"]: out["q"], self.columns["tau"]: out["tau"]}

    def smooth(self, rec, effects, rows=None):
        f = self.model.smooth_function(rec.t, self.motor_angle(rec), list(effects), rows=rows,
                                       eps_phi=self.eps_phi, eps_q=self.eps_q, newton_steps=self.newton_steps,
                                       max_delay=self.max_delay)
        return f if f.is_a("SXFunction") else f.expand()

    def motor_angle(self, rec: Recording) -> np.ndarray:
        """The motor angle the model is driven with [rad]: the recorded column, or — when it
        is an encoder's staircase (:func:`~exo_opt.signals.quantization.quantization_step`)
        and ``dequantize`` is on — its transition-time reconstruction
        (:func:`~exo_opt.signals.quantization.dequantize`): the staircase taken as the exact
        input biases the play's engagement and a delay's shift by up to a step. Memoized per
        recording."""
        from exo_opt.signals.quantization import dequantize, quantization_step

        phi = rec[self.columns["phi"]]
        if not self.dequantize:
            return phi
        m = self._memo(rec)
        if "angle" not in m:
            step = quantization_step(phi)
            m["angle"] = phi if step is None else dequantize(phi, rec.t, step)
        return m["angle"]

    def _memo(self, rec) -> dict:
        """What the plant derives from one recording (motor angle, turning points, sample
        period), kept while the recording and its motor-angle column are the same objects."""
        memo = self.__dict__.setdefault("_recording_memo", {})
        phi = rec[self.columns["phi"]]
        entry = memo.get(id(rec))
        if entry is None or entry[0] is not rec or entry[1] is not phi:
            if len(memo) > 8:
                memo.clear()
            entry = memo[id(rec)] = (rec, phi, {})
        return entry[2]

    def smooth_inputs(self, rec, effects, rows, window=None):
        """φ at the fitting rows, or its lag matrix with a delay (:meth:`~exo_opt.actuators.simulation.SEAJointModel.smooth_inputs`;
        ``window`` k₀: the lags of the window k₀ … k₀ + ``delay_window``)."""
        timing = tuple(e.name for e in effects if e.stage == "timing")
        key = ("inputs", timing, np.asarray(rows).tobytes(), window, self.max_delay, self.delay_window)
        m = self._memo(rec)
        if key not in m:  # the same for every set with the same delay (or none)
            m[key] = self.model.smooth_inputs(rec.t, self.motor_angle(rec), list(effects), rows, self.max_delay,
                                              None if window is None else (window, self.delay_window))
        return m[key]

    def _windowed(self, effects, dt: float) -> bool:
        """Whether a set's delay is fitted in windows (a timing effect, and a window narrower
        than the delay range)."""
        from exo_opt.effects.time_delay import TimeDelay

        return (self.delay_window is not None and any(e.stage == "timing" for e in effects)
                and int(self.delay_window) < TimeDelay.lag_count(dt, self.max_delay) - 2)

    def smooth_template(self, effects, dt, shape, symbol="SX"):
        f = self.model.smooth_template(list(effects), dt, shape, symbol=symbol, eps_phi=self.eps_phi,
                                       eps_q=self.eps_q, newton_steps=self.newton_steps, max_delay=self.max_delay,
                                       window=int(self.delay_window) if self._windowed(effects, dt) else None)
        return f if symbol == "MX" or f.is_a("SXFunction") else f.expand()

    def template_key(self):
        return (id(self.model), self.eps_phi, self.eps_q, self.newton_steps, self.max_delay, self.delay_window)

    def fitting_window(self, effects, values, dt, current=None):
        """k₀ of the delay window (:attr:`delay_window` W samples, lags k₀ … k₀ + W + 1) for
        the delay T_d in ``values``: centred, k₀ = clip(round(T_d/dt) − ⌊W/2⌋, 0, J − W)
        (J = ⌈max_delay/dt⌉). A fit solved in window ``current`` stays there when T_d is at
        least half a sample inside each edge that is not the end of the range (beyond an edge
        the window's lags are extrapolated, so a fit that reached one moves on)."""
        from exo_opt.effects.time_delay import TimeDelay

        if not self._windowed(effects, dt):
            return None
        e = next(e for e in effects if e.stage == "timing")
        W, J = int(self.delay_window), TimeDelay.lag_count(dt, self.max_delay) - 2
        s = float(values.get(f"{e.name}.{e.parameters[0].name}", e.parameters[0].off)) / dt
        if current is not None:
            low_ok = current == 0 or s - current >= 0.5
            high_ok = current + W >= J or current + W - s >= 0.5
            if low_ok and high_ok:
                return int(current)
        return int(np.clip(round(s) - W // 2, 0, J - W))

    def _turning(self, rec) -> tuple[np.ndarray, float]:
        """(turning points of :meth:`motor_angle`, sample period [s]) of a recording, memoized."""
        from exo_opt.signals.play import turning_points

        m = self._memo(rec)
        if "turning" not in m:
            m["turning"] = (turning_points(self.motor_angle(rec)), float(np.median(np.diff(rec.t))))
        return m["turning"]

    def window_rows_bound(self, rec, decimate, effects):
        """Uniform rows plus W + 2 rows per turning point of φ (:func:`~exo_opt.signals.play.memory_rows`)."""
        turning, dt = self._turning(rec)
        if not self._windowed(effects, dt):
            return None
        return len(range(0, len(rec), max(1, int(decimate)))) + turning.size * (int(self.delay_window) + 2)

    def parameter_defaults(self, effects):
        """Effect parameters with the delay bounded by ``max_delay`` (what the smooth part
        represents)."""
        out = super().parameter_defaults(effects)
        timing = {f"{e.name}.{p.name}" for e in effects if e.stage == "timing" for p in e.parameters}
        for d in out:
            if d.name in timing:
                d.upper = min(d.upper, self.max_delay)
        return out

    def fitting_rows(self, rec, decimate, effects, window=None):
        """Uniform decimation plus every turning point of φ (play and stick/slip memory stay
        exact) and, with a timing effect among ``effects``, the rows a delay of up to
        ``max_delay`` needs after each turning point (:func:`exo_opt.signals.play.memory_rows`);
        ``window`` k₀ (:meth:`fitting_window`): only the rows k₀ … k₀ + W + 1 after each, those
        the delays of that window need."""
        from exo_opt.effects.time_delay import TimeDelay
        from exo_opt.signals.play import memory_rows

        turning, dt = self._turning(rec)
        timing = any(e.stage == "timing" for e in effects)
        m = self._memo(rec)
        key = ("rows", int(decimate), timing, window, self.max_delay, self.delay_window)
        if key not in m:  # the same for every set with (or every set without) a delay
            if window is not None:
                m[key] = memory_rows(self.motor_angle(rec), decimate, int(self.delay_window) + 1, int(window), turning)
            else:
                after = TimeDelay.lag_count(dt, self.max_delay) - 1 if timing else 0
                m[key] = memory_rows(self.motor_angle(rec), decimate, after, turning=turning)
        return m[key]

    @property
    def input_units(self) -> dict[str, str]:
        return {self.columns["phi"]: "rad"}

    def unmeasured_noise(self, sigma: dict) -> dict[str, float]:
        """Signals a further sensor would record: ``spring_torque`` τ_s = S(q̃ − q) [N·m] (a
        spring-deflection sensor, with the load cell's noise) and ``pulley_angle`` q̃ [rad],
        the transmission output (an encoder on the SEA pulley, with the joint sensor's noise)."""
        return {"spring_torque": sigma[self.columns["tau"]], "pulley_angle": sigma[self.columns["q"]]}

    def unmeasured_signals(self, rec, effects, nominal=None):
        """τ_s [N·m] and q̃ [rad] of the exact model (delay, transmission, joint equilibrium)."""
        m = self.model
        t, phi = rec.t, self.motor_angle(rec)
        d = m.delay(list(effects))
        seen = phi if d == 0 else np.interp(np.maximum(t - d, t[0]), t, phi)
        qt = m.transmission(seen, list(effects))
        q = m.joint_angle(qt, list(effects))
        return {"spring_torque": m.spring_torque(qt - q, list(effects)), "pulley_angle": qt}

    def signals(self, rec):
        """φ, its rate, the nominal load and deflection (memoized per recording: read them,
        do not write them)."""
        m = self._memo(rec)
        if "signals" not in m:
            phi = self.motor_angle(rec)
            q_nom, tau_nom = self.model.nominal(phi)
            m["signals"] = {"input": phi, "rate": np.gradient(phi, rec.t), "load": tau_nom,
                            "deflection": self.model.actuator.alpha * phi - q_nom}
        return m["signals"]
