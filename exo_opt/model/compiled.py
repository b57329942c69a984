"""Generated C for CasADi functions, compiled with the system C compiler and called
through ctypes with preallocated buffers.

A Python call into a CasADi ``Function`` costs tens of microseconds of argument
conversion; the same function generated as C (``casadi.CodeGenerator``), compiled once
(``cc -O2 -shared``) and called through ctypes costs a few. This is the fast path for
per-configuration work in controllers and sweeps, and the same C is what a real-time
controller links.

Compiled libraries are cached by the hash of their source under ``$EXO_OPT_CACHE``
(default ``~/.cache/exo_opt``); building is atomic, so parallel processes may race safely.
"""

from __future__ import annotations

import ctypes
import functools
import os
import shutil
import subprocess
import tempfile
import warnings
from pathlib import Path

import casadi as ca
import numpy as np

from exo_opt.errors import CompilationError, ExoOptError


def cache_dir() -> Path:
    """The private compiled-code cache (see :mod:`exo_opt.libcache`: 0700, owner checked)."""
    from exo_opt.libcache import cache_root

    return cache_root()


def find_compiler() -> str | None:
    """The C compiler: ``$CC`` if it is on the PATH, else cc, gcc or clang (None: none)."""
    return _compiler(os.environ.get("CC"), os.environ.get("PATH"))


@functools.lru_cache(maxsize=8)
def _compiler(cc_env: str | None, path: str | None) -> str | None:
    for cc in (cc_env, "cc", "gcc", "clang"):
        if cc and shutil.which(cc, path=path):
            return cc
    return None


def densified(f: ca.Function, name: str | None = None) -> ca.Function:
    """The same function with dense outputs (so C buffers map 1:1 to numpy arrays)."""
    name = name or f.name()
    ins = f.sx_in() if f.is_a("SXFunction") else f.mx_in()
    outs = f.call(ins)
    return ca.Function(name, ins, [ca.densify(o) for o in outs],
                       [f.name_in(i) for i in range(f.n_in())],
                       [f.name_out(i) for i in range(f.n_out())])


def generate_c(f: ca.Function, directory: Path, with_main: bool = False) -> Path:
    """Write ``<name>.c`` (+ header) for a densified copy of f into directory."""
    g = densified(f)
    cg = ca.CodeGenerator(f"{g.name()}.c", {"with_header": True, "with_mem": False,
                                             "main": with_main})
    cg.add(g)
    directory.mkdir(parents=True, exist_ok=True)
    cg.generate(str(directory) + os.sep)
    return directory / f"{g.name()}.c"


def _sources(source) -> list[str]:
    if isinstance(source, (str, Path)):
        return [str(source)]
    return [str(s) for s in source]


def _run_compiler(cmd: list[str]) -> None:
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise CompilationError(cmd, proc.stdout + proc.stderr)


def compile_shared(source, output: Path, flags: list[str] | None = None) -> Path:
    """Compile C source(s) (a path or a list of paths) into a shared library; raises
    :class:`CompilationError` with the compiler output."""
    cc = find_compiler()
    if cc is None:
        raise CompilationError(["cc"], "no C compiler found (set CC or install gcc)")
    _run_compiler([cc, "-O2", "-fPIC", "-shared", *(flags or []), *_sources(source), "-o", str(output), "-lm"])
    return output


def compile_program(source, output: Path, flags: list[str] | None = None) -> Path:
    """Compile C source(s) with a ``main`` into an executable (same errors as
    :func:`compile_shared`)."""
    cc = find_compiler()
    if cc is None:
        raise CompilationError(["cc"], "no C compiler found (set CC or install gcc)")
    _run_compiler([cc, "-O2", *(flags or []), *_sources(source), "-o", str(output), "-lm"])
    return output


def cached_library(tag: str, sources: list[Path], flags: list[str] | None = None, on_build=None) -> Path:
    """Cache folder holding ``lib<tag>.so`` compiled from ``sources`` (copied beside it),
    built once per sources + flags + compiler + architecture and verified by its recorded
    SHA-256 before every use (:func:`exo_opt.libcache.cached_build`); ``on_build()`` is called
    when it had to be compiled (not found in the cache)."""
    from exo_opt.libcache import cache_key, cached_build

    cc = find_compiler()
    if cc is None:
        raise CompilationError(["cc"], "no C compiler found (set CC or install gcc)")
    texts = [Path(s).read_bytes() for s in sources]
    key = cache_key([Path(s).name.encode() for s in sources] + texts, flags, cc)

    def build(folder: Path) -> None:
        if on_build is not None:
            on_build()
        for s in sources:
            shutil.copy(s, folder / Path(s).name)
        compile_shared(folder / Path(sources[0]).name, folder / f"lib{tag}.so", flags)

    return cached_build(tag, key, [f"lib{tag}.so"], build)


