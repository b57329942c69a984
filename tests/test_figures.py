"""Figures: each figure kind is rendered once from small inputs built here (Agg backend) and
read back through matplotlib's Figure / Axes objects: every axis has an x and a y label
(a stacked panel may share the x label of the panel below it), labels of quantities with a
unit end in ``[unit]``, titles within a figure are distinct, and the figure-specific fixes
hold (Jacobian structural zeros and colour limits, traces broken at data gaps, mechanism
panels in size order, signature panels naming channel and effect)."""

from __future__ import annotations

import re
from pathlib import Path
from types import SimpleNamespace

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from exo_opt import System  # noqa: E402

from conftest import URDF  # noqa: E402

UNIT = re.compile(r"\[[^\[\]]+\]\s*$")
# labels of dimensionless or categorical quantities (no unit to show)
UNITLESS = {"count", "parameter component"}


def _is_colorbar(ax) -> bool:
    return getattr(ax, "_colorbar", None) is not None


def _has_unit(label: str, unitless=()) -> bool:
    return label in UNITLESS or label in unitless or any(label.endswith(u) for u in unitless) \
        or bool(UNIT.search(label))


def check_figure(fig: Figure, unitless=()) -> list:
    """Assert the common rules on ``fig``; returns its (non-colour-bar) data axes."""
    axes = [a for a in fig.axes if a.get_visible() and a.axison]
    data = [a for a in axes if not _is_colorbar(a)]
    assert data, "figure has no visible axes"
    for a in axes:
        if _is_colorbar(a):
            cb = a._colorbar
            label = a.get_ylabel() if cb.orientation == "vertical" else a.get_xlabel()
            assert label and _has_unit(label, unitless), f"colour bar label {label!r}"
            continue
        for axis, get, shared in (("x", a.get_xlabel, a.get_shared_x_axes()),
                                  ("y", a.get_ylabel, a.get_shared_y_axes())):
            label = get()
            if not label:  # a panel sharing this axis with a labelled one
                sib = [b for b in shared.get_siblings(a) if b is not a]
                assert any((b.get_xlabel() if axis == "x" else b.get_ylabel()) for b in sib), \
                    f"{axis} axis without a label (title {a.get_title()!r})"
                continue
            assert _has_unit(label, unitless), f"{axis} label without a unit: {label!r}"
    titles = [a.get_title() for a in data if a.get_title()]
    assert len(titles) == len(set(titles)), f"repeated titles {titles}"
    return data


@pytest.fixture
def saved(monkeypatch):
    """Figures passed to Figure.savefig, by the file name they end up under (written at a
    low resolution: the checks read the Figure objects, the files only have to exist)."""
    figs = {}
    orig = Figure.savefig

    def record(self, fname, *a, **k):
        name = Path(str(fname)).name
        m = re.match(r"^\.(.+?\.png)\.", name)  # temporary file of an atomic write
        figs[m.group(1) if m else name] = self
        return orig(self, fname, *a, **{**k, "dpi": 30})

    monkeypatch.setattr(Figure, "savefig", record)
    yield figs
    plt.close("all")


def _mesh_of(ax):
    from matplotlib.collections import QuadMesh

    return next(c for c in ax.collections if isinstance(c, QuadMesh))


