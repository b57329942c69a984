"""C code for a :class:`~exo_opt.control.program.StepProgram`, built with the system compiler.

Generated into one folder:

* ``<name>_pre.c``, ``<name>_post.c``, ``<name>_safe.c`` — CasADi code generation
  (:func:`exo_opt.model.compiled.generate_c`) of the program's functions;
* ``osqp/`` — OSQP's embedded code generation of each QP (workspace ``<name>_qp<k>_``,
  matrices updatable) with the OSQP sources; or, for a program with
  ``qp_solver = "active_set"``, ``dense_qp_ineq.c`` — exo_opt's dense dual active-set solver
  (:class:`~exo_opt.allocation.dense_qp.ActiveSetQP`), compiled into the glue, one
  workspace per QP (warm start and the factor of a constant Hessian kept between steps);
* ``<name>.h`` / ``<name>.c`` — the glue: sizes, default parameters and initial state, and

      int  <name>_step(const double* u, double* x, const double* par, double* y);
      void <name>_reset(double* x);
      int  <name>_run(long n, const double* U, double* x, const double* par, double* Y);
      double <name>_time_run(long n, long repeats, const double* U, const double* par);
      double <name>_time_parts(long n, long repeats, const double* U, const double* par,
                               double* parts);

  ``step`` does exactly what :class:`~exo_opt.control.program.PythonStep` does: NaN check →
  ``safe``; else ``pre`` → QP fallback chain → ``post``. ``time_run`` times ``repeats``
  passes over U inside C (``clock_gettime``) and returns seconds per step; ``time_parts``
  runs ``repeats`` passes with the clock read around each stage and writes the seconds per
  step of ``pre``, the QP chain and ``post`` of the fastest pass into ``parts[3]`` (the
  four clock reads per step, ~20-30 ns each, are inside the stages' times; the state runs
  on across passes);
* ``<name>_harness.c`` — a plain C ``main``: ``harness INPUTS.csv OUTPUTS.csv [REPEATS]``
  reads recorded measurements (CSV with a header row, one step per row, ``nan`` allowed),
  runs the controller with the default parameters and writes the outputs (``%.17g``), then
  optionally prints ``step_us <mean µs per step>``. No Python involved.

:func:`build` compiles the shared library (for :class:`CStep`, ctypes) and the harness;
a compiler failure raises :class:`~exo_opt.model.compiled.CompilationError` carrying the
compiler's output.
"""

from __future__ import annotations

import ctypes
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from exo_opt.errors import CompilationError
from exo_opt.model.compiled import compile_program, compile_shared, densified, generate_c
from exo_opt.errors import ExoOptError
from exo_opt.io import atomic_path
from exo_opt.control.program import StepProgram


@dataclass
class GeneratedProgram:
    """Paths of a generated program: folder, glue header/source, harness, all library
    sources and include directories."""

    program: StepProgram
    folder: Path
    header: Path
    glue: Path
    harness: Path
    sources: list[Path] = field(default_factory=list)
    include_dirs: list[Path] = field(default_factory=list)

    def flags(self) -> list[str]:
        return [f"-I{d}" for d in self.include_dirs]


@dataclass
class BuiltProgram:
    """A compiled program: shared library and harness executable."""

    generated: GeneratedProgram
    library: Path
    harness: Path


def _c_array(name: str, values: np.ndarray, ctype: str = "double") -> str:
    vals = ", ".join(repr(float(v)) if np.isfinite(v) else ("1e300" if v > 0 else "-1e300")
                     for v in np.asarray(values, dtype=float).reshape(-1))
    return f"const {ctype} {name}[{max(len(values), 1)}] = {{{vals or '0.0'}}};\n"


