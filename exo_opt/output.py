"""Output targets checked before any work, and output folders written as one transaction.

Every file exo_opt writes goes through :func:`exo_opt.io.atomic_path` (a temporary file
renamed over the target). This module adds what makes that safe for hostile or careless
targets and for whole run folders:

* :func:`check_output_file` / :func:`check_output_dir` — refuse, *before* computing, an
  empty path, a symbolic link, a FIFO, a device or a directory where a file is expected (and
  a file where a folder is expected), and a folder that is not writable; ``-`` means
  standard output only where a command says so.
* :func:`run_folder` — a command's output folder as a transaction: the folder is locked
  against a second concurrent run (``flock`` on the folder itself, released by the kernel
  if the process dies), every atomic write below it goes to a hidden staging folder
  ``DIR/.staging_<pid>_*``, and only when the whole run succeeded are the staged files
  moved into place in write order with the JSON result files last. A failure, Ctrl-C or
  SIGTERM (see :func:`terminate_on_sigterm`) removes the staging folder: the folder keeps
  its previous complete contents. A typed error raised after the run wrote its JSON result
  (a reported outcome such as an infeasible design, exit 3) moves the staged files in. A SIGKILL can leave a staging folder behind (hidden,
  removed by the next run) but never new figures beside an old result, because the old
  result is removed before the first new file is moved in.
"""

from __future__ import annotations

import contextvars
import errno
import fcntl
import os
import shutil
import signal
import stat
import tempfile
from contextlib import contextmanager
from pathlib import Path

from exo_opt.errors import ExoOptError


class OutputError(ExoOptError):
    """An output target cannot (or must not) be written."""


class Terminated(KeyboardInterrupt):
    """SIGTERM received; unwinds like Ctrl-C so temporary files are removed."""


STDOUT = "-"
_ACTIVE: contextvars.ContextVar = contextvars.ContextVar("exo_opt_run_folder", default=None)


def _kind(mode: int) -> str:
    if stat.S_ISLNK(mode):
        return "a symbolic link"
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISREG(mode):
        return "a file"
    return "not a regular file"


