"""Recordings (CSV, one header row, SI units) and sample selection: the one recording type
every plant, problem and command consumes.

A :class:`Recording` is a set of equally long numeric columns (plus ``meta``, e.g. the truth
of a simulated recording). :func:`read_csv` loads one file, or several files that share a
time column, merged on exact time stamps (:func:`merge`); a UTF-8 byte-order mark is
accepted. :meth:`Recording.check_uniform` / :func:`uniform_step` check a fixed sample rate
for time-series work, :meth:`Recording.slice_time` cuts a time window, and :meth:`Recording.check` rejects what a calibration cannot use, each with a one-line
:class:`~exo_opt.errors.DataError`: missing columns (listing the present ones), NaN/inf,
a time column that does not increase, angle columns that look like degrees (any
``|value| > 2π``, or a range wider than 2π), too few samples for the number of unknowns.
Extra columns are ignored unless ``strict`` is set.

Sample selection (:class:`SampleSelection`): ``all`` rows, ``N`` rows drawn at ``random``
without replacement (Yun's protocol), or ``N`` rows ``uniform``-ly spread; optional
decimation first.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from exo_opt.errors import DataError, InputFileError, ProblemError, UnknownName

SELECTIONS = ("all", "random", "uniform", "designed")


@dataclass
class Recording:
    """Named columns of equal length N.

    columns: {name: (N,) array}; source: file it came from (for messages); meta: free-form
    facts about it (e.g. the hidden effects of a simulated recording).
    ``rec[name]`` is a column, ``len(rec)`` its length, ``rec.t`` the column ``t`` [s].
    """

    columns: dict[str, np.ndarray]
    source: str = "<memory>"
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        lens = {len(v) for v in self.columns.values()}
        if len(lens) > 1:
            raise DataError(f"{self.source}: columns of different lengths {sorted(lens)}")
        self.columns = {k: np.asarray(v, dtype=float).reshape(-1) for k, v in self.columns.items()}

    def __getstate__(self):
        state = dict(self.__dict__)
        state.pop("_lm_dm", None)  # solver-side copies of the columns (calibration engine), rebuilt on use
        return state

    @property
    def n(self) -> int:
        return len(next(iter(self.columns.values()))) if self.columns else 0

    @property
    def names(self) -> list[str]:
        return list(self.columns)

    def __getitem__(self, name: str) -> np.ndarray:
        self.require([name])
        return self.columns[name]

    def __len__(self) -> int:
        return self.n

    @property
    def t(self) -> np.ndarray:
        """The time column ``t`` [s]."""
        return self["t"]

    def matrix(self, names: list[str], rows: np.ndarray | None = None) -> np.ndarray:
        """(len(names), N) array of the named columns (optionally selected rows)."""
        self.require(names)
        M = np.vstack([self.columns[n] for n in names]) if names else np.zeros((0, self.n))
        return M if rows is None else M[:, rows]

    def require(self, names: list[str], strict: bool = False, min_samples: int = 0) -> None:
        """DataError for missing columns (listing the present ones), unexpected ones with
        ``strict``, or fewer than ``min_samples`` rows."""
        names = list(names)
        missing = [n for n in names if n not in self.columns]
        if missing:
            raise DataError(f"{self.source}: missing column(s) {', '.join(missing)}; present: "
                            f"{', '.join(self.names)}")
        if strict:
            extra = [n for n in self.names if n not in names]
            if extra:
                raise DataError(f"{self.source}: unexpected column(s) {', '.join(extra)}; expected: "
                                f"{', '.join(names)}")
        if self.n < min_samples:
            raise DataError(f"{self.source}: {self.n} samples, needs at least {min_samples}")

    def check(self, needed: list[str], time: str | None = None, angles: list[str] = (),
              min_samples: int = 1, strict: bool = False) -> None:
        """Validate the columns a problem needs (see module docstring)."""
        cols = list(dict.fromkeys(([time] if time else []) + list(needed)))
        self.require(cols, strict=strict)
        for n in cols:
            v = self.columns[n]
            bad = ~np.isfinite(v)
            if bad.any():
                k = int(np.argmax(bad))
                raise DataError(f"{self.source}: column '{n}' has {int(bad.sum())} non-finite value(s) "
                                f"(first at sample {k + 1}: {v[k]})")
        if time:
            dt = np.diff(self.columns[time])
            if np.any(dt <= 0):
                k = int(np.argmax(dt <= 0))
                raise DataError(f"{self.source}: time column '{time}' is not increasing at sample {k + 2} "
                                f"({self.columns[time][k]:g} -> {self.columns[time][k + 1]:g})")
        for n in angles:
            v = self.columns[n]
            if v.size and (np.max(np.abs(v)) > 2 * np.pi + 1e-9 or np.ptp(v) > 2 * np.pi + 1e-9):
                raise DataError(f"{self.source}: angle column '{n}' spans {np.min(v):.4g}..{np.max(v):.4g}, "
                                f"which looks like degrees; angles must be in radians")
        if self.n < min_samples:
            raise DataError(f"{self.source}: {self.n} sample(s), at least {min_samples} needed")

    def rows(self, idx: np.ndarray) -> "Recording":
        """The recording restricted to rows ``idx`` (indices or a mask)."""
        return Recording({k: v[idx] for k, v in self.columns.items()}, self.source, dict(self.meta))

    def check_uniform(self, time: str = "t", rtol: float = 1e-3) -> float:
        """Check every column is finite and ``time`` increases with a uniform step (within
        ``rtol``); returns the step dt [s]."""
        self.check(list(self.columns), time=time)
        return uniform_step(self.columns[time], self.source, rtol)

    def slice_time(self, t0: float, t1: float, time: str = "t") -> "Recording":
        """Rows with t0 ≤ t ≤ t1 [s]."""
        t = self[time]
        return self.rows(np.flatnonzero((t >= t0) & (t <= t1)))


def uniform_step(t: np.ndarray, where: str = "recording", rtol: float = 1e-3) -> float:
    """Sample step dt [s] of an increasing, uniformly sampled time column (within rtol).

    Raises DataError naming the first offending row for non-increasing or non-uniform time.
    """
    t = np.asarray(t, dtype=float).reshape(-1)
    d = np.diff(t)
    if d.size == 0:
        raise DataError(f"{where}: a single sample has no sample rate")
    if np.any(d <= 0):
        i = int(np.flatnonzero(d <= 0)[0])
        raise DataError(f"{where}: time does not increase at row {i + 2} (t = {t[i + 1]:.6g} s)")
    dt = float(np.median(d))
    i = int(np.argmax(np.abs(d - dt)))
    if abs(d[i] - dt) > rtol * dt:
        raise DataError(f"{where}: sample rate is not uniform: step {d[i]:.6g} s at row {i + 2} vs median "
                        f"{dt:.6g} s (resample to a fixed rate first)")
    return dt


def read_csv(path: str | Path | list, time: str = "t") -> Recording:
    """Read a comma-separated recording with one header row; a list of paths is several
    files of one recording merged on their shared ``time`` column (:func:`merge`)."""
    if isinstance(path, (list, tuple)):
        if len(path) == 1:
            return read_csv(path[0], time)
        return merge([read_csv(p, time) for p in path], time)
    p = Path(path)
    if not p.is_file():
        raise InputFileError(str(p), "file not found")
    try:
        with open(p, newline="", encoding="utf-8-sig") as fh:  # a UTF-8 byte-order mark is dropped
            reader = csv.reader(fh)
            header = next(reader, None)
            if not header:
                raise InputFileError(str(p), "empty file (expected a header row)")
            header = [h.strip() for h in header]
            if len(set(header)) != len(header):
                raise InputFileError(str(p), "duplicate column names in the header")
            rows = [r for r in reader if r and any(c.strip() for c in r)]
    except UnicodeDecodeError:
        raise InputFileError(str(p), "not a text CSV file") from None
    except csv.Error as exc:
        raise InputFileError(str(p), f"malformed CSV: {exc}") from None
    except OSError as exc:
        raise InputFileError(str(p), f"cannot read: {exc.strerror}") from None
    try:  # the common case in one conversion; the loop below names the first bad field
        data = np.asarray(rows, dtype=float).reshape(len(rows), len(header))
        return Recording({h: data[:, j] for j, h in enumerate(header)}, str(p))
    except ValueError:
        pass
    data = np.full((len(rows), len(header)), np.nan)
    for k, r in enumerate(rows):
        if len(r) != len(header):
            raise DataError(f"{p}: line {k + 2} has {len(r)} fields, the header has {len(header)}")
        for j, c in enumerate(r):
            try:
                data[k, j] = float(c)
            except ValueError:
                raise DataError(f"{p}: line {k + 2}, column '{header[j]}': '{c}' is not a number") from None
    return Recording({h: data[:, j] for j, h in enumerate(header)}, str(p))


def read_timeseries(path: str | Path | list, needed: list[str], angles: list[str] = (),
                    time: str = "t", min_samples: int = 2) -> tuple[Recording, float]:
    """Read a recording (one CSV or several merged), check the needed columns and a uniform
    time column; return (recording, dt [s])."""
    rec = read_csv(path, time)
    rec.check(list(needed), time=time, angles=list(angles), min_samples=min_samples)
    return rec, uniform_step(rec.columns[time], rec.source)


def merge(recordings: list[Recording], time: str = "t") -> Recording:
    """One recording from several files of one logger: the time column ``time`` must have
    exactly the same stamps in every file (nothing is interpolated), no other column may
    appear twice; every violation is a one-line DataError naming the first differing sample."""
    if not recordings:
        raise DataError("no recording given")
    first = recordings[0]
    for rec in recordings:
        if time not in rec.columns:
            raise DataError(f"{rec.source}: no time column '{time}'; present: {', '.join(rec.names)}")
    t0 = first.columns[time]
    columns = {time: t0}
    owner = {time: first.source}
    for rec in recordings:
        t = rec.columns[time]
        if t.size != t0.size:
            raise DataError(f"{rec.source}: {t.size} time stamps, {first.source} has {t0.size}: "
                            "the files do not share one time base")
        diff = np.flatnonzero(t != t0)
        if diff.size:
            k = int(diff[0])
            raise DataError(f"{rec.source}: time stamp {k + 1} is {t[k]!r} s, {first.source} has {t0[k]!r} s "
                            f"({diff.size} differing): files are merged on exact time stamps")
        for name, col in rec.columns.items():
            if name == time:
                continue
            if name in columns:
                raise DataError(f"column '{name}' appears in both {owner[name]} and {rec.source}")
            columns[name] = col
            owner[name] = rec.source
    return Recording(columns, " + ".join(r.source for r in recordings))


def scale_columns(rec: Recording, scale: dict[str, float] | None, where: str = "") -> Recording:
    """A copy of ``rec`` with the named columns multiplied by their factors,
    column ← scale[column] · column (e.g. current [A] × reduction × k_motor [N·m/A] = torque [N·m])."""
    if not scale:
        return rec
    cols = dict(rec.columns)
    for name, factor in scale.items():
        if name not in cols:
            raise UnknownName("column to scale", name, rec.names, where=where or rec.source)
        if not np.isfinite(factor) or factor == 0:
            raise DataError(f"{where or rec.source}: scale of '{name}' must be a finite non-zero number, got {factor}")
        cols[name] = cols[name] * float(factor)
    return Recording(cols, rec.source, dict(rec.meta))


def write_csv(path: str | Path, rec: Recording) -> None:
    """Write a recording as CSV (atomically)."""
    from exo_opt.io import atomic_path

    with atomic_path(path) as tmp:
        with open(tmp, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(rec.names)
            M = np.vstack([rec.columns[n] for n in rec.names]).T
            for row in M:
                w.writerow([repr(float(v)) for v in row])


@dataclass
class SampleSelection:
    """Which rows enter the fit.

    mode: "all" | "random" (count rows without replacement) | "uniform" (count rows evenly
    spaced) | "designed" (count rows chosen by optimal experiment design, criterion
    "d" | "a" | "e" | "target", see :mod:`exo_opt.experiment.selection`; the problem picks them,
    :meth:`CalibrationProblem.fit_rows`); decimate: keep every k-th row first; robust: for
    "designed", the number of prior draws of a pseudo-Bayesian design (0: local design).
    """

    mode: str = "all"
    count: int | None = None
    decimate: int = 1
    criterion: str = "d"
    robust: int = 0

    def __post_init__(self):
        if self.mode not in SELECTIONS:
            raise ProblemError(f"sample selection '{self.mode}' unknown; valid: {', '.join(SELECTIONS)}")
        if self.decimate < 1:
            raise ProblemError(f"decimate must be >= 1, got {self.decimate}")
        if self.mode != "all" and (self.count is None or self.count < 1):
            raise ProblemError(f"sample selection '{self.mode}' needs count >= 1")
        if isinstance(self.robust, bool) or not float(self.robust).is_integer() or self.robust < 0:
            raise ProblemError(f"sample selection: robust must be a whole number >= 0 (prior draws), "
                               f"got {self.robust!r}")
        self.robust = int(self.robust)

    def n_selected(self, n_rows: int) -> int:
        n = len(range(0, n_rows, self.decimate))
        return n if self.mode == "all" else min(self.count, n)

    def select(self, n_rows: int, rng: np.random.Generator | None = None) -> np.ndarray:
        base = np.arange(0, n_rows, self.decimate)
        if self.mode == "all":
            return base
        if self.count > len(base):
            raise DataError(f"asked for {self.count} samples but the recording has {len(base)} "
                            f"(after decimation by {self.decimate})")
        if self.mode == "designed":
            raise ProblemError("a designed sample selection is made by the calibration problem (fit_rows)")
        if self.mode == "uniform":
            return base[np.unique(np.linspace(0, len(base) - 1, self.count).round().astype(int))]
        rng = rng or np.random.default_rng(0)
        return np.sort(rng.choice(base, size=self.count, replace=False))
