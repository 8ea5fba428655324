"""Where runs execute: this process, a local process pool, or a Dask cluster.

Every backend maps :func:`twin.study.execute.run_one` over run specs and yields records in
completion order; the study sorts them by run id, so the table does not depend on the
backend or the worker count. Each run builds its own PyBullet client and generators from
its spec, so no state leaks between runs sharing a worker.
"""

from __future__ import annotations

import contextlib
import multiprocessing
from collections.abc import Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Protocol

from twin.study.execute import failed_record, run_one
from twin.study.spec import RunSpec


class BackendError(RuntimeError):
    """A backend cannot start (no Dask installed, scheduler unreachable)."""


class Backend(Protocol):
    """Runs studies' runs somewhere."""

    name: str

    def map(self, runs: Iterable[RunSpec]) -> Iterator[dict[str, Any]]:
        """Yield one record per run, in completion order."""
        ...


class InlineBackend:
    """Runs in this process, one after the other (``--workers 1``)."""

    name = "inline"

    def map(self, runs: Iterable[RunSpec]) -> Iterator[dict[str, Any]]:
        for run in runs:
            yield run_one(run)


PRELOAD = ("twin.study.execute", "twin.loop")
"""What a worker imports before its first run: PyBullet, SciPy and python-control (which
imports matplotlib.pyplot) cost about 1–2 s on an idle core and many more on a loaded
one."""


def pool_context(method: str | None = None) -> multiprocessing.context.BaseContext:
    """``forkserver`` with :data:`PRELOAD` imported once where available, else ``spawn``
    (``method`` forces one of the two).

    The fork server is a fresh interpreter (not a fork of this process) that imports the
    heavy modules once; workers are forked from it, warm, before any PyBullet client
    exists. With ``spawn`` every worker pays the imports itself. Results do not depend on
    it: a run builds its own client and generators from its spec either way.
    """
    if method not in (None, "forkserver", "spawn"):
        raise BackendError(f"start method: expected forkserver or spawn, got {method!r}")
    if method != "spawn" and "forkserver" in multiprocessing.get_all_start_methods():
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(list(PRELOAD))
        return ctx
    return multiprocessing.get_context("spawn")


class ProcessBackend:
    """A local pool of ``workers`` processes, forked from a clean, warm fork server.

    Workers never fork this process (PyBullet and BLAS threads are not fork-safe): they
    come from a fork server that has only imported :data:`PRELOAD`
    (:func:`pool_context`), or are ``spawn``ed fresh interpreters where there is no
    fork server (Windows).
    At most ``2 × workers`` runs are in flight, so a huge study does not queue every
    spec in memory at once. A worker that dies (a crash in C code) breaks the pool: the
    runs in flight are recorded as failed and the rest go on in a fresh pool.
    """

    name = "processes"

    def __init__(self, workers: int, start_method: str | None = None) -> None:
        if workers < 1:
            raise BackendError(f"--workers: expected at least 1, got {workers}")
        self.workers = workers
        self.start_method = start_method

    def map(self, runs: Iterable[RunSpec]) -> Iterator[dict[str, Any]]:
        ctx = pool_context(self.start_method)
        todo = list(runs)
        while todo:
            pending: dict[Future[dict[str, Any]], RunSpec] = {}
            broken = False
            with ProcessPoolExecutor(max_workers=self.workers, mp_context=ctx) as pool:
                try:
                    while todo or pending:
                        while todo and len(pending) < 2 * self.workers:
                            run = todo.pop(0)
                            pending[pool.submit(run_one, run)] = run
                        done, _ = wait(pending, return_when=FIRST_COMPLETED)
                        for f in done:
                            run = pending.pop(f)
                            try:
                                yield f.result()
                            except BrokenProcessPool as exc:
                                broken = True
                                yield failed_record(run, f"worker process died: {exc}")
                        if broken:
                            # the pool is unusable: the runs in flight fail with it
                            for run in pending.values():
                                yield failed_record(run, "worker process died (pool broken "
                                                         "while this run was in flight)")
                            pending.clear()
                            break
                finally:
                    for f in pending:
                        f.cancel()


class DaskBackend:
    """A Dask distributed cluster: a scheduler ``address`` or ``"local"``.

    ``"local"`` starts a :class:`distributed.LocalCluster` of ``workers`` single-threaded
    worker processes and shuts it down afterwards; an address connects to a running
    scheduler whose workers can import ``twin`` (the same version as this process).
    Tasks are submitted with ``pure=False`` and a key per run id, so retries after a lost
    worker rerun exactly that run.
    """

    name = "dask"

    def __init__(self, address: str, workers: int = 2) -> None:
        self.address = address
        self.workers = workers

    def map(self, runs: Iterable[RunSpec]) -> Iterator[dict[str, Any]]:
        try:
            from distributed import Client, LocalCluster, as_completed
        except ImportError:
            raise BackendError(
                "--dask needs the 'dask' extra: pip install 'unicycle-twin[dask]'"
            ) from None
        with contextlib.ExitStack() as stack:
            if self.address == "local":
                cluster = stack.enter_context(LocalCluster(
                    n_workers=self.workers, threads_per_worker=1, processes=True,
                    dashboard_address=None, silence_logs=50,
                ))
                client = stack.enter_context(Client(cluster))
            else:
                try:
                    client = stack.enter_context(Client(self.address, timeout=10))
                except OSError as exc:
                    raise BackendError(f"--dask {self.address}: {exc}") from None
            runs = list(runs)
            futures = [client.submit(run_one, r, key=f"twin-run-{r.key}", pure=False)
                       for r in runs]
            try:
                for f in as_completed(futures):
                    yield f.result()
            finally:
                client.cancel(futures)


def make_backend(workers: int = 1, dask: str | None = None) -> Backend:
    """The backend for ``--workers N`` and ``--dask ADDRESS|local``."""
    if dask:
        return DaskBackend(dask, workers=max(workers, 1))
    if workers == 1:
        return InlineBackend()
    return ProcessBackend(workers)