# ------------------------------------------------------------------ sweep figures
@pytest.fixture(scope="module")
def sweep_result(finger):
    """A 2-D sweep result built by hand (no closure): smooth Jacobian entries, one panel of
    rounding noise (a structural zero), one panel with a single outlying point."""
    from exo_opt.model.workspace import SweepAxis, SweepResult, SweepSpec

    spec = SweepSpec([SweepAxis("exo_mcp", 0.0, 0.6, 8), SweepAxis("exo_pip", 0.0, 1.2, 7)])
    g0, g1 = np.meshgrid(spec.axes[0].values(), spec.axes[1].values(), indexing="ij")
    grid = np.column_stack([g0.ravel(), g1.ravel()])
    N = len(grid)
    rng = np.random.default_rng(7)
    Q = np.tile(finger.q_reference, (N, 1))
    for name, v in (("exo_mcp", grid[:, 0]), ("exo_pip", grid[:, 1]), ("mcp", 0.8 * grid[:, 0]),
                    ("pip", 0.5 * grid[:, 1] + 0.2 * grid[:, 0])):
        Q[:, finger.index(name)] = v
    J = np.zeros((N, 2, 2))
    J[:, 0, 0] = 1.0 + 0.5 * np.sin(grid[:, 0] * 3)          # 0.5 .. 1.5
    J[:, 0, 1] = 1e-15 * rng.standard_normal(N)               # structural zero (rounding)
    J[:, 1, 0] = -(2.0 + grid[:, 1])                          # -3.2 .. -2
    J[:, 1, 1] = 0.5 + grid[:, 1]                             # 0.5 .. 1.7 ...
    J[17, 1, 1] = 50.0                                        # ... and one outlier
    ok = np.ones(N, bool)
    return SweepResult(finger.name, spec, list(finger.coordinate_names), ["mcp", "pip"], ["exo_mcp", "exo_pip"],
                       grid, Q, J, np.ones(N), ok, ok, np.ones(N))


def test_jacobian_zeros_are_exact_and_colour_limits_ignore_one_outlier(finger, sweep_result):
    from exo_opt.model.plots import jacobian_figure

    fig = jacobian_figure(sweep_result, finger)
    data = check_figure(fig)
    panels = {a.get_title().split(" ")[0]: a for a in data}
    assert set(panels) == {"∂mcp/∂exo_mcp", "∂mcp/∂exo_pip", "∂pip/∂exo_mcp", "∂pip/∂exo_pip"}
    zero = panels["∂mcp/∂exo_pip"]
    assert "structural zero" in zero.get_title()
    assert np.all(np.asarray(_mesh_of(zero).get_array()) == 0.0)
    smooth = np.asarray(_mesh_of(panels["∂mcp/∂exo_mcp"]).get_array()).ravel()
    np.testing.assert_allclose(np.sort(smooth), np.sort(sweep_result.J[:, 0, 0]))  # genuine values kept
    lo, hi = _mesh_of(panels["∂pip/∂exo_pip"]).get_clim()
    bulk = np.sort(np.abs(sweep_result.J[:, 1, 1]))[-2]     # largest value but the outlier (1.7)
    assert lo == -hi
    assert 0.9 * bulk <= hi <= 1.5 * bulk                  # not the outlier's 50
    for a in fig.axes:
        if _is_colorbar(a):
            assert a.get_ylabel().endswith("[rad/rad]")
    plt.close(fig)


def test_sweep_figures_label_every_axis(finger, sweep_result, tmp_path, saved):
    from exo_opt.model.plots import sweep_figures

    files = sweep_figures(sweep_result, finger, tmp_path)
    assert [f.name for f in files] == ["outputs.png", "jacobian.png", "slices.png", "mechanism.png"]
    for f in files:
        assert f.is_file()
        check_figure(saved[f.name])
    slices = saved["slices.png"].axes
    assert all(a.get_ylabel().endswith("[deg]") for a in slices)