class CompiledFunction:
    """A CasADi function as compiled C called through ctypes.

    ``f(*inputs)`` takes array-likes shaped like the CasADi inputs and returns a tuple of
    numpy arrays shaped like the outputs (vectors as 1-D). Not thread safe: buffers are
    shared between calls.
    """

    def __init__(self, f: ca.Function, flags: list[str] | None = None):
        self.function = densified(f)
        self.name = self.function.name()
        with tempfile.TemporaryDirectory() as tmp:
            src = generate_c(self.function, Path(tmp))
            hdr = src.with_suffix(".h")
            target_dir = cached_library(self.name, [src] + ([hdr] if hdr.exists() else []), flags)
        lib = target_dir / f"lib{self.name}.so"
        self.source = target_dir / f"{self.name}.c"
        self.library = lib
        try:
            self._lib = ctypes.CDLL(str(lib))
        except OSError as exc:  # verified just before: only a race with another writer
            raise CompilationError(["dlopen"], f"error loading {lib}: {exc}") from None
        self._fn = getattr(self._lib, self.name)
        self._fn.restype = ctypes.c_int
        work = getattr(self._lib, f"{self.name}_work")
        sz = [ctypes.c_longlong() for _ in range(4)]
        work(*[ctypes.byref(s) for s in sz])
        n_arg, n_res, n_iw, n_w = (int(s.value) for s in sz)
        f = self.function
        self._in_shapes = [f.size_in(i) for i in range(f.n_in())]
        self._out_shapes = [f.size_out(i) for i in range(f.n_out())]
        self._in = [np.zeros(r * c) for r, c in self._in_shapes]
        self._out = [np.zeros(r * c) for r, c in self._out_shapes]
        self._iw = np.zeros(max(n_iw, 1), dtype=np.int64)
        self._w = np.zeros(max(n_w, 1))
        self._arg = (ctypes.c_void_p * max(n_arg, 1))()
        self._res = (ctypes.c_void_p * max(n_res, 1))()
        for i, b in enumerate(self._in):
            self._arg[i] = b.ctypes.data
        for i, b in enumerate(self._out):
            self._res[i] = b.ctypes.data
        self._fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int]
        self._args = (ctypes.addressof(self._arg), ctypes.addressof(self._res),
                      self._iw.ctypes.data, self._w.ctypes.data, 0)

    def __call__(self, *inputs):
        for buf, x, (r, c) in zip(self._in, inputs, self._in_shapes):
            if c == 1:
                buf[:] = x
            else:
                buf[:] = np.asarray(x, dtype=float).reshape(r, c).ravel(order="F")
        status = self._fn(*self._args)
        if status:
            raise ExoOptError(f"compiled function {self.name} returned status {status}")
        out = []
        for buf, (r, c) in zip(self._out, self._out_shapes):
            out.append(buf.copy() if c == 1 else buf.reshape(c, r).T.copy())
        return tuple(out)

    def bind_input(self, i: int, buf: np.ndarray) -> None:
        """Read input i from ``buf`` (contiguous float64, column-major, kept alive here)
        instead of an internal copy: :meth:`call_bound` then needs no argument copies."""
        r, c = self._in_shapes[i]
        if not (isinstance(buf, np.ndarray) and buf.dtype == np.float64 and buf.flags.c_contiguous
                and buf.size == r * c):
            raise ExoOptError(f"{self.name}: input {i} needs a contiguous float64 buffer of {r * c} values")
        self._in[i] = buf
        self._arg[i] = buf.ctypes.data

    def c_call(self) -> tuple[int, int, int, int, int]:
        """Addresses (function, argument array, result array, iw, w) for a C caller that
        evaluates this function on its bound buffers (valid while this object lives)."""
        return (ctypes.cast(self._fn, ctypes.c_void_p).value, ctypes.addressof(self._arg),
                ctypes.addressof(self._res), self._iw.ctypes.data, self._w.ctypes.data)

    def call_bound(self) -> list[np.ndarray]:
        """Evaluate on the input buffers as they are (see :meth:`bind_input`); returns the
        output buffers (flat, column-major, valid until the next call)."""
        status = self._fn(*self._args)
        if status:
            raise ExoOptError(f"compiled function {self.name} returned status {status}")
        return self._out

    def views(self, *inputs) -> list[np.ndarray]:
        """Like a call, but the outputs are the function's own flat (column-major) buffers,
        valid until the next call (the hot path of a controller step: no copies)."""
        for buf, x in zip(self._in, inputs):
            buf[:] = x
        status = self._fn(*self._args)
        if status:
            raise ExoOptError(f"compiled function {self.name} returned status {status}")
        return self._out


class CasadiCallable:
    """Same interface as :class:`CompiledFunction`, evaluated by the CasADi VM (fallback)."""

    def __init__(self, f: ca.Function):
        self.function = f
        self.name = f.name()

    def __call__(self, *inputs):
        outs = self.function(*inputs)
        if not isinstance(outs, (list, tuple)):
            outs = [outs]
        res = []
        for o in outs:
            a = np.array(ca.densify(o))
            res.append(a.ravel() if a.shape[1] == 1 else a)
        return tuple(res)


def fast_function(f: ca.Function, allow_fallback: bool = True):
    """Compiled C if a compiler is available, else the CasADi VM (with a warning)."""
    try:
        return CompiledFunction(f)
    except CompilationError as exc:
        if not allow_fallback:
            raise
        warnings.warn(f"{exc}; evaluating {f.name()} with the CasADi virtual machine", RuntimeWarning)
        return CasadiCallable(f)