def _writable_parent(path: Path, what: str) -> None:
    parent = path.parent
    while not parent.exists():  # the nearest existing ancestor decides
        if parent == parent.parent:
            break
        parent = parent.parent
    if not parent.is_dir():
        raise OutputError(f"{what} '{path}': '{parent}' is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"{what} '{path}': folder '{parent}' is not writable")


def check_output_file(path, what: str = "output file", allow_stdout: bool = False) -> None:
    """Raise :class:`OutputError` unless ``path`` can be (re)placed by a regular file.

    Refused: "" (empty), an existing symbolic link (its target would silently stay
    untouched while the link is replaced), FIFO, device, socket or directory, and a
    location whose folder is not writable. ``-`` is accepted only with ``allow_stdout``.
    """
    text = str(path) if path is not None else ""
    if text == STDOUT and allow_stdout:
        return
    if not text.strip():
        raise OutputError(f"{what}: empty path")
    if text == STDOUT:
        raise OutputError(f"{what}: '-' (standard output) is not supported here; give a file name")
    p = Path(text)
    st = _lstat(p, what)
    if st is not None:
        if not stat.S_ISREG(st.st_mode):
            raise OutputError(f"{what} '{p}' is {_kind(st.st_mode)}; refusing to replace it "
                              "(give a regular file path)")
        if not os.access(p, os.W_OK):
            raise OutputError(f"{what} '{p}' is read-only")
    _writable_parent(p, what)


def _lstat(p: Path, what: str):
    """``os.lstat(p)``, None when ``p`` does not exist; a parent that is not a folder or any
    other OS error is an :class:`OutputError` naming ``what``."""
    try:
        return os.lstat(p)
    except FileNotFoundError:
        return None
    except NotADirectoryError:
        raise OutputError(f"{what} '{p}': a parent of it is not a directory") from None
    except OSError as exc:
        raise OutputError(f"{what} '{p}': {exc.strerror}") from None


def check_output_dir(path, what: str = "output folder") -> None:
    """Raise :class:`OutputError` unless ``path`` is (or can become) a writable folder.

    Refused: "", an existing file, symbolic link or special file, a read-only folder.
    """
    text = str(path) if path is not None else ""
    if not text.strip():
        raise OutputError(f"{what}: empty path")
    p = Path(text)
    st = _lstat(p, what)
    if st is not None:
        if not stat.S_ISDIR(st.st_mode):
            raise OutputError(f"{what} '{p}' exists and is {_kind(st.st_mode)}, not a folder")
        if not os.access(p, os.W_OK | os.X_OK):
            raise OutputError(f"{what} '{p}' is not writable")
        return
    _writable_parent(p / "x", what)


class _RunFolder:
    def __init__(self, root: Path):
        self.root = root
        self.staging = Path(tempfile.mkdtemp(prefix=f".staging_{os.getpid()}_", dir=root))
        self.staged: list[tuple[Path, Path]] = []  # (temporary, final), in write order

    def stage(self, final: Path, suffix: str) -> Path | None:
        """A temporary path in the staging folder for ``final``, or None if ``final`` is
        not inside this run folder."""
        try:
            rel = final.resolve().relative_to(self.root.resolve())
        except ValueError:
            return None
        fd, tmp = tempfile.mkstemp(prefix=f".{final.name}.", suffix=suffix, dir=self.staging)
        os.close(fd)
        self.staged.append((Path(tmp), self.root / rel))
        return Path(tmp)

    def commit(self) -> None:
        latest: dict[Path, Path] = {}
        for tmp, final in self.staged:  # a file written twice: the last version wins
            if tmp.exists():
                latest[final] = tmp
        order = sorted(latest, key=lambda f: (f.suffix == ".json", list(latest).index(f)))
        for f in order:  # results of the previous run go first: never new figures + old result
            if f.suffix == ".json" and f.exists():
                f.unlink()
        for final in order:
            final.parent.mkdir(parents=True, exist_ok=True)
            os.replace(latest[final], final)
        self.cleanup()

    def cleanup(self) -> None:
        shutil.rmtree(self.staging, ignore_errors=True)


def remove_stale(root: Path, patterns: tuple[str, ...] = (".staging_*",)) -> None:
    """Remove the folders ``root/<pattern>`` named ``<prefix>_<pid>_...`` whose process is gone
    (a run or build killed midway); those of live processes and of this one are kept."""
    for d in [d for pat in patterns for d in root.glob(pat)]:
        try:
            pid = int(d.name.split("_")[1])
        except (IndexError, ValueError):
            continue
        if pid != os.getpid() and not _alive(pid):
            shutil.rmtree(d, ignore_errors=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


@contextmanager
def run_folder(path, what: str = "output folder"):
    """Lock ``path`` and stage every atomic write below it until the block succeeds.

    Yields the folder (a :class:`~pathlib.Path`) to write into as usual. Raises
    :class:`OutputError` before any work if the folder is unusable (see
    :func:`check_output_dir`) or another run holds its lock. A folder this call created
    is removed again when the run leaves it empty (e.g. a problem file rejected).
    """
    check_output_dir(path, what)
    root = Path(path)
    created = not root.exists()
    root.mkdir(parents=True, exist_ok=True)
    fd = os.open(root, os.O_RDONLY | os.O_DIRECTORY)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise OutputError(f"{what} '{root}' is in use by another exo-opt run; "
                                  "wait for it or choose another --out") from None
            raise
        remove_stale(root)
        run = _RunFolder(root)
        token = _ACTIVE.set(run)
        try:
            yield root
            run.commit()
        except ExoOptError:
            # a decided outcome (e.g. "infeasible", exit 3) after the run wrote its result
            # file: keep what it wrote; without a result file nothing is moved into place
            if any(final.suffix == ".json" and tmp.exists() for tmp, final in run.staged):
                run.commit()
            raise
        finally:
            _ACTIVE.reset(token)
            run.cleanup()
    finally:
        os.close(fd)  # releases the lock
        if created:   # a run that wrote nothing leaves no empty folder it made
            try:
                root.rmdir()
            except OSError:
                pass


def staged_path(final: Path, suffix: str) -> Path | None:
    """Temporary path for ``final`` inside the active run folder's staging area (used by
    :func:`exo_opt.io.atomic_path`), or None when no run folder covers ``final``."""
    run = _ACTIVE.get()
    return run.stage(final, suffix) if run is not None else None


def terminate_on_sigterm():
    """Turn SIGTERM into :class:`Terminated` (a KeyboardInterrupt) in the main thread, so
    ``finally`` blocks remove temporary files and staged outputs as for Ctrl-C. Returns the
    previous handler (for ``signal.signal(signal.SIGTERM, previous)``), None off the main
    thread."""
    def handler(signum, frame):
        raise Terminated()

    try:
        return signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread
        return None


def progress_bar(iterable=None, *, total: int | None = None, desc: str | None = None, unit: str = "it",
                 enabled: bool = True, stream=None):
    """The one progress bar of exo_opt (a tqdm bar on standard error).

    Shown only when ``enabled`` and the stream (default ``sys.stderr``) is a terminal: on a
    pipe or a log file it is disabled, so no ``\\r`` frames or cursor escapes end up among the
    result lines. It clears itself when done (``leave=False``); result lines are printed
    after it is closed."""
    import sys

    from tqdm import tqdm

    stream = stream if stream is not None else sys.stderr
    try:
        tty = bool(stream.isatty())
    except (AttributeError, ValueError):  # closed or not a file
        tty = False
    return tqdm(iterable, total=total, desc=desc, unit=unit, leave=False, file=stream,
                disable=not (enabled and tty))
