"""Jobs: long work (a program run over the captured flights) on one worker thread.

DuckDB allows one writer per file and a run writes the engine state and an output folder, so
jobs run one at a time, in the order they were submitted, on the server's own thread; reads
carry on beside them on their own cursors. A job reports ``done``/``total`` as it goes (each
report is published to the event hub), and can be cancelled: a queued job at once, a running
one at its next report, which raises :class:`~skyquery.server.errors.JobCancelledError`
inside the work so that it stops before writing anything.
"""

from __future__ import annotations

import itertools
import logging
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from skyquery.errors import NotFoundError, SkyQueryError
from skyquery.server.errors import ConflictError, JobCancelledError
from skyquery.server.events import EventHub

log = logging.getLogger("skyquery.server")

#: The states of a job; the last three are final.
STATES: tuple[str, ...] = ("queued", "running", "done", "failed", "cancelled")
FINAL: frozenset[str] = frozenset({"done", "failed", "cancelled"})

#: ``report(done, total)``: what work calls as it goes (it raises when cancelled).
Report = Callable[[int, int], None]
#: The work of a job: it gets the report callback and returns the job's result.
Work = Callable[[Report], dict[str, Any]]


@dataclass
class Job:
    """One job and its progress (``Job`` in ``docs/api.md``)."""

    id: str
    kind: str
    program: str | None
    work: Work = field(repr=False)
    state: str = "queued"
    done: int = 0
    total: int = 0
    created_t: float = field(default_factory=time.time)
    started_t: float | None = None
    finished_t: float | None = None
    error: str | None = None
    result: dict[str, Any] | None = None
    cancel_requested: bool = False
    #: What the job is doing now (a loop round's ``fly``, ``engine``, ...), or None.
    stage: str | None = None
    #: Whether its work runs elsewhere (:meth:`JobQueue.track`), not on the worker.
    external: bool = False

    def to_json(self) -> dict[str, Any]:
        """The job as the API shows it."""
        return {
            "id": self.id,
            "kind": self.kind,
            "program": self.program,
            "state": self.state,
            "done": self.done,
            "total": self.total,
            "progress": 1.0
            if self.state == "done"
            else (self.done / self.total if self.total else 0.0),
            "created_t": self.created_t,
            "started_t": self.started_t,
            "finished_t": self.finished_t,
            "error": self.error,
            "result": self.result,
            "stage": self.stage,
        }