def generate(program: StepProgram, folder: str | Path, par: np.ndarray | None = None,
             x0: np.ndarray | None = None) -> GeneratedProgram:
    """Write the C sources of ``program`` (default parameters ``par``, initial state ``x0``)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    name = program.name
    par = program.par0 if par is None else np.asarray(par, dtype=float)
    x0 = program.x0 if x0 is None else np.asarray(x0, dtype=float)
    funcs = {"post": program.post, "safe": program.safe}
    if program.pre is not None:
        funcs["pre"] = program.pre
    sources, sizes = [], {}
    for key, f in funcs.items():
        sources.append(generate_c(f, folder))
        g = densified(f)
        sizes[key] = (g.sz_arg(), g.sz_res(), g.sz_iw(), g.sz_w())
    osqp_dir = folder / "osqp"
    dense = program.qp_solver == "active_set" and bool(program.qps)
    include = [folder]
    if dense:
        from exo_opt.allocation.dense_qp import HEADERS, INEQ_SOURCE, ActiveSetSettings

        for src in [INEQ_SOURCE, *HEADERS]:
            (folder / src.name).write_bytes(src.read_bytes())
        aset = ActiveSetSettings()
    elif program.qps:
        for k, qp in enumerate(program.qps):
            qp.codegen(osqp_dir, prefix=f"{name}_qp{k}_")
        sources += sorted((osqp_dir / "src").glob("*.c"))
        sources += [osqp_dir / f"{name}_qp{k}_workspace.c" for k in range(len(program.qps))]
        include += [osqp_dir, osqp_dir / "inc" / "public", osqp_dir / "inc" / "private"]

    NU, NX, NP, NY = program.inputs.size, program.state.size, program.params.size, program.outputs.size
    NZ, NA, NS, NQ = program.n_z, program.n_aux, program.n_status, len(program.qps)
    n_arg = max(v[0] for v in sizes.values())
    n_res = max(v[1] for v in sizes.values())
    n_iw = max(max(v[2] for v in sizes.values()), 1)
    n_w = max(max(v[3] for v in sizes.values()), 1)
    up = name.upper()

    header = folder / f"{name}.h"
    header.write_text(f"""/* {name}: fixed-size controller step generated by exo_opt (SI units).
 * inputs u[{NU}]:  {', '.join(program.inputs.labels())}
 * outputs y[{NY}]: {', '.join(program.outputs.labels())}
 * state x[{NX}], parameters par[{NP}] (defaults {name}_par0). */
#ifndef {up}_H
#define {up}_H
#define {up}_NU {NU}
#define {up}_NX {NX}
#define {up}_NP {NP}
#define {up}_NY {NY}
extern const double {name}_x0[{max(NX, 1)}];
extern const double {name}_par0[{max(NP, 1)}];
void {name}_reset(double* x);
int {name}_step(const double* u, double* x, const double* par, double* y);
int {name}_run(long n, const double* U, double* x, const double* par, double* Y);
double {name}_time_run(long n, long repeats, const double* U, const double* par);
double {name}_time_parts(long n, long repeats, const double* U, const double* par, double* parts);
#endif
""")
    qp_decl, qp_code = "", ""
    if NQ:
        if dense:
            qp_decl += f'#include "{INEQ_SOURCE.name}"\n'
            qp_decl += f"static exo_dqpg_work {name}_dqp[{NQ}];\nstatic int {name}_dqp_ready = 0;\n"
            qp_decl += f"static double {name}_y[{max(max(q.m for q in program.qps), 1)}];\n"
            init = ""
            for k, qp in enumerate(program.qps):
                for nm, v in (("Pr", qp.P_rows), ("Pc", qp.P_cols), ("Ar", qp.A_rows), ("Ac", qp.A_cols)):
                    vals = ", ".join(str(int(i)) for i in v) or "0"
                    qp_decl += f"static const long {name}_{nm}{k}[{max(len(v), 1)}] = {{{vals}}};\n"
                init += (f"  exo_dqpg_init(&{name}_dqp[{k}], {qp.n}, {qp.m}, {aset.max_iter}, {aset.tol!r});\n"
                         f"  exo_dqpg_pattern(&{name}_dqp[{k}], {qp.nnz_P}, {name}_Pr{k}, {name}_Pc{k}, {qp.nnz_A}, "
                         f"{name}_Ar{k}, {name}_Ac{k});\n")
            qp_decl += f"static void {name}_dqp_init(void) {{\n{init}  {name}_dqp_ready = 1;\n}}\n"
        else:
            qp_decl += '#include "osqp.h"\n'
            for k in range(NQ):
                qp_decl += f'#include "{name}_qp{k}_workspace.h"\n'
        for k, qp in enumerate(program.qps):
            for nm, size in (("Px", qp.nnz_P), ("q", qp.n), ("Ax", qp.nnz_A), ("l", qp.m), ("u", qp.m)):
                qp_decl += f"static double {name}_{nm}{k}[{max(size, 1)}];\n"
        qp_decl += f"static double {name}_aux[{NA}];\n"
        outs = []
        for k in range(NQ):
            outs += [f"{name}_{nm}{k}" for nm in ("Px", "q", "Ax", "l", "u")]
        outs.append(f"{name}_aux")
        qp_code += f"  {name}_arg[0] = u; {name}_arg[1] = x; {name}_arg[2] = par;\n"
        qp_code += "".join(f"  {name}_res[{i}] = {o};\n" for i, o in enumerate(outs))
        qp_code += f"  {name}_pre({name}_arg, {name}_res, {name}_iw, {name}_w, 0);\n"
        qp_code += "  if (ts) clock_gettime(CLOCK_MONOTONIC, ts + 1);\n"
        qp_code += f"  for (k = 0; k < {NQ}; ++k) {{ {name}_s[k] = -1.0; {name}_s[{NQ} + k] = 0.0; }}\n"
        if dense:
            qp_code += f"  if (!{name}_dqp_ready) {name}_dqp_init();\n"
        for k, qp in enumerate(program.qps):
            if dense:
                qp_code += (f"  status = exo_dqpg_solve_report(&{name}_dqp[{k}], {name}_Px{k}, {name}_q{k}, {name}_Ax{k}, "
                            f"{name}_l{k}, {name}_u{k}, {name}_z, {name}_y, &{name}_s[{k}], &{name}_s[{NQ + k}]);\n"
                            f"  if (status != 1) goto post;\n")
                continue
            sv = f"{name}_qp{k}_solver"
            qp_code += f"""  osqp_update_data_vec(&{sv}, {name}_q{k}, {name}_l{k}, {name}_u{k});
  osqp_update_data_mat(&{sv}, {name}_Px{k}, OSQP_NULL, {qp.nnz_P}, {name}_Ax{k}, OSQP_NULL, {qp.nnz_A});
  osqp_solve(&{sv});
  status = (long){sv}.info->status_val;
  {name}_s[{k}] = (double)status; {name}_s[{NQ + k}] = (double){sv}.info->iter;
  memcpy({name}_z, {sv}.solution->x, sizeof(double) * {NZ});
  if (status != 3 && status != 4) goto post;
