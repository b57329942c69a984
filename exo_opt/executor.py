"""One executor for embarrassingly parallel studies (Monte Carlo, multi-start, sweeps, maps).

``Executor.map(fn, items)`` returns ``[fn(item) for item in items]`` in order, computed

* in this process (``workers=1``),
* by local worker processes (default: as many as CPU cores, at most ``os.cpu_count()``;
  ``spawn`` start method so CasADi / Pinocchio state is never forked), or
* on a Dask distributed cluster when given a scheduler address (``dask="tcp://host:8786"``,
  the ``--dask ADDR`` option of the CLI) — the same call, so a study scales past one machine
  unchanged. Tasks of a worker that dies are rerun on the remaining workers; with no worker
  connected for ``worker_wait`` seconds (default 30 s, ``EXO_OPT_DASK_WORKER_WAIT``) the map
  fails with a one-line error instead of waiting forever. A malformed or empty address is a
  one-line error.

Local worker processes exit when the leader process is gone (a watcher thread polls the
parent pid every 0.5 s), and are terminated at once when the leader is interrupted.

``fn`` and the items must be picklable (module-level functions; objects that drop their
compiled parts in ``__getstate__``). Items are sent in chunks (``chunksize``) so per-task
set-up such as building an NLP is paid once per chunk; :func:`cached` keeps such objects
per worker process. A tqdm progress bar counts finished items.
"""

from __future__ import annotations

import os
import re
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any, Callable, Sequence


