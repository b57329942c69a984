"""The play operator (backlash with memory) and its smooth, CasADi-differentiable version.

Exact play. For an input sequence x_k and an engaged band [x_k − c_r, x_k − c_l]
(c_l ≤ c_r), the output with memory is

    y_k = clip(y_{k−1}, lo_k, hi_k),      lo_k = x_k − c_r,  hi_k = x_k − c_l,

i.e. y follows x − c_r while x pushes up, x − c_l while it pulls down, and holds its last
value in between (Yun et al., eq. 5, with y = q̃/α). The same recursion with general
bounds lo_k ≤ hi_k describes any rate-independent stick/slip with memory (Coulomb
friction in a quasi-static spring chain).

Clamps compose into clamps, clip(clip(y, a₁, b₁), a₂, b₂) = clip(y, clip(a₁, a₂, b₂),
clip(b₁, a₂, b₂)), so the recursion is an associative prefix scan: :func:`clamp_scan`
evaluates it exactly (bit-identical to the sequential loop: only min/max) with ⌈log₂ n⌉
vectorized numpy passes instead of n Python steps.

Smooth play. :func:`smooth_clip` replaces the two kinks of clip by softplus corners of
width ``eps`` (same units as y); :func:`smooth_clamp_function` builds the recursion as a
CasADi ``mapaccum`` so it can sit inside NLPs (derivatives w.r.t. the bounds, hence the
backlash or friction parameters). As eps → 0 it converges to the exact play.
"""

from __future__ import annotations

from exo_opt.errors import InvalidValue
import casadi as ca
import numpy as np


def clamp_scan(lo: np.ndarray, hi: np.ndarray, y0: float) -> np.ndarray:
    """y_k = clip(y_{k−1}, lo_k, hi_k) for k = 0..n−1 with y_{−1} = y0 (exact, vectorized).

    lo, hi: bound sequences (n,), lo ≤ hi elementwise; y0: state before the first sample.
    """
    a = np.array(lo, dtype=float).reshape(-1).copy()
    b = np.array(hi, dtype=float).reshape(-1).copy()
    if a.shape != b.shape:
        raise InvalidValue("lo and hi must have the same length")
    if np.any(a > b):
        raise InvalidValue("clamp_scan needs lo <= hi everywhere")
    n = a.shape[0]
    d = 1
    while d < n:
        # F_k <- f_k ∘ F_{k−d} for k ≥ d (Hillis–Steele inclusive scan)
        a_prev, b_prev = a[:-d], b[:-d]
        a_new = np.minimum(np.maximum(a_prev, a[d:]), b[d:])
        b_new = np.minimum(np.maximum(b_prev, a[d:]), b[d:])
        a[d:], b[d:] = a_new, b_new
        d *= 2
    return np.minimum(np.maximum(float(y0), a), b)


def clamp_loop(lo: np.ndarray, hi: np.ndarray, y0: float) -> np.ndarray:
    """Reference sequential implementation of :func:`clamp_scan` (one Python step per sample)."""
    out = np.empty(len(lo))
    y = float(y0)
    for k in range(len(lo)):
        y = min(max(y, lo[k]), hi[k])
        out[k] = y
    return out


def play(x: np.ndarray, c_r: float, c_l: float, y0: float | None = None) -> np.ndarray:
    """Exact play operator: output y with y = x − c_r pushing up, x − c_l pulling down.

    x: input sequence; c_r ≥ c_l: right / left offsets (units of x); y0: output before the
    first sample (default: x₀ clipped into the first band, i.e. no offset at rest).
    """
    x = np.asarray(x, dtype=float).reshape(-1)
    if c_l > c_r:
        raise InvalidValue(f"play needs c_l <= c_r (got c_l={c_l}, c_r={c_r})")
    if y0 is None:
        y0 = float(np.clip(x[0], x[0] - c_r, x[0] - c_l)) if x.size else 0.0
    return clamp_scan(x - c_r, x - c_l, y0)


def softplus(x, eps):
    """ε·log(1 + exp(x/ε)), overflow-safe; works on numpy arrays and CasADi expressions."""
    if isinstance(x, (ca.SX, ca.MX, ca.DM)):
        return ca.fmax(x, 0) + eps * ca.log1p(ca.exp(-ca.fabs(x) / eps))
    x = np.asarray(x, dtype=float)
    return np.maximum(x, 0) + eps * np.log1p(np.exp(-np.abs(x) / eps))


