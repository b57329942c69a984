"""Optimality criteria of a Fisher information matrix I (n × n, scaled variables, see
:mod:`exo_opt.experiment.fisher`). Every criterion is a *cost*: smaller is better.

* ``d``: −log det I (D-optimal: the volume of the confidence ellipsoid);
* ``a``: tr I⁻¹ (A-optimal: the sum of the parameter variances in prior-scaled units, i.e.
  each variance divided by s², s the calibration's scale, normally the prior σ);
* ``e``: −λ_min(I) (E-optimal: the worst-determined direction);
* ``target``: tr(T I⁻¹) / n_T with T = Σ_v g_v g_vᵀ (g_v = ∂v/∂x / σ_v of each target
  quantity v at each validation pose): the mean predicted variance of the target
  quantities in units of their noise σ².

Functions take a batch of matrices (K, n, n) and return (K,) costs, so a selection
algorithm can score every candidate exchange at once.

Directions no data inform. When a combination of parameters enters no measurement (the
finger's ``l_GH - 0.833·l_FG``: the redundant sensor sees only √(l_FG² + l_GH²)), the data
information M = Σ_k B_kᵀ B_k has a null vector v and λ_min(P + M) = vᵀ P v is the prior's
whatever the design: the ``e`` criterion is then constant (−1 with the calibration's scaling
s = σ_p) and gives the optimizer nothing. :func:`informed_basis` returns an orthonormal basis V
(n × r) of the directions M informs (eigenvalues above rtol·λ_max), and ``e`` is taken over
them, −λ_min(Vᵀ I V) (:func:`reduce`): the worst-determined direction among those the data can
determine at all. ``d``, ``a`` and ``target`` need no such reduction (the null direction adds the
constant log vᵀPv, resp. a constant variance).
"""

from __future__ import annotations

import numpy as np

from exo_opt.errors import UnknownName

CRITERIA = ("d", "a", "e", "target")


def check(name: str) -> str:
    if name not in CRITERIA:
        raise UnknownName("criterion", name, CRITERIA, where="design-experiment")
    return name


def cost(name: str, I: np.ndarray, T: np.ndarray | None = None, n_target: int = 1) -> np.ndarray:
    """Criterion ``name`` of information matrices I ((n, n) or (K, n, n)); smaller is better.
    Singular matrices score +inf for d, a and target."""
    check(name)
    single = I.ndim == 2
    Ib = I[None] if single else I
    Ib = 0.5 * (Ib + np.swapaxes(Ib, 1, 2))
    if name == "e":
        out = -np.linalg.eigvalsh(Ib)[:, 0]
    elif name == "d":
        sign, logdet = np.linalg.slogdet(Ib)
        out = np.where(sign > 0, -logdet, np.inf)
    else:
        try:
            L = np.linalg.cholesky(Ib)
        except np.linalg.LinAlgError:
            out = np.array([cost(name, M, T, n_target) for M in Ib]) if not single else np.array([np.inf])
            return out[0] if single else out
        Li = np.linalg.inv(L)
        if name == "a":
            out = np.sum(Li ** 2, axis=(1, 2))
        else:
            if T is None:
                raise ValueError("the target criterion needs the target matrix T")
            out = np.einsum("kij,jl,kil->k", Li, T, Li) / n_target
    return out[0] if single else out


def target_matrix(g: np.ndarray) -> tuple[np.ndarray, int]:
    """(T = gᵀ g, number of target rows) from the σ-normalized target sensitivities g (m × n)."""
    return g.T @ g, int(g.shape[0])


def informed_basis(M: np.ndarray, rtol: float = 1e-9) -> np.ndarray | None:
    """Orthonormal basis V (n × r) of the directions the data information M (n × n, scaled
    variables, *without* the prior) informs: the eigenvectors with eigenvalue > rtol·λ_max.
    None when every direction is informed (no reduction) or none is."""
    Ms = 0.5 * (M + M.T)
    w, Q = np.linalg.eigh(Ms)
    keep = w > rtol * max(float(w.max()), 0.0)
    if keep.all() or not keep.any():
        return None
    return Q[:, keep]


def uninformed(M: np.ndarray, rtol: float = 1e-9) -> np.ndarray:
    """Orthonormal basis (n × (n − r)) of the directions M leaves without information."""
    Ms = 0.5 * (M + M.T)
    w, Q = np.linalg.eigh(Ms)
    return Q[:, ~(w > rtol * max(float(w.max()), 0.0))]


def reduce(I: np.ndarray, V: np.ndarray | None) -> np.ndarray:
    """Vᵀ I V for one (n, n) or a batch (..., n, n) of information matrices (I itself when V is None)."""
    if V is None:
        return I
    return np.einsum("ia,...ij,jb->...ab", V, I, V)
