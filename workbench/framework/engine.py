"""The engine that runs work side by side: Dask's distributed scheduler (`dask.distributed`).

`dask_client` opens a client on a `LocalCluster` of worker processes (one single-threaded
worker per core unless told how many) or on an existing cluster given by its scheduler's
address. `run_all` submits one task per item and yields each item's result as it completes;
a task whose worker died (distributed's KilledWorker) is submitted again, up to `retries`
times. A task tells the client when it starts on a worker (a Dask event on the run's own
topic), so that progress can show what is running where. Nothing here schedules work itself.
"""

from __future__ import annotations

import functools
import logging
import os
import socket
import uuid
import warnings
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from workbench.errors import WorkbenchError

CONNECT_TIMEOUT_S = 10
LOCAL_CLUSTER_CONFIG = {
    # a worker's death fails its task at once, so that run_all counts every retry itself
    "distributed.scheduler.allowed-failures": 0,
    # one task on a worker per thread: a death touches only the task that was running
    "distributed.scheduler.worker-saturation": 1.0,
    # Dask's nanny sets MALLOC_TRIM_THRESHOLD_ in its workers, which pins glibc's threshold
    # for serving an allocation by mmap at 128 KiB: every frame-sized array is then mapped
    # and unmapped anew and its pages faulted in each time (a scene's system time triples,
    # 1.7 s to 4.9 s, its wall time 15 % longer). Unset, glibc's thresholds adapt.
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
}


class EngineError(WorkbenchError):
    """The Dask cluster cannot be started or reached."""


@dataclass(frozen=True)
class Started:
    """A task began on a worker: its label, the worker's address and process id."""

    label: str
    worker: str
    pid: int


@dataclass(frozen=True)
class Completed:
    """A task's end: its item, its result (None when it failed), the attempts it took and,
    when its workers kept dying, why it was given up."""

    item: Any
    result: Any
    attempts: int
    lost: str | None = None


def machine_cores() -> int:
    """The cores this process may use."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


@contextmanager
def dask_client(
    workers: int | None = None,
    scheduler: str | None = None,
    announce: Callable[[str], None] = lambda line: None,
    preload: Sequence[str] = (),
) -> Iterator[Any]:
    """A Dask client: on the cluster whose scheduler is at `scheduler`, else on a new local
    cluster of `workers` processes (default: one per core) that import the `preload` modules
    as they start, side by side, before any task; its dashboard address is announced.
    EngineError when the scheduler cannot be reached."""
    import dask
    from distributed import Client, LocalCluster

    if scheduler is not None:
        with _connected(scheduler) as client:
            announce(f"Dask scheduler {scheduler}, dashboard {client.dashboard_link}")
            yield client
        return
    with (
        dask.config.set(LOCAL_CLUSTER_CONFIG),
        warnings.catch_warnings(),
    ):
        warnings.simplefilter("ignore", UserWarning)  # "port 8787 in use: another port taken"
        cluster = LocalCluster(
            n_workers=workers or machine_cores(),
            threads_per_worker=1,
            silence_logs=logging.ERROR,
            preload=list(preload),
        )
    with cluster, Client(cluster) as client:
        size = len(cluster.workers)
        announce(f"Dask local cluster of {size} workers, dashboard {client.dashboard_link}")
        yield client


def _check_listening(address: str) -> None:
    """Fail at once when nothing listens at a tcp:// address (distributed would keep trying
    until its timeout)."""
    from distributed.comm import parse_address, parse_host_port

    scheme, location = parse_address(address)
    if scheme == "tcp":
        with socket.create_connection(parse_host_port(location), timeout=CONNECT_TIMEOUT_S):
            pass


@contextmanager
def _connected(address: str) -> Iterator[Any]:
    from distributed import Client

    try:
        _check_listening(address)
        client = Client(address, timeout=f"{CONNECT_TIMEOUT_S}s")
    except (OSError, ValueError, TypeError) as error:
        raise EngineError(
            f"cannot reach the Dask scheduler at {address}: {error}; start one with `dask "
            "scheduler` and workers with `dask worker ADDRESS` (docs/batch.md), or leave out "
            "--scheduler to run on a local cluster"
        ) from None
    with client:
        yield client


def _traced(topic: str, label: str, function: Callable[..., Any], *arguments: Any) -> Any:
    """Run `function` on a worker, first telling the client it started there."""
    from distributed import get_worker

    worker = get_worker()
    worker.log_event(topic, {"label": label, "worker": worker.address, "pid": os.getpid()})
    return function(*arguments)


def run_all(
    client: Any,
    function: Callable[..., Any],
    items: Sequence[Any],
    labels: Sequence[str],
    retries: int = 0,
    on_start: Callable[[Started], None] = lambda started: None,
) -> Iterator[Completed]:
    """Run `function(item)` for every item on the client's cluster, yielding each as it
    completes. A task whose worker died is submitted again up to `retries` times, then given
    up (`Completed.lost`); any exception the function raises is re-raised here."""
    from distributed import as_completed
    from distributed.scheduler import KilledWorker

    topic = f"workbench-{uuid.uuid4().hex}"
    client.subscribe_topic(topic, lambda event: on_start(Started(**event[1])))
    try:
        attempts: dict[Any, tuple[int, int]] = {}  # future: (index, attempt)

        def submit(index: int, attempt: int) -> Any:
            future = client.submit(
                _traced, topic, labels[index], function, items[index], pure=False,
                key=f"{labels[index]}-{uuid.uuid4().hex[:8]}",
            )  # fmt: skip
            attempts[future] = (index, attempt)
            return future

        pending = as_completed([submit(index, 1) for index in range(len(items))])
        for future in pending:
            index, attempt = attempts.pop(future)
            try:
                done = Completed(items[index], future.result(), attempt)
            except KilledWorker as error:
                if attempt <= retries:
                    pending.add(submit(index, attempt + 1))
                    continue
                done = Completed(items[index], None, attempt, f"its worker died ({error})")
            yield done
    finally:
        client.unsubscribe_topic(topic)


def _apply(function: Callable[..., Any], item: tuple[int, tuple[Any, ...]]) -> Any:
    """`function` on the arguments of an indexed item of `map_all`."""
    return function(*item[1])


def map_all(
    client: Any,
    function: Callable[..., Any],
    arguments: Sequence[tuple[Any, ...]],
    progress: Callable[[str, int, int], None] | None = None,
    retries: int = 2,
) -> list[Any]:
    """`function(*each)` for each tuple of arguments on the client's cluster, the results in
    order; the function's exception is re-raised, and a task whose workers kept dying raises
    EngineError. `progress` is told of each completion."""
    name = getattr(function, "__name__", "task")
    labels = [f"{name}-{index}" for index in range(len(arguments))]
    results: dict[int, Any] = {}
    work = functools.partial(_apply, function)
    for completed in run_all(client, work, list(enumerate(arguments)), labels, retries):
        index, given = completed.item
        if completed.lost is not None:
            raise EngineError(f"{name}{given} was not run: {completed.lost}")
        results[index] = completed.result
        if progress is not None:
            progress(name, len(results), len(arguments))
    return [results[index] for index in range(len(arguments))]