"""
        qp_code += "post:\n"
        aux = f"{name}_aux"
    else:
        qp_code += "  if (ts) clock_gettime(CLOCK_MONOTONIC, ts + 1);\n"
        qp_decl += f"static const double {name}_aux[1] = {{0.0}};\n"
        aux = f"{name}_aux"
    pre_inc = f'#include "{name}_pre.h"\n' if program.pre is not None else ""
    glue = folder / f"{name}.c"
    glue.write_text(f"""/* {name}: glue of the generated controller step (see {name}.h). */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <string.h>
#include <time.h>
#include "{name}.h"
#include "{name}_post.h"
#include "{name}_safe.h"
{pre_inc}{qp_decl}
{_c_array(f"{name}_x0", x0)}{_c_array(f"{name}_par0", par)}
static const casadi_real* {name}_arg[{n_arg}];
static casadi_real* {name}_res[{n_res}];
static casadi_int {name}_iw[{n_iw}];
static casadi_real {name}_w[{n_w}];
static double {name}_z[{NZ}];
static double {name}_s[{NS}] = {{0.0}};
static double {name}_xn[{max(NX, 1)}];

void {name}_reset(double* x) {{ memcpy(x, {name}_x0, sizeof(double) * {NX}); }}

/* one step; ts == NULL: untimed, else ts[0..3] take the clock before pre, after pre,
   after the QP chain and after post */
