"""One executor interface for the study's units (configuration x round): local processes by
default, a thread for ``--jobs 1``, or a Ray cluster (``--ray ADDRESS``, the optional ``ray``
extra, imported only then).

An executor runs ``fn(*args, progress_queue)`` somewhere and hands back results as they
finish; workers report progress by putting ``(unit_id, event, value)`` on the queue, which the
driver drains to update its progress bars.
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

    def submit(self, fn: Callable[..., Any], *args: Any) -> Any:
        """Start ``fn(*args, self.queue)``; returns a handle."""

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
        self._pool: Executor
        if jobs == 1:
            self.name = "local (1 thread)"
            self._pool = ThreadPoolExecutor(max_workers=1)
            self.queue: ProgressQueue = queue_mod.Queue()
        else:
            self.name = f"local ({jobs} processes)"
            self._manager = mp.Manager()
            self.queue = self._manager.Queue()
            self._pool = ProcessPoolExecutor(max_workers=jobs)

    def submit(self, fn: Callable[..., Any], *args: Any) -> Future[Any]:
        return self._pool.submit(fn, *args, self.queue)

    def wait_any(self, handles: Sequence[Future[Any]], timeout: float) -> list[Future[Any]]:
        done, _ = wait(handles, timeout=timeout, return_when=FIRST_COMPLETED)
        return list(done)

    def result(self, handle: Future[Any]) -> Any:
        return handle.result()

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)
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

    def submit(self, fn: Callable[..., Any], *args: Any) -> Any:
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