def smooth_clip(y, lo, hi, eps):
    """Smooth clip(y, lo, hi) = lo + sp(y − lo) − sp(y − hi) with softplus corners of width eps.

    Exact to within eps·log 2 at the corners and to exp(−d/eps) at distance d from them.
    eps = 0 gives the exact clip (CasADi: fmin/fmax, derivatives defined almost everywhere:
    the engaged side's, which is what Gauss–Newton on the piecewise-linear play needs).
    """
    if eps == 0:
        if isinstance(y, (ca.SX, ca.MX, ca.DM)) or isinstance(lo, (ca.SX, ca.MX, ca.DM)):
            return ca.fmin(ca.fmax(y, lo), hi)
        return np.minimum(np.maximum(y, lo), hi)
    return lo + softplus(y - lo, eps) - softplus(y - hi, eps)


def smooth_clamp_function(n: int, eps: float, name: str = "smooth_play", chunk: int = 64) -> ca.Function:
    """CasADi Function (lo[n], hi[n], y0) -> y[n] of the smooth recursion
    y_k = smooth_clip(y_{k−1}, lo_k, hi_k; eps).

    Built with ``mapaccum`` over chunks of ``chunk`` samples (each chunk one SX function of
    ``chunk`` unrolled steps): the graph stays small for long recordings and the per-call
    overhead is paid once per chunk; derivatives by algorithmic differentiation through the
    recursion. The input is padded with its last sample to a whole number of chunks.
    """
    B = max(1, min(int(chunk), n))
    m = -(-n // B)  # chunks
    y = ca.SX.sym("y")
    lo = ca.SX.sym("lo", B)
    hi = ca.SX.sym("hi", B)
    ys, yk = [], y
    for k in range(B):
        yk = smooth_clip(yk, lo[k], hi[k], eps)
        ys.append(yk)
    step = ca.Function(f"{name}_chunk", [y, ca.vertcat(lo, hi)], [yk, ca.vertcat(*ys)])
    acc = step.mapaccum(f"{name}_acc", m)
    LO = ca.MX.sym("lo", n)
    HI = ca.MX.sym("hi", n)
    Y0 = ca.MX.sym("y0")
    pad = m * B - n
    lo_p = ca.vertcat(LO, ca.repmat(LO[n - 1], pad, 1)) if pad else LO
    hi_p = ca.vertcat(HI, ca.repmat(HI[n - 1], pad, 1)) if pad else HI
    args = ca.vertcat(ca.reshape(lo_p, B, m), ca.reshape(hi_p, B, m))
    _, Ys = acc(Y0, args)
    Y = ca.vec(Ys)[:n]
    return ca.Function(name, [LO, HI, Y0], [Y], ["lo", "hi", "y0"], ["y"])


def turning_points(u: np.ndarray) -> np.ndarray:
    """Indices of the turning points of a series: the first sample of each extreme plateau
    (where the direction of motion reverses), in order."""
    u = np.asarray(u, dtype=float)
    if u.size < 3:
        return np.zeros(0, dtype=int)
    d = np.sign(np.diff(u))
    idx = np.flatnonzero(d)
    if idx.size < 2:
        return np.zeros(0, dtype=int)
    s = d[idx]
    ends = idx[1:][s[1:] != s[:-1]]  # the step into the new direction leaves a turning plateau's last sample
    # first sample of each plateau: walk back over equal values (vectorised by run starts)
    run_start = np.concatenate([[0], np.flatnonzero(np.diff(u) != 0) + 1])
    return run_start[np.searchsorted(run_start, ends, side="right") - 1]


def memory_rows(u: np.ndarray, decimate: int, after: int = 0, first: int = 0,
                turning: np.ndarray | None = None) -> np.ndarray:
    """Rows of a decimated copy of a series that keeps rate-independent memory exact.

    Every ``decimate``-th row plus, for every turning point p of the input u
    (:func:`turning_points`), the rows p + first … p + first + after. The play and any clamp
    recursion driven by u depend on the input only through its extremes, so on these rows
    they equal the full-rate recursion whatever the decimation; ``after`` covers an input
    delayed by up to ``after`` − 1 samples (its extremes come that much later), and
    ``first`` > 0 one delayed by ``first`` … ``first + after − 1`` samples only.
    ``turning``: u's :func:`turning_points` when already known.
    """
    u = np.asarray(u, dtype=float)
    base = np.arange(0, u.size, max(1, int(decimate)))
    starts = turning_points(u) if turning is None else np.asarray(turning, dtype=int)
    if starts.size == 0:
        return base
    extra = (starts[:, None] + int(first) + np.arange(int(after) + 1)[None, :]).ravel()
    extra = extra[extra < u.size]
    return np.union1d(base, extra)