class JobQueue:
    """Jobs in submission order, run one at a time on a worker thread.

    Examples
    --------
    >>> q = JobQueue(EventHub())
    >>> job = q.submit("run", "p", lambda report: {"n": 1})
    >>> q.wait(job.id, timeout_s=5).state
    'done'
    >>> q.close()
    """

    def __init__(self, hub: EventHub) -> None:
        self.hub = hub
        self._lock = threading.Lock()
        self._jobs: dict[str, Job] = {}
        self._queue: queue.Queue[Job | None] = queue.Queue()
        self._ids = itertools.count(1)
        self._thread: threading.Thread | None = None
        self._finished = threading.Condition(self._lock)

    def submit(self, kind: str, program: str | None, work: Work) -> Job:
        """Queue ``work``; returns its job (state ``queued``)."""
        with self._lock:
            job = Job(id=f"j{next(self._ids)}", kind=kind, program=program, work=work)
            self._jobs[job.id] = job
            if self._thread is None:
                self._thread = threading.Thread(target=self._run, name="skyquery-jobs", daemon=True)
                self._thread.start()
        self._queue.put(job)
        self.hub.publish_job(job.to_json())
        return job

    def track(self, kind: str, program: str | None) -> Job:
        """A job whose work runs on another thread (a round of the demo's loop): it is
        ``running`` at once; report with :meth:`progress` and end it with :meth:`finish`.
        It cannot be cancelled through the API (409)."""

        def elsewhere(report: Report) -> dict[str, Any]:  # never called: not queued
            raise ConflictError(f"expected the {kind} job to run elsewhere, got it queued")

        with self._lock:
            job = Job(id=f"j{next(self._ids)}", kind=kind, program=program, work=elsewhere,
                      state="running", started_t=time.time(), external=True)  # fmt: skip
            self._jobs[job.id] = job
        self.hub.publish_job(job.to_json())
        return job

    def progress(self, job: Job, done: int, total: int, stage: str | None = None) -> None:
        """Report a tracked job's progress (published to the hub)."""
        with self._lock:
            if job.state in FINAL:
                return
            job.done, job.total, job.stage = int(done), int(total), stage
        self.hub.publish_job(job.to_json())

    def finish(
        self, job: Job, result: dict[str, Any] | None = None, error: str | None = None
    ) -> None:
        """End a tracked job: ``done`` with ``result``, or ``failed`` with ``error``."""
        with self._lock:
            if job.state in FINAL:
                return
            job.result = result
            self._finish(job, "failed" if error is not None else "done", error=error)
        self.hub.publish_job(job.to_json())

    def get(self, job_id: str) -> Job:
        """The job ``job_id``; NotFoundError when there is none."""
        with self._lock:
            job = self._jobs.get(job_id)
        if job is None:
            raise NotFoundError(f"expected a job {job_id!r}, found none")
        return job

    def list(self) -> list[Job]:
        """Every job, newest first."""
        with self._lock:
            return sorted(self._jobs.values(), key=lambda j: int(j.id[1:]), reverse=True)

    def running(self) -> int:
        """How many jobs are queued or running."""
        with self._lock:
            return sum(j.state not in FINAL for j in self._jobs.values())

    def cancel(self, job_id: str) -> Job:
        """Cancel a queued job now, or a running one at its next report."""
        job = self.get(job_id)
        with self._lock:
            if job.state in FINAL:
                raise ConflictError(
                    f"expected a queued or running job to cancel, got job {job_id} {job.state}"
                )
            if job.external:
                raise ConflictError(
                    f"expected a job the server runs, got job {job_id}, a {job.kind} that runs "
                    "on its own (stop the demo with Ctrl-C to stop the loop)"
                )
            job.cancel_requested = True
            if job.state == "queued":
                self._finish(job, "cancelled", error="cancelled before it started")
        self.hub.publish_job(job.to_json())
        return job

    def wait(self, job_id: str, timeout_s: float = 60.0) -> Job:
        """Block until the job is final (or ``timeout_s`` passes); returns it."""
        job = self.get(job_id)
        deadline = time.monotonic() + timeout_s
        with self._finished:
            while job.state not in FINAL:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self._finished.wait(left)
        return job

    def close(self) -> None:
        """Stop the worker after the job it is running (queued jobs are cancelled)."""
        with self._lock:
            for job in self._jobs.values():
                if job.state == "queued":
                    self._finish(job, "cancelled", error="the server stopped")
            thread = self._thread
        self._queue.put(None)
        if thread is not None:
            thread.join(timeout=10.0)

    # ----- the worker ---------------------------------------------------------------
    def _finish(self, job: Job, state: str, error: str | None = None) -> None:  # under the lock
        job.state = state
        job.error = error
        job.finished_t = time.time()
        self._finished.notify_all()

    def _run(self) -> None:
        while True:
            job = self._queue.get()
            if job is None:
                return
            with self._lock:
                if job.state != "queued":
                    continue
                job.state = "running"
                job.started_t = time.time()
            self.hub.publish_job(job.to_json())
            self._execute(job)
            self.hub.publish_job(job.to_json())

    def _execute(self, job: Job) -> None:
        def report(done: int, total: int) -> None:
            with self._lock:
                job.done, job.total = int(done), int(total)
                cancelled = job.cancel_requested
            if cancelled:
                raise JobCancelledError(f"job {job.id} was cancelled")
            self.hub.publish_job(job.to_json())

        try:
            report(0, 0)
            result = job.work(report)
        except JobCancelledError:
            with self._lock:
                self._finish(job, "cancelled", error="cancelled while running; nothing written")
        except SkyQueryError as e:
            with self._lock:
                self._finish(job, "failed", error=str(e).splitlines()[0])
        except Exception as e:  # a bug in the work: the job fails, the server stays up
            log.exception("job %s failed", job.id)
            with self._lock:
                self._finish(
                    job, "failed", error=f"internal error ({type(e).__name__}): this is a bug"
                )
        else:
            with self._lock:
                job.result = result
                self._finish(job, "done")
