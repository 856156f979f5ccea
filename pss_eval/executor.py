"""One executor interface for the study's units (configuration x round): local processes by
default, a thread for ``--jobs 1``, or a Ray cluster (``--ray ADDRESS``, the optional ``ray``
extra, imported only then).

An executor runs ``fn(*args, progress_queue)`` somewhere and hands back results as they
finish; workers report progress by putting ``(unit_id, event, value)`` on the queue, which the
driver drains to update its progress bars.

Affinity: a unit may name an ``affinity`` key and an estimated ``cost``. The local process
executor gives each of its ``jobs`` workers a process of its own and sends every unit with the
same key to the same worker (the first unit of a key to the worker with the least estimated
work), so a per-process cache keyed the same way — the transformer's decision memo, one per
(policy, faults, seed, checkpoint) — serves all of them; units without a key go to the least
loaded worker. Ray schedules as it likes (its workers share nothing).
"""

from __future__ import annotations

import multiprocessing as mp
import queue as queue_mod
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, ThreadPoolExecutor, wait
from typing import Any, Protocol

__all__ = ["LocalExecutor", "RayExecutor", "StudyExecutor", "make_executor"]


class ProgressQueue(Protocol):
    def put(self, item: Any) -> None: ...

    def get_nowait(self) -> Any: ...


class StudyExecutor(Protocol):
    """What the study driver needs from an executor."""

    name: str
    queue: ProgressQueue
    workers: int | None  # parallel workers, None when unknown (a cluster)

    def submit(self, fn: Callable[..., Any], *args: Any, affinity: str | None = None, cost: float = 1.0) -> Any:
        """Start ``fn(*args, self.queue)``; returns a handle. ``affinity``/``cost``: a hint, see
        the module docstring."""

    def wait_any(self, handles: Sequence[Any], timeout: float) -> list[Any]:
        """The handles among ``handles`` that have finished (waits at most ``timeout`` s)."""

    def result(self, handle: Any) -> Any:
        """The finished handle's return value (re-raises the worker's exception)."""

    def close(self) -> None: ...


class LocalExecutor:
    """``concurrent.futures``: a process pool of ``jobs`` workers, or one thread for ``jobs=1``."""

    def __init__(self, jobs: int = 2) -> None:
        if jobs < 1:
            raise ValueError("jobs must be >= 1")
        self.jobs = jobs
        self.workers: int | None = jobs
        self._manager: Any = None
        self._pools: list[Executor]
        if jobs == 1:
            self.name = "local (1 thread)"
            self._pools = [ThreadPoolExecutor(max_workers=1)]
            self.queue: ProgressQueue = queue_mod.Queue()
        else:
            self.name = f"local ({jobs} processes)"
            self._manager = mp.Manager()
            self.queue = self._manager.Queue()
            self._pools = [ProcessPoolExecutor(max_workers=1) for _ in range(jobs)]
        self._load = [0.0] * len(self._pools)  # estimated work sent to each worker
        self._home: dict[str, int] = {}  # affinity key -> worker
        self.placement: list[tuple[str | None, int]] = []  # (affinity, worker) of each submission

    def submit(self, fn: Callable[..., Any], *args: Any, affinity: str | None = None,
               cost: float = 1.0) -> Future[Any]:
        least = min(range(len(self._pools)), key=lambda k: (self._load[k], k))
        w = least if affinity is None else self._home.setdefault(affinity, least)
        self._load[w] += cost
        self.placement.append((affinity, w))
        return self._pools[w].submit(fn, *args, self.queue)

    def wait_any(self, handles: Sequence[Future[Any]], timeout: float) -> list[Future[Any]]:
        done, _ = wait(handles, timeout=timeout, return_when=FIRST_COMPLETED)
        return list(done)

    def result(self, handle: Future[Any]) -> Any:
        return handle.result()

    def close(self) -> None:
        for pool in self._pools:
            pool.shutdown(wait=True, cancel_futures=True)
        if self._manager is not None:
            self._manager.shutdown()


class RayExecutor:
    """Ray tasks on the cluster at ``address`` (``local`` starts a private local instance)."""

    def __init__(self, address: str) -> None:
        try:
            import ray
            from ray.util.queue import Queue
        except ImportError as exc:
            raise RuntimeError("--ray needs the optional 'ray' extra: pip install 'pss-toolkit[ray]' "
                               f"({exc})") from exc
        self._ray = ray
        self._started = not ray.is_initialized()
        if self._started:
            kw: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
            if address == "local":
                ray.init(**kw)
            else:
                ray.init(address=address, **kw)
        self.name = f"ray ({address})"
        self.workers: int | None = None
        self._queue = Queue()
        self.queue: ProgressQueue = self._queue
        self._remote: dict[Callable[..., Any], Any] = {}

    def submit(self, fn: Callable[..., Any], *args: Any, affinity: str | None = None, cost: float = 1.0) -> Any:
        del affinity, cost  # Ray places tasks itself
        if fn not in self._remote:
            self._remote[fn] = self._ray.remote(fn)
        return self._remote[fn].remote(*args, self.queue)

    def wait_any(self, handles: Sequence[Any], timeout: float) -> list[Any]:
        done, _ = self._ray.wait(list(handles), num_returns=1, timeout=timeout)
        return list(done)

    def result(self, handle: Any) -> Any:
        return self._ray.get(handle)

    def close(self) -> None:
        self._queue.shutdown()
        if self._started:
            self._ray.shutdown()


def make_executor(jobs: int = 2, ray_address: str | None = None) -> StudyExecutor:
    return RayExecutor(ray_address) if ray_address else LocalExecutor(jobs)
