"""The private cache of compiled libraries: built here, verified before every load.

A folder of ``$EXO_OPT_CACHE`` (default ``~/.cache/exo_opt``) holds what one build produced
(generated C, ``lib*.so``, executables) and ``manifest.json``: the cache key and the SHA-256
of every binary recorded when it was built. Rules:

* The cache root is created with mode 0700; a root (or entry) owned by another user or
  writable by group/others is refused (:class:`CacheUnsafe`) — nothing there is loaded.
* The key is the SHA-256 of the generated sources, the compiler flags, the compiler (path
  and ``-dumpfullversion``/``-dumpmachine`` output) and the machine architecture, so a cache
  shared between machines or compilers never hands one the other's binaries.
* Before a binary is loaded its SHA-256 is compared with the manifest; a missing manifest,
  a missing, truncated, emptied or replaced binary (a library planted under a predictable
  name, a half-written file) is rebuilt, never loaded.
* Builds happen in a hidden staging folder renamed into place once (parallel processes may
  race; the loser's copy is discarded). A cache that cannot be written raises
  :class:`CacheUnavailable` (a :class:`~exo_opt.model.compiled.CompilationError`), so callers fall
  back to the CasADi virtual machine with a one-line warning.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import platform
import shutil
import stat
import subprocess
import tempfile
from pathlib import Path
from typing import Callable

from exo_opt.errors import CompilationError

MANIFEST = "manifest.json"


class CacheUnavailable(CompilationError):
    """The compiled-code cache cannot be used (callers fall back to the CasADi VM)."""

    def __init__(self, reason: str):
        self.command, self.output = ["cache"], reason
        Exception.__init__(self, f"compiled-code cache unavailable: {reason}")


class CacheUnsafe(CacheUnavailable):
    """The cache folder could be written by someone else; nothing in it is trusted."""

    def __init__(self, reason: str):
        self.command, self.output = ["cache"], reason
        Exception.__init__(self, f"unsafe compiled-code cache: {reason}")


def unavailable(reason: str) -> CacheUnavailable:
    return CacheUnavailable(reason)


def _check_private(path: Path, what: str) -> None:
    st = os.lstat(path)
    if stat.S_ISLNK(st.st_mode):
        st = os.stat(path)
    if not stat.S_ISDIR(st.st_mode):
        raise CacheUnsafe(f"{what} '{path}' is not a folder")
    if st.st_uid != os.geteuid():
        raise CacheUnsafe(f"{what} '{path}' is owned by uid {st.st_uid}, not by this user "
                          f"(uid {os.geteuid()}); refusing to load compiled code from it")
    if st.st_mode & 0o022:
        raise CacheUnsafe(f"{what} '{path}' is writable by group or others (mode "
                          f"{stat.S_IMODE(st.st_mode):03o}); refusing to load compiled code from it "
                          f"(chmod 700 it or set EXO_OPT_CACHE)")


def cache_root() -> Path:
    """The cache folder, created 0700 if missing and checked to be private (see module)."""
    d = Path(os.environ.get("EXO_OPT_CACHE") or Path.home() / ".cache" / "exo_opt")
    if not d.exists():
        try:
            d.mkdir(parents=True, mode=0o700)
            os.chmod(d, 0o700)  # mkdir's mode is filtered by the umask; 0700 whatever the umask
        except FileExistsError:
            pass
        except OSError as exc:
            raise unavailable(f"cannot create {d}: {exc.strerror}") from None
    _check_private(d, "compiled-code cache")
    return d


@functools.lru_cache(maxsize=8)
def _toolchain(cc: str) -> str:
    parts = [str(Path(shutil.which(cc) or cc).resolve()), platform.machine(), platform.system()]
    for flag in ("-dumpfullversion", "-dumpmachine"):
        try:
            proc = subprocess.run([cc, flag], capture_output=True, text=True, timeout=20)
            parts.append(proc.stdout.strip())
        except (OSError, subprocess.SubprocessError):
            parts.append("?")
    return "|".join(parts)


def cache_key(sources: list[bytes], flags: list[str] | None, cc: str) -> str:
    """SHA-256 (hex) of the sources, flags, compiler identity and architecture."""
    h = hashlib.sha256()
    for s in sources:
        h.update(len(s).to_bytes(8, "little"))
        h.update(s)
    h.update(" ".join(flags or []).encode())
    h.update(_toolchain(cc).encode())
    return h.hexdigest()


def file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _verified(entry: Path, key: str, binaries: list[str]) -> bool:
    """True if ``entry`` holds a manifest for ``key`` whose binary hashes all match."""
    try:
        _check_private(entry, "cache entry")
        manifest = json.loads((entry / MANIFEST).read_text())
        if manifest.get("key") != key:
            return False
        recorded = manifest.get("sha256", {})
        for name in binaries:
            f = entry / name
            if not f.is_file() or f.is_symlink() or recorded.get(name) != file_sha256(f):
                return False
        return True
    except CacheUnsafe:
        raise
    except (OSError, ValueError, AttributeError):
        return False


def cached_build(tag: str, key: str, binaries: list[str], build: Callable[[Path], None]) -> Path:
    """Folder ``<cache>/<tag>_<key[:24]>`` holding ``binaries`` built by ``build(folder)``.

    An existing entry is used only if its manifest matches ``key`` and every binary's
    SHA-256; otherwise ``build`` runs in a staging folder that then replaces the entry.
    Raises :class:`CacheUnavailable` if the cache cannot be written, :class:`CacheUnsafe` if
    it is not private, and whatever ``build`` raises (e.g. a compiler error).
    """
    root = cache_root()
    entry = root / f"{tag}_{key[:24]}"
    if entry.exists() and _verified(entry, key, binaries):
        return entry
    from exo_opt.output import remove_stale

    remove_stale(root, (".staging_*", ".old_*"))  # builds killed mid-way
    try:
        staging = Path(tempfile.mkdtemp(prefix=f".staging_{os.getpid()}_{tag}_", dir=root))
    except OSError as exc:
        raise unavailable(f"cannot write to {root}: {exc.strerror}") from None
    try:
        build(staging)
        for f in staging.rglob("*"):  # whatever the umask: nobody else may write an entry
            if not f.is_symlink():
                os.chmod(f, stat.S_IMODE(f.stat().st_mode) & ~0o022)
        sha = {name: file_sha256(staging / name) for name in binaries}
        (staging / MANIFEST).write_text(json.dumps({"key": key, "sha256": sha}, indent=1) + "\n")
        os.chmod(staging / MANIFEST, 0o600)
        if entry.exists() or entry.is_symlink():  # corrupt or foreign: replace it
            old = Path(tempfile.mkdtemp(prefix=f".old_{os.getpid()}_", dir=root))
            try:
                os.replace(entry, old / "entry")
            except OSError:
                pass
            shutil.rmtree(old, ignore_errors=True)
        try:
            os.replace(staging, entry)
        except OSError:
            if not _verified(entry, key, binaries):  # lost a race to a broken copy
                raise
    except OSError as exc:
        raise unavailable(f"cannot write to {root}: {exc.strerror or exc}") from None
    finally:
        if staging.exists():
            shutil.rmtree(staging, ignore_errors=True)
    if not _verified(entry, key, binaries):
        raise unavailable(f"{entry} changed while it was being installed")
    return entry


__all__ = ["CacheUnavailable", "CacheUnsafe", "cache_root", "cache_key", "cached_build", "file_sha256", "unavailable"]
