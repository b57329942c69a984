"""Quasi-static simulation of a series elastic actuator driving a sprung joint, with effects.

The model (any model file with a ``bowden_sea`` actuator whose driven joint carries
springs; e.g. ``urdf/sea_testbed.urdf``), inertia neglected (Yun sec. II):

    transmission   q̃ = α · T(φ(t − T_d))          T: identity, or the backlash play
    spring         τ_s = S(δ),  δ = q̃ − q,         S: k_s δ (k_s = 2 k r_s²), changed by
                                                    series_compliance / spring_nonlinearity
    joint          τ_s(q̃ − q) − k_t (q − q_rest) = f,   |f| ≤ F_c  (stick/slip, memory)
    channels       q_rec = q + o + noise,  τ_rec = k_t (q − q_rest) + noise,
                   φ_rec = φ quantized to the motor encoder resolution

Effects enter by stage (:mod:`exo_opt.effects`), never by name: timing (T_d), transmission
(T), spring (S), friction (F_c), measurement (o). With all effects off this is the
nominal relation of the bench spec: q = k_s α φ / (k_s + k_t), τ = k_t q.

Exact part (simulation): the equilibrium δ(q̃, f) by vectorized Newton (monotone spring
law), the stick/slip band by :func:`exo_opt.signals.play.clamp_scan`. Smooth part (fitting):
:meth:`SEAJointModel.smooth_function` builds the same chain as a CasADi function of the
effect parameters for a given input recording.

Noise is seeded (``numpy.random.default_rng(seed)``), so a (model, excitation, effects,
seed) tuple always gives the same recording; :func:`exo_opt.effects.sample` draws random
effect magnitudes from the same generator for hidden-effect test data.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from exo_opt.actuators import BowdenSEA, read_actuators
from exo_opt.effects import Effect, by_stage
from exo_opt.errors import ModelError
from exo_opt.signals.play import clamp_scan, smooth_clamp_function
from exo_opt.signals.recording import Recording
from exo_opt.model.system import System

CHANNELS = ("t", "phi", "q", "tau")


@dataclass
class NoiseSettings:
    """Sensor noise: σ of the joint angle q [rad] and torque τ [N·m] (white, Gaussian);
    motor encoder resolution [bit per turn] (None: no quantization of φ)."""

    q: float = 0.05 * np.pi / 180
    tau: float = 1e-3
    motor_encoder_bits: int | None = 12

    @classmethod
    def none(cls) -> "NoiseSettings":
        return cls(0.0, 0.0, None)


@dataclass
class SEAJointModel:
    """A Bowden-cable SEA driving one joint held by springs.

    actuator: the SEA; joint / motor: coordinate names; load_stiffness k_t [N·m/rad] and
    load_rest [rad]: the springs on the driven joint (summed).
    """

    actuator: BowdenSEA
    load_stiffness: float
    load_rest: float = 0.0
    joint: str = "q"
    motor: str = "phi"
    newton_iterations: int = 40

    stages = ("timing", "transmission", "spring", "friction", "measurement")
    """The effect stages this chain implements (others, e.g. ``kinematics``, are rejected)."""

    def check_effects(self, effects: list[Effect]) -> None:
        """ModelError for an effect of a stage this chain does not implement."""
        for e in effects:
            if e.stage not in self.stages:
                raise ModelError(f"the SEA joint model has no '{e.stage}' stage for effect '{e.name}' "
                                 f"(stages: {', '.join(self.stages)})")

    @classmethod
    def from_system(cls, system: System, actuator: str | None = None) -> "SEAJointModel":
        """Build from a System whose model file declares a ``bowden_sea`` actuator."""
        acts = [a for a in read_actuators(system.path, system.coordinate_names) if a.type == "bowden_sea"]
        if actuator is not None:
            acts = [a for a in acts if a.name == actuator]
        if not acts:
            raise ModelError(f"{system.path}: no bowden_sea actuator" + (f" named '{actuator}'" if actuator else ""))
        a = acts[0]
        springs = [s for s in system.springs if s.joint == a.joint]
        kt = float(sum(s.stiffness for s in springs))
        rest = float(sum(s.stiffness * s.rest for s in springs) / kt) if kt > 0 else 0.0
        return cls(a.model, kt, rest, a.joint, a.motor)

    # ------------------------------------------------------------------ nominal
    @property
    def gain(self) -> float:
        """Nominal q/φ = k_s α / (k_s + k_t) [-]."""
        ks = self.actuator.rotational_stiffness
        return ks * self.actuator.alpha / (ks + self.load_stiffness)

    def nominal(self, phi):
        """Nominal (effect-free) joint angle q [rad] and torque τ [N·m] for motor angles φ."""
        q = self.gain * np.asarray(phi, dtype=float) + self.load_stiffness * self.load_rest / (
            self.actuator.rotational_stiffness + self.load_stiffness)
        return q, self.load_stiffness * (q - self.load_rest)

    # -------------------------------------------------------------------- exact
    def spring_torque(self, delta, effects: list[Effect], values: dict | None = None):
        """τ_s(δ) [N·m] with the spring-stage effects (numpy or CasADi)."""
        tau = self.actuator.rotational_stiffness * delta
        for e in by_stage(effects, "spring") if values is None else [e for e in effects if e.stage == "spring"]:
            tau = e.torque(delta, tau, None if values is None else values[e.name])
        return tau

    def deflection(self, q_tilde: np.ndarray, f: float, effects: list[Effect]) -> np.ndarray:
        """δ solving S(δ) + k_t δ = k_t (q̃ − q_rest) + f (vectorized Newton; S monotone)."""
        kt = self.load_stiffness
        rhs = kt * (np.asarray(q_tilde, dtype=float) - self.load_rest) + f
        h = 1e-7
        slope0 = (self.spring_torque(h, effects) - self.spring_torque(-h, effects)) / (2 * h) + kt
        d = rhs / slope0
        if not by_stage(effects, "spring"):
            return d
        for _ in range(self.newton_iterations):
            g = self.spring_torque(d, effects) + kt * d - rhs
            dg = (self.spring_torque(d + h, effects) - self.spring_torque(d - h, effects)) / (2 * h) + kt
            step = g / dg
            d = d - step
            if np.max(np.abs(step)) < 1e-15 * (1 + np.max(np.abs(d))):
                break
        return d

    def joint_angle(self, q_tilde: np.ndarray, effects: list[Effect]) -> np.ndarray:
        """Equilibrium joint angle q [rad] for the transmission output q̃, with stick/slip."""
        fr = by_stage(effects, "friction")
        if not fr:
            return q_tilde - self.deflection(q_tilde, 0.0, effects)
        Fc = float(sum(e.band() for e in fr))
        lo = q_tilde - self.deflection(q_tilde, Fc, effects)
        hi = q_tilde - self.deflection(q_tilde, -Fc, effects)
        q0 = float(q_tilde[0] - self.deflection(q_tilde[:1], 0.0, effects)[0])
        return clamp_scan(lo, hi, q0)

    def transmission(self, phi_seen: np.ndarray, effects: list[Effect]) -> np.ndarray:
        """q̃ = α T(φ) [rad] with the transmission-stage effects applied in order."""
        u = np.asarray(phi_seen, dtype=float)
        for e in by_stage(effects, "transmission"):
            u = e.exact(u)
        return self.actuator.alpha * u

    def delay(self, effects: list[Effect]) -> float:
        return float(sum(e.delay() for e in by_stage(effects, "timing")))

    def outputs(self, t: np.ndarray, excitation, effects: list[Effect]) -> dict[str, np.ndarray]:
        """Noise-free channels at times t [s]: phi (true), q (with measurement effects), tau."""
        self.check_effects(effects)
        t = np.asarray(t, dtype=float)
        phi = np.asarray(excitation(t), dtype=float)
        d = self.delay(effects)
        phi_seen = phi if d == 0 else np.asarray(excitation(np.maximum(t - d, t[0])), dtype=float)
        q = self.joint_angle(self.transmission(phi_seen, effects), effects)
        tau = self.load_stiffness * (q - self.load_rest)
        q_rec = q
        for e in by_stage(effects, "measurement"):
            if e.channel == "q":
                q_rec = e.measure(q_rec)
            elif e.channel == "tau":
                tau = e.measure(tau)
        return {"phi": phi, "q": q_rec, "tau": tau}

    # ------------------------------------------------------------------- smooth
    def smooth_build(self, effects: list[Effect], dt: float, eps_phi: float = 2e-3, eps_q: float = 5e-4,
                     newton_steps: int = 8, max_delay: float | None = None, window: int | None = None):
        """Callable build(θ, U) -> Y: the smooth chain as CasADi expressions.

        U: motor angle row φ (1×N, numeric or CasADi) sampled every dt [s], or — for any
        subset of N samples of a series sampled every dt — the lag matrix of φ (row j: φ
        j samples of dt before each sample, :meth:`~exo_opt.effects.time_delay.TimeDelay.lag_matrix`
        with ``lag_count(dt, max_delay)`` rows) so that delays interpolate the full-rate input;
        Y: rows (q, τ) (2×N). θ stacks the parameters of ``effects`` (in order, each effect's
        ``parameter_names``), so any subset can be fitted; effects not listed are off.
        Non-smooth parts are smoothed: play corners over eps_phi [rad of φ], stick/slip
        corners over eps_q [rad of q]; the spring equilibrium uses ``newton_steps`` unrolled
        Newton steps; delays up to ``max_delay`` [s] (default: the parameter's upper bound).
        ``window`` (W samples, with a timing effect): U is a windowed lag matrix of
        :meth:`smooth_inputs` — W + 2 lags starting k₀ samples back, then a row holding the
        window's start k₀·dt [s] — and the delay interpolates inside k₀·dt … (k₀ + W)·dt
        (continued linearly beyond, :meth:`~exo_opt.effects.time_delay.TimeDelay.window_weights`:
        a fit that leaves the window is moved to another, whose lags are other data for the
        same function).
        """
        effects = list(effects)
        self.check_effects(effects)
        sizes = [len(e.parameters) for e in effects]
        ks, kt, rest = self.actuator.rotational_stiffness, self.load_stiffness, self.load_rest
        alpha = self.actuator.alpha
        spring_effects = [e for e in effects if e.stage == "spring"]

        def build(theta, U):
            vals, k = {}, 0
            for e, m in zip(effects, sizes):
                vals[e.name] = [theta[k + i] for i in range(m)]
                k += m
            by = lambda st: [e for e in effects if e.stage == st]  # noqa: E731
            u = U[0, :].T
            n = u.shape[0]
            for e in by("timing"):
                top = max_delay if max_delay is not None else e.parameters[0].upper
                if window is not None:
                    u = e.smooth_lagged(U[:-1, :], e.delay(vals[e.name]) - U[-1, 0], dt, window * dt, window)
                else:
                    u = (e.smooth_shift(u, e.delay(vals[e.name]), dt, top) if U.shape[0] == 1 else
                         e.smooth_lagged(U, e.delay(vals[e.name]), dt, top))
            for e in by("transmission"):
                u = e.smooth(u, vals[e.name], eps_phi)
            q_tilde = alpha * u
            spring_theta = [v for e in spring_effects for v in vals[e.name]]
            S = ca.SX if isinstance(theta, ca.SX) or isinstance(U, ca.SX) else ca.MX

            def deflection(rhs):
                d = rhs / (ks + kt)
                if not spring_effects:
                    return d
                dsym = S.sym("d")
                psym = S.sym("p", len(spring_theta))
                pv, j = {}, 0
                for e in spring_effects:
                    pv[e.name] = [psym[j + i] for i in range(len(e.parameters))]
                    j += len(e.parameters)
                g = self.spring_torque(dsym, spring_effects, pv) + kt * dsym
                # one equilibrium per entry of rhs (the whole series, or the first sample alone)
                gf = ca.Function("spring_equilibrium", [dsym, psym], [g, ca.jacobian(g, dsym)]).map(rhs.shape[0])
                pvec = ca.vertcat(*spring_theta)
                for _ in range(newton_steps):
                    gv, dg = gf(d.T, pvec)
                    d = d - (gv.T - rhs) / dg.T
                return d

            base = kt * (q_tilde - rest)
            fr = by("friction")
            if fr:
                Fc = sum(e.band(vals[e.name]) for e in fr)
                lo = q_tilde - deflection(base + Fc)
                hi = q_tilde - deflection(base - Fc)
                q0 = q_tilde[0] - deflection(base[0])
                q = smooth_clamp_function(n, eps_q, "stick_slip")(lo, hi, q0)
            else:
                q = q_tilde - deflection(base)
            tau = kt * (q - rest)
            for e in by("measurement"):
                if e.channel == "q":
                    q = e.measure(q, vals[e.name])
                else:
                    tau = e.measure(tau, vals[e.name])
            return ca.horzcat(q, tau).T

        return build

    def measurement_model(self, effects: list[Effect], dt: float, priors: bool = False, **kw):
        """The chain with ``effects`` as a calibration-engine model (inputs ``phi``, outputs
        ``q`` and ``tau``): parameters ``<effect>.<parameter>`` with the effects' bounds,
        nominal = their current values, prior σ = the effects' ``prior_std`` (``priors``) or
        none. Keyword arguments go to :meth:`smooth_build` (``eps_phi = eps_q = 0``: the exact
        play and stick/slip with almost-everywhere derivatives)."""
        from exo_opt.calibration.models import TrajectoryModel
        from exo_opt.calibration.parameters import ParameterDefault

        params = [ParameterDefault(f"{e.name}.{p.name}", e.values[p.name], p.lower, p.upper,
                                   p.prior_std if priors else np.inf, p.unit)
                  for e in effects for p in e.parameters]
        name = "sea_joint[" + ",".join(e.name for e in effects) + "]"
        model = TrajectoryModel(self.smooth_build(effects, dt, **kw), params, ["phi"], ["q", "tau"], name, symbol="MX")
        model.output_units = {"q": "rad", "tau": "N m"}
        return model

    def smooth_inputs(self, t: np.ndarray, phi: np.ndarray, effects: list[Effect],
                      rows: np.ndarray | None = None, max_delay: float | None = None,
                      window: tuple[int, int] | None = None) -> np.ndarray:
        """The input matrix U :meth:`smooth_build` reads for a recorded φ(t) [rad] (uniformly
        sampled) at the samples ``rows`` (default all): the row φ[rows] (1 × n), or with a
        timing effect among ``effects`` its lag matrix (``lag_count(dt, max_delay)`` × n, row j
        φ j full-rate samples before each row), so a delay interpolates the full-rate input.
        ``window`` = (k₀, W) [samples]: only the W + 2 lags k₀ … k₀ + W + 1 (delays k₀·dt …
        (k₀ + W)·dt) and a last row k₀·dt [s] (``smooth_build(..., window=W)``)."""
        phi = np.asarray(phi, dtype=float)
        sel = np.arange(phi.size) if rows is None else np.asarray(rows, dtype=int)
        timing = [e for e in effects if e.stage == "timing"]
        if not timing:
            return phi[sel][None, :]
        dt = float(np.median(np.diff(np.asarray(t, dtype=float))))
        cls = type(timing[0])
        if window is not None:
            k0, W = (int(v) for v in window)
            return np.vstack([cls.lag_matrix(phi, sel, W + 2, k0), np.full((1, sel.size), k0 * dt)])
        top = max_delay or max(e.parameters[0].upper for e in timing)
        return cls.lag_matrix(phi, sel, cls.lag_count(dt, top))

    def smooth_template(self, effects: list[Effect], dt: float, shape: tuple[int, int], symbol: str = "SX",
                        **kw) -> ca.Function:
        """CasADi Function (θ, U) -> (q, τ) of :meth:`smooth_build` with the input matrix U
        (``shape``, as :meth:`smooth_inputs` makes it for samples every dt [s]) a symbol: the
        same function serves every recording whose inputs have that shape (the data are its
        arguments, not constants of the graph). ``symbol`` "SX": every operation expanded (the
        fastest for CasADi's virtual machine); "MX": the scans and maps kept as loops (compact
        generated C)."""
        build = self.smooth_build(effects, dt, **kw)
        S = ca.MX if symbol == "MX" else ca.SX
        theta = S.sym("theta", int(sum(len(e.parameters) for e in effects)))
        U = S.sym("U", int(shape[0]), int(shape[1]))
        Y = build(theta, U)
        return ca.Function("sea_predict_u", [theta, U], [Y[0, :].T, Y[1, :].T], ["theta", "U"], ["q", "tau"])

    def smooth_function(self, t: np.ndarray, phi: np.ndarray, effects: list[Effect],
                        rows: np.ndarray | None = None, **kw) -> ca.Function:
        """CasADi Function θ -> (q, τ) of :meth:`smooth_build` for a recorded input φ(t)
        (uniformly sampled), at the samples ``rows`` (default all; any increasing subset that
        keeps the input's turning points reproduces the play and stick/slip memory, and
        delays interpolate the full-rate input through its lag matrix, :meth:`smooth_inputs`)."""
        t = np.asarray(t, dtype=float)
        dt = float(np.median(np.diff(t)))
        build = self.smooth_build(effects, dt, **kw)
        U = self.smooth_inputs(t, phi, effects, rows, kw.get("max_delay"))
        theta = ca.SX.sym("theta", int(sum(len(e.parameters) for e in effects)))
        Y = build(theta, ca.DM(U))
        return ca.Function("sea_predict", [theta], [Y[0, :].T, Y[1, :].T], ["theta"], ["q", "tau"])


@dataclass
class SimulatedRecording(Recording):
    """A recording made by the simulator; ``truth`` holds the effects, seed and noise used."""

    truth: dict = field(default_factory=dict)


@dataclass
class Simulator:
    """Produces recordings (columns t, phi, q, tau) of a :class:`SEAJointModel`.

    sample_rate [Hz]; noise: :class:`NoiseSettings`.
    """

    model: SEAJointModel
    sample_rate: float = 500.0
    noise: NoiseSettings = field(default_factory=NoiseSettings)

    def time(self, duration: float) -> np.ndarray:
        n = int(round(duration * self.sample_rate))
        return np.arange(n) / self.sample_rate

    def simulate(self, excitation, duration: float | None = None, effects: list[Effect] | None = None,
                 seed: int = 0, t: np.ndarray | None = None) -> SimulatedRecording:
        """Simulate ``excitation`` (callable φ(t) [rad]) for ``duration`` [s] (default: the
        excitation's) or at the given times ``t``; effects switched on as listed; noise seeded."""
        effects = list(effects or [])
        if t is None:
            duration = duration if duration is not None else getattr(excitation, "duration", None)
            if duration is None or duration <= 0:
                raise ModelError("simulation needs a positive duration")
            t = self.time(duration)
        ch = self.model.outputs(t, excitation, effects)
        rng = np.random.default_rng(seed)
        phi = ch["phi"]
        if self.noise.motor_encoder_bits:
            step = 2 * np.pi / 2 ** self.noise.motor_encoder_bits
            phi = np.round(phi / step) * step
        q = ch["q"] + self.noise.q * rng.standard_normal(t.size)
        tau = ch["tau"] + self.noise.tau * rng.standard_normal(t.size)
        truth = {"effects": {e.name: dict(e.values) for e in effects if not e.is_off}, "seed": seed,
                "sample_rate": self.sample_rate,
                "noise": {"q": self.noise.q, "tau": self.noise.tau, "motor_encoder_bits": self.noise.motor_encoder_bits}}
        return SimulatedRecording({"t": t, "phi": phi, "q": q, "tau": tau}, "simulation", truth=truth)
