"""Benchmarks: exo_opt against a named baseline, measured side by side in the same run.

Each module ``exo_opt/bench/cases_*.py`` defines ``cases(quick: bool) -> list[BenchCase]``.
A case's ``setup()`` returns ``(run_exo, run_baseline, info)``: two zero-argument callables
doing the same work, and a dict of extra facts (accuracy, sizes) to report. Times are
medians over repeats [s], exo_opt and baseline timed alternately; ratio = baseline / exo_opt.

A case's :class:`Goal` turns its target into a pass/fail ``met``: a time bound on exo_opt's
median (per unit of work), a bound on the ratio, and/or a check on the reported facts
(accuracy cases). An ``info`` entry ``"max_diff"`` (text with units) is the largest
difference between exo_opt's and the baseline's solutions; it is reported as its own field.
"""

from __future__ import annotations

import importlib
import os
import pkgutil
import statistics
import time
from dataclasses import dataclass, field
from typing import Callable


#: run-wide options set by ``exo-opt bench`` (``progress``: cases that show their own
#: progress, e.g. the 20 k-sample diagnosis, do so only when this is true)
OPTIONS = {"progress": True}


def fmt_time(t: float | None) -> str:
    """A duration [s] for people (µs, ms or s)."""
    if t is None:
        return "-"
    if t < 1e-3:
        return f"{t * 1e6:.2f} µs" if t < 1e-5 else f"{t * 1e6:.1f} µs"
    if t < 1:
        return f"{t * 1e3:.2f} ms"
    return f"{t:.2f} s"


@dataclass(frozen=True)
class Goal:
    """A case's target as numbers.

    max_s: exo_opt's median time per unit of work must be ≤ this [s]; min_ratio: baseline /
    exo_opt time must be ≥ this [-]; check: a predicate on the case's ``info`` dict (for
    accuracy targets), with ``check_text`` saying what it checks.
    """

    max_s: float | None = None
    min_ratio: float | None = None
    check: Callable[[dict], bool] | None = None
    check_text: str = ""

    def text(self) -> str:
        parts = []
        if self.max_s is not None:
            parts.append(f"≤ {fmt_time(self.max_s)}")
        if self.min_ratio is not None:
            parts.append(f"ratio ≥ {self.min_ratio:g}")
        if self.check_text:
            parts.append(self.check_text)
        return ", ".join(parts)

    def evaluate(self, t_exo: float, ratio: float | None, info: dict) -> tuple[bool, list[str]]:
        """(met, reasons it is not met)."""
        why = []
        if self.max_s is not None and not t_exo <= self.max_s:
            why.append(f"{fmt_time(t_exo)} > {fmt_time(self.max_s)}")
        if self.min_ratio is not None and not (ratio is not None and ratio >= self.min_ratio):
            why.append(f"ratio {ratio:.2f} < {self.min_ratio:g}" if ratio is not None else "no ratio")
        if self.check is not None:
            try:
                ok = bool(self.check(info))
            except (KeyError, TypeError, ValueError):
                ok = False
            if not ok:
                why.append(f"not {self.check_text}" if self.check_text else "check failed")
        return not why, why


@dataclass
class BenchCase:
    """One benchmark case.

    name: stable case name (JSON contract); baseline: what the baseline is (the strongest
    competitor measured); setup: builds the two callables; repeats: timed calls of each;
    target: the performance target in words (default: the goal's text); goal: the target
    as numbers (:class:`Goal`), from which ``met`` is computed (None: not judged — e.g. a
    quick-mode sample too small for the target, said so in ``target``); warmup: one untimed
    call of each side first (off for cases that run for seconds and compile in setup).
    """

    name: str
    baseline: str
    setup: Callable[[], tuple[Callable[[], object], Callable[[], object] | None, dict]]
    repeats: int = 7
    target: str = ""
    unit_scale: float = 1.0  # time per unit of work: divide a call's time by this
    tags: list[str] = field(default_factory=list)
    goal: Goal | None = None
    warmup: bool = True


def discover(quick: bool = False) -> list[BenchCase]:
    from exo_opt.bench import __path__ as pkg_path

    out: list[BenchCase] = []
    for info in sorted(pkgutil.iter_modules(pkg_path), key=lambda m: m.name):
        if not info.name.startswith("cases_"):
            continue
        mod = importlib.import_module(f"{__name__}.{info.name}")
        out.extend(mod.cases(quick))
    return out


def machine_load() -> dict:
    """Cores and load average (1, 5, 15 min) now."""
    try:
        la = [round(v, 2) for v in os.getloadavg()]
    except OSError:
        la = None
    return {"cores": os.cpu_count(), "load_average": la}


def _median_time(fn: Callable[[], object], repeats: int, warmup: bool = True) -> float:
    if warmup:
        fn()  # warm-up (compilation, caches)
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def _median_times(fa: Callable[[], object], fb: Callable[[], object], repeats: int,
                  warmup: bool = True) -> tuple[float, float]:
    """Medians [s] of ``fa`` and ``fb`` timed alternately (a, b, a, b, ...), so that both see
    the same machine load when it changes during the run (shared machines)."""
    if warmup:
        fa()
        fb()
    ta, tb = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fa()
        t1 = time.perf_counter()
        fb()
        t2 = time.perf_counter()
        ta.append(t1 - t0)
        tb.append(t2 - t1)
    return statistics.median(ta), statistics.median(tb)


def run_case(case: BenchCase) -> dict:
    load = machine_load()["load_average"]
    t0 = time.perf_counter()
    run_exo, run_base, info = case.setup()
    if run_base is None:
        t_exo, t_base = _median_time(run_exo, case.repeats, case.warmup) / case.unit_scale, None
    else:
        t_exo, t_base = (t / case.unit_scale for t in _median_times(run_exo, run_base, case.repeats, case.warmup))
    ratio = (t_base / t_exo) if (t_base is not None and t_exo > 0) else None
    met, why = (None, []) if case.goal is None else case.goal.evaluate(t_exo, ratio, info)
    return {
        "name": case.name,
        "exo_opt_s": t_exo,
        "baseline": case.baseline,
        "baseline_s": t_base,
        "ratio": ratio,
        "target": case.target or (case.goal.text() if case.goal else ""),
        "met": met,
        "short_by": why,
        "max_diff": info.pop("max_diff", None),
        "load_average_at_start": load,
        "wall_s": round(time.perf_counter() - t0, 2),
        "info": info,
    }
