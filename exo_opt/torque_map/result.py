"""A torque map on a workspace grid: arrays with axes and units, files, and lookup.

A :class:`TorqueMap` holds, for a regular grid of 1 or 2 workspace coordinates
(:class:`MapAxis`), named arrays (:class:`MapArray`) of shape ``grid + component dims`` with
their unit, description and component labels, plus the boolean masks

* ``closed`` — the kinematic chain closed at the point,
* ``in_limits`` — every joint within its limits,
* ``singular`` — the transmission is (near) singular there (condition above the bound or a
  closure that failed on a singular Jacobian),
* ``valid`` = closed ∧ in_limits ∧ ¬singular (arrays are NaN where not valid).

Files: :meth:`TorqueMap.write_npz` (compressed, axes and masks included, units and labels as
JSON metadata; :meth:`TorqueMap.load` reads it back), :meth:`TorqueMap.write_csv` (one row
per grid point, small grids), :meth:`TorqueMap.summary` (plain JSON). :meth:`TorqueMap.lookup`
gives a multilinear interpolator for controllers (NaN inside cells touching invalid points).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from exo_opt.config import format_quantity, format_range, unit_label
from exo_opt.errors import InputFileError, ProblemError, UnknownName
from exo_opt.io import atomic_path, to_jsonable


@dataclass
class MapAxis:
    """A grid axis: coordinate name, values (increasing), unit."""

    name: str
    values: np.ndarray
    unit: str = "rad"

    @classmethod
    def linspace(cls, name: str, lower: float, upper: float, n: int, unit: str = "rad") -> "MapAxis":
        if n < 1:
            raise ProblemError(f"axis {name}: n must be >= 1")
        if n > 1 and not upper > lower:
            raise ProblemError(f"axis {name}: upper ({upper}) must be above lower ({lower})")
        return cls(name, np.linspace(lower, upper, int(n)), unit)


@dataclass
class MapArray:
    """data: grid shape + component shape; unit; description; labels: per component dim."""

    name: str
    data: np.ndarray
    unit: str
    description: str
    labels: list[list[str]] = field(default_factory=list)

    def meta(self) -> dict:
        return {"unit": self.unit, "description": self.description, "labels": self.labels,
                "shape": list(self.data.shape)}


class TorqueMap:
    """The result of a torque-map problem (see module docstring)."""

    def __init__(self, kind: str, system: str, axes: list[MapAxis], arrays: dict[str, MapArray],
                 closed: np.ndarray, in_limits: np.ndarray, singular: np.ndarray, meta: dict | None = None):
        self.kind, self.system, self.axes = kind, system, list(axes)
        self.arrays = dict(arrays)
        self.closed = np.asarray(closed, bool)
        self.in_limits = np.asarray(in_limits, bool)
        self.singular = np.asarray(singular, bool)
        self.meta = dict(meta or {})
        shape = self.shape
        for m in (self.closed, self.in_limits, self.singular):
            if m.shape != shape:
                raise ProblemError(f"mask shape {m.shape} does not match the grid {shape}")
        for a in self.arrays.values():
            if a.data.shape[:len(shape)] != shape:
                raise ProblemError(f"array {a.name}: shape {a.data.shape} does not start with the grid {shape}")

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(a.values) for a in self.axes)

    @property
    def valid(self) -> np.ndarray:
        return self.closed & self.in_limits & ~self.singular

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self.arrays:
            raise UnknownName("torque-map array", name, sorted(self.arrays))
        return self.arrays[name].data

    def grid(self) -> np.ndarray:
        """(N × n_axes) coordinates of the grid points in row-major order."""
        mesh = np.meshgrid(*[a.values for a in self.axes], indexing="ij")
        return np.stack([m.ravel() for m in mesh], axis=1)

    # ------------------------------------------------------------------ files
    def metadata(self) -> dict:
        return {"kind": self.kind, "system": self.system,
                "axes": [{"name": a.name, "unit": a.unit, "n": len(a.values)} for a in self.axes],
                "arrays": {k: v.meta() for k, v in self.arrays.items()}, "meta": to_jsonable(self.meta),
                "masks": ["closed", "in_limits", "singular", "valid"]}

    def write_npz(self, path: str | Path) -> Path:
        path = Path(path)
        data = {f"axis_{a.name}": a.values for a in self.axes}
        data.update({k: v.data for k, v in self.arrays.items()})
        data.update(closed=self.closed, in_limits=self.in_limits, singular=self.singular, valid=self.valid,
                    metadata=np.array(json.dumps(self.metadata())))
        with atomic_path(path, suffix=".npz") as tmp:
            with open(tmp, "wb") as fh:
                np.savez_compressed(fh, **data)
        return path

    @classmethod
    def load(cls, path: str | Path) -> "TorqueMap":
        path = Path(path)
        if not path.exists():
            raise InputFileError(str(path), "file not found")
        try:
            z = np.load(path, allow_pickle=False)
            meta = json.loads(str(z["metadata"]))
        except (OSError, ValueError, KeyError) as exc:
            raise InputFileError(str(path), f"not a torque-map file: {exc}") from None
        axes = [MapAxis(a["name"], z[f"axis_{a['name']}"], a["unit"]) for a in meta["axes"]]
        arrays = {k: MapArray(k, z[k], m["unit"], m["description"], m["labels"]) for k, m in meta["arrays"].items()}
        return cls(meta["kind"], meta["system"], axes, arrays, z["closed"], z["in_limits"], z["singular"], meta["meta"])

    def columns(self) -> list[tuple[str, np.ndarray]]:
        """Flat (name, values per grid point) columns for CSV."""
        N = int(np.prod(self.shape))
        cols = [(f"{a.name} [{a.unit}]", g) for a, g in zip(self.axes, self.grid().T)]
        for k, a in self.arrays.items():
            comp = a.data.reshape(N, -1)
            labs = _component_names(a, len(self.shape))
            for j in range(comp.shape[1]):
                cols.append((f"{k}{labs[j]} [{a.unit}]", comp[:, j]))
        for k in ("closed", "in_limits", "singular", "valid"):
            cols.append((k, getattr(self, k).ravel().astype(float)))
        return cols

    def write_csv(self, path: str | Path) -> Path:
        cols = self.columns()
        header = ",".join(c[0] for c in cols)
        data = np.column_stack([c[1] for c in cols])
        with atomic_path(path) as tmp:
            np.savetxt(tmp, data, delimiter=",", header=header, comments="", fmt="%.10g")
        return Path(path)

    def summary(self) -> dict:
        v = self.valid
        out = {"kind": self.kind, "system": self.system, "grid": list(self.shape),
               "axes": [{"name": a.name, "unit": a.unit, "lower": float(a.values[0]), "upper": float(a.values[-1]),
                         "n": len(a.values)} for a in self.axes],
               "points": int(v.size), "closed": int(self.closed.sum()), "in_limits": int((self.closed & self.in_limits).sum()),
               "singular": int(self.singular.sum()), "valid": int(v.sum()), "ranges": {}}
        for k, a in self.arrays.items():
            d = a.data[v] if v.any() else np.zeros((0,))
            d = d[np.isfinite(d)] if d.size else d
            out["ranges"][k] = {"unit": a.unit, "min": float(d.min()) if d.size else None,
                                "max": float(d.max()) if d.size else None}
        out["meta"] = to_jsonable(self.meta)
        return out

    # ----------------------------------------------------------------- lookup
    def lookup(self, names: list[str] | None = None) -> "TorqueMapLookup":
        return TorqueMapLookup(self, names)


def _component_names(a: MapArray, grid_ndim: int) -> list[str]:
    comp_shape = a.data.shape[grid_ndim:]
    if not comp_shape:
        return [""]
    labels = [a.labels[d] if d < len(a.labels) and a.labels[d] else [str(i) for i in range(n)]
              for d, n in enumerate(comp_shape)]
    idx = np.indices(comp_shape).reshape(len(comp_shape), -1).T
    return ["[" + ",".join(labels[d][i] for d, i in enumerate(row)) + "]" for row in idx]


class TorqueMapLookup:
    """Multilinear interpolation of torque-map arrays at workspace points (for controllers).

    ``lookup(point)`` with point of length n_axes (or N × n_axes) returns {name: values};
    outside the grid or in a cell touching an invalid point the values are NaN.
    """

    def __init__(self, tmap: TorqueMap, names: list[str] | None = None):
        from scipy.interpolate import RegularGridInterpolator

        self.map = tmap
        self.names = list(names or tmap.arrays)
        for n in self.names:
            tmap[n]
        pts = tuple(a.values for a in tmap.axes)
        self._interp = {}
        for n in self.names:
            d = np.where(tmap.valid.reshape(tmap.shape + (1,) * (tmap[n].ndim - len(tmap.shape))), tmap[n], np.nan)
            self._interp[n] = RegularGridInterpolator(pts, d.astype(float), method="linear",
                                                      bounds_error=False, fill_value=np.nan)

    def __call__(self, point) -> dict[str, np.ndarray]:
        p = np.atleast_2d(np.asarray(point, dtype=float))
        if p.shape[1] != len(self.map.axes):
            raise ProblemError(f"lookup point needs {len(self.map.axes)} coordinates "
                               f"({', '.join(a.name for a in self.map.axes)}), got {p.shape[1]}")
        out = {n: f(p) for n, f in self._interp.items()}
        if np.asarray(point).ndim == 1:
            out = {n: v[0] for n, v in out.items()}
        return out


@dataclass(frozen=True)
class TorqueMapFile:
    """A loaded torque-map problem file: ``run(options)`` computes the map (either kind);
    ``options.csv_max_points`` overrides the file's CSV size limit for one run."""

    path: Path
    problem: object
    csv_max_points: int = 2601

    def run(self, options=None) -> "TorqueMapResult":
        import time

        progress = True if options is None else options.progress
        executor = None if options is None else options.executor
        t0 = time.perf_counter()
        tmap = (self.problem.run(progress=progress, executor=executor) if executor is not None
                else self.problem.run(progress=progress))
        limit = self.csv_max_points if options is None or options.csv_max_points is None else options.csv_max_points
        return TorqueMapResult(tmap, time.perf_counter() - t0, limit)


