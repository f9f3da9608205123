"""Where ``skyquery process`` runs its flights' heavy work: in process, in a process pool,
or on a Ray cluster.

An executor runs module-level functions on picklable arguments (a flight's alignment, one
model's detection of a flight) and hands back futures; the caller alone writes the store,
so that the store keeps one writer whatever runs the work. All three give the same
results: the work is deterministic, and the caller writes in flight order.

Ray is imported here and nowhere else (DESIGN.md). ``ray="auto"`` starts a local Ray with
``workers`` CPUs; any other string is the address of a running cluster
(``ray://head:10001`` or ``head:6379``), which then also needs the flights' folders and
the models on a disk every node sees.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from skyquery.errors import ParamError, SkyQueryError

#: The executor kinds of :func:`make_executor`.
EXECUTORS = ("inprocess", "processes", "ray")


class RayError(SkyQueryError, RuntimeError):
    """Ray could not be started or reached."""


class Future(Protocol):
    """What :meth:`Executor.submit` returns."""

    def result(self) -> Any:
        """The function's return value (or its exception, raised)."""
        ...


class Executor(Protocol):
    """Runs functions and returns futures; closed by :meth:`close`."""

    name: str

    def submit(self, fn: Callable[..., Any], *args: Any) -> Future:
        """Run ``fn(*args)`` (now or later) and return its future."""
        ...

    def close(self) -> None:
        """Release the workers."""
        ...


@dataclass
class _Done:
    """A future already resolved (the in-process executor's)."""

    value: Any = None
    error: BaseException | None = None

    def result(self) -> Any:
        if self.error is not None:
            raise self.error
        return self.value


class InProcess:
    """Runs each function at once, in this process (the default: no start-up cost)."""

    name = "inprocess"

    def submit(self, fn: Callable[..., Any], *args: Any) -> Future:
        try:
            return _Done(fn(*args))
        except Exception as e:  # handed back, as a pool's future would
            return _Done(error=e)

    def close(self) -> None:
        return None


class ProcessPool:
    """A pool of ``workers`` processes (spawned, so that no thread state is forked)."""

    name = "processes"

    def __init__(self, workers: int) -> None:
        self._pool = cf.ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"))

    def submit(self, fn: Callable[..., Any], *args: Any) -> Future:
        return self._pool.submit(fn, *args)

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


class _RayFuture:
    def __init__(self, ray: Any, ref: Any) -> None:
        self._ray = ray
        self._ref = ref

    def result(self) -> Any:
        try:
            return self._ray.get(self._ref)
        except self._ray.exceptions.RayTaskError as e:
            # The task's own exception, as the other executors raise it.
            raise e.as_instanceof_cause() from None


class RayExecutor:
    """Tasks on a Ray cluster: a local one (``address="auto"``) or a running one."""

    name = "ray"

    def __init__(self, address: str, workers: int) -> None:
        try:
            import ray
        except ImportError:  # pragma: no cover - ray is in the dev extra
            raise RayError(
                "expected Ray installed for --ray (pip install 'skyquery[ray]'), found none"
            ) from None
        self._ray = ray
        self._own = not ray.is_initialized()
        if self._own:
            try:
                if address == "auto":
                    ray.init(
                        num_cpus=workers, include_dashboard=False, log_to_driver=False,
                        configure_logging=False,
                    )  # fmt: skip
                else:
                    ray.init(address=address, log_to_driver=False, configure_logging=False)
            except Exception as e:  # ConnectionError, RuntimeError, ... by Ray version
                first = (str(e).strip().splitlines() or [type(e).__name__])[0]
                raise RayError(f"expected a Ray cluster at {address!r}, got: {first}") from None
        self._remote: dict[Callable[..., Any], Any] = {}

    def submit(self, fn: Callable[..., Any], *args: Any) -> Future:
        task = self._remote.get(fn)
        if task is None:
            task = self._remote[fn] = self._ray.remote(num_cpus=1)(fn)
        return _RayFuture(self._ray, task.remote(*args))

    def close(self) -> None:
        if self._own:
            self._ray.shutdown()


def make_executor(kind: str = "inprocess", *, workers: int = 0, ray: str = "auto") -> Executor:
    """An executor of ``kind`` (:data:`EXECUTORS`) with ``workers`` workers (0: the usable
    CPU count)."""
    if kind not in EXECUTORS:
        raise ParamError(f"expected an executor in {', '.join(EXECUTORS)}, got {kind!r}")
    if not isinstance(workers, int) or workers < 0:
        raise ParamError(f"expected workers >= 0 (0: one per CPU), got {workers!r}")
    n = workers or len(os.sched_getaffinity(0))
    if kind == "processes":
        return ProcessPool(n)
    if kind == "ray":
        return RayExecutor(ray, n)
    return InProcess()
