"""Problem kind ``rigid_body_identification``: inertial parameters, joint friction, offsets
and reflected actuator inertia of any open-chain URDF from joint positions and torques.

Problem file (TOML; unknown keys are errors; numbers in SI units)::

    kind = "rigid_body_identification"
    name = "arm"
    model = "robot.urdf"        # relative to this file; if absent there, relative to the
                                # folder of the first recording file
    joints = ["j1", "j2"]       # actuated joints, in order; all others are locked at neutral
    data = ["pos.csv", "eff.csv"]   # optional (relative to this file); --data replaces it
    gravity = [0, 0, -9.81]     # optional, world gravity [m/s²]
    [columns]
    time = "t"
    position = { j1 = "q1", j2 = "q2" }        # rad (revolute) | m (prismatic)
    torque = { j1 = "tau1", j2 = "tau2" }      # after scale: N·m | N
    velocity = { j1 = "dq1", j2 = "dq2" }      # optional, rad/s | m/s (else differentiated)
    scale = { tau1 = 13.6 }                    # optional, per column (e.g. reduction × k_motor)
    [settings]
    friction = ["viscous", "coulomb", "offset", "actuator_inertia"]
    coulomb_velocity_scale = 0.01   # v_s of tanh(q̇/v_s) [rad/s]
    cutoff = "auto"                 # or a low-pass cut-off [Hz]
    filter_order = 4
    trim = "auto"                   # or seconds removed at each border
    decimate = 1
    prior_weight = 1e-3             # λ of the divergence from the URDF inertials
    validation = "second_half"      # fit the first half, validate on the second; or "in_sample"
    min_levels = 100                # torque channels with fewer distinct values are not fitted

A torque channel that carries no information (constant, or quantized to fewer than
``min_levels`` distinct values) or a joint that does not move (velocity RMS below
1e-3 rad/s) is not fitted and is listed under ``untested`` with the reason; its joint still
moves the model. ``exo-opt calibrate FILE --data A.csv --data B.csv --out DIR`` merges the
files on the time column (:mod:`exo_opt.signals.multi_csv`).
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from exo_opt.config import unit_label
from exo_opt.signals.recording import Recording
from exo_opt.dynamics.identification import (FRICTION_TERMS, FrictionModel, Identification, identify,
                                             make_setup)
from exo_opt.dynamics.pseudo_inertia import min_eigenvalues
from exo_opt.dynamics.rigid_body import RigidBodyModel
from exo_opt.dynamics.closed_chain import rigid_body_model
from exo_opt.errors import DataError, InputFileError, ProblemError, UnknownName
from exo_opt.config import resolve_relative
from exo_opt.io import savefig_atomic, write_result
from exo_opt.signals.conditioning import ConditionedMotion, ConditioningSettings, condition_motion
from exo_opt.signals.recording import read_csv, scale_columns

KEYS = {"kind", "name", "model", "joints", "data", "gravity", "columns", "settings"}
COLUMN_KEYS = {"time", "position", "velocity", "torque", "scale"}
SETTING_KEYS = {"friction", "coulomb_velocity_scale", "cutoff", "filter_order", "trim", "decimate",
                "prior_weight", "validation", "min_levels"}
VALIDATIONS = ("second_half", "in_sample")
#: a joint whose (filtered) velocity RMS stays below this does not move [rad/s | m/s]
NO_MOTION = 1e-3


@dataclass(frozen=True)
class Columns:
    """Column names of the recording: time, and per joint position / velocity / torque;
    scale: factor per column applied when reading."""

    time: str
    position: dict
    torque: dict
    velocity: dict | None
    scale: dict


@dataclass(frozen=True)
class Settings:
    """Identification settings (see the module docstring for each key)."""

    friction: tuple[str, ...] = FRICTION_TERMS
    coulomb_velocity_scale: float = 0.01
    conditioning: ConditioningSettings = ConditioningSettings()
    prior_weight: float = 1e-3
    validation: str = "second_half"
    min_levels: int = 100


@dataclass
class RigidBodyIdentification:
    """The identification problem (build, then ``run``)."""

    path: Path
    name: str
    model_ref: str
    joints: list[str]
    columns: Columns
    settings: Settings
    data: list[Path] = field(default_factory=list)
    gravity: tuple = (0.0, 0.0, -9.81)

    accepts_multiple_data = True

    def __str__(self) -> str:
        s = self.settings
        return (f"rigid_body_identification '{self.name}' ({self.path}): model {self.model_ref}, joints "
                f"{', '.join(self.joints)}; friction {', '.join(s.friction)} (v_s {s.coulomb_velocity_scale:g} rad/s), "
                f"prior weight {s.prior_weight:g}, validation {s.validation}")

    # ------------------------------------------------------------ inputs
    def data_files(self, options) -> list[Path]:
        files = list(options.data_files or ([options.data] if options.data else []))
        files = [Path(f) for f in files] or list(self.data)
        if not files:
            raise ProblemError(f"{self.path}: no recording: give it with --data FILE (repeatable) or 'data' "
                               "in the problem file")
        return files

    def model_path(self, data_files: list[Path]) -> Path:
        """``model`` relative to the problem file, else relative to the first recording's folder."""
        first = resolve_relative(self.path, self.model_ref)
        if first.exists():
            return first
        second = resolve_relative(data_files[0], self.model_ref) if data_files else None
        if second is not None and second.exists():
            return second
        tried = f"{first}" + (f" or {second}" if second is not None else "")
        raise InputFileError(self.model_ref, f"model file not found (looked for {tried})")

    def read(self, files: list[Path]) -> Recording:
        c = self.columns
        rec = scale_columns(read_csv(files, c.time), c.scale, where=str(self.path))
        needed = list(c.position.values()) + list(c.torque.values()) + list((c.velocity or {}).values())
        rec.check(needed, time=c.time, min_samples=2)
        return rec

    def build_model(self, files: list[Path]) -> RigidBodyModel:
        return rigid_body_model(self.model_path(files), self.joints, self.gravity)

    # ------------------------------------------------------------ run
    def run(self, options):
        files = self.data_files(options)
        model = self.build_model(files)
        rec = self.read(files)
        angles = [self.columns.position[j] for j, k in zip(self.joints, model.kinds) if k == "revolute"]
        rec.check([], angles=angles)
        return self.identify(model, rec)

    def identify(self, model: RigidBodyModel, rec: Recording) -> "RigidBodyIdentificationResult":
        """Condition, split, fit both estimates, validate; a checked recording in memory."""
        c, s = self.columns, self.settings
        t = rec.columns[c.time]
        Q = np.column_stack([rec.columns[c.position[j]] for j in self.joints])
        V = None if c.velocity is None else np.column_stack([rec.columns[c.velocity[j]] for j in self.joints])
        T = np.column_stack([rec.columns[c.torque[j]] for j in self.joints])
        if t.size < 128:
            raise DataError(f"{rec.source}: {t.size} samples; a dynamics identification needs at least 128")
        t0 = _time.perf_counter()
        motion = condition_motion(t, Q, V, T, self.joints, s.conditioning)
        untested = {}
        for j, name in enumerate(self.joints):
            raw = T[:, j]
            levels = np.unique(raw).size
            if np.ptp(raw) == 0:
                untested[name] = f"torque channel '{c.torque[name]}' is constant ({raw[0]:g})"
            elif levels < s.min_levels:
                untested[name] = (f"torque channel '{c.torque[name]}' takes only {levels} distinct values "
                                  f"(range {np.min(raw):.3g}..{np.max(raw):.3g} {model.torque_units[j]}): "
                                  "no usable torque information")
            elif np.sqrt(np.mean(motion.v[:, j] ** 2)) < NO_MOTION:
                untested[name] = f"joint does not move (velocity RMS < {NO_MOTION:g})"
        fit = np.array([n not in untested for n in self.joints])
        if not fit.any():
            raise DataError(f"{rec.source}: no joint has a usable torque channel: "
                            + "; ".join(f"{k}: {v}" for k, v in untested.items()))
        setup = make_setup(model, FrictionModel(s.coulomb_velocity_scale, tuple(s.friction)), fit, s.prior_weight)
        N = motion.t.size
        parts = lambda sl: (motion.q[sl], motion.v[sl], motion.a[sl], motion.tau[sl])
        if s.validation == "second_half":
            h = N // 2
            fit_rows, val_rows = slice(0, h), slice(h, N)
        else:
            fit_rows, val_rows = slice(0, N), None
        n_fit = (fit_rows.stop - fit_rows.start) * int(fit.sum())
        if n_fit < 4 * setup.base.rank:
            raise DataError(f"{rec.source}: {n_fit} torque samples to fit, too few for {setup.base.rank} base "
                            "parameters (at least 4 per parameter)")
        ident = identify(setup, parts(fit_rows), None if val_rows is None else parts(val_rows))
        elapsed = _time.perf_counter() - t0
        return RigidBodyIdentificationResult(self, model, motion, ident, untested, elapsed,
                                             fit_rows, val_rows, rec.source)