# ------------------------------------------------------------------ calibration figures
@pytest.fixture(scope="module")
def cable_calibration(cable_arm):
    """A cable-arm calibration result (θ given, no solve) on a recording with a 1.2 s gap."""
    from exo_opt.calibration.models import CableModel
    from exo_opt.calibration.parameters import ParameterBlock
    from exo_opt.calibration.problem import CalibrationProblem, Channel, InputSignal, Solution
    from exo_opt.calibration.result import CalibrationResult, MonteCarloSummary
    from exo_opt.signals.recording import Recording

    model = CableModel(cable_arm)
    t = np.arange(0.0, 8.0, 0.02)
    t = t[(t < 3.0) | (t > 4.2)]                             # the gap: 3.0 .. 4.2 s
    cols = {"t": t}
    qn = ["shoulder_rx", "shoulder_ry", "shoulder_rz", "elbow"]
    for k, n in enumerate(qn):
        cols[n] = 0.3 * np.sin(0.7 * (k + 1) * t) + (0.6 if n == "elbow" else 0.0)
    theta_nom = np.array([d.nominal for d in model.parameter_defaults()])
    names = [d.name for d in model.parameter_defaults()]
    theta_true = theta_nom.copy()
    theta_true[[i for i, n in enumerate(names) if n.startswith("l0.")]] += 0.004
    Y = model.predict(theta_true, np.vstack([cols[n] for n in qn]))
    for i, c in enumerate(model.cables.names[:2]):
        cols[f"theta{i + 1}"] = Y[model.output_index(f"{c}.motor")]
        cols[f"l{i + 1}"] = Y[model.output_index(f"{c}.length")]
    rec = Recording(cols, "gap recording")
    chans = [Channel("theta1", "cable1.motor", "fit", 1e-4), Channel("theta2", "cable2.motor", "fit", 1e-4),
             Channel("l1", "cable1.length", "validate", 5e-4), Channel("l2", "cable2.length", "validate", 5e-4)]
    pb = CalibrationProblem(model, [ParameterBlock("l0", ["l0.cable1", "l0.cable2"])], chans, rec,
                            inputs=[InputSignal(n) for n in qn], time_column="t", name="gap test")
    rows = np.arange(0, rec.n, 4)
    sol = Solution(theta_true, True, "Solve_Succeeded", 0, 0.0, 0.0, rows, theta_nom[pb.params.free])
    n_free = pb.params.n_free
    rng = np.random.default_rng(3)
    mc = MonteCarloSummary(pb.params.free_names, theta_true[pb.params.free] + 1e-4 * rng.standard_normal((6, n_free)),
                           np.array([True] * 5 + [False]), theta_nom[pb.params.free] + 0.01 * rng.standard_normal((6, n_free)),
                           np.zeros(6), np.zeros(6), theta_true[pb.params.free], 1e-3)
    return CalibrationResult(pb, sol, theta_nom, monte_carlo=mc), rec


def test_calibration_traces_have_units_and_break_at_gaps(cable_calibration):
    res, rec = cable_calibration
    fig = res.traces_figure()
    data = check_figure(fig)
    assert [a.get_ylabel() for a in data] == ["l1 [mm]", "l2 [mm]"]
    for a, col in zip(data, ("l1", "l2")):
        lines = {ln.get_label(): ln for ln in a.get_lines()}
        for lab in ("before", "after"):
            x = np.asarray(lines[lab].get_xdata(), float)
            gaps = np.flatnonzero(np.isnan(x))
            assert len(gaps) == 1                              # one break, at the gap
            assert x[gaps[0] - 1] < 3.0 + 1e-9 and x[gaps[0] + 1] > 4.2 - 1e-9
        ym = np.asarray(lines["measured"].get_ydata(), float)
        assert np.nanmax(ym) == pytest.approx(1e3 * rec[col].max(), rel=1e-12)   # shown in mm
    plt.close(fig)


def test_calibration_residual_histogram_labels(cable_calibration):
    res, _ = cable_calibration
    fig = res.residuals_figure()
    data = check_figure(fig)
    assert [a.get_ylabel() for a in data] == ["count", "count"]
    assert all(a.get_xlabel().endswith("[deg]") for a in data)      # motor angles in degrees
    assert [a.get_title() for a in data] == ["theta1", "theta2"]
    plt.close(fig)


def test_calibration_figures_written(cable_calibration, tmp_path, saved):
    res, _ = cable_calibration
    files = res.figures(tmp_path)
    assert [f.name for f in files] == ["residuals.png", "traces.png", "monte_carlo.png"]
    for f in files:
        check_figure(saved[f.name])
    assert saved["monte_carlo.png"].axes[0].get_ylabel().endswith("[mm]")