static int {name}_step_impl(const double* u, double* x, const double* par, double* y, struct timespec* ts) {{
  long k;
  long status = 0;
  (void)status;
  if (ts) clock_gettime(CLOCK_MONOTONIC, ts);
  for (k = 0; k < {NU}; ++k) {{
    if (!isfinite(u[k])) {{
      {name}_arg[0] = x; {name}_arg[1] = par;
      {name}_res[0] = y; {name}_res[1] = {name}_xn;
      {name}_safe({name}_arg, {name}_res, {name}_iw, {name}_w, 0);
      memcpy(x, {name}_xn, sizeof(double) * {NX});
      if (ts) {{ clock_gettime(CLOCK_MONOTONIC, ts + 1); ts[2] = ts[3] = ts[1]; }}
      return 1;
    }}
  }}
{qp_code}  if (ts) clock_gettime(CLOCK_MONOTONIC, ts + 2);
  {name}_arg[0] = u; {name}_arg[1] = x; {name}_arg[2] = par; {name}_arg[3] = {aux};
  {name}_arg[4] = {name}_z; {name}_arg[5] = {name}_s;
  {name}_res[0] = y; {name}_res[1] = {name}_xn;
  {name}_post({name}_arg, {name}_res, {name}_iw, {name}_w, 0);
  memcpy(x, {name}_xn, sizeof(double) * {NX});
  if (ts) clock_gettime(CLOCK_MONOTONIC, ts + 3);
  return 0;
}}

int {name}_step(const double* u, double* x, const double* par, double* y) {{
  return {name}_step_impl(u, x, par, y, 0);
}}

static double {name}_dt(const struct timespec* a, const struct timespec* b) {{
  return (double)(b->tv_sec - a->tv_sec) + 1e-9 * (double)(b->tv_nsec - a->tv_nsec);
}}

double {name}_time_parts(long n, long repeats, const double* U, const double* par, double* parts) {{
  double x[{max(NX, 1)}], y[{NY}], best = -1.0;
  struct timespec ts[4];
  long r, i;
  parts[0] = parts[1] = parts[2] = 0.0;
  {name}_reset(x);
  for (r = 0; r < repeats; ++r) {{      /* the fastest pass: a preempted pass does not count */
    double sum[3] = {{0.0, 0.0, 0.0}};
    for (i = 0; i < n; ++i) {{
      {name}_step_impl(U + i * {NU}, x, par, y, ts);
      sum[0] += {name}_dt(ts, ts + 1);
      sum[1] += {name}_dt(ts + 1, ts + 2);
      sum[2] += {name}_dt(ts + 2, ts + 3);
    }}
    if (best < 0.0 || sum[0] + sum[1] + sum[2] < best) {{
      best = sum[0] + sum[1] + sum[2];
      for (i = 0; i < 3; ++i) parts[i] = sum[i] / (double)(n > 0 ? n : 1);
    }}
  }}
  return parts[0] + parts[1] + parts[2];
}}

int {name}_run(long n, const double* U, double* x, const double* par, double* Y) {{
  long i;
  int flags = 0;
  for (i = 0; i < n; ++i) flags |= {name}_step(U + i * {NU}, x, par, Y + i * {NY});
  return flags;
}}

double {name}_time_run(long n, long repeats, const double* U, const double* par) {{
  double x[{max(NX, 1)}], y[{NY}];
  struct timespec t0, t1;
  long r, i;
  {name}_reset(x);
  clock_gettime(CLOCK_MONOTONIC, &t0);
  for (r = 0; r < repeats; ++r)
    for (i = 0; i < n; ++i) {name}_step(U + i * {NU}, x, par, y);
  clock_gettime(CLOCK_MONOTONIC, &t1);
  return ((double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec)) / (double)(n * repeats);
}}
""")
    harness = folder / f"{name}_harness.c"
    labels = ",".join(program.outputs.labels())
    harness.write_text(f"""/* Test harness for {name}: {name}_harness INPUTS.csv OUTPUTS.csv [REPEATS] (plain C). */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "{name}.h"

static int read_rows(const char* path, double** data, long* rows) {{
  FILE* f = fopen(path, "r");
  char line[65536];
  long cap = 1024, n = 0;
  if (!f) return 1;
  if (!fgets(line, sizeof line, f)) {{ fclose(f); return 2; }}  /* header */
  *data = (double*)malloc(sizeof(double) * {NU} * cap);
  while (fgets(line, sizeof line, f)) {{
    char* p = line;
    char* end;
    int c;
    if (line[0] == '\\n' || line[0] == '\\0') continue;
    if (n == cap) {{ cap *= 2; *data = (double*)realloc(*data, sizeof(double) * {NU} * cap); }}
    for (c = 0; c < {NU}; ++c) {{
      (*data)[n * {NU} + c] = strtod(p, &end);
      if (end == p) {{ fclose(f); return 3; }}
      p = end;
      while (*p == ',' || *p == ' ') ++p;
    }}
    ++n;
  }}
  fclose(f);
  *rows = n;
  return 0;
}}

