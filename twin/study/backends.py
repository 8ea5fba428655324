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


class ProcessBackend:
    """A local pool of ``workers`` processes, started with ``spawn``.

    ``spawn`` (not ``fork``) gives each worker a fresh interpreter: PyBullet and BLAS
    threads are not fork-safe, and spawn behaves the same on Linux, macOS and Windows.
    At most ``2 × workers`` runs are in flight, so a huge study does not queue every
    spec in memory at once. A worker that dies (a crash in C code) breaks the pool: the
    runs in flight are recorded as failed and the rest go on in a fresh pool.
    """

    name = "processes"

    def __init__(self, workers: int) -> None:
        if workers < 1:
            raise BackendError(f"--workers: expected at least 1, got {workers}")
        self.workers = workers

    def map(self, runs: Iterable[RunSpec]) -> Iterator[dict[str, Any]]:
        ctx = multiprocessing.get_context("spawn")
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
