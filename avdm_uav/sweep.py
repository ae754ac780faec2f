"""Running many independent jobs (flights, sweep points) across cores or machines with Dask.

The only module that imports dask and distributed (the ``sweep`` extra).

- ``map_jobs``: a list of results, in ``jobs`` worker processes (dask's processes scheduler);
  with ``jobs=1`` one after another in this process. For sweeps of short points.
- ``cluster_client`` and ``stream_jobs``: a campaign's jobs as tasks on a
  ``distributed`` cluster (a local one of single-threaded worker processes, or a running
  ``dask scheduler`` and its workers on other machines), results streamed back as each job
  finishes, a lost worker's task run again elsewhere.
"""

from __future__ import annotations

import logging
import signal
import threading
from collections.abc import Callable, Generator, Iterator, Sequence
from contextlib import contextmanager
from typing import Any, TypeVar

from avdm_common.errors import AVDMError

T = TypeVar("T")
R = TypeVar("R")


def map_jobs(fn: Callable[[T], R], items: Sequence[T], jobs: int = 1) -> list[R]:
    """``[fn(x) for x in items]``, in ``jobs`` worker processes when ``jobs > 1``.

    ``fn`` must be a module-level function (it is pickled to the workers).
    """
    if jobs <= 1 or len(items) <= 1:
        return [fn(x) for x in items]
    try:
        import dask
    except ModuleNotFoundError as exc:  # pragma: no cover - the extra is in [dev]
        raise RuntimeError("parallel jobs need Dask: pip install -e '.[sweep]' (or use --jobs 1)") from exc
    tasks = [dask.delayed(fn)(x) for x in items]
    return list(dask.compute(*tasks, scheduler="processes", num_workers=jobs))


# --- campaigns on a Dask distributed cluster -------------------------------------------------

RESOURCE = "flight"  # the worker resource a campaign's task holds: one flight at a time per unit
WORKER_ENV = {  # one thread per flight: the flights are CPU-bound (numba, JSBSim) and there is one worker per core
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "NUMBA_NUM_THREADS": "1",
}
CONNECT_TIMEOUT_S = 10.0  # to reach a --scheduler address
WORKER_WAIT_S = 60.0  # for a first worker to join the scheduler
ALLOWED_FAILURES = 3  # a task whose worker died (killed, out of memory) is run again on another this many times


class ClusterError(AVDMError):
    """The cluster cannot be reached or cannot run the campaign's tasks (the message says why)."""


@contextmanager
def _ignoring_sigint() -> Iterator[None]:
    """SIGINT ignored while worker processes are spawned: they inherit the disposition, so a
    terminal's Ctrl-C (sent to the whole process group) stops only this process, which then
    closes the cluster; the workers never see a KeyboardInterrupt of their own."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


@contextmanager
def cluster_client(scheduler: str | None = None, workers: int = 2) -> Iterator[Any]:
    """A ``distributed.Client``: connected to ``scheduler`` (``tcp://host:port`` of a running
    ``dask scheduler``), or to a ``LocalCluster`` of ``workers`` single-threaded worker
    processes, each offering one ``RESOURCE`` and run with ``WORKER_ENV``. Closed (and the local
    cluster shut down) on the way out, an interruption included."""
    import dask
    from distributed import Client, LocalCluster

    with dask.config.set({"distributed.scheduler.allowed-failures": ALLOWED_FAILURES}):
        if scheduler is not None:
            try:
                client = Client(scheduler, timeout=f"{CONNECT_TIMEOUT_S}s")
            except (OSError, TimeoutError) as exc:
                why = " ".join(str(exc).split()) or exc.__class__.__name__
                raise ClusterError(f"cannot reach the Dask scheduler at {scheduler}: {why}") from None
            try:
                _check_workers(client, scheduler)
                yield client
            finally:
                client.close()
            return
        with _ignoring_sigint():
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, resources={RESOURCE: 1},
                                   env=WORKER_ENV, dashboard_address=None, silence_logs=logging.ERROR)  # fmt: skip
        try:
            client = Client(cluster)
            try:
                yield client
            finally:
                client.close()
        finally:
            cluster.close()


def _check_workers(client: Any, address: str) -> None:
    """At least one worker, and one that offers the campaign's resource (a task asking for a
    resource no worker has would wait forever)."""
    try:
        client.wait_for_workers(1, timeout=WORKER_WAIT_S)
    except TimeoutError:
        raise ClusterError(f"no Dask worker joined the scheduler at {address} within {WORKER_WAIT_S:g} s "
                           f"(start one: dask worker {address} --nthreads 1 --resources {RESOURCE}=1)") from None  # fmt: skip
    workers = client.scheduler_info(n_workers=-1)["workers"].values()
    if not any(w.get("resources", {}).get(RESOURCE, 0) >= 1 for w in workers):
        raise ClusterError(f"no worker of the scheduler at {address} offers the '{RESOURCE}' resource "
                           f"(start workers with: dask worker {address} --nthreads 1 --resources {RESOURCE}=1)")  # fmt: skip


def stream_jobs(
    fn: Callable[[T], R], items: Sequence[T], client: Any | None = None
) -> Generator[tuple[T, R | BaseException], None, None]:
    """``(item, fn(item))`` as each job finishes, in the order they finish; a job that raised
    (or whose worker was lost ``ALLOWED_FAILURES`` times) gives ``(item, exception)``.

    With ``client`` (``cluster_client``), each job is a task holding one ``RESOURCE``;
    without, the jobs run here one after another. Closing the iterator (or an interruption
    while it waits) cancels the jobs not yet finished. ``fn`` must be a module-level function.
    """
    if client is None:
        for x in items:
            try:
                yield x, fn(x)
            except Exception as exc:
                yield x, exc
        return
    from distributed import as_completed

    futures = {client.submit(fn, x, pure=False, resources={RESOURCE: 1}): x for x in items}
    try:
        for fut in as_completed(futures):
            try:
                yield futures[fut], fut.result()
            except Exception as exc:
                yield futures[fut], exc
    finally:
        client.cancel(list(futures))