int main(int argc, char** argv) {{
  double* U = NULL;
  double x[{max(NX, 1)}], y[{NY}];
  long n = 0, i, repeats = 0;
  int c;
  FILE* out;
  if (argc < 3) {{ fprintf(stderr, "usage: %s INPUTS.csv OUTPUTS.csv [REPEATS]\\n", argv[0]); return 2; }}
  if (read_rows(argv[1], &U, &n)) {{ fprintf(stderr, "%s: cannot read %d columns per row\\n", argv[1], {NU}); return 3; }}
  if (argc > 3) repeats = atol(argv[3]);
  out = fopen(argv[2], "w");
  if (!out) {{ fprintf(stderr, "cannot write %s\\n", argv[2]); return 4; }}
  fprintf(out, "{labels}\\n");
  {name}_reset(x);
  for (i = 0; i < n; ++i) {{
    {name}_step(U + i * {NU}, x, {name}_par0, y);
    for (c = 0; c < {NY}; ++c) fprintf(out, c ? ",%.17g" : "%.17g", y[c]);
    fprintf(out, "\\n");
  }}
  fclose(out);
  if (repeats > 0 && n > 0) printf("step_us %.6f\\n", 1e6 * {name}_time_run(n, repeats, U, {name}_par0));
  free(U);
  return 0;
}}
""")
    lib_sources = [glue, *sources]
    return GeneratedProgram(program, folder, header, glue, harness, lib_sources, include)


def build(gen: GeneratedProgram, out_dir: str | Path | None = None, flags: list[str] | None = None) -> BuiltProgram:
    """Compile the shared library ``lib<name>.so`` and the harness ``<name>_harness``."""
    out_dir = Path(out_dir or gen.folder)
    out_dir.mkdir(parents=True, exist_ok=True)
    name = gen.program.name
    fl = [*gen.flags(), *(flags or [])]
    lib = out_dir / f"lib{name}.so"
    exe = out_dir / f"{name}_harness"
    with atomic_path(lib) as tmp:
        compile_shared(gen.sources, tmp, fl)
    with atomic_path(exe) as tmp:
        compile_program([gen.harness, *gen.sources], tmp, fl)
    exe.chmod(0o755)
    return BuiltProgram(gen, lib, exe)


def cached_build(program: StepProgram, flags: list[str] | None = None) -> BuiltProgram:
    """Generate and build ``program`` once per content: the folder under
    ``$EXO_OPT_CACHE`` is keyed by the generated sources, flags, compiler and architecture,
    and its library and harness are verified by their recorded SHA-256 before use
    (:func:`exo_opt.libcache.cached_build`)."""
    import tempfile

    from exo_opt.model.compiled import find_compiler
    from exo_opt.libcache import cache_key
    from exo_opt.libcache import cached_build as cache_entry

    cc = find_compiler()
    if cc is None:
        raise CompilationError(["cc"], "no C compiler found (set CC or install gcc)")
    with tempfile.TemporaryDirectory() as tmp:
        generate(program, Path(tmp) / "c")
        parts = []
        for f in sorted(Path(tmp).rglob("*")):
            if f.suffix in (".c", ".h"):
                parts += [f.name.encode(), f.read_bytes()]
    key = cache_key(parts, flags, cc)
    binaries = [f"lib{program.name}.so", f"{program.name}_harness"]
    target = cache_entry(f"ctrl_{program.name}", key, binaries,
                         lambda folder: build(generate(program, folder / "c"), folder, flags) and None)
    gen = GeneratedProgram(program, target / "c", target / "c" / f"{program.name}.h",
                           target / "c" / f"{program.name}.c", target / "c" / f"{program.name}_harness.c")
    return BuiltProgram(gen, target / f"lib{program.name}.so", target / f"{program.name}_harness")


def write_inputs(path: str | Path, program: StepProgram, U: np.ndarray) -> None:
    """Recorded measurements as the CSV the harness reads (header = input labels)."""
    U = np.atleast_2d(np.asarray(U, dtype=float))
    with atomic_path(path) as tmp:
        np.savetxt(tmp, U, delimiter=",", header=",".join(program.inputs.labels()), comments="", fmt="%.17g")


def read_outputs(path: str | Path) -> np.ndarray:
    return np.atleast_2d(np.loadtxt(path, delimiter=",", skiprows=1))


def run_harness(built: BuiltProgram, inputs: Path, outputs: Path, repeats: int = 0, timeout: float = 120) -> dict:
    """Run the C harness on a recorded-input CSV; returns {"step_us": ...} when timed."""
    cmd = [str(built.harness), str(inputs), str(outputs)] + ([str(repeats)] if repeats else [])
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    if proc.returncode != 0:
        raise ExoOptError(f"harness {built.harness.name} failed ({proc.returncode}): "
                          f"{(proc.stderr or proc.stdout).strip()[:300]}")
    info = {}
    for line in proc.stdout.splitlines():
        parts = line.split()
        if len(parts) == 2 and parts[0] == "step_us":
            info["step_us"] = float(parts[1])
    return info


class CStep:
    """The compiled program through ctypes, same interface as
    :class:`~exo_opt.control.program.PythonStep` (``step``, ``run``, ``reset``), plus
    :meth:`time_per_step` (a loop timed inside C). Loading the same library twice shares
    the OSQP workspaces; build into separate folders for independent instances."""

    def __init__(self, built: BuiltProgram, par: np.ndarray | None = None):
        prog = built.generated.program
        self.program = prog
        self._lib = ctypes.CDLL(str(built.library))
        n = prog.name
        dp = ctypes.POINTER(ctypes.c_double)
        self._step = getattr(self._lib, f"{n}_step")
        self._step.argtypes = [dp, dp, dp, dp]
        self._step.restype = ctypes.c_int
        self._run = getattr(self._lib, f"{n}_run")
        self._run.argtypes = [ctypes.c_long, dp, dp, dp, dp]
        self._run.restype = ctypes.c_int
        self._time = getattr(self._lib, f"{n}_time_run")
        self._time.argtypes = [ctypes.c_long, ctypes.c_long, dp, dp]
        self._time.restype = ctypes.c_double
        self._parts = getattr(self._lib, f"{n}_time_parts")
        self._parts.argtypes = [ctypes.c_long, ctypes.c_long, dp, dp, dp]
        self._parts.restype = ctypes.c_double
        self.par = np.ascontiguousarray(prog.par0 if par is None else par, dtype=float)
        self.x = np.ascontiguousarray(prog.x0, dtype=float).copy()
        self._y = np.zeros(prog.outputs.size)

    @staticmethod
    def _p(a):
        return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))

    def reset(self) -> None:
        self.x[:] = self.program.x0

    def step(self, u) -> np.ndarray:
        u = np.ascontiguousarray(u, dtype=float)
        self._step(self._p(u), self._p(self.x), self._p(self.par), self._p(self._y))
        return self._y.copy()

    def run(self, U: np.ndarray) -> np.ndarray:
        U = np.ascontiguousarray(np.atleast_2d(U), dtype=float)
        Y = np.zeros((U.shape[0], self.program.outputs.size))
        self._run(U.shape[0], self._p(U), self._p(self.x), self._p(self.par), self._p(Y))
        return Y

    def time_per_step(self, U: np.ndarray, repeats: int = 10) -> float:
        """Seconds per step of ``repeats`` passes over U, timed in C (state reset first)."""
        U = np.ascontiguousarray(np.atleast_2d(U), dtype=float)
        return float(self._time(U.shape[0], repeats, self._p(U), self._p(self.par)))

    def time_parts(self, U: np.ndarray, repeats: int = 10) -> dict[str, float]:
        """Seconds per step of each stage — ``pre``, ``qp`` (the fallback chain), ``post`` —
        in the fastest of ``repeats`` passes over U, timed in C with the clock read between
        the stages (state reset first; the safe step of a NaN row counts as ``pre``)."""
        U = np.ascontiguousarray(np.atleast_2d(U), dtype=float)
        out = np.zeros(3)
        self._parts(U.shape[0], repeats, self._p(U), self._p(self.par), self._p(out))
        return {"pre": float(out[0]), "qp": float(out[1]), "post": float(out[2])}


__all__ = ["generate", "build", "cached_build", "CStep", "GeneratedProgram", "BuiltProgram", "write_inputs",
           "read_outputs", "run_harness", "CompilationError"]
