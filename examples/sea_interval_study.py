"""Measured study of the SEA doctor's 95 % intervals: sandwich against scaled Gauss–Newton.

``python examples/sea_interval_study.py N [DURATION]`` simulates the SEA testbed's bench
protocol (growing sine, then chirp; DURATION seconds, default 16) N times with each of
backlash, Coulomb friction and a time delay hidden at a fixed magnitude (noise and
excitation seed 700 + k), diagnoses each recording, and, on the doctor's final fit, compares
the two standard errors :class:`~exo_opt.diagnosis.fitting.Fitter` can report: the
heteroskedasticity- and autocorrelation-consistent sandwich (``covariance = "sandwich"``,
the default) and the Gauss–Newton one inflated by one AR(1) factor (``"ar1"``). Per effect
and parameter it prints how many true values fall inside θ̂ ± 1.96·se and the RMS of
(θ̂ − θ)/se (1 for honest intervals; above 1: too narrow).

``--encoder-bits B`` sets the simulated motor encoder's resolution (``none``: φ recorded
without quantization; default the simulator's 12 bits) and ``--no-dequantize`` gives the
model the recorded staircase as it is (``SEAPlant.dequantize = False``), to compare the
intervals with and without the reconstruction of a quantized motor angle.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEG = np.pi / 180
HIDDEN = {"backlash": {"c_r": 3.5 * DEG, "c_l": -4.4 * DEG}, "coulomb_friction": {"torque": 0.015},
          "time_delay": {"delay": 0.008}}


def study(n: int, duration: float = 16.0, log=print, encoder_bits: int | None | str = "default",
          dequantize: bool = True) -> dict:
    """{effect: {parameter: {method: {"inside": k, "of": m, "rms_z": v}}}} over n recordings."""
    from exo_opt import System, effects as fx
    from exo_opt.actuators.simulation import NoiseSettings, Simulator
    from exo_opt.diagnosis import DiagnosisSettings, FitSettings, SEAPlant, diagnose
    from exo_opt.diagnosis.cases import bench_excitation, hidden_case
    from exo_opt.diagnosis.fitting import Fitter

    plant = SEAPlant.from_system(System.from_urdf(ROOT / "urdf" / "sea_testbed.urdf"), dequantize=dequantize)
    noise = NoiseSettings()
    if encoder_bits != "default":
        noise = replace(noise, motor_encoder_bits=encoder_bits)
    sim = Simulator(plant.model, noise=noise)
    settings = DiagnosisSettings(fit=FitSettings(fit_samples=1000))
    exc = bench_excitation(duration)
    z = {e: {p: {"sandwich": [], "ar1": []} for p in v} for e, v in HIDDEN.items()}
    for name, values in HIDDEN.items():
        for k in range(n):
            case = hidden_case(sim, [fx.create(name, **values)], exc, exc.duration, seed=700 + k)
            d = diagnose(plant, case.recording, settings=settings)
            if name not in d.final.names:
                log(f"{name} seed {700 + k}: not named ({d.effect_names})")
                continue
            for method in ("sandwich", "ar1"):
                fitter = Fitter(d.plant, d.recording, d.sigma, replace(settings.fit, covariance=method))
                se = fitter.standard_errors(d.final)
                for p, v in values.items():
                    key = f"{name}.{p}"
                    z[name][p][method].append((d.final.theta[key] - v) / se[key])
            log(f"{name} seed {700 + k}: " + ", ".join(
                f"{p}: z sandwich {z[name][p]['sandwich'][-1]:+.2f}, ar1 {z[name][p]['ar1'][-1]:+.2f}" for p in values))
    out = {}
    for name, per in z.items():
        out[name] = {}
        for p, by in per.items():
            out[name][p] = {m: {"inside": int(np.sum(np.abs(v) <= 1.96)), "of": len(v),
                                "rms_z": float(np.sqrt(np.mean(np.square(v)))) if v else float("nan")}
                            for m, v in by.items()}
            log(f"{name}.{p}: " + "; ".join(f"{m} {r['inside']}/{r['of']} inside, RMS z {r['rms_z']:.2f}"
                                            for m, r in out[name][p].items()))
    return out


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("n", type=int, nargs="?", default=4, help="recordings per effect")
    ap.add_argument("duration", type=float, nargs="?", default=16.0, help="recording length [s]")
    ap.add_argument("--encoder-bits", default="default", help="motor encoder bits per turn, or none")
    ap.add_argument("--no-dequantize", action="store_true", help="drive the model with the recorded staircase")
    a = ap.parse_args()
    bits = a.encoder_bits if a.encoder_bits == "default" else (None if a.encoder_bits == "none" else int(a.encoder_bits))
    study(a.n, a.duration, encoder_bits=bits, dequantize=not a.no_dequantize)