def test_break_gaps_only_where_the_step_jumps():
    from exo_opt.model.plots import break_gaps

    t = np.array([0.0, 0.1, 0.2, 0.3, 0.45, 0.55, 0.9, 1.0])   # 0.15 s: no gap; 0.35 s: gap
    tt, y = break_gaps(t, t ** 2)
    assert np.flatnonzero(np.isnan(tt)).tolist() == [6]
    assert np.isnan(y[6]) and y[7] == pytest.approx(0.81)
    tu, yu = break_gaps(np.arange(5.0), np.ones(5))
    assert not np.isnan(tu).any() and len(yu) == 5


# ------------------------------------------------------------------ design: mechanism
def test_exofing_mechanism_panels_in_size_order(saved, tmp_path):
    from exo_opt.design.links import ExoFingLinkDesign, ExoFingRequirements
    from exo_opt.design.plots import linkage_figures

    sysm = System.from_urdf(URDF / "exofing.urdf")
    sizes = [1.2, 0.8, 1.0]                                   # deliberately unsorted
    prob = ExoFingLinkDesign(sysm, req=ExoFingRequirements(sizes=sizes, samples=2))
    x = {}
    for s in sizes:
        for k, q in enumerate(prob.initial_postures(s)[:2]):
            x.update({f"q[{s:g}:{k}].{nm}": float(v) for nm, v in zip(sysm.coordinate_names, q)})
    files = linkage_figures(prob, SimpleNamespace(ok=True, x=x), tmp_path)
    fig = saved[files[0].name]
    data = check_figure(fig)
    titles = [a.get_title() for a in data]
    assert [re.search(r"hand size ([\d.]+)", t).group(1) for t in titles] == ["0.8", "1", "1.2"]
    # the drawn finger grows with the panel's size: panels carry their own size's geometry
    spans = [max(np.ptp(np.concatenate([ln.get_xdata() for ln in a.get_lines()])),
                 np.ptp(np.concatenate([ln.get_ydata() for ln in a.get_lines()]))) for a in data]
    assert spans[0] < spans[1] < spans[2]
    assert linkage_figures(prob, SimpleNamespace(ok=False, x={}), tmp_path) == []


# ------------------------------------------------------------------ diagnosis
def _signature_inputs():
    dt = 1e-3
    t = np.arange(0.0, 4.0, dt)
    phi = 0.4 * np.sin(2 * np.pi * 0.75 * t)
    rate = np.gradient(phi, dt)
    load = 0.05 * np.sin(2 * np.pi * 0.5 * t)
    pred = {"q": phi, "tau": load}
    lag = 8
    meas = {c: np.concatenate([np.full(lag, v[0]), v[:-lag]]) for c, v in pred.items()}
    res = {c: meas[c] - pred[c] for c in pred}
    ctx = {"signals": {"input": phi, "rate": rate, "load": load}, "predictions": pred, "measured": meas, "dt": dt}
    return ctx, res


@pytest.mark.parametrize("effect", ["time_delay", "backlash", "sensor_offset", "series_compliance"])
def test_signature_panels_name_channel_and_effect(effect):
    from exo_opt.diagnosis.report import signature_figure
    from exo_opt.diagnosis.signatures import features_of

    ctx, res = _signature_inputs()
    fig = signature_figure(effect, ["q", "tau"], ctx, res, {"q": "rad", "tau": "N m"},
                           {"input": "motor angle φ", "load": "spring torque"})
    data = check_figure(fig)
    titles = [a.get_title() for a in data]
    assert len(titles) == 2 and titles[0] != titles[1]
    for a, c in zip(data, ("q", "tau")):
        assert a.get_title().startswith(f"{c}: {effect}")
    if features_of(effect)[0] == "input_lag":
        peaks = [ln for a in data for ln in a.get_lines() if ln.get_label().startswith("peak at")]
        assert [float(p.get_label().split()[2]) for p in peaks] == pytest.approx([8.0, 8.0], abs=1.5)
    plt.close(fig)


