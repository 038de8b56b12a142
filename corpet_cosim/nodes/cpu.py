"""One CPU and its preemptive scheduler: the pure scheduling core of a computing node
(``nodes``, docs/nodes.md). No SimPy here: the node's process (``nodes/process.py``) tells
the CPU what happens when (:meth:`Cpu.release`, :meth:`Cpu.advance`, :meth:`Cpu.abort`) and
asks it when the next job with an output would complete (:meth:`Cpu.next_callback`).

Schedulers (one CPU, preemptive, no context-switch cost):

* ``fixed_priority``: the ready job of the lowest priority number runs;
* ``edf``: the ready job of the earliest absolute deadline runs (Liu and Layland 1973).

Ties are broken by a fixed order, so a run is deterministic: fixed priority orders jobs by
(priority, release tick, task index, job number), EDF by (absolute deadline, release tick,
task index, job number); the task index is the task's place on its node (the scenario's
order; a loop's controller task after the node's own tasks). A job that is released with a
key equal to the running job's does not preempt it: the running one was released first.

Jobs of one task run in release order: a release that finds the previous job of its task
unfinished is *queued* behind it (``overlap: queue``, the default, as TrueTime queues the
jobs of a periodic task; counted in ``queued``) or dropped (``overlap: skip``: no job is
made, counted in ``skipped``). A job still unfinished at its absolute deadline is a deadline
miss; ``overrun: continue`` (default) lets it run on, ``overrun: abort`` removes it at its
deadline (counted in ``aborted``; its ``on_complete`` is never called).

Time is integer ticks; execution times are whole ticks (at least one), so every response
time is exact.
"""

from __future__ import annotations

import heapq
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

FIXED_PRIORITY = "fixed_priority"
EDF = "edf"
SCHEDULERS = (FIXED_PRIORITY, EDF)
CONTINUE = "continue"
ABORT = "abort"
QUEUE = "queue"
SKIP = "skip"


@dataclass(eq=False)
class Task:
    """A task on a CPU: its parameters (ticks) and what its jobs did."""

    name: str
    index: int
    priority: int
    deadline: int  # relative deadline (ticks)
    execution: Callable[[], int]  # the next job's execution time (ticks ≥ 1)
    overrun: str = CONTINUE
    overlap: str = QUEUE
    jobs: int = 0  # jobs released (made)
    completed: int = 0
    misses: int = 0  # finished after, or aborted at, the deadline
    skipped: int = 0
    queued: int = 0
    aborted: int = 0
    preemptions: int = 0
    responses: list[int] = field(default_factory=list)  # ticks, completed jobs in order
    pending: deque[Job] = field(default_factory=deque)  # released, unfinished, in release order


@dataclass(eq=False, slots=True)
class Job:
    """One release of a task."""

    task: Task
    release: int
    deadline: int  # absolute (ticks)
    remaining: int  # execution time still to run (ticks)
    seq: int
    key: tuple[int, int, int, int]
    on_complete: Callable[[Job, int], None] | None = None
    payload: Any = None
    done: bool = False
    finish: int = -1  # the completion tick


