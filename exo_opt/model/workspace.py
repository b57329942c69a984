"""Workspace sweeps: close the chain over a grid of independent coordinates.

A sweep evaluates the closed-chain map on a grid (continuation in serpentine order so each
point warm-starts from its neighbour) and records, per point, the full configuration, the
limb Jacobian J = ∂θ/∂q_a, its conditioning, whether the configuration respects every
joint limit, and whether the closure succeeded. The reachable range of motion of each limb
joint is the span of its values over the valid points (Agarwal 2015 Table 3 reports the
active ROM with the device: MCP ≈ 0–72°, PIP ≈ 0–92°).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from exo_opt.errors import ProblemError, UnknownName
from exo_opt.io import atomic_path
from exo_opt.model.kinematics import ClosedChain
from exo_opt.model.system import System


@dataclass
class SweepAxis:
    """One swept independent coordinate: ``n`` values from ``lower`` to ``upper`` [rad or m]."""

    name: str
    lower: float
    upper: float
    n: int

    def values(self) -> np.ndarray:
        return np.linspace(self.lower, self.upper, self.n)


@dataclass
class SweepSpec:
    """Grid of independent coordinates; coordinates not swept stay at ``fixed`` (default:
    their reference value)."""

    axes: list[SweepAxis]
    fixed: dict[str, float] = field(default_factory=dict)

    @classmethod
    def full_range(cls, system: System, names: list[str] | None = None, n: int = 41,
                   fixed: dict[str, float] | None = None) -> "SweepSpec":
        """Sweep the named independent coordinates (default: the actuated ones) over their limits."""
        names = names or [k for k in system.roles["actuated"] if k in system.roles["independent"]]
        axes = []
        for nm in names:
            i = system.index(nm)
            axes.append(SweepAxis(nm, float(system.lower[i]), float(system.upper[i]), n))
        return cls(axes, dict(fixed or {}))


@dataclass
class SweepResult:
    """Everything computed on the grid (N points, serpentine order undone: row-major)."""

    system_name: str
    spec: SweepSpec
    coordinate_names: list[str]
    outputs: list[str]
    inputs: list[str]
    grid: np.ndarray            # N × n_axes values of the swept coordinates
    Q: np.ndarray               # N × nq (NaN where the closure failed)
    J: np.ndarray               # N × n_out × n_in
    condition: np.ndarray       # N, condition number of J (inf where singular)
    closed: np.ndarray          # N bool
    in_limits: np.ndarray       # N bool
    limit_margin: np.ndarray    # N, smallest distance to a joint limit (negative: outside)

    @property
    def valid(self) -> np.ndarray:
        return self.closed & self.in_limits

    def column(self, name: str) -> np.ndarray:
        if name not in self.coordinate_names:
            raise UnknownName("coordinate", name, self.coordinate_names)
        return self.Q[:, self.coordinate_names.index(name)]

    def range_of_motion(self) -> dict[str, tuple[float, float]]:
        """(min, max) of every limb output over the valid points [rad / m]."""
        out = {}
        v = self.valid
        for k, name in enumerate(self.outputs):
            col = self.column(name)[v]
            out[name] = (float(np.min(col)), float(np.max(col))) if col.size else (np.nan, np.nan)
        return out

    def shape(self) -> tuple[int, ...]:
        return tuple(a.n for a in self.spec.axes)

    def write_csv(self, path: str | Path) -> None:
        """One row per grid point: swept values, all coordinates, J entries, flags."""
        cols = [f"{a.name}_cmd" for a in self.spec.axes] + list(self.coordinate_names)
        jn = [f"J_{o}_{i}" for o in self.outputs for i in self.inputs]
        cols += jn + ["condition", "closed", "in_limits"]
        data = np.hstack([
            self.grid, self.Q, self.J.reshape(len(self.Q), -1), self.condition[:, None],
            self.closed[:, None].astype(float), self.in_limits[:, None].astype(float),
        ])
        with atomic_path(path) as tmp:
            np.savetxt(tmp, data, delimiter=",", header=",".join(cols), comments="", fmt="%.10g")

    def summary(self) -> dict:
        rom = self.range_of_motion()
        return {
            "system": self.system_name,
            "points": int(len(self.Q)),
            "closed": int(self.closed.sum()),
            "valid": int(self.valid.sum()),
            "range_of_motion_rad": {k: list(v) for k, v in rom.items()},
            "range_of_motion_deg": {k: [float(np.degrees(v[0])), float(np.degrees(v[1]))] for k, v in rom.items()},
            "max_condition_valid": float(np.nanmax(np.where(self.valid, self.condition, np.nan)))
            if self.valid.any() else None,
        }


def _serpentine(shape: tuple[int, ...]) -> list[tuple[int, ...]]:
    """Grid indices in boustrophedon order (neighbouring points are consecutive)."""
    if len(shape) == 1:
        return [(i,) for i in range(shape[0])]
    out = []
    sub = _serpentine(shape[1:])
    for i in range(shape[0]):
        seq = sub if i % 2 == 0 else sub[::-1]
        out.extend((i,) + s for s in seq)
    return out


def closed_neighbour(k: int, shape: tuple[int, ...], closed: np.ndarray) -> int | None:
    """Flat index of a grid neighbour (±1 along one axis) of point k that is closed, or None."""
    idx = np.unravel_index(k, shape)
    for d in range(len(shape)):
        for step in (-1, 1):
            nb = list(idx)
            nb[d] += step
            if 0 <= nb[d] < shape[d]:
                j = int(np.ravel_multi_index(tuple(nb), shape))
                if closed[j]:
                    return j
    return None


def sweep(system: System, spec: SweepSpec, outputs: list[str] | None = None,
          inputs: list[str] | None = None, chain: ClosedChain | None = None,
          progress: bool = False) -> SweepResult:
    """Close the chain on every grid point of ``spec`` (see module docstring)."""
    chain = chain or ClosedChain(system, outputs=outputs, inputs=inputs)
    ind = chain.independent
    for a in spec.axes:
        if a.name not in ind:
            raise UnknownName("independent coordinate", a.name, ind, where="sweep axis")
        if a.n < 1:
            raise ProblemError(f"sweep axis {a.name}: n must be >= 1")
    for k in spec.fixed:
        if k not in ind:
            raise UnknownName("independent coordinate", k, ind, where="sweep fixed value")
    base = system.q_reference[chain.symbolic.i_ind].copy()
    for k, v in spec.fixed.items():
        base[ind.index(k)] = v
    shape = tuple(a.n for a in spec.axes)
    vals = [a.values() for a in spec.axes]
    order = _serpentine(shape)
    N = int(np.prod(shape))
    flat = {idx: int(np.ravel_multi_index(idx, shape)) for idx in order}
    grid = np.array([[vals[d][i] for d, i in enumerate(idx)] for idx in itertools.product(*[range(n) for n in shape])])
    Qin = np.tile(base, (N, 1))
    for d, a in enumerate(spec.axes):
        Qin[:, ind.index(a.name)] = grid[:, d]
    seq = [flat[idx] for idx in order]
    chain.reset()
    iterator = seq
    if progress:
        from exo_opt.output import progress_bar
        iterator = progress_bar(seq, desc="sweep", unit="pt")
    Q = np.full((N, system.nq), np.nan)
    J = np.full((N, len(chain.outputs), len(chain.inputs)), np.nan)
    closed = np.zeros(N, dtype=bool)
    from exo_opt.errors import ClosureDidNotConverge, SingularConfiguration
    last_good = None
    for k in iterator:
        # warm start from an already closed grid neighbour, else from the last closed point
        j = closed_neighbour(k, shape, closed)
        guess = Q[j] if j is not None else last_good
        try:
            st = chain.evaluate(Qin[k], system.p, guess=guess, robust=last_good is None)
        except (ClosureDidNotConverge, SingularConfiguration):
            continue
        Q[k], J[k], closed[k] = st.q, st.J, True
        last_good = st.q
    cond = np.full(N, np.inf)
    for k in np.flatnonzero(closed):
        s = np.linalg.svd(J[k], compute_uv=False)
        cond[k] = s[0] / s[-1] if s[-1] > 0 else np.inf
    lo, hi = system.lower, system.upper
    margin = np.where(closed, np.min(np.minimum(Q - lo, hi - Q), axis=1, initial=np.inf), -np.inf)
    margin = np.nan_to_num(margin, nan=-np.inf)
    in_limits = closed & (margin >= -1e-9)
    return SweepResult(system.name, spec, list(system.coordinate_names), list(chain.outputs),
                       list(chain.inputs), grid, Q, J, cond, closed, in_limits, margin)


def range_of_motion(system: System, n: int = 41, chain: ClosedChain | None = None) -> dict[str, tuple[float, float]]:
    """Reachable (min, max) of each limb joint over the actuated joints' limits [rad]."""
    return sweep(system, SweepSpec.full_range(system, n=n), chain=chain).range_of_motion()