def small_blas():
    """Context in which BLAS runs on one thread. Least-squares problems of exo_opt have at
    most a few hundred columns, where extra BLAS threads only contend for the cores: on a
    loaded 2-core machine a 1500×112 pivoted QR took 6.5 s threaded against 0.07 s on one
    thread, and the doctor's 20 000-sample dot products 24 ms against 0.1 ms."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")

from exo_opt.errors import ExoOptError

_CACHE: dict[str, Any] = {}


def cached(key: str, build: Callable[[], Any]) -> Any:
    """Per-process memo: ``build()`` once per worker for a given key."""
    if key not in _CACHE:
        if len(_CACHE) > 8:
            _CACHE.clear()
        _CACHE[key] = build()
    return _CACHE[key]


def _run_chunk(fn: Callable, chunk: list) -> list:
    return [fn(item) for item in chunk]


def default_workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - non-Linux
        return max(1, os.cpu_count() or 1)


DASK_WORKER_WAIT = 30.0  # s a Dask study waits with no worker connected before it fails
_ADDRESS = re.compile(r"^(?:(tcp|tls|ucx|inproc|ws|wss)://)?(\[[0-9a-fA-F:]+\]|[A-Za-z0-9_.-]+):(\d{1,5})$")


def check_dask_address(address: str) -> str:
    """``[tcp://]host:port`` (or tls://, ucx://, ...) with a port in 1..65535, else a one-line
    :class:`ExoOptError` (an empty address is an error, not a silent local run)."""
    text = str(address).strip()
    m = _ADDRESS.match(text)
    if not text or m is None or not 0 < int(m.group(3)) < 65536:
        raise ExoOptError(f"--dask: '{address}' is not a scheduler address; expected [tcp://]HOST:PORT, "
                          "e.g. tcp://127.0.0.1:8786")
    return text if m.group(1) else f"tcp://{text}"


def _watch_parent(parent: int) -> None:
    """Worker-process initializer: exit when the leader process is gone (also after a
    SIGKILL of the leader, which no handler sees), so no orphaned pool keeps computing."""
    import threading
    import time

    def watch():
        while True:
            if os.getppid() != parent:
                os._exit(1)
            time.sleep(0.5)

    threading.Thread(target=watch, daemon=True, name="exo_opt-parent-watch").start()


class Executor:
    """Map a function over items locally or on a Dask cluster (see module docstring).

    workers: local processes (None: one per core; 1: in this process);
    dask: scheduler address, e.g. ``tcp://127.0.0.1:8786`` (overrides workers);
    progress: show a tqdm bar; desc: its label.
    """

    def __init__(self, workers: int | None = None, dask: str | None = None, progress: bool = True,
                 worker_wait: float | None = None):
        if workers is not None and workers < 1:
            raise ExoOptError(f"workers must be >= 1, got {workers}")
        self.workers = workers or default_workers()
        self.dask = check_dask_address(dask) if dask is not None else None
        self.progress = progress
        self.worker_wait = float(worker_wait if worker_wait is not None
                                 else os.environ.get("EXO_OPT_DASK_WORKER_WAIT", DASK_WORKER_WAIT))

    @property
    def backend(self) -> str:
        if self.dask:
            return "dask"
        return "serial" if self.workers == 1 else "processes"

    def __repr__(self) -> str:
        where = self.dask if self.dask else f"{self.workers} local worker(s)"
        return f"Executor({self.backend}, {where})"

    def map(self, fn: Callable, items: Sequence, desc: str = "runs", chunksize: int | None = None) -> list:
        items = list(items)
        if not items:
            return []
        from exo_opt.output import progress_bar

        bar = progress_bar(total=len(items), desc=desc, unit="run", enabled=self.progress)
        try:
            if self.backend == "serial":
                out = []
                for it in items:
                    out.append(fn(it))
                    bar.update(1)
                return out
            n_par = self.workers if self.backend == "processes" else 4 * max(self.workers, 1)
            size = chunksize or max(1, -(-len(items) // (2 * n_par)))
            chunks = [items[i:i + size] for i in range(0, len(items), size)]
            results: list = [None] * len(chunks)
            if self.backend == "processes":
                import multiprocessing as mp

                pool = ProcessPoolExecutor(max_workers=min(self.workers, len(chunks)),
                                           mp_context=mp.get_context("spawn"),
                                           initializer=_watch_parent, initargs=(os.getpid(),))
                try:
                    futs = {pool.submit(_run_chunk, fn, c): k for k, c in enumerate(chunks)}
                    for fut in as_completed(futs):
                        k = futs[fut]
                        results[k] = fut.result()
                        bar.update(len(chunks[k]))
                except BaseException:  # error, Ctrl-C, SIGTERM: take the workers down now
                    procs = list((getattr(pool, "_processes", None) or {}).values())
                    pool.shutdown(wait=False, cancel_futures=True)
                    for p in procs:
                        if p.is_alive():
                            p.terminate()
                    raise
                pool.shutdown(wait=True)
            else:
                results = self._dask_map(fn, chunks, bar)
            return [r for chunk in results for r in chunk]
        finally:
            bar.close()

    def _dask_map(self, fn, chunks, bar) -> list:
        from distributed.scheduler import KilledWorker

        client = _dask_client(self.dask, timeout=5.0)
        try:
            # a lost worker's tasks are rescheduled on the remaining ones (retries for errors)
            futs = client.map(_run_chunk, [fn] * len(chunks), chunks, pure=False, retries=2)
            index = {f.key: k for k, f in enumerate(futs)}
            results: list = [None] * len(chunks)
            pending = set(futs)
            no_worker_since = None
            while pending:
                done, pending = _dask_wait(pending, timeout=1.0)
                for fut in done:
                    k = index[fut.key]
                    try:
                        results[k] = fut.result()
                    except KilledWorker as exc:
                        # the scheduler retried the task on other workers (``allowed-failures``)
                        # and every attempt lost its worker: no partial result is returned
                        raise ExoOptError(f"Dask workers at {self.dask} died running a task "
                                          f"({exc.args[0] if exc.args else 'task'}); the run was stopped, "
                                          "no result") from None
                    bar.update(len(chunks[k]))
                if not pending:
                    break
                try:
                    n_workers = len(client.scheduler_info().get("workers", {}))
                except (OSError, TimeoutError) as exc:
                    raise ExoOptError(f"lost the Dask scheduler at {self.dask}: {exc}") from None
                if n_workers:
                    no_worker_since = None
                elif no_worker_since is None:
                    no_worker_since = time.monotonic()
                elif time.monotonic() - no_worker_since > self.worker_wait:
                    raise ExoOptError(
                        f"no Dask worker left at {self.dask} for {self.worker_wait:g} s; "
                        f"{len(pending)} of {len(chunks)} task(s) unfinished (start workers and rerun)")
            return results
        finally:
            client.close()


def _dask_wait(futures: set, timeout: float):
    from distributed import wait
    from distributed.client import FIRST_COMPLETED

    try:
        res = wait(list(futures), timeout=timeout, return_when=FIRST_COMPLETED)
    except TimeoutError:
        return set(), futures
    return set(res.done), set(res.not_done)


def _dask_client(address: str, timeout: float = 3.0):
    """A distributed Client for ``address`` or a one-line ExoOptError within ``timeout`` [s]."""
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover - dependency declared in pyproject
        raise ExoOptError("--dask needs the 'distributed' package (pip install distributed)") from None
    try:
        return Client(address, timeout=f"{timeout:g}s")
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        raise ExoOptError(f"cannot reach the Dask scheduler at {address}: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}") from None


def check_dask(address: str, timeout: float = 3.0) -> None:
    """Fail fast (one line, within ``timeout`` s) when no Dask scheduler answers at ``address``."""
    _dask_client(address, timeout).close()