def _mapping(table: dict, key: str, joints: list[str], where: str, required: bool) -> dict | None:
    if key not in table:
        if required:
            raise ProblemError(f"{where} [columns]: missing '{key}' (a table joint = column)")
        return None
    m = table[key]
    if not isinstance(m, dict):
        raise ProblemError(f"{where} [columns]: '{key}' must be a table joint = column, got {m!r}")
    for j in m:
        if j not in joints:
            raise UnknownName("joint", j, joints, where=f"{where} [columns] {key}")
    missing = [j for j in joints if j not in m]
    if missing:
        raise ProblemError(f"{where} [columns] {key}: no column for joint(s) {', '.join(missing)}")
    return {j: str(m[j]) for j in joints}


def _num(t: dict, key: str, default, where: str, positive: bool = False, integer: bool = False):
    v = t.get(key, default)
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ProblemError(f"{where}: '{key}' must be a number, got {v!r}")
    if integer and int(v) != v:
        raise ProblemError(f"{where}: '{key}' must be an integer, got {v!r}")
    if positive and v <= 0:
        raise ProblemError(f"{where}: '{key}' must be > 0, got {v}")
    return int(v) if integer else float(v)


def _auto(t: dict, key: str, where: str) -> float | None:
    v = t.get(key, "auto")
    if v == "auto":
        return None
    return _num(t, key, None, where, positive=True)


