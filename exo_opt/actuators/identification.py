"""Measurement models for actuator identification with the calibration engine.

Each model predicts recorded channels from recorded inputs and parameters θ, as smooth
CasADi expressions for the NLP (:meth:`symbolic`) and with the exact numeric model for
evaluation and reporting (:meth:`predict`), so RMS before/after are those of the real
(non-smooth) model:

- :class:`BacklashModel` (Yun eq. 5, Fig. 4): q = g α BL(φ; c_r, c_l), θ = (α, c_r, c_l);
  g = k_s/(k_s + k_load) is the quasi-static load factor (1 when unloaded).
- :class:`SEATorqueModel` (Yun eq. 5–6, Fig. 9): τ̂ = k_s (α BL(φ) − q), θ = (k_s, α, c_r, c_l).
- :class:`SpringRateModel` (De Groof Fig. 5): τ = K φ + τ₀, θ = (K, τ₀).
- :class:`PlantFrequencyModel` (De Groof eq. 7): log|P(jω)| and ∠P(jω) of
  K N e^{−jωT_d}/(I(jω)² + B jω + K), θ = (N, K, B, I, T_d), fitted to an estimated
  frequency response (:func:`exo_opt.signals.metrics.transfer_estimate`).

Helpers: :func:`direction_reversals` (is backlash identifiable from this excitation?) and
:func:`backlash_initial_guess` (exact engaged-side classification + linear least squares,
the warm start of the NLP).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from exo_opt.calibration.models import MeasurementModel
from exo_opt.calibration.parameters import ParameterDefault
from exo_opt.signals.play import play, smooth_clamp_function
from exo_opt.actuators.bowden_sea import BowdenSEA


def direction_reversals(x: np.ndarray, swing: float) -> int:
    """Number of direction reversals of x after which x travels at least ``swing`` back
    from its turning point (hysteresis counting: wiggles smaller than swing are ignored)."""
    x = np.asarray(x, dtype=float).reshape(-1)
    if x.size < 2 or swing <= 0:
        return 0
    count, direction = 0, 0
    hi = lo = float(x[0])
    for v in x[1:].tolist():  # one pass; sequential by nature
        if direction == 0:
            hi, lo = max(hi, v), min(lo, v)
            if v - lo >= swing:
                direction, hi = 1, v
            elif hi - v >= swing:
                direction, lo = -1, v
        elif direction == 1:
            if v > hi:
                hi = v
            elif hi - v >= swing:
                count, direction, lo = count + 1, -1, v
        else:
            if v < lo:
                lo = v
            elif v - lo >= swing:
                count, direction, hi = count + 1, 1, v
    return count


def backlash_initial_guess(phi: np.ndarray, q: np.ndarray, gain: float = 1.0,
                           iterations: int = 20) -> tuple[float, float, float]:
    """(α, c_r, c_l) from q ≈ g α BL(φ): a common-slope line fit on rising / falling samples,
    then alternating exact engaged-side classification (play with the current offsets) and
    linear least squares in (α, α c_r, α c_l) on the engaged samples."""
    phi = np.asarray(phi, float)
    y = np.asarray(q, float) / gain
    d = np.sign(np.diff(phi, prepend=phi[0]))
    rising, falling = d > 0, d < 0

    def solve(r, f):
        M = np.zeros((r.sum() + f.sum(), 3))
        M[: r.sum(), 0], M[: r.sum(), 1] = phi[r], -1.0
        M[r.sum():, 0], M[r.sum():, 2] = phi[f], -1.0
        sol, *_ = np.linalg.lstsq(M, np.concatenate([y[r], y[f]]), rcond=None)
        a = sol[0] if sol[0] != 0 else 1.0
        cr, cl = sol[1] / a, sol[2] / a
        if cl > cr:
            cr = cl = 0.5 * (cr + cl)
        return float(a), float(cr), float(cl)

    if not (rising.any() and falling.any()):
        a = float(np.polyfit(phi, y, 1)[0]) if np.ptp(phi) > 0 else 1.0
        return a, 0.0, 0.0
    a, cr, cl = solve(rising, falling)
    for _ in range(iterations):
        u = play(phi, cr, cl)
        r = np.abs(u - (phi - cr)) <= 1e-12
        f = (np.abs(u - (phi - cl)) <= 1e-12) & ~r
        if r.sum() < 2 or f.sum() < 2:
            break
        a2, cr2, cl2 = solve(r, f)
        done = abs(cr2 - cr) + abs(cl2 - cl) < 1e-12
        a, cr, cl = a2, cr2, cl2
        if done:
            break
    return a, max(cr, 0.0), min(cl, 0.0)


class _SmoothPlayModel(MeasurementModel):
    """Shared parts of models with a backlash play on the motor angle (MX: the recursion
    stays one ``mapaccum`` node, cheap to set up for long recordings)."""

    pointwise = False
    symbol = "MX"
    expandable = False

    def __init__(self, actuator: BowdenSEA, eps: float):
        self.actuator = actuator
        self.eps = float(eps)

    def _smooth_play(self, phi_row, c_r, c_l):
        n = phi_row.shape[1]
        phi = phi_row.T
        return smooth_clamp_function(n, self.eps)(phi - c_r, phi - c_l, phi[0]).T

    def _backlash_params(self):
        a = self.actuator
        return [ParameterDefault("c_r", a.c_r, 0.0, 0.5, np.inf, "rad"),
                ParameterDefault("c_l", a.c_l, -0.5, 0.0, np.inf, "rad")]


class BacklashModel(_SmoothPlayModel):
    """q = g α BL(φ; c_r, c_l) (unloaded: g = 1). θ = (alpha, c_r, c_l).

    eps: smoothing of the play corners in the NLP [rad of motor angle]; 0: the exact play."""

    name = "bowden_backlash"
    inputs = ["phi"]
    outputs = ["q"]
    output_units = {"q": "rad"}
    angle_inputs = ["phi"]
    angle_outputs = ["q"]

    def __init__(self, actuator: BowdenSEA, load_gain: float = 1.0, eps: float = 0.0):
        super().__init__(actuator, eps)
        self.load_gain = float(load_gain)

    def parameter_defaults(self):
        return [ParameterDefault("alpha", self.actuator.alpha, 0.05, 20.0, np.inf, "1"),
                *self._backlash_params()]

    def symbolic(self, theta, U, A, Z):
        Y = self.load_gain * theta[0] * self._smooth_play(U[0, :], theta[1], theta[2])
        return Y, ca.MX.zeros(0, 1)

    def predict(self, theta, U):
        a, cr, cl = (float(v) for v in theta[:3])
        return (self.load_gain * a * play(U[0], cr, min(cl, cr))).reshape(1, -1)


class SEATorqueModel(_SmoothPlayModel):
    """τ̂ = k_s (α BL(φ; c_r, c_l) − q) (Yun eq. 5–6). θ = (k_s, alpha, c_r, c_l)."""

    name = "sea_torque_estimate"
    inputs = ["phi", "q"]
    outputs = ["tau"]
    output_units = {"tau": "N m"}
    angle_inputs = ["phi", "q"]

    def __init__(self, actuator: BowdenSEA, eps: float = 0.0):
        super().__init__(actuator, eps)

    def parameter_defaults(self):
        a = self.actuator
        return [ParameterDefault("k_s", a.rotational_stiffness, 1e-4, 1e4, np.inf, "N m/rad"),
                ParameterDefault("alpha", a.alpha, 0.05, 20.0, np.inf, "1"),
                *self._backlash_params()]

    def symbolic(self, theta, U, A, Z):
        qt = theta[1] * self._smooth_play(U[0, :], theta[2], theta[3])
        return theta[0] * (qt - U[1, :]), ca.MX.zeros(0, 1)

    def predict(self, theta, U):
        ks, a, cr, cl = (float(v) for v in theta[:4])
        return (ks * (a * play(U[0], cr, min(cl, cr)) - U[1])).reshape(1, -1)


class SpringRateModel(MeasurementModel):
    """τ = K φ + τ₀ on deflection φ [rad]; θ = (K [N·m/rad], tau0 [N·m])."""

    name = "spring_rate"
    inputs = ["deflection"]
    outputs = ["torque"]
    output_units = {"torque": "N m"}

    def __init__(self, nominal_stiffness: float = 1.0, torque_range: float = 1.0):
        """torque_range [N·m]: bound on |τ₀| (the largest measured |τ|; sets its scale)."""
        self.nominal_stiffness = float(nominal_stiffness)
        self.torque_range = float(torque_range)

    def parameter_defaults(self):
        r = self.torque_range
        return [ParameterDefault("K", self.nominal_stiffness, 0.0, np.inf, np.inf, "N m/rad"),
                ParameterDefault("tau0", 0.0, -r, r, np.inf, "N m")]

    def symbolic(self, theta, U, A, Z):
        return theta[0] * U[0, :] + theta[1], (ca.SX if isinstance(theta, ca.SX) else ca.MX).zeros(0, 1)


class PlantFrequencyModel(MeasurementModel):
    """log|P(jω)| and unwrapped ∠P(jω) [rad] of the locked-output plant (De Groof eq. 7)
    at angular frequencies ω [rad/s] (input column ``omega``).

    The phase of the rational part is −atan2(Bω, K − Iω²) ∈ (−π, 0], continuous in ω;
    the delay adds −ω T_d. A command held over the sample period ``hold`` [s] (zero-order
    hold, as a digital controller's output) adds its own e^{−jω h/2} sinc(ω h/2), so T_d is
    the transport delay alone. θ = (N, K, B, I, T_d)."""

    name = "locked_output_plant"
    inputs = ["omega"]
    outputs = ["log_magnitude", "phase"]
    output_units = {"log_magnitude": "1", "phase": "rad"}

    def __init__(self, plant, hold: float = 0.0):
        self.plant = plant
        self.hold = float(hold)

    def parameter_defaults(self):
        p = self.plant
        return [ParameterDefault("N", p.gain, 1.0, 500.0, np.inf, "1"),
                ParameterDefault("K", p.stiffness, 1.0, 1e5, np.inf, "N m/rad"),
                ParameterDefault("B", p.damping, 0.0, 1e3, np.inf, "N m s/rad"),
                ParameterDefault("I", p.inertia, 1e-4, 100.0, np.inf, "kg m^2"),
                ParameterDefault("delay", p.delay, 0.0, 0.1, np.inf, "s")]

    def symbolic(self, theta, U, A, Z):
        N, K, B, I, Td = (theta[i] for i in range(5))
        w = U[0, :]
        re = K - I * w ** 2
        im = B * w
        logmag = ca.log(K * N) - 0.5 * ca.log(re ** 2 + im ** 2)
        phase = -ca.atan2(im, re) - w * Td
        if self.hold > 0:
            x = w * self.hold / 2
            logmag = logmag + ca.log(ca.sin(x) / x)
            phase = phase - x
        S = ca.SX if isinstance(theta, ca.SX) else ca.MX
        return ca.vertcat(logmag, phase), S.zeros(0, 1)


class PlantTimeModel(MeasurementModel):
    """Spring torque τ(t) of the locked-output plant (De Groof eq. 7) driven by the recorded
    motor-torque command u(t), sampled every dt [s]: I τ̈ + B τ̇ + K τ = K N u(t − T_d),
    starting at rest. The NLP integrates it with one RK4 step per sample (input held over
    the step, as the zero-order-hold data) inside a ``mapaccum``; the delay is the
    hat-weight linear interpolation of :meth:`exo_opt.effects.time_delay.TimeDelay.smooth_shift`.
    :meth:`predict` uses the exact zero-order-hold discretization. θ = (N, K, B, I, T_d)."""

    name = "locked_output_plant_time"
    inputs = ["u"]
    outputs = ["tau"]
    output_units = {"tau": "N m"}
    pointwise = False
    symbol = "MX"
    expandable = False

    def __init__(self, plant, dt: float, max_delay: float = 0.02):
        self.plant = plant
        self.dt = float(dt)
        self.max_delay = float(max_delay)

    def parameter_defaults(self):
        out = PlantFrequencyModel(self.plant).parameter_defaults()
        out[-1] = ParameterDefault("delay", self.plant.delay, 0.0, self.max_delay, np.inf, "s")
        return out

    def _chunk(self, B: int) -> ca.Function:
        """B RK4 steps in one SX function: (x, [u_1..u_B; N, K, B, I]) -> (x_B, τ after each step)."""
        x = ca.SX.sym("x", 2)
        u = ca.SX.sym("u", B)
        p = ca.SX.sym("p", 4)
        N, K, Bd, I = (p[i] for i in range(4))
        h = self.dt
        z, out = x, []
        for k in range(B):
            def f(w, uk=u[k]):
                return ca.vertcat(w[1], (K * N * uk - Bd * w[1] - K * w[0]) / I)

            k1 = f(z)
            k2 = f(z + h / 2 * k1)
            k3 = f(z + h / 2 * k2)
            k4 = f(z + h * k3)
            z = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            out.append(z[0])
        return ca.Function("plant_rk4_chunk", [x, ca.vertcat(u, p)], [z, ca.vertcat(*out)])

    def symbolic(self, theta, U, A, Z):
        from exo_opt.effects.time_delay import TimeDelay

        n = U.shape[1]
        u = TimeDelay.smooth_shift(U[0, :].T, theta[4], self.dt, self.max_delay)
        B = max(1, min(32, n))
        m = -(-n // B)
        pad = m * B - n
        if pad:
            u = ca.vertcat(u, ca.repmat(u[n - 1], pad, 1))
        args = ca.vertcat(ca.reshape(u, B, m), ca.repmat(theta[0:4], 1, m))
        _, Ys = self._chunk(B).mapaccum("plant_sim", m)(ca.DM.zeros(2), args)
        # sample k holds the state reached after the input held over [t_{k−1}, t_k)
        Y = ca.horzcat(ca.MX.zeros(1, 1), ca.vec(Ys)[: n - 1].T)
        return Y, ca.MX.zeros(0, 1)

    def predict(self, theta, U):
        from exo_opt.actuators.harmonic_drive_sea import LockedOutputPlant

        N, K, B, I, Td = (float(v) for v in theta[:5])
        t = np.arange(U.shape[1]) * self.dt
        return LockedOutputPlant(N, K, B, I, Td).simulate(t, U[0]).reshape(1, -1)


def plant_initial_guess(frequency: np.ndarray, magnitude: np.ndarray, phase: np.ndarray,
                        stiffness: float) -> dict:
    """Start values (N, B, I, T_d) of the locked-output plant from its frequency response,
    K known, by two linear least-squares problems:

    1/|P|² = a + b ω² + c ω⁴ with a = 1/N², b = (B² − 2KI)/(KN)², c = (I/(KN))²
    (equation error |P|²(a + bω² + cω⁴) − 1), then T_d from the phase left after the
    rational part, ∠P + atan2(Bω, K − Iω²) ≈ −ω T_d."""
    w = 2 * np.pi * np.asarray(frequency, float)
    m2 = np.asarray(magnitude, float) ** 2
    K = float(stiffness)
    A = m2[:, None] * np.column_stack([np.ones_like(w), w ** 2, w ** 4])
    (a, b, c), *_ = np.linalg.lstsq(A, np.ones_like(w), rcond=None)
    N = 1 / np.sqrt(a) if a > 0 else float(np.sqrt(np.max(m2)))
    I = K * N * np.sqrt(c) if c > 0 else 1.0
    B = float(np.sqrt(max(b * (K * N) ** 2 + 2 * K * I, 0.0)))
    rest = np.asarray(phase, float) + np.arctan2(B * w, K - I * w ** 2)
    Td = float(max(-(w @ rest) / (w @ w), 0.0))
    return {"N": float(N), "B": B, "I": float(I), "delay": Td}
