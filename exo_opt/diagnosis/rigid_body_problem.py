"""Rigid-body diagnosis problems (``plant = "rigid_body"``): file, recordings, run, report.

Problem file (TOML, SI units)::

    kind = "diagnosis"
    name = "arm"
    model = "../urdf/arm.urdf"           # relative to this file; or absent: see model_beside_data
    # model_beside_data = "robot.urdf"   # the URDF next to the first --data file
    plant = "rigid_body"
    joints = ["j1", "j2"]                # the actuated joints, in order
    candidates = ["viscous_friction", "coulomb_friction", ...]   # optional (vocabulary words)
    [columns]
    time = "t"
    position = { j1 = "q1", j2 = "q2" }  # [rad] (prismatic: m)
    torque = { j1 = "tau1", j2 = "tau2" }
    velocity = { j1 = "qd1" }            # optional [rad/s]; else differentiated
    scale = { tau1 = 13.6 }              # optional: recorded value × factor = SI value
    [settings]
    nominal = "trusted"                  # URDF inertials are trusted ("refit": re-identified first)
    cutoff = 5.0                         # optional low-pass cut-off [Hz] (default: from the spectrum)
    rest_velocity = 1e-3                 # optional: |q̇| below it is rest [rad/s] (default: from the noise)
    velocity_scale = 1e-4                # optional: v_s of the smooth Coulomb sign [rad/s] (default: rest/10)
    max_delay = 0.05                     # largest delay the fit represents [s]
    filter_torque = false                # true: the torque through the kinematics' low-pass (parallel filtering)
    sample_count = "long_run"            # effective samples for BIC / score test ("ar1": the AR(1) count)
    testable_chi2 = 25                   # testability guard (TESTABLE_CHI2; the workflow's default is 100)
    # ... and any DiagnosisSettings / FitSettings field

Several ``--data`` files are merged on their time column (identical stamps required). The
model path may be overridden on the command line (``--model``).

Result (``diagnosis.json``): ``effects`` [{name, joint, parameters, standard_errors,
evidence}], ``verdict``, ``rms_before`` / ``rms_after`` / ``noise_floor`` keyed by joint
[N·m], ``untested`` [{joint, reason}] (and per-joint effects the recording cannot test),
``conditioning`` (cut-off, resampling, trimming), ``joints`` (each joint's full diagnosis
JSON) and ``units``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from pathlib import Path

import numpy as np
from scipy.ndimage import median_filter

from exo_opt import effects as fx
from exo_opt.diagnosis.plant import Recording
from exo_opt.dynamics.rigid_body import RigidBodyModel
from exo_opt.dynamics.closed_chain import rigid_body_model
from exo_opt.diagnosis.rigid_body import (Conditioning, JointPlant, acceleration_column, direction_column,
                                          raw_torque_column, resample_uniform, rest_column, rigid_column,
                                          velocity_column)
from exo_opt.diagnosis.search import Diagnosis, DiagnosisSettings, Workflow
from exo_opt.errors import DataError, ProblemError, UnknownName
from exo_opt.config import unit_label
from exo_opt.diagnosis.rigid_body_figures import word
from exo_opt.signals.conditioning import lowpass, lowpass_noise_gain
from exo_opt.signals import residuals as rs

VOCABULARY = {"viscous_friction": "viscous_friction", "coulomb_friction": "joint_coulomb_friction",
              "torque_offset": "torque_offset", "actuator_inertia": "actuator_inertia", "time_delay": "time_delay"}
"""Vocabulary word -> effect module name of the joint-level effects (the rigid-body plant's
``coulomb_friction`` is the joint-torque form, :mod:`exo_opt.effects.joint_coulomb_friction`)."""


TESTABLE_CHI2 = 25.0
"""The rigid-body plant's testability guard, its default for ``[settings] testable_chi2``
(the workflow's 100 stays the default of the other plants). The guard fits nothing: a
candidate is tested only if the effect at its typical large magnitude would change the joint's
torque by χ² ≥ the guard, counted in independent samples (χ² over the residual spacing 1/g² of a
filtered torque channel, :class:`~exo_opt.diagnosis.search.Workflow`). 25 = 5²: the large
effect's signature stands 5σ above the noise of the independent samples that carry it. Naming
still takes every evidence test (score, BIC by the margin on the long-run effective samples,
held-out folds, interval, bootstrap, signature), which is what keeps clean recordings clean
(measured: no effect named on 100 of 100 clean recordings of each study model). At 100 a
7–10 ms delay on the finger exoskeleton's slow exo_pip joint (χ² 31–33 for the 10 ms the step
tries) was reported untested although, fitted, it passes every test with a wide margin."""

NOMINAL_MODES = ("trusted", "refit")
SAMPLE_COUNTS = ("long_run", "ar1")


@dataclass
class RigidBodySettings:
    """nominal: "trusted" (URDF inertials) or "refit" (inertials re-identified from the
    recording before the diagnosis, see :meth:`RigidBodyProblem.refit_nominal`); rest_velocity: |q̇| at or below it is rest [rad/s]
    (None: 3 × the filtered velocity's white noise per joint, σ_v,raw·√(2 f_c Δt)); velocity_scale: v_s of the smooth
    Coulomb sign [rad/s] (None: rest_velocity/10); max_delay [s]; min_motion:
    smallest joint range worth testing [rad | m]; min_levels: fewer distinct torque values
    means quantized; saturation: largest share of samples allowed at one extreme value;
    flat_ratio: a channel whose std is below this × the model's predicted std is flat;
    filter_torque: pass the recorded torque through the same zero-phase low-pass as the
    kinematics (parallel filtering: τ_f = H[τ] is compared with the model evaluated on
    H-filtered kinematics; the noise floor becomes that of the filtered residual, σ_f = g σ,
    g² = Σ h_k², and the held-out χ² and testability count 1/g² samples per independent one).
    False (default): the raw torque (what the recording carries above the cut-off stays in the
    residual, counted as white noise of the MAD σ); sample_count: effective samples of the
    residuals for BIC and the score test, "long_run" (N γ₀/Ω from the Bartlett long-run
    variance at the sandwich's bandwidth, :meth:`JointPlant.effective_samples`; default) or
    "ar1" (the AR(1) count at the residual spacing, the former count); workflow: the workflow's
    thresholds (its ``testable_chi2`` defaults to :data:`TESTABLE_CHI2` here)."""

    nominal: str = "trusted"
    rest_velocity: float | None = None
    velocity_scale: float | None = None
    max_delay: float = 0.05
    min_motion: float = 0.02
    min_levels: int = 64
    saturation: float = 0.05
    flat_ratio: float = 0.1
    filter_torque: bool = False
    sample_count: str = "long_run"
    conditioning: Conditioning = field(default_factory=Conditioning)
    workflow: DiagnosisSettings = field(default_factory=lambda: DiagnosisSettings(testable_chi2=TESTABLE_CHI2))


def settings_from_table(table: dict, where: str) -> RigidBodySettings:
    from exo_opt.diagnosis.problem import settings_from_table as workflow_settings

    table = dict(table)
    rb = {f.name for f in fields(RigidBodySettings)} - {"conditioning", "workflow"}
    cond = {f.name for f in fields(Conditioning)}
    kw = {k: table.pop(k) for k in list(table) if k in rb}
    ck = {k: table.pop(k) for k in list(table) if k in cond}
    if kw.get("nominal", "trusted") not in NOMINAL_MODES:
        raise ProblemError(f"{where} [settings]: nominal = {kw['nominal']!r} is not valid; valid: "
                           f"'trusted' (the URDF inertials) or 'refit' (re-identified from the recording first)")
    table.setdefault("testable_chi2", TESTABLE_CHI2)
    try:
        wf = workflow_settings(table, where)
    except UnknownName as e:
        raise UnknownName("key", e.name, sorted(set(e.valid) | rb | cond), where=f"{where} [settings]") from None
    if kw.get("sample_count", "long_run") not in SAMPLE_COUNTS:
        raise ProblemError(f"{where} [settings]: sample_count = {kw['sample_count']!r} is not valid; valid: "
                           f"'long_run' (from the residual's long-run variance) or 'ar1' (the AR(1) count)")
    if not isinstance(kw.get("filter_torque", False), bool):
        raise ProblemError(f"{where} [settings]: 'filter_torque' must be true or false, got {kw['filter_torque']!r}")
    for k, v in {**kw, **ck}.items():
        if k not in ("nominal", "filter_torque", "sample_count") and (isinstance(v, bool) or not isinstance(v, (int, float))):
            raise ProblemError(f"{where} [settings]: '{k}' must be a number, got {v!r}")
    return RigidBodySettings(**kw, conditioning=Conditioning(**ck), workflow=wf)


# -------------------------------------------------------------------------- reading
def merge_recordings(paths: list[str | Path], time: str) -> Recording:
    """Read CSV files and merge their columns on the time column ``time`` (identical stamps
    in every file, else a one-line DataError); the time column becomes ``t`` [s]."""
    from exo_opt.signals.recording import read_csv

    cols, t_ref, src, owner = {}, None, [], {}
    for p in paths:
        rec = read_csv(p)
        if time not in rec.columns:
            raise DataError(f"{p}: no time column '{time}'; columns: {', '.join(rec.columns)}")
        t = rec.columns[time]
        if t_ref is None:
            t_ref = t
        elif t.shape != t_ref.shape or not np.array_equal(t, t_ref):
            if t.shape != t_ref.shape:
                why = f"{t.size} rows vs {t_ref.size} in {paths[0]}"
            else:
                k = int(np.argmax(t != t_ref))
                why = f"row {k + 2}: t = {t[k]:.9g} s vs {t_ref[k]:.9g} s in {paths[0]}"
            raise DataError(f"{p}: time stamps differ from {paths[0]} ({why}); files are merged on exact time stamps")
        for k, v in rec.columns.items():
            if k == time:
                continue
            if k in cols:
                raise DataError(f"{p}: column '{k}' is also in {owner[k]}")
            cols[k], owner[k] = v, str(p)
        src.append(str(p))
    return Recording({"t": t_ref, **cols}, " + ".join(src))


@dataclass
class JointResult:
    joint: str
    plant: JointPlant
    diagnosis: Diagnosis | None
    reason: str | None = None


@dataclass
class RigidBodyProblem:
    """A rigid-body diagnosis problem (inspect before running; see module docstring)."""

    name: str
    joints: list[str]
    columns: dict
    model_path: Path | None = None
    model_beside_data: str | None = None
    candidates: list[str] | None = None
    settings: RigidBodySettings = field(default_factory=RigidBodySettings)
    source: str = ""
    accepts_multiple_data = True  # a recording split over files, merged on time
    accepts_model = True  # --model replaces the problem file's URDF

    def __repr__(self):
        return (f"rigid-body diagnosis problem '{self.name}' ({self.source}): joints {', '.join(self.joints)}; "
                f"candidates {', '.join(self.candidates or VOCABULARY)}")

    # ------------------------------------------------------------------ inputs
    def model(self, data: list[Path], override: str | Path | None = None) -> RigidBodyModel:
        """The URDF: ``override``, else ``model`` (relative to the problem file), else
        ``model_beside_data`` next to the first data file."""
        if override is not None:
            path = Path(override)
        elif self.model_path is not None:
            path = self.model_path
        elif self.model_beside_data and data:
            path = Path(data[0]).resolve().parent / self.model_beside_data
        else:
            raise ProblemError(f"{self.source}: no model: give 'model', 'model_beside_data' or --model URDF")
        return rigid_body_model(path, self.joints)

    def read(self, paths: list[str | Path]) -> Recording:
        """Merged recording with scale factors applied (SI units), checked."""
        rec = merge_recordings(paths, self.columns["time"])
        need = [self.columns["position"][j] for j in self.joints] + [self.columns["torque"][j] for j in self.joints]
        need += list(self.columns.get("velocity", {}).values())
        rec.require(need)
        rec.check(need, time="t")
        for c, s in self.columns.get("scale", {}).items():
            rec.columns[c] = rec.columns[c] * float(s)
        return rec

    def condition(self, rec: Recording, model: RigidBodyModel) -> tuple[Recording, dict]:
        """Conditioned recording (uniform, filtered, differentiated, trimmed, with the nominal
        RNEA torque of every joint) and what was done."""
        cp, ct, cv = self.columns["position"], self.columns["torque"], self.columns.get("velocity", {})
        for j in self.joints:
            q = rec[cp[j]]
            if not model.prismatic[j] and (np.max(np.abs(q)) > 2 * np.pi + 1e-9):
                raise DataError(f"{rec.source}: position column '{cp[j]}' of {j} spans {q.min():.4g}..{q.max():.4g}, "
                                f"which looks like degrees; positions must be in radians")
        keep = {c: rec[c] for c in dict.fromkeys([cp[j] for j in self.joints] + [ct[j] for j in self.joints]
                                                  + [cv[j] for j in cv])}
        t, cols, resampled = resample_uniform(rec.t, keep)
        raw = {ct[j]: rec[ct[j]] for j in self.joints}
        n = t.size
        if n < 16:
            return Recording({"t": t, **cols}, rec.source), {"samples": n}
        dt = float(np.median(np.diff(t)))
        Q = np.column_stack([cols[cp[j]] for j in self.joints])
        X = np.column_stack([cols[cv[j]] for j in self.joints]) if all(j in cv for j in self.joints) else Q
        fc = self.settings.conditioning.choose_cutoff(X, dt)
        Qf = lowpass(Q, 1.0 / dt, fc)
        V = np.column_stack([lowpass(cols[cv[j]], 1.0 / dt, fc) if j in cv else np.gradient(Qf[:, i], dt)
                             for i, j in enumerate(self.joints)])
        A = np.gradient(V, dt, axis=0)

        rest, stuck = {}, {}
        for i, j in enumerate(self.joints):
            raw_v = cols[cv[j]] if j in cv else np.gradient(cols[cp[j]], dt)
            sv = rs.noise_floor_differences(raw_v, order=3)
            white = sv * np.sqrt(2 * fc * dt)  # after the low-pass
            rest[j] = float(self.settings.rest_velocity or max(3 * white, 1e-6))
            # stiction: the joint holds still (the filtered velocity rings around a stop, so
            # the raw velocity's 5-sample running median is asked too, within 2 σ_v,raw)
            med = median_filter(raw_v, size=5, mode="nearest")
            stuck[j] = (np.abs(V[:, i]) <= rest[j]) | (np.abs(med) <= max(2 * sv, rest[j]))
        # Coulomb friction acting on the dynamics puts steps into the true acceleration at
        # each reversal; the filtered acceleration smears them, so the friction torque the
        # data show next to RNEA(q̈_f) is the friction direction through the same low-pass:
        # d = H[sign(q̇)] (exact) and H[tanh(q̇/v_s)] (smooth), with q̇ = 0 inside the rest band
        from exo_opt.effects.joint_coulomb_friction import JointCoulombFriction

        unit = JointCoulombFriction(torque=1.0)
        direction = {}
        for i, j in enumerate(self.joints):
            moving = np.where(stuck[j], 0.0, V[:, i])
            vs = self.settings.velocity_scale or 0.1 * rest[j]
            direction[j] = (lowpass(unit.joint_torque(moving, None), 1.0 / dt, fc),
                            lowpass(unit.joint_torque(moving, None, smooth=True, velocity_scale=vs), 1.0 / dt, fc))
        # parallel filtering: the torque through the same low-pass as the kinematics, so the
        # model on filtered kinematics meets a torque without content above f_c; its white
        # noise becomes σ_f = g σ (g² = Σ h_k²), correlated over 1/g² samples
        gain2 = lowpass_noise_gain(1.0 / dt, fc) if self.settings.filter_torque else 1.0
        torque, noise = {}, {}
        for j in self.joints:
            y = cols[ct[j]]
            s_raw = rs.noise_floor_differences(y, order=3)
            s_raw = float(s_raw) if s_raw > 0 else max(float(np.std(np.diff(y))) / np.sqrt(2), 1e-12)
            torque[j] = lowpass(y, 1.0 / dt, fc) if self.settings.filter_torque else y
            noise[j] = {"raw": s_raw, "filtered": s_raw * float(np.sqrt(gain2))}
        trim = int(np.ceil(self.settings.conditioning.trim_periods / fc / dt))
        sl = slice(trim, n - trim) if n > 4 * trim + 16 else slice(0, n)
        tau = model.inverse_dynamics(Qf[sl], V[sl], A[sl])
        out = {"t": t[sl]}
        for i, j in enumerate(self.joints):
            out[cp[j]] = cols[cp[j]][sl]
            out[ct[j]] = torque[j][sl]
            out[velocity_column(j)] = V[sl, i]
            out[acceleration_column(j)] = A[sl, i]
            out[rigid_column(j)] = tau[:, i]
            out[direction_column(j)] = direction[j][0][sl]
            out[direction_column(j, True)] = direction[j][1][sl]
            out[rest_column(j)] = stuck[j][sl].astype(float)
            if self.settings.filter_torque:  # static friction is estimated from the raw torque
                out[raw_torque_column(j)] = cols[ct[j]][sl]
        info = {"samples_in": int(rec.n), "samples": int(t[sl].size), "dt_s": dt, "resampled": bool(resampled),
                "cutoff_hz": fc, "filter": "4th-order Butterworth, zero-phase (forward-backward)",
                "trimmed_each_end_s": float(trim * dt) if sl.start else 0.0,
                "velocity": {j: ("recorded, filtered" if j in cv else "differentiated from filtered position")
                             for j in self.joints},
                "acceleration": "differentiated from the filtered velocity", "rest_velocity": rest,
                "coulomb_direction": "sign of the moving velocity through the same low-pass",
                "at_rest": {j: float(np.mean(stuck[j][sl])) for j in self.joints},
                "torque": "recorded, through the same low-pass" if self.settings.filter_torque else "recorded, unfiltered",
                "torque_noise": noise, "noise_gain_squared": gain2, "residual_spacing": 1.0 / gain2}
        info["levels"] = {j: int(np.unique(raw[ct[j]]).size) for j in self.joints}
        info["saturation"] = {}
        for j in self.joints:  # on the raw channel: a filtered one never repeats its extremes
            y = raw[ct[j]]
            info["saturation"][j] = max((float(np.mean(np.abs(y - v) <= 1e-12 * max(1.0, abs(v)))), float(v))
                                        for v in (y.max(), y.min()))
        return Recording(out, rec.source, {"conditioning": info}), info

    def untestable(self, rec: Recording, joint: str, info: dict, model: RigidBodyModel) -> str | None:
        """Why joint ``joint``'s torque channel carries no information (None: it does)."""
        S = self.settings
        cp, ct = self.columns["position"], self.columns["torque"]
        u = "m" if model.prismatic[joint] else "rad"
        if len(rec) < S.workflow.min_samples:
            return f"recording too short ({len(rec)} samples after conditioning, needs at least {S.workflow.min_samples})"
        q, y, yr = rec[cp[joint]], rec[ct[joint]], rec[rigid_column(joint)]
        if np.ptp(q) < S.min_motion:
            return f"no motion: the joint moves over {np.ptp(q):.3g} {u} (needs at least {S.min_motion:g} {u})"
        levels = info.get("levels", {}).get(joint, np.unique(y).size)
        if levels < S.min_levels:
            return f"torque channel quantized to {levels} levels (needs at least {S.min_levels})"
        extremes = [info["saturation"][joint]] if joint in info.get("saturation", {}) else [
            (float(np.mean(np.abs(y - v) <= 1e-12 * max(1.0, abs(v)))), float(v)) for v in (y.max(), y.min())]
        for share, v in extremes:
            if share > S.saturation:
                return f"torque channel saturated: {100 * share:.0f} % of samples at {v:.4g} N·m"
        if np.std(y) < S.flat_ratio * np.std(yr):
            return (f"torque channel flat: std {np.std(y):.3g} N·m while the rigid-body model predicts "
                    f"{np.std(yr):.3g} N·m")
        return None

    def refit_nominal(self, crec: Recording, model: RigidBodyModel, info: dict) -> dict:
        """Re-identify the link inertials from the conditioned recording and make them the
        nominal model (``[settings] nominal = "refit"``), in place.

        The physically consistent estimate of :mod:`exo_opt.dynamics.identification`, with
        the velocity-odd joint terms beside the inertials so that friction does not bend them:
        x̂ = argmin ‖W(Y π + F φ − τ)‖² + λ·(log-det divergence of π from the URDF), F the
        viscous and smooth-Coulomb columns of every fitted joint (torque offsets and rotor
        inertias are left out: over a recording's range an offset is largely reproduced by the
        gravity parameters and a rotor inertia by the joint's own link inertia, so fitting
        them here would split those directions arbitrarily and hand the doctor effects that
        are not there). The fit uses the joints whose torque channel can be tested (moving,
        not quantized); the nominal torque of every joint becomes Y π̂ alone, and the doctor
        then looks for the joint effects in τ − Y π̂ as with trusted inertials. What the
        refit inertials absorb cannot be named afterwards: most of a torque offset and the
        rotor inertia where the joint's diagonal inertia is a base parameter.
        Returns what was done (``conditioning.refit`` of the result)."""
        from exo_opt.dynamics.identification import FrictionModel, identify, make_setup, rms_per_joint

        cp, ct = self.columns["position"], self.columns["torque"]
        fit = np.array([np.ptp(crec[cp[j]]) >= self.settings.min_motion
                        and info.get("levels", {}).get(j, self.settings.min_levels) >= self.settings.min_levels
                        for j in self.joints])
        if not fit.any():
            return {"refitted": False, "reason": "no joint moves with an unquantized torque"}
        q = np.column_stack([crec[cp[j]] for j in self.joints])
        v = np.column_stack([crec[velocity_column(j)] for j in self.joints])
        a = np.column_stack([crec[acceleration_column(j)] for j in self.joints])
        tau = np.column_stack([crec[ct[j]] for j in self.joints])
        rest = np.median([info.get("rest_velocity", {}).get(j, 1e-3) for j in self.joints])
        setup = make_setup(model, FrictionModel(velocity_scale=float(self.settings.velocity_scale or rest),
                                                terms=("viscous", "coulomb")), fit=fit)
        ident = identify(setup, (q, v, a, tau))
        ni = setup.n_inertial
        Y = model.regressor(q, v, a)
        urdf = np.column_stack([crec[rigid_column(j)] for j in self.joints])
        pred = np.einsum("nkp,p->nk", Y, ident.x[:ni])
        for i, j in enumerate(self.joints):
            crec.columns[rigid_column(j)] = pred[:, i]
        joint_terms = np.einsum("nkp,p->nk", setup.friction.columns(v, a), ident.x[ni:])
        rms_u, rms_r = rms_per_joint(urdf + joint_terms, tau), rms_per_joint(pred + joint_terms, tau)
        return {"refitted": True, "joints": [j for j, f in zip(self.joints, fit) if f],
                "base_parameters": len(setup.base.independent),
                "rms_urdf": {j: float(rms_u[i]) for i, j in enumerate(self.joints) if fit[i]},
                "rms_refit": {j: float(rms_r[i]) for i, j in enumerate(self.joints) if fit[i]},
                "min_pseudo_inertia_eigenvalue": float(np.min(ident.min_eigenvalues()))}

    def plant(self, joint: str, model: RigidBodyModel, rest_velocity: dict | None = None,
              info: dict | None = None) -> JointPlant:
        """The joint's plant; ``info`` (what :meth:`condition` did) gives the noise floor of
        a filtered torque channel and its residual spacing."""
        rest = self.settings.rest_velocity or (rest_velocity or {}).get(joint, 1e-3)
        info = info or {}
        filtered = info.get("residual_spacing", 1.0) > 1.0
        noise = info.get("torque_noise", {}).get(joint, {}).get("filtered") if filtered else None
        return JointPlant(joint, self.columns["position"][joint], self.columns["torque"][joint], rest_velocity=rest,
                          velocity_scale=self.settings.velocity_scale, max_delay=self.settings.max_delay,
                          unit="N" if model.prismatic[joint] else "N m", torque_noise=noise,
                          residual_spacing=float(info.get("residual_spacing", 1.0)) if filtered else 1.0,
                          sample_count=self.settings.sample_count)

    def effect_names(self) -> list[str]:
        return [VOCABULARY.get(c, c) for c in (self.candidates or list(VOCABULARY))]

    # --------------------------------------------------------------------- run
    def diagnose(self, rec: Recording, model: RigidBodyModel, seed: int = 0, progress: bool = False,
                 fit_samples: int | None = None) -> "RigidBodyDiagnosis":
        """Condition ``rec`` (SI, merged), re-identify the inertials first when ``nominal =
        "refit"`` (:meth:`refit_nominal`), and diagnose every joint (see module docstring)."""
        crec, info = self.condition(rec, model)
        wf = self.settings.workflow
        settings = replace(wf, seed=int(seed),
                           fit=replace(wf.fit, fit_samples=int(fit_samples)) if fit_samples is not None else wf.fit)
        if self.settings.nominal == "refit" and len(crec) >= 16:
            info["refit"] = self.refit_nominal(crec, model, info)
        return RigidBodyDiagnosis(self, crec, info, self._diagnose_joints(crec, info, model, settings, progress))

    def _diagnose_joints(self, crec, info, model, settings, progress) -> list[JointResult]:
        results = []
        for j in self.joints:
            plant = self.plant(j, model, info.get("rest_velocity"), info)
            why = self.untestable(crec, j, info, model) if len(crec) >= 16 else "recording too short"
            if why:
                results.append(JointResult(j, plant, None, why))
                continue
            d = Workflow(plant, crec, self.effect_names(), settings, progress).run()
            results.append(JointResult(j, plant, d))
        return results

    def run(self, options) -> "RigidBodyDiagnosis":
        paths = [Path(p) for p in (options.data_files or ([options.data] if options.data else []))]
        if not paths:
            raise ProblemError(f"{self.name}: diagnosis needs a recording (--data CSV, repeatable)")
        model = self.model(paths, options.model)
        return self.diagnose(self.read(paths), model, seed=options.seed, progress=options.progress,
                             fit_samples=options.fit_samples)


# --------------------------------------------------------------------------- result
@dataclass
class RigidBodyDiagnosis:
    problem: RigidBodyProblem
    recording: Recording
    conditioning: dict
    joints: list[JointResult]

    @property
    def status(self) -> str:
        return self.verdict

    @property
    def diagnosis(self):  # the CLI prints timings of a single workflow; here their sum
        return self

    @property
    def timings(self) -> dict:
        out = {"setup_s": 0.0, "ipopt_s": 0.0, "solves": 0}
        for r in self.joints:
            if r.diagnosis:
                for k, v in r.diagnosis.timings.items():
                    out[k] = out.get(k, 0) + v
        return out

    @property
    def verdict(self) -> str:
        vs = [r.diagnosis.verdict for r in self.joints if r.diagnosis]
        if not vs:
            return "unexplained"
        return "ambiguous" if "ambiguous" in vs else ("explained" if all(v == "explained" for v in vs) else "unexplained")

    def effects(self) -> list[dict]:
        """[{name (vocabulary word), joint, effect (module), parameters, standard_errors, evidence}]."""
        out = []
        for r in self.joints:
            d = r.diagnosis
            if d is None:
                continue
            for name in d.final.names:
                ev = d.evidence.get(name)
                se = {k.split(".", 1)[1]: v for k, v in d.final.se.items() if k.startswith(name + ".")}
                pars = d.final.values(name)
                item = {"name": word(name), "joint": r.joint, "effect": name, "parameters": pars,
                        "standard_errors": se,
                        "interval_95": {k: list(d.final.intervals.get(f"{name}.{k}", (np.nan, np.nan))) for k in pars},
                        "units": {p.name: p.unit for p in fx.effect_class(name).parameters},
                        "evidence": ev.to_json() if ev else {}}
                alts = [word(c) for e, c, _ in d.ambiguous if e == name]
                if alts:
                    item["ambiguous_with"] = alts
                out.append(item)
        return out

    def to_json(self) -> dict:
        from exo_opt.diagnosis.report import to_json as joint_json

        tested = [r for r in self.joints if r.diagnosis]
        untested = [{"joint": r.joint, "reason": r.reason} for r in self.joints if r.diagnosis is None]
        for r in tested:
            for n, why in r.diagnosis.untested.items():
                untested.append({"joint": r.joint, "effect": word(n), "reason": why})
        per = {}
        for r in tested:
            j = joint_json(r.diagnosis)
            j.pop("location", None)
            per[r.joint] = {k: j[k] for k in ("verdict", "scores", "history", "ambiguous", "excitation", "timings_s")}
        return {
            "effects": self.effects(),
            "verdict": self.verdict,
            "rms_before": {r.joint: r.diagnosis.nominal.rms()[r.plant.torque] for r in tested},
            "rms_after": {r.joint: r.diagnosis.final.rms()[r.plant.torque] for r in tested},
            "noise_floor": {r.joint: r.diagnosis.sigma[r.plant.torque] for r in tested},
            "noise_floor_method": ("MAD of third differences of each recorded torque channel × g, g² = Σ h_k² "
                                   "the white-noise variance ratio of the low-pass the torque went through"
                                   if self.conditioning.get("residual_spacing", 1.0) > 1.0 else
                                   "MAD of third differences of each recorded torque channel"),
            "untested": untested,
            "ambiguous": [{"joint": r.joint, "effects": [word(e), word(c)], "delta_bic": v}
                          for r in tested for e, c, v in r.diagnosis.ambiguous],
            "plant": "rigid_body",
            "nominal": self.problem.settings.nominal,
            "model": self.problem.model_path and str(self.problem.model_path),
            "conditioning": self.conditioning,
            "joints": per,
            "units": {"rms_before": "N m (N for prismatic joints)", "rms_after": "N m (N for prismatic joints)",
                      "noise_floor": "N m (N for prismatic joints)", "time": "s", **self.units()},
        }

    def units(self) -> dict[str, str]:
        """Per-joint entries of the ``units`` map: ``rms_before.<joint>`` (and ``rms_after``,
        ``noise_floor``) in N·m, or N for prismatic joints, and the fitted effect parameters
        ``effects.<joint>.<effect>.<parameter>``."""
        out = {}
        for r in self.joints:
            if r.diagnosis is None:
                continue
            u = "N" if r.plant.unit == "N" else "N·m"
            out.update({f"{f}.{r.joint}": u for f in ("rms_before", "rms_after", "noise_floor")})
            for n in r.diagnosis.final.names:
                for p in fx.effect_class(n).parameters:
                    out[f"effects.{r.joint}.{word(n)}.{p.name}"] = unit_label(p.unit) or "1"
        return out

    def summary(self) -> str:
        lines = []
        fc = self.conditioning.get("cutoff_hz")
        if fc:
            lines.append(f"conditioning: {self.conditioning['samples']} samples at {1 / self.conditioning['dt_s']:.4g} Hz"
                         f"{' (resampled to a uniform step)' if self.conditioning['resampled'] else ''}, "
                         f"low-pass {fc:.3g} Hz zero-phase")
        for r in self.joints:
            if r.diagnosis is None:
                lines.append(f"{r.joint}: not tested ({r.reason})")
                continue
            d, c, u = r.diagnosis, r.plant.torque, ("N" if r.plant.unit == "N" else "N·m")
            names = []
            for n in d.final.names:
                vals = ", ".join(f"{p.name} = {d.final.theta[f'{n}.{p.name}']:.4g} {p.unit.replace('N m', 'N·m')}"
                                 for p in fx.effect_class(n).parameters)
                names.append(f"{word(n)} ({vals})")
            lines.append(f"{r.joint}: " + ("; ".join(names) if names else "no effect named") +
                         f"; RMS {d.nominal.rms()[c]:.3g} {u} → {d.final.rms()[c]:.3g} {u}, noise {d.sigma[c]:.3g} {u}"
                         f" [{d.verdict}]")
            for e, a, v in d.ambiguous:
                lines.append(f"  ambiguous: {word(e)} or {word(a)} explain {r.joint} equally (ΔBIC {v:+.1f})")
        lines.append(f"verdict: {self.verdict}")
        return "\n".join(lines)

    def write(self, out_dir: Path, with_figures: bool = True) -> Path:
        from exo_opt.io import write_json

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        if with_figures:
            from exo_opt.diagnosis.rigid_body_figures import figures

            figures(self, out)
        p = out / "diagnosis.json"
        write_json(p, self.to_json())
        return p


def load(path: Path, table: dict) -> RigidBodyProblem:
    """Problem-file loader for ``plant = "rigid_body"`` (see module docstring)."""
    from exo_opt.config import resolve_relative
    from exo_opt.config import check_keys

    where = str(path)
    check_keys(table, {"kind", "name", "model", "model_beside_data", "plant", "joints", "candidates", "columns",
                       "settings"}, where)
    joints = table.get("joints")
    if not isinstance(joints, list) or not joints or not all(isinstance(j, str) for j in joints):
        raise ProblemError(f"{where}: 'joints' must be a non-empty list of joint names")
    cols = dict(table.get("columns", {}))
    check_keys(cols, {"time", "position", "torque", "velocity", "scale"}, f"{where} [columns]")
    for role in ("position", "torque"):
        m = cols.get(role)
        if not isinstance(m, dict):
            raise ProblemError(f"{where} [columns]: '{role}' must map each joint to a column, e.g. {{ {joints[0]} = \"q1\" }}")
        for j in joints:
            if j not in m:
                raise ProblemError(f"{where} [columns] {role}: no column for joint '{j}'")
        for j in m:
            if j not in joints:
                raise UnknownName("joint", j, joints, where=f"{where} [columns] {role}")
    for j in cols.get("velocity", {}):
        if j not in joints:
            raise UnknownName("joint", j, joints, where=f"{where} [columns] velocity")
    named = set(cols["position"].values()) | set(cols["torque"].values()) | set(cols.get("velocity", {}).values())
    for c, s in cols.get("scale", {}).items():
        if c not in named:
            raise UnknownName("column", c, sorted(named), where=f"{where} [columns] scale")
        if isinstance(s, bool) or not isinstance(s, (int, float)):
            raise ProblemError(f"{where} [columns] scale: '{c}' must be a number, got {s!r}")
    cols.setdefault("time", "t")
    cands = table.get("candidates")
    if cands is not None:
        if not isinstance(cands, list) or not cands or not all(isinstance(c, str) for c in cands):
            raise ProblemError(f"{where}: 'candidates' must be a non-empty list of effect names")
        valid = sorted(set(VOCABULARY) | set(VOCABULARY.values()))
        for c in cands:
            if c not in valid:
                raise UnknownName("candidate effect", c, sorted(VOCABULARY), where=where)
    settings = settings_from_table(dict(table.get("settings", {})), where)
    model = resolve_relative(path, table["model"]) if "model" in table else None
    if model is not None and not model.is_file():
        raise ProblemError(f"{where}: model file not found: {model}")
    if model is not None:
        rigid_body_model(model, joints)  # unknown joints are a load-time error
    return RigidBodyProblem(str(table.get("name", path.stem)), joints, cols, model, table.get("model_beside_data"),
                            cands, settings, where)