class TorqueMapResult:
    """The Result of a torque-map problem run (``exo-opt torque-map``): writes
    ``torque_map.npz``, ``torque_map.csv`` (grids up to ``csv_max_points``), heat maps and
    ``torque_map.json`` (summary, files, compute time)."""

    status = "ok"

    def __init__(self, tmap: TorqueMap, seconds: float, csv_max_points: int = 2601):
        self.map = tmap
        self.seconds = float(seconds)
        self.csv_max_points = int(csv_max_points)
        self.files: list[str] = []

    def to_json(self) -> dict:
        s = self.map.summary()
        units = {**{f"axes.{a['name']}": unit_label(a["unit"]) for a in s["axes"]},
                 **{f"ranges.{k}": unit_label("1" if r["unit"] == "-" else r["unit"]) for k, r in s["ranges"].items()},
                 "compute_time_s": "s"}
        return {"status": self.status, **s, "compute_time_s": self.seconds, "files": self.files, "units": units}

    def write(self, out_dir: str | Path) -> None:
        from exo_opt.io import write_json
        from exo_opt.torque_map.figures import map_figures

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        files = [self.map.write_npz(out / "torque_map.npz")]
        if int(np.prod(self.map.shape)) <= self.csv_max_points:
            files.append(self.map.write_csv(out / "torque_map.csv"))
        files += map_figures(self.map, out)
        self.files = [str(f) for f in files] + [str(out / "torque_map.json")]
        write_json(out / "torque_map.json", self.to_json())

    def summary(self) -> str:
        s = self.map.summary()
        axes = ", ".join(f"{a['name']} {format_range(a['lower'], a['upper'], a['unit'])}" for a in s["axes"])
        lines = [f"{s['system']} {s['kind']} torque map: grid {' x '.join(map(str, s['grid']))} "
                 f"({axes}), {s['valid']}/{s['points']} valid, {s['singular']} singular, {self.seconds:.2f} s"]
        for k, r in s["ranges"].items():
            if r["min"] is not None:
                u = "1" if r["unit"] == "-" else r["unit"]
                lines.append(f"  {k:<22} {format_quantity(r['min'], u, signed=True)} .. "
                             f"{format_quantity(r['max'], u, signed=True)}")
        return "\n".join(lines)