def load(path: Path, table: dict) -> RigidBodyIdentification:
    """Build the problem from a parsed problem file (see module docstring)."""
    from exo_opt.config import check_keys

    where = str(path)
    check_keys(table, KEYS, where)
    for k in ("model", "joints", "columns"):
        if k not in table:
            raise ProblemError(f"{where}: missing '{k}'")
    joints = table["joints"]
    if not isinstance(joints, list) or not joints or not all(isinstance(j, str) for j in joints):
        raise ProblemError(f"{where}: 'joints' must be a non-empty list of joint names")
    cols = table["columns"]
    check_keys(cols, COLUMN_KEYS, f"{where} [columns]")
    scale = cols.get("scale", {})
    if not isinstance(scale, dict):
        raise ProblemError(f"{where} [columns]: 'scale' must be a table column = factor")
    scale = {k: _num(scale, k, None, f"{where} [columns] scale") for k in scale}
    columns = Columns(str(cols.get("time", "t")), _mapping(cols, "position", joints, where, True),
                      _mapping(cols, "torque", joints, where, True), _mapping(cols, "velocity", joints, where, False),
                      scale)
    st = table.get("settings", {})
    check_keys(st, SETTING_KEYS, f"{where} [settings]")
    w = f"{where} [settings]"
    friction = tuple(st.get("friction", FRICTION_TERMS))
    for f in friction:
        if f not in FRICTION_TERMS:
            raise UnknownName("friction term", f, list(FRICTION_TERMS), where=w)
    validation = st.get("validation", "second_half")
    if validation not in VALIDATIONS:
        raise UnknownName("validation", str(validation), list(VALIDATIONS), where=w)
    trim = st.get("trim", "auto")
    cond = ConditioningSettings(cutoff=_auto(st, "cutoff", w), order=_num(st, "filter_order", 4, w, True, True),
                                trim=None if trim == "auto" else _num(st, "trim", None, w),
                                decimate=_num(st, "decimate", 1, w, True, True))
    settings = Settings(friction, _num(st, "coulomb_velocity_scale", 0.01, w, positive=True), cond,
                        _num(st, "prior_weight", 1e-3, w, positive=True), validation,
                        _num(st, "min_levels", 100, w, True, True))
    data = table.get("data", [])
    data = [data] if isinstance(data, str) else data
    gravity = table.get("gravity", [0.0, 0.0, -9.81])
    if not (isinstance(gravity, list) and len(gravity) == 3):
        raise ProblemError(f"{where}: 'gravity' must be a list of three numbers [m/s²]")
    return RigidBodyIdentification(path, str(table.get("name", path.stem)), str(table["model"]), list(joints),
                                   columns, settings, [resolve_relative(path, d) for d in data],
                                   tuple(float(g) for g in gravity))