class Cpu:
    """One CPU with its ready jobs; ``trace`` keeps the schedule in a window (ticks)."""

    def __init__(self, name: str, scheduler: str, window: tuple[int, int] | None = None) -> None:
        if scheduler not in SCHEDULERS:
            raise ValueError(f"unknown scheduler {scheduler!r}")
        self.name = name
        self.scheduler = scheduler
        self.tasks: list[Task] = []
        self._ready: list[tuple[tuple[int, int, int, int], Job]] = []
        self.running: Job | None = None
        self.last = 0  # the CPU is accounted up to this tick
        self.busy = 0  # ticks spent running jobs
        self._seq = 0
        self._done: list[Job] = []  # completed in the current operation, callbacks pending
        #: (start, end, task name) of every stretch a job ran, where it meets ``window``
        self.trace: list[tuple[int, int, str]] = []
        #: (tick, task name) of every release in ``window``
        self.releases: list[tuple[int, str]] = []
        self._window = window
        #: whether a release or a stretch may still meet ``window`` (off once time passes it)
        self._tracing = window is not None
        self._edf = scheduler == EDF
        self._since = 0  # the running job runs since this tick
        self._callbacks = 0  # unfinished jobs with an on_complete
        #: (deadline, job number, job) of the released jobs of ``overrun: abort`` tasks: the
        #: node applies :meth:`abort` at each (``nodes/process.py``)
        self.deadlines: list[tuple[int, int, Job]] = []

    def add_task(self, task: Task) -> Task:
        self.tasks.append(task)
        return task

    # ------------------------------------------------------------------ the core
    # Invariant between operations: the running job is the ready job of the smallest key
    # (the top of ``_ready`` once the jobs marked done by an ``abort`` are popped), or None
    # when no job is ready. So a release changes the running job only if it is pushed with
    # a smaller key, an abort only if it removes the running job or makes a task's next job
    # ready, and a completion always (the completed job is the top).

    def release(
        self,
        task: Task,
        now: int,
        on_complete: Callable[[Job, int], None] | None = None,
        payload: Any = None,
    ) -> Job | None:
        """A job of ``task`` is released at ``now``; returns it (None: skipped)."""
        self._advance(now)
        if self._tracing:
            w = self._window
            assert w is not None
            if w[0] <= now < w[1]:
                self.releases.append((now, task.name))
        if task.pending and task.overlap == SKIP:
            task.skipped += 1
            self._run_callbacks()
            return None
        c = task.execution()
        seq = self._seq = self._seq + 1
        deadline = now + task.deadline
        key = (deadline if self._edf else task.priority, now, task.index, seq)
        job = Job(task, now, deadline, c, seq, key, on_complete, payload)
        task.jobs += 1
        if on_complete is not None:
            self._callbacks += 1
        if task.overrun == ABORT:
            heapq.heappush(self.deadlines, (deadline, seq, job))
        pending = task.pending
        pending.append(job)
        if len(pending) == 1:
            heapq.heappush(self._ready, (key, job))
            running = self.running
            if running is None or key < running.key:
                self._switch(job, now)
        else:
            task.queued += 1
        self._run_callbacks()
        return job

    def advance(self, now: int) -> None:
        """Account the CPU up to ``now``, completing the jobs that finish by then."""
        self._advance(now)
        self._run_callbacks()

    def abort(self, job: Job, now: int) -> None:
        """``job``'s deadline at ``now`` (``overrun: abort``): if it is still unfinished it
        misses and is removed."""
        self._advance(now)
        if not job.done:
            job.done = True
            task = job.task
            task.misses += 1
            task.aborted += 1
            if job.on_complete is not None:
                self._callbacks -= 1
            head = task.pending[0] is job
            task.pending.remove(job)
            if head and task.pending:
                nxt = task.pending[0]
                heapq.heappush(self._ready, (nxt.key, nxt))
            self._dispatch(now)
        self._run_callbacks()

    def next_callback(self) -> int | None:
        """The tick at which the first job with an ``on_complete`` completes if nothing else
        is released (None: no such job). The jobs without one complete without a wake-up of
        their own: the CPU finishes them at their exact ticks whenever it is next advanced,
        so only what someone waits for needs an event. The dispatch order is the keys'
        (unique), a queued job of a task entering when the job before it completes."""
        if self._callbacks == 0:
            return None
        running = self.running
        if running is not None and running.on_complete is not None:
            return self.last + running.remaining  # the common case: the awaited job runs
        ready = [entry for entry in self._ready if not entry[1].done]
        heapq.heapify(ready)
        nxt: dict[int, int] = {}  # task index → place of its next pending job
        t = self.last
        while ready:
            _, job = heapq.heappop(ready)
            t += job.remaining
            if job.on_complete is not None:
                return t
            task = job.task
            k = nxt.get(task.index, 1)
            if k < len(task.pending):
                heapq.heappush(ready, (task.pending[k].key, task.pending[k]))
                nxt[task.index] = k + 1
        return None

    def _advance(self, now: int) -> None:
        """Run the CPU from ``last`` to ``now``: the running job progresses; each job that
        completes on the way is finished at its exact tick and the next one dispatched."""
        job = self.running
        while job is not None:
            run = now - self.last
            if run < job.remaining:  # it runs on past ``now`` (or ``now`` is not later)
                if run > 0:
                    job.remaining -= run
                    self.busy += run
                    self.last = now
                return
            tick = self.last = self.last + job.remaining
            self.busy += job.remaining
            job.remaining = 0
            job = self._finish(job, tick)
        self.last = max(self.last, now)

    def _finish(self, job: Job, tick: int) -> Job | None:
        """``job`` (the running one, the top of ``_ready``) completes at ``tick``; the job
        dispatched next is returned."""
        job.done = True
        job.finish = tick
        task = job.task
        task.completed += 1
        task.responses.append(tick - job.release)
        if tick > job.deadline:
            task.misses += 1
        pending = task.pending
        pending.popleft()
        ready = self._ready
        if pending:  # the task's next job (a larger key: the top stays ``job`` until popped)
            nxt = pending[0]
            heapq.heapreplace(ready, (nxt.key, nxt))
        else:
            heapq.heappop(ready)
        if job.on_complete is not None:
            self._callbacks -= 1
            self._done.append(job)
        self._dispatch(tick)
        return self.running

    def _dispatch(self, now: int) -> None:
        """The ready job of the smallest key runs (the running one keeps the CPU on a tie)."""
        ready = self._ready
        while ready and ready[0][1].done:
            heapq.heappop(ready)
        nxt = ready[0][1] if ready else None
        if nxt is not self.running:
            self._switch(nxt, now)

    def _switch(self, nxt: Job | None, now: int) -> None:
        """``nxt`` takes the CPU at ``now`` (a running job not done is preempted)."""
        current = self.running
        if current is not None:
            if not current.done:
                current.task.preemptions += 1
            if self._tracing:
                self._segment(self._since, now, current.task.name)
        self.running = nxt
        self._since = now

    def _run_callbacks(self) -> None:
        """Call the completed jobs' callbacks (the CPU is consistent by then, so a callback
        may release another job)."""
        while self._done:
            done, self._done = self._done, []
            for job in done:
                assert job.on_complete is not None
                job.on_complete(job, job.finish)

    def _segment(self, start: int, end: int, name: str) -> None:
        w = self._window
        assert w is not None
        if start >= w[1]:  # time only moves on: nothing later meets the window
            self._tracing = False
        elif end > start and end > w[0]:
            self.trace.append((max(start, w[0]), min(end, w[1]), name))

    # ------------------------------------------------------------------ the report
    def settle_to(self, end: int) -> None:
        """Account the CPU for a report on [0, end): the jobs that complete before ``end``
        are finished (one completing at ``end`` is outside the span), but no callback runs:
        every job with one that completes before ``end`` had its own event."""
        if end - 1 > self.last:
            self._advance(end - 1)  # (it dispatches at every completion)
            self._done.clear()

    def busy_until(self, end: int) -> int:
        """Ticks run in [0, end) (after :meth:`settle_to` ``end``)."""
        job = self.running
        extra = 0 if job is None else max(0, min(end - self.last, job.remaining))
        return self.busy + extra

    def late_unfinished(self, task: Task, end: int) -> int:
        """Jobs of ``task`` still unfinished at ``end`` whose deadline is before it (misses
        not yet counted: ``overrun: continue`` counts a miss when the job completes)."""
        return sum(1 for job in task.pending if job.deadline < end and not job.done)

    def schedule(self, end: int) -> list[tuple[int, int, str]]:
        """The trace with the running stretch closed at ``end``."""
        out = list(self.trace)
        job = self.running
        w = self._window
        if job is not None and w is not None:
            stop = min(end, self.last + job.remaining)
            start = self._since
            if stop > start and start < w[1] and stop > w[0]:
                out.append((max(start, w[0]), min(stop, w[1]), job.task.name))
        return out
