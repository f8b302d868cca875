"""The Dask side of a fleet run: a cluster, the bags submitted, results as they finish.

By default an embedded ``LocalCluster`` with worker *processes* (``--workers N``, one thread each:
the diagnosis is pure Python and numpy on small matrices, so threads would share one GIL), so it
works on one machine with nothing to start; ``--address tcp://HOST:8786`` runs the same job on an
existing Dask cluster (dask-jobqueue, dask-kubernetes, Coiled ...). Each bag is one task holding
only its path and the parameter values; the worker reads the bag from the path itself (on a real
cluster: a shared file system or object store mount). A task is retried once when it raises
(``retries=1``); a worker that dies loses only the task it held, which the scheduler gives to
another worker (the local cluster allows one such death per bag: ``allowed-failures`` 1; a second
one is a ``KilledWorker`` error row).
"""

from __future__ import annotations

import copy
import sys
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from contextlib import AbstractContextManager
from dataclasses import dataclass
from typing import Any

# A worker takes one bag at a time (no bags queued on it: a dying worker takes no other bag with it),
# and a bag whose worker died is given to another worker once.
#
# Two of Dask's defaults cost a CPU-bound diagnosis 27 % of its wall time on a worker (measured:
# one 10 s 200 Hz bag, the same ``diagnose_bag`` in a plain loop and on a 1-worker cluster; README,
# "Throughput"), so the local cluster turns them off:
# - the nanny starts workers with ``MALLOC_TRIM_THRESHOLD_=65536``; setting it also switches off
#   glibc's dynamic mmap threshold, so every numpy array above 128 kB is a fresh mmap and munmap:
#   360 000 minor page faults and 0.5 s of system time per bag, 8 % (60 faults in the plain loop).
#   None unsets it (Dask sets it so freed memory goes back to the OS quickly for its memory
#   monitor; a worker here holds one bag, and the peak is the same either way).
# - the worker's statistical profiler samples the running thread's stack every 10 ms; the samples
#   take the GIL from the fit each time: 1.2 s of 8.4 s per bag the fit waited. The dashboard's
#   "Profile" page stays empty; everything else on the dashboard works.
# The idle event loops (scheduler, nannies, workers) wake every 20 ms (the blocked-loop watchdog
# "tick"), 100 ms (memory monitor) and 500 ms (system monitor): 1.45 s of CPU per 20 s of two idle
# workers, 0.45 s at the intervals below. The memory monitor then enforces a worker's memory limit
# within 1 s instead of 0.1 s (a bag's memory grows over seconds).
LOCAL_CONFIG = {
    "distributed.scheduler.allowed-failures": 1,
    "distributed.scheduler.worker-saturation": 1.0,
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.admin.system-monitor.interval": "2s",
}


def local_cluster(workers: int, **kwargs: Any) -> Any:
    """The embedded cluster: ``workers`` processes with one thread each, dashboard on a free port."""
    import dask
    from distributed import LocalCluster

    with dask.config.set(LOCAL_CONFIG):
        # Given to each nanny as its own deep copy: a nanny keeps a shallow merge of the global
        # config, whose nested dicts dask.config.set restores on leaving this block, so a worker the
        # nanny restarts after a death would otherwise get Dask's defaults back (test_fleet checks).
        worker_config = copy.deepcopy(dask.config.config)
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                            dashboard_address=kwargs.pop("dashboard_address", ":0"), config=worker_config,
                            **kwargs)


CONNECT_TIMEOUT_S = 30.0  # s for a scheduler to answer, as distributed's own connect timeout


def probe_scheduler(address: str, timeout: float | None = None) -> None:
    """A ConnectionError (one line, exit 2) unless a Dask *scheduler* answers at ``address`` within
    ``timeout`` (default CONNECT_TIMEOUT_S): Dask's handshake, then its ``identity``.

    ``Client(address)`` alone waits for ever on a server that accepts the connection and never
    answers as Dask does (an HTTP server; the scheduler's dashboard port, an easy mistake), and a
    peer that sends other bytes can make it try to allocate exabytes; a worker's address would be
    taken for a scheduler's."""
    import asyncio

    from distributed.comm import connect

    timeout = CONNECT_TIMEOUT_S if timeout is None else timeout

    async def identity() -> dict:
        comm = await asyncio.wait_for(connect(address, timeout=timeout), timeout + 1.0)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await asyncio.wait_for(comm.read(), timeout)
        finally:
            await comm.close()

    try:
        info = asyncio.run(identity())
    except asyncio.TimeoutError:
        raise ConnectionError(f"{address}: no Dask scheduler answered within {timeout:g} s (give the "
                              "scheduler's own address, e.g. tcp://HOST:8786, not its dashboard's)") from None
    except Exception as exc:  # a refused or unroutable address, or bytes that are not Dask's
        raise ConnectionError(f"{address}: cannot reach a Dask scheduler there ({type(exc).__name__}: "
                              f"{str(exc).splitlines()[0] if str(exc) else 'no reason given'})") from None
    kind = info.get("type") if isinstance(info, dict) else None
    if kind != "Scheduler":
        raise ConnectionError(f"{address}: a Dask {kind or 'endpoint'} answered, not a scheduler (give the "
                              "scheduler's address)")