@dataclass
class RigidBodyIdentificationResult:
    """Result of a rigid-body identification (result.json contract of ``exo-opt calibrate``)."""

    problem: RigidBodyIdentification
    model: RigidBodyModel
    motion: ConditionedMotion
    ident: Identification
    untested: dict
    time_s: float
    fit_rows: slice
    validation_rows: slice | None
    source: str

    @property
    def status(self) -> str:
        return "converged" if self.ident.consistent.status == "converged" else "not_converged"

    def _rms_block(self, key: str, fitted: list[int]) -> dict:
        r = self.ident.rms[key]
        return {"channels": [self.model.joints[j] for j in fitted],
                "rms_before": [float(r["nominal"][j]) for j in fitted],
                "rms_after": [float(r["ours"][j]) for j in fitted],
                "baseline_rms_after": [float(r["baseline"][j]) for j in fitted],
                "units": {self.model.joints[j]: self.model.torque_units[j] for j in fitted}}

    def to_json(self) -> dict:
        st, m, idn = self.ident.setup, self.model, self.ident
        fitted = [j for j in range(m.n) if st.fit[j]]
        x, nt = idn.x, len(st.friction.terms)
        base = st.base
        ni = st.n_inertial
        friction = {}
        base_friction = {}
        exprs = base.expressions()
        for j in fitted:
            jn = m.joints[j]
            friction[jn] = {t: float(x[ni + j * nt + i]) for i, t in enumerate(st.friction.terms)}
            bf = {}
            for i, t in enumerate(st.friction.terms):
                col = ni + j * nt + i
                rows = np.flatnonzero(np.abs(base.K[:, col]) > 0)
                pure = [r for r in rows if np.count_nonzero(base.K[r]) == 1]
                bf[t] = float(idn.beta_baseline[pure[0]]) if pure else None
            base_friction[jn] = bf
        val_key = "validation" if "validation" in idn.rms else "fit"
        validation = self._rms_block(val_key, fitted)
        validation["split"] = ("fit on the first half, validated on the second half"
                               if val_key == "validation" else "in-sample (fit rows)")
        links = m.body_links
        eig = min_eigenvalues(x[:ni])
        eig_urdf = min_eigenvalues(st.x_nominal[:ni])
        eig_base = min_eigenvalues(idn.baseline_standard()[:ni])
        sol = idn.consistent
        units = {n: u for n, u in zip(st.names, st.units)}
        return {
            "status": self.status,
            "problem": self.problem.name,
            "data": self.source,
            "parameters": {st.names[k]: float(x[k]) for k in range(len(st.names))
                           if k < ni or st.fit[(k - ni) // nt]},
            "units": {**units, **{f"parameters.{n}": unit_label(u) for n, u in units.items()}, "solver.time_s": "s"},
            "base_parameters": {"expressions": exprs, "ours": base.project(x), "baseline": idn.beta_baseline},
            "friction": friction,
            "baseline_friction": base_friction,
            "validation": validation,
            "in_sample": self._rms_block("fit", fitted),
            "baseline": {"method": "weighted least squares on the base regressor (FIGAROH practice)",
                         "validation_rms": validation["baseline_rms_after"],
                         "in_sample_rms": self._rms_block("fit", fitted)["baseline_rms_after"]},
            "consistency": {
                "all_positive_definite": bool(np.all(eig > 0)),
                "min_eigenvalue": dict(zip(links, eig)),
                "urdf_min_eigenvalue": dict(zip(links, eig_urdf)),
                "baseline_closest_min_eigenvalue": dict(zip(links, eig_base)),
                "baseline_consistent": bool(np.all(eig_base > 0)),
                "note": "min eigenvalue of each body's 4×4 pseudo-inertia [kg·m² / kg·m / kg mixed]; > 0 is "
                        "physically consistent. The baseline has base parameters only: its check uses the "
                        "standard parameters closest to the URDF that reproduce them."},
            "identifiability": {"rank": base.rank, "n_parameters": base.n_parameters,
                                "condition_number": base.condition_number,
                                "unidentifiable": base.unidentifiable()},
            "untested": dict(self.untested),
            "weights": {m.joints[j]: float(idn.weights[j]) for j in fitted},
            "conditioning": self.motion.to_json(),
            "settings": {"coulomb_velocity_scale": st.friction.velocity_scale, "friction": list(st.friction.terms),
                         "prior_weight": st.prior_weight, "validation": self.problem.settings.validation},
            "solver": {"name": "ipopt", "iterations": sol.iterations, "time_s": sol.time_s,
                       "return_status": sol.status, "cost": sol.cost, "prior": sol.prior,
                       "total_time_s": self.time_s},
        }

    def summary(self) -> str:
        d = self.to_json()
        v, ins = d["validation"], d["in_sample"]
        lines = [f"rigid_body_identification '{self.problem.name}': {d['status']} "
                 f"({d['solver']['iterations']} IPOPT iterations, {d['solver']['time_s']:.2f} s; total {self.time_s:.2f} s)",
                 f"  base parameters: rank {d['identifiability']['rank']}/{d['identifiability']['n_parameters']}, "
                 f"low-pass {self.motion.cutoff:.3g} Hz, {self.motion.rows.size} samples",
                 f"  RMS per joint, {v['split']} (in-sample in brackets): URDF / least squares / consistent"]
        for k, j in enumerate(v["channels"]):
            u = v["units"][j]
            lines.append(f"    {j}: {v['rms_before'][k]:.3g} / {v['baseline_rms_after'][k]:.3g} / "
                         f"{v['rms_after'][k]:.3g} {u}  ({ins['rms_before'][k]:.3g} / {ins['baseline_rms_after'][k]:.3g}"
                         f" / {ins['rms_after'][k]:.3g} {u})")
        c = d["consistency"]
        lines.append(f"  physically consistent: {'yes' if c['all_positive_definite'] else 'no'} (min pseudo-inertia "
                     f"eigenvalue {min(c['min_eigenvalue'].values()):.3g}); least-squares baseline: "
                     f"{'yes' if c['baseline_consistent'] else 'no'}")
        for j, why in self.untested.items():
            lines.append(f"  untested {j}: {why}")
        return "\n".join(lines)

    def write(self, out_dir: Path) -> list[Path]:
        return write_result(self, out_dir)

    def figures(self, out_dir: Path) -> list[Path]:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        st, m, idn = self.ident.setup, self.model, self.ident
        fitted = [j for j in range(m.n) if st.fit[j]]
        rows = self.validation_rows or self.fit_rows
        n_rows = rows.stop - rows.start
        rows = slice(rows.start, rows.stop, max(1, n_rows // 2000))  # at most ~2000 points per trace
        mo = self.motion
        X = st.regressor(mo.q[rows], mo.v[rows], mo.a[rows])
        tau = mo.tau[rows]
        preds = {"URDF": X @ st.x_nominal, "least squares": st.base.columns(X) @ idn.beta_baseline,
                 "consistent": X @ idn.x}
        fig, axes = plt.subplots(len(fitted), 1, figsize=(9, 1.7 * len(fitted) + 0.6), sharex=True, squeeze=False)
        for ax, j in zip(axes[:, 0], fitted):
            ax.plot(mo.t[rows], tau[:, j], "k-", lw=0.6, label="measured")
            for (lab, P), col in zip(preds.items(), ("C0", "C2", "C3")):
                ax.plot(mo.t[rows], P[:, j], col, lw=0.6, label=lab)
            ax.set_ylabel(f"{m.joints[j]} torque [{m.torque_units[j]}]", fontsize=7)
        axes[0, 0].legend(fontsize=6, loc="upper right", ncol=4)
        axes[-1, 0].set_xlabel("time [s]")
        fig.tight_layout()
        p1 = out_dir / "torque_traces.png"
        savefig_atomic(fig, p1, dpi=110)
        plt.close(fig)
        fig, axes = plt.subplots(1, len(fitted), figsize=(2.6 * len(fitted), 2.6), squeeze=False)
        for ax, j in zip(axes[0], fitted):
            ax.plot(mo.v[rows, j], tau[:, j] - preds["URDF"][:, j], ".", ms=1, color="0.6", label="URDF")
            ax.plot(mo.v[rows, j], tau[:, j] - preds["consistent"][:, j], ".", ms=1, color="C3", label="consistent")
            vu = "m/s" if m.torque_units[j] == "N" else "rad/s"
            ax.set_xlabel(f"{m.joints[j]} velocity [{vu}]", fontsize=7)
            ax.set_ylabel(f"{m.joints[j]} torque residual [{m.torque_units[j]}]", fontsize=7)
            ax.set_title(f"{m.joints[j]}: residual vs velocity", fontsize=7)
        axes[0, 0].legend(fontsize=6, markerscale=6)
        fig.tight_layout()
        p2 = out_dir / "residual_vs_velocity.png"
        savefig_atomic(fig, p2, dpi=110)
        plt.close(fig)
        return [p1, p2]