def test_diagnosis_residuals_figure(tmp_path, saved):
    from exo_opt.diagnosis.report import figures

    t = np.linspace(0.0, 2.0, 400)
    r = {"q": 1e-3 * np.sin(5 * t), "tau": 2e-3 * np.cos(3 * t)}
    d = SimpleNamespace(
        recording=SimpleNamespace(t=t), verdict="explained", sigma={"q": 5e-4, "tau": 1e-3},
        plant=SimpleNamespace(channels=["q", "tau"], channel_units={"q": "rad", "tau": "N m"}),
        nominal=SimpleNamespace(residuals=r), final=SimpleNamespace(residuals={c: v / 3 for c, v in r.items()}, names=[]))
    paths = figures(d, tmp_path)
    data = check_figure(saved[paths[0].name])
    assert [a.get_ylabel() for a in data] == ["q residual [deg]", "tau residual [mN·m]"]


# ------------------------------------------------------------------ other figures the CLI writes
def test_torque_map_heatmaps_1d_and_2d(tmp_path, saved):
    from exo_opt.torque_map.figures import heatmaps
    from exo_opt.torque_map.result import MapArray, MapAxis, TorqueMap

    a0, a1 = MapAxis.linspace("mcp", 0.0, 1.0, 5), MapAxis.linspace("pip", 0.0, 1.5, 4)
    g = np.add.outer(a0.values, a1.values)
    noise = 1e-16 * np.random.default_rng(5).standard_normal(g.shape)   # a structural zero
    m2 = TorqueMap("finger", "test", [a0, a1], {"tau": MapArray("tau", np.stack([g, -g, noise], -1), "N m", "torque",
                                                                 [["mcp", "pip", "dip"]])},
                   np.ones((5, 4), bool), np.ones((5, 4), bool), np.zeros((5, 4), bool))
    data = check_figure(saved[heatmaps(m2, "tau", tmp_path / "tau2.png").name])
    titles = [a.get_title() for a in data]
    assert titles == ["tau[mcp]", "tau[pip]", "tau[dip] ≡ 0 (structural zero)"]
    assert np.all(np.asarray(_mesh_of(data[2]).get_array()) == 0.0)
    np.testing.assert_allclose(np.asarray(_mesh_of(data[1]).get_array()).reshape(g.shape), -g)
    m1 = TorqueMap("finger", "test", [a0], {"tau": MapArray("tau", a0.values ** 2, "N m", "torque")},
                   np.ones(5, bool), np.ones(5, bool), np.zeros(5, bool))
    data = check_figure(saved[heatmaps(m1, "tau", tmp_path / "tau1.png").name])
    assert data[0].get_ylabel() == "tau [N m]"


def test_control_panels_and_bode(tmp_path, saved):
    from exo_opt.control.bandwidth import plot_bode
    from exo_opt.signals.metrics import FrequencyResponse
    from exo_opt.control.report import plot_panels

    t = np.linspace(0, 1, 50)
    p = plot_panels(tmp_path / "tracking.png", t, [("joint torque", [("tau", np.sin(t))], "N m"),
                                                   ("motor angle", [("phi", np.cos(t))], "deg")], "test")
    data = check_figure(saved[p.name])
    assert [a.get_ylabel() for a in data] == ["joint torque [N m]", "motor angle [deg]"]
    f = np.geomspace(0.1, 50, 40)
    H = 1.0 / (1 + 1j * f / 5.0)
    check_figure(saved[Path(plot_bode(tmp_path / "bode.png", {"loop": FrequencyResponse(f, H, (0.1, 50.0))}, "bode")).name])


def test_experiment_figures(tmp_path, saved):
    from exo_opt.experiment.design import ExperimentDesign

    t = np.linspace(0, 2, 30)
    ed = ExperimentDesign("p", "trajectory", "d", 30, ["q1", "q2"], t, np.vstack([np.sin(t), np.cos(t)]),
                          ["P_S.x", "k"], np.array([0.1, 2.0]), np.array([1e-3, 0.1]), np.array([5e-4, 0.05]),
                          1.0, 0.5, {}, {}, {}, {}, units={"P_S.x": "m", "k": "N m"})
    files = ed.figures(tmp_path)
    for f in files:
        check_figure(saved[f.name])
    assert saved["intervals.png"].axes[0].get_ylabel() == "predicted 95 % half-width [mm | N·m]"


