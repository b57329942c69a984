"""Time delay: the joint angle and torque channels are recorded late relative to the motor
angle (bus latency; De Groof's 5 ms transport delay).

Recorded y(t) = y_true(t − T_d): a rate-independent model is evaluated at the input it saw
T_d earlier (exact for analytic excitations, linear interpolation of sampled ones; the
smooth part is the same linear interpolation written as weights on the lagged samples, so
the input may itself be symbolic and T_d is a differentiable parameter, with the one-sided
derivative at T_d = 0). The lags can be taken from the full-rate series at any subset of
samples (:meth:`TimeDelay.lag_matrix`), so a decimated fitting copy keeps the full-rate
interpolation. Off: T_d = 0.
"""

from __future__ import annotations

from exo_opt.errors import InvalidValue
import casadi as ca
import numpy as np

from exo_opt.effects import Effect, EffectParameter


class TimeDelay(Effect):
    name = "time_delay"
    stage = "timing"
    parameters = (
        EffectParameter("delay", "s", 0.0, 0.0, 0.2, 0.01, 0.003, 0.010,
                        "lag of the q and tau channels behind phi"),
    )
    signature = ("residual proportional to φ̇ (grows with chirp frequency); input–residual "
                 "cross-correlation peaks at a non-zero lag; phase lag ω T_d")
    confounders = ("coulomb_friction",)

    def delay(self, values=None):
        """T_d [s] (values: (T_d,), CasADi symbols allowed)."""
        return values[0] if values is not None else self.values["delay"]

    @staticmethod
    def shift(t: np.ndarray, x: np.ndarray, delay: float) -> np.ndarray:
        """Exact-on-grid delayed copy x(t − T_d) by linear interpolation (held before t₀)."""
        return np.interp(np.asarray(t) - delay, t, x, left=x[0])

    @staticmethod
    def lag_count(dt: float, max_delay: float) -> int:
        """Number of sample lags j = 0..J+1 the interpolation of a delay in [0, max_delay] uses
        (J = ⌈max_delay/dt⌉)."""
        return int(np.ceil(max_delay / dt - 1e-9)) + 2

    @staticmethod
    def window_weights(delay, dt: float, width: int) -> list:
        """Weights w_j, j = 0..W+1, of x(t_i − T_d) = Σ_j w_j x_{i−j} inside a window of W
        samples (delays 0 … W·dt of the window's lags, :meth:`lag_matrix` with ``first``):
        the linear interpolation of :meth:`lag_weights`, continued linearly beyond the
        window's ends instead of held (s = T_d/dt, k = clip(⌊s⌋, 0, W − 1), φ = s − k):
        a fit that crosses an end keeps a slope to follow and is then moved to the window
        it reached, whose lags are other data."""
        W = int(width)
        s = delay / dt
        k = ca.if_else(s < 0, 0, ca.if_else(s > W - 1, W - 1, ca.floor(s)))
        return TimeDelay._hat(k, s - k, W + 2)

    @staticmethod
    def _hat(k, frac, n: int) -> list:
        """w_j = (1 − φ)[k = j] + φ[k = j − 1], j = 0..n−1: linear interpolation between lags k
        and k + 1 at fraction φ (CasADi symbols allowed)."""
        return [(1 - frac) * (k == j) + (frac * (k == j - 1) if j > 0 else 0) for j in range(n)]

    @staticmethod
    def lag_weights(delay, dt: float, max_delay: float) -> list:
        """Interpolation weights w_j(T_d), j = 0..J+1, of x(t_i − T_d) = Σ_j w_j x_{i−j}.

        With s = T_d/dt clipped to [0, J] (J = ⌈max_delay/dt⌉), k = ⌊s⌋ and the fraction
        φ = s − k: w_j = (1 − φ)[k = j] + φ[k = j − 1], i.e. linear interpolation between the
        two neighbouring samples. Piecewise linear in T_d (CasADi symbols allowed); since ⌊·⌋
        has zero derivative, the derivative at a whole number of samples — T_d = 0, where
        "off" sits, in particular — is the one-sided one towards longer delays, never zero."""
        n_lags = TimeDelay.lag_count(dt, max_delay)
        J = n_lags - 2
        s = delay / dt
        s = ca.if_else(s < 0, 0, ca.if_else(s > J, J, s))  # the branch taken at a tie keeps ds/dT_d
        k = ca.floor(s)
        return TimeDelay._hat(k, s - k, n_lags)

    @staticmethod
    def lag_matrix(x: np.ndarray, rows: np.ndarray, n_lags: int, first: int = 0) -> np.ndarray:
        """(n_lags × len(rows)) numeric lags of a full-rate series: L[j, i] = x[rows_i − first − j]
        (x₀ before the first sample); ``first`` > 0 starts the lags at that many samples (a
        window of delays first·dt … (first + n_lags − 2)·dt)."""
        x = np.asarray(x, dtype=float)
        idx = np.asarray(rows, dtype=int)[None, :] - int(first) - np.arange(n_lags)[:, None]
        return x[np.maximum(idx, 0)]

    @staticmethod
    def smooth_lagged(L, delay, dt: float, max_delay: float, window: int | None = None):
        """x(t_i − T_d) (n×1) from the lags L (n_lags × n, numeric or CasADi; row j holds x
        j full-rate samples before each evaluated sample, see :meth:`lag_matrix`). The
        evaluated samples may be any subset of the full-rate series (a decimated copy keeps
        the exact full-rate interpolation). ``window`` W: L holds the lags of a window
        (:meth:`window_weights`; ``max_delay`` unused)."""
        w = TimeDelay.lag_weights(delay, dt, max_delay) if window is None else TimeDelay.window_weights(delay, dt, window)
        if L.shape[0] != len(w):
            raise InvalidValue(f"lag matrix has {L.shape[0]} rows, the delay range needs {len(w)}")
        out = 0
        for j, wj in enumerate(w):
            out = out + wj * L[j, :].T
        return out

    @staticmethod
    def smooth_shift(x, delay, dt: float, max_delay: float):
        """x(t − T_d) for a uniformly sampled column x (n×1, numeric or CasADi) and a
        (symbolic) delay: Σ_j w_j(T_d) x_{i−j} with the weights of :meth:`lag_weights`
        (x_{i−j} = x₀ before t₀); exact linear interpolation for 0 ≤ T_d ≤ max_delay."""
        n = x.shape[0]
        out = 0
        for j, wj in enumerate(TimeDelay.lag_weights(delay, dt, max_delay)):
            if j > n - 1:
                break
            shifted = x if j == 0 else ca.vertcat(ca.repmat(x[0], j, 1), x[: n - j])
            out = out + wj * shifted
        return out