def dashboard_note(cluster: Any) -> str:
    """The dashboard link, or why there is none (the dashboard needs bokeh)."""
    try:
        import bokeh  # noqa: F401
    except ImportError:
        return "Dask dashboard: not served (pip install 'bokeh>=3.1' for it)"
    return f"Dask dashboard: {cluster.dashboard_link}"


@dataclass
class Task:
    """One bag's job: a label for messages, the function and its arguments."""

    label: str
    fn: Callable[..., dict[str, Any]]
    args: tuple[Any, ...]


@dataclass
class Outcome:
    """A finished task: its index in the submitted list, the job's dict or the exception."""

    index: int
    result: dict[str, Any] | None
    exception: BaseException | None


class Engine(AbstractContextManager):
    """A client on a local or remote cluster; :meth:`run` yields outcomes as tasks finish."""

    def __init__(self, workers: int | None = None, address: str | None = None,
                 log: Callable[[str], None] | None = None) -> None:
        self.workers = workers
        self.address = address
        self.log = log or (lambda text: print(text, file=sys.stderr, flush=True))
        self.cluster: Any = None
        self.client: Any = None

    def __enter__(self) -> Engine:
        from distributed import Client

        if self.address:
            probe_scheduler(self.address)
            self.client = Client(self.address, timeout=CONNECT_TIMEOUT_S)
            n = len(self.client.scheduler_info(n_workers=-1).get("workers", {}))
            self.log(f"Dask cluster at {self.address}: {n} worker(s); dashboard {self.client.dashboard_link}")
        else:
            n = self.workers or 2
            self.cluster = local_cluster(n)
            self.client = Client(self.cluster)
            self.log(f"Dask local cluster: {n} worker process(es), 1 thread each; "
                     + dashboard_note(self.cluster))
        return self

    def __exit__(self, *exc: object) -> None:
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()

    def run(self, tasks: Sequence[Task]) -> Iterator[Outcome]:
        """Submit every task (retried once when it raises) and yield each as it finishes."""
        from distributed import as_completed

        token = uuid.uuid4().hex[:8]
        futures = {}
        for i, t in enumerate(tasks):
            f = self.client.submit(t.fn, *t.args, key=f"fleet-{t.label}-{i}-{token}", retries=1, pure=False)
            futures[f.key] = (i, f)
        for future in as_completed([f for _, f in futures.values()]):
            i = futures.pop(future.key)[0]
            if future.status == "finished":
                yield Outcome(i, future.result(), None)
            elif future.status == "error":
                yield Outcome(i, None, future.exception())
            else:  # cancelled: the cluster went away under it
                yield Outcome(i, None, RuntimeError(f"task {future.status} (the cluster lost it)"))
            future.release()


class ProgressLine:
    """Bags done, failed, skipped, rate and time left on stderr: a rich bar on a terminal, else a
    plain line at most once a second (and at the end), for logs and CI."""

    def __init__(self, command: str, total: int, skipped: int) -> None:
        self.command, self.total, self.skipped = command, total, skipped
        self.done = self.failed = 0
        self.t0 = time.monotonic()
        self._last = 0.0
        self.bar: Any = None
        if sys.stderr.isatty() and total:
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            self.bar = Progress(TextColumn(f"fleet {command}"), BarColumn(), MofNCompleteColumn(),
                                TextColumn("{task.fields[info]}"), TimeRemainingColumn(),
                                console=Console(stderr=True))
            self.bar.start()
            self.task = self.bar.add_task(command, total=total, info=self._info())

    def _info(self) -> str:
        elapsed = max(time.monotonic() - self.t0, 1e-9)
        rate = self.done / elapsed
        left = (self.total - self.done) / rate if rate > 0 else float("nan")
        eta = f"{left:.0f} s" if left == left else "?"
        return (f"{self.failed} failed, {self.skipped} skipped, {rate * 60:.1f} bags/min, "
                f"ETA {eta}")

    def update(self, failed: bool) -> None:
        self.done += 1
        self.failed += int(failed)
        if self.bar is not None:
            self.bar.update(self.task, completed=self.done, info=self._info())
            return
        now = time.monotonic()
        if now - self._last >= 1.0 or self.done == self.total:
            self._last = now
            print(f"fleet {self.command}: {self.done}/{self.total} done, {self._info()}",
                  file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()
            self.bar = None