# ------------------------------------------------------------------ design figures
def test_spring_sizing_figures(finger, tmp_path, saved):
    from exo_opt.design.finger_spring import FingerSpringSizing
    from exo_opt.design.hip_spring import HipSpringSizing

    for prob in (FingerSpringSizing(finger), HipSpringSizing(objective="peak_power")):
        res = prob.run()
        assert res.status == "optimal"
        for f in prob.figures(tmp_path / prob.kind, res.solution):
            check_figure(saved[f.name])


@pytest.mark.parametrize("axes", [{"torque_scale": [0.8, 1.2, 1.7]},
                                  {"torque_scale": [0.8, 1.7], "bandwidth_floor": [2.0, 2.4]}])
def test_design_sweep_figure(axes, tmp_path, saved):
    from exo_opt.design.hip_spring import HipSpringSizing
    from exo_opt.design.plots import sweep_figures
    from exo_opt.design.sweep import RequirementSweep

    fixed = {} if "bandwidth_floor" in axes else {"bandwidth_floor": 2.4}
    res = RequirementSweep(lambda: HipSpringSizing(objective="peak_power"), axes, fixed=fixed).run(progress=False)
    (f,) = sweep_figures(res, tmp_path)
    check_figure(saved[f.name])


# ------------------------------------------------------------------ actuator identification figures
@pytest.mark.parametrize("name", ["hip_spring_stiffness", "sea_torque_estimation", "sea_backlash"])
def test_actuator_identification_figures(name, tmp_path, saved):
    from exo_opt.problems import RunOptions, load_problem

    from conftest import PROBLEMS

    res = load_problem(PROBLEMS / f"{name}.toml").run(RunOptions())
    for fig in (res.residuals_figure(), res.traces_figure()):   # written as for any calibration
        for a in check_figure(fig):
            assert not a.get_xlabel().endswith("[σ]")               # the model gives its units
    files = [f for plot in res.plots for f in plot(res, tmp_path)]   # the kind's own figure
    assert files
    for f in files:
        check_figure(saved[f.name])


# ------------------------------------------------------------------ rigid-body identification figures
def test_rigid_body_identification_figures(tmp_path, saved):
    from exo_opt.problems import load_problem
    from exo_opt.signals.recording import Recording
    from test_dynamics_rigid_body import CHAIN_URDF

    (tmp_path / "chain3.urdf").write_text(CHAIN_URDF)
    (tmp_path / "p.toml").write_text('kind = "rigid_body_identification"\nname = "chain"\nmodel = "chain3.urdf"\n'
                                     'joints = ["j1", "j2", "j3"]\n[columns]\ntime = "t"\n'
                                     'position = { j1 = "q1", j2 = "q2", j3 = "q3" }\n'
                                     'torque = { j1 = "i1", j2 = "i2", j3 = "i3" }\n')
    pb = load_problem(tmp_path / "p.toml")
    model = pb.build_model([])
    t = np.arange(1500) * 0.005
    q = np.column_stack([0.5 * np.sin(2 * np.pi * f * t) for f in (0.3, 0.5, 0.7)])
    v = np.gradient(q, t, axis=0)
    tau = model.inverse_dynamics(q, v, np.gradient(v, t, axis=0)) + 0.2 * np.tanh(v / 0.01)
    cols = {"t": t, **{f"q{k + 1}": q[:, k] for k in range(3)}, **{f"i{k + 1}": tau[:, k] for k in range(3)}}
    res = pb.identify(model, Recording(cols, "synthetic"))
    files = res.figures(tmp_path)
    assert [f.name for f in files] == ["torque_traces.png", "residual_vs_velocity.png"]
    for f in files:
        check_figure(saved[f.name])
    assert saved["residual_vs_velocity.png"].axes[0].get_xlabel() == "j1 velocity [rad/s]"
