"""A computing node on the engine's event queue: its CPU (``nodes/cpu.py``), its periodic
tasks' releases, its jobs' completions, and its block of ``report.json`` (docs/nodes.md).

Every CPU wake-up is an event of the CPU phase of its tick (``engine/timebase.py``): after
the sampling instants of that tick (a sensor samples and its rule decides in the SAMPLE
phase) and after the DELIVER phase (deliveries, and the shared medium's frame ends and
arbitration: a job's actuator message never races the bus's decision at that tick), before
the CONTROL, PLANT and RECORD phases. A delivered sample releases its controller's job at
once, in the delivery's own callback. Within a tick the CPU's events run in the order they
were scheduled; the CPU itself completes a job at its exact tick whichever event of that
tick comes first, so the schedule does not depend on that order (docs/nodes.md).

Periodic releases are at ``phase + k·period`` on the node's clock (``network.clocks.NODE``,
``network/clock.py``: the true tick nearest to each local instant), or on true time.
Execution times and deadlines are true-time durations from the release. Only what
something outside the CPU waits for is an event (a job with an output completing, and
while one is unfinished the next release or deadline before it); the other releases and
``abort`` deadlines are applied, in tick order and each at its own tick, when the CPU is
next looked at (:meth:`NodeRuntime._catch_up`).

Execution times are drawn per job from one numpy stream per task, seeded by
``[network.seed, 27, *utf8("NODE/TASK")]``: a task's draws depend on nothing but the seed
and its own name, so adding a task does not change another's draws. A drawn time is rounded
to the nearest tick, at least one.
"""

from __future__ import annotations

import heapq
from collections.abc import Callable, Iterator
from functools import partial
from typing import Any

import numpy as np

from corpet_cosim.engine.timebase import Phase, Scheduler
from corpet_cosim.network.clock import LocalClock
from corpet_cosim.nodes.cpu import Cpu, Job, Task
from corpet_cosim.scenario.nodes import NodeConfig, NormalTime, TaskConfig, UniformTime

#: Tag in the execution-time streams' seeds (no other stream of the engine starts [seed, 27])
STREAM_TAG = 27


def task_stream(seed: int, node: str, task: str) -> np.random.Generator:
    """The random stream of one task's execution times."""
    return np.random.default_rng([seed, STREAM_TAG, *f"{node}/{task}".encode()])


#: draws taken from a task's stream at once (the same values as one at a time: numpy's
#: generators consume their stream in order either way, tests/test_nodes.py)
BATCH = 256


class _Draws:
    """A task's execution times in ticks, drawn ``BATCH`` at a time."""

    def __init__(self, draw: Callable[[int], Any], tick: float) -> None:
        self._draw = draw
        self._tick = tick
        self._buffer: list[int] = []
        self._next = 0

    def __call__(self) -> int:
        if self._next == len(self._buffer):
            values = np.rint(np.asarray(self._draw(BATCH)) / self._tick)
            self._buffer = np.maximum(values, 1).astype(np.int64).tolist()
            self._next = 0
        self._next += 1
        return self._buffer[self._next - 1]


def execution_sampler(spec: Any, tick: float, rng: np.random.Generator | None) -> Callable[[], int]:
    """A callable giving the next job's execution time in ticks (≥ 1)."""

    def ticks(seconds: float) -> int:
        return max(1, round(seconds / tick))

    if isinstance(spec, UniformTime):
        a, b = spec.uniform
        assert rng is not None
        if a == b:
            return partial(int, ticks(a))
        return _Draws(lambda n: rng.uniform(a, b, size=n), tick)
    if isinstance(spec, NormalTime):
        p = spec.normal
        assert rng is not None
        if p.std == 0.0:
            return partial(int, ticks(min(max(p.mean, p.min), p.max)))
        return _Draws(lambda n: np.clip(rng.normal(p.mean, p.std, size=n), p.min, p.max), tick)
    return partial(int, ticks(float(spec)))


class NodeRuntime:
    """One node: its CPU, its periodic tasks on the scheduler, and the loops' jobs."""

    def __init__(
        self,
        name: str,
        cfg: NodeConfig,
        schedule: Scheduler,
        *,
        seed: int,
        clock: LocalClock | None = None,
        window: tuple[int, int] | None = None,
    ) -> None:
        self.name = name
        self.cfg = cfg
        self.schedule = schedule
        self.seed = seed
        self.clock = clock
        self.cpu = Cpu(name, cfg.scheduler, window)
        self._armed: int | None = None
        #: the periodic tasks' next releases: (tick, task order, task, its later instants)
        self._due: list[tuple[int, int, Task, Iterator[int]]] = []
        #: the deadlines of unfinished jobs of ``overrun: abort`` tasks (the CPU's list)
        self._deadlines = self.cpu.deadlines
        #: the node's interfering messages on the shared medium (``nodes/traffic.py``)
        self.traffic: Any = None
        self.periodic: list[tuple[Task, TaskConfig]] = []
        for tname, tcfg in cfg.tasks.items():
            deadline = tcfg.deadline if tcfg.deadline is not None else tcfg.period
            task = self.add_task(
                tname, tcfg.execution_time, tcfg.priority or 0, deadline, tcfg.overrun, tcfg.overlap
            )
            self.periodic.append((task, tcfg))

    def add_task(
        self,
        name: str,
        execution: Any,
        priority: int,
        deadline: float,
        overrun: str = "continue",
        overlap: str = "queue",
    ) -> Task:
        """A task on this CPU (a periodic one, or a loop's controller released by its samples)."""
        tb = self.schedule.tb
        rng = None if isinstance(execution, float | int) else task_stream(self.seed, self.name, name)
        task = Task(
            name,
            len(self.cpu.tasks),
            priority,
            tb.ticks(deadline),
            execution_sampler(execution, tb.tick, rng),
            overrun,
            overlap,
        )
        return self.cpu.add_task(task)

    def start(self) -> None:
        """Queue every periodic task's first release (applied when the CPU is next looked
        at: :meth:`_catch_up`) and start the traffic."""
        tb = self.schedule.tb
        stop = self.schedule.stop_ticks
        if self.traffic is not None:
            self.traffic.start()
        for k, (task, tcfg) in enumerate(self.periodic):
            period, phase = tb.ticks(tcfg.period), tb.ticks(tcfg.phase)
            if self.clock is None:
                instants: Iterator[int] = iter(range(phase, stop, period))
            else:
                instants = (t for t, _ in self.clock.instants(period, phase, stop))
            tick = next(instants, None)
            if tick is not None:
                heapq.heappush(self._due, (tick, k, task, instants))

    def _catch_up(self, now: int) -> None:
        """Apply the periodic releases and the ``abort`` deadlines due at ticks ≤ ``now``, in
        tick order (each advances the CPU to its tick first, so the schedule is exact; at one
        tick, a deadline before a release). They need no event of their own: nothing outside
        the CPU waits for them, and everything that looks at the CPU — a loop's release, a
        wake-up, the report — catches up first."""
        due, deadlines = self._due, self._deadlines
        while True:
            if deadlines:
                tick = deadlines[0][0]
                if tick <= now and (not due or tick <= due[0][0]):
                    job = heapq.heappop(deadlines)[2]
                    self.cpu.abort(job, tick)  # overrun: abort, at the job's deadline
                    continue
            if not due or due[0][0] > now:
                return
            tick, k, task, instants = heapq.heappop(due)
            self.cpu.release(task, tick)
            nxt = next(instants, None)
            if nxt is not None:
                heapq.heappush(due, (nxt, k, task, instants))

    def controller(self, loop: str, ctrl: Any, sensor_period: float) -> NodeRelease:
        """The task ``LOOP.controller`` of a loop's controller on this CPU (after the node's
        own tasks, in loop order) and the releaser the loop calls at each delivered sample."""
        deadline = ctrl.deadline if ctrl.deadline is not None else sensor_period
        task = self.add_task(
            f"{loop}.controller",
            ctrl.execution_time,
            ctrl.priority or 0,
            deadline,
            ctrl.overrun,
            ctrl.overlap,
        )
        return NodeRelease(self, task)

    # ------------------------------------------------------------------ jobs
    def release(
        self,
        task: Task,
        tick: int,
        on_complete: Callable[[Job, int], None] | None = None,
        payload: Any = None,
    ) -> Job | None:
        """Release a job of ``task`` now (``tick`` is the current instant); ``on_complete(job,
        tick)`` is called at its completion tick (the CPU phase, docs/nodes.md). None: skipped."""
        if self._due or self._deadlines:
            self._catch_up(tick)
        job = self.cpu.release(task, tick, on_complete, payload)
        self._arm()
        return job

    def _arm(self) -> None:
        """Schedule a wake-up at the next completion someone waits for (a job with an
        ``on_complete``: :meth:`Cpu.next_callback`), or at the next periodic release before
        it (which may preempt that job); a stale wake-up, after a preemption, only accounts
        the CPU to its tick. Without such a job there is no wake-up at all."""
        tick = self.cpu.next_callback()
        if tick is None:
            return
        if self._due and self._due[0][0] < tick:
            tick = self._due[0][0]
        if self._deadlines and self._deadlines[0][0] < tick:
            tick = self._deadlines[0][0]
        if tick != self._armed and tick < self.schedule.stop_ticks:
            self._armed = tick
            self.schedule.at(tick, Phase.CPU).callbacks.append(self._wake)

    def _wake(self, event: Any) -> None:
        tick = int(event.env.now)
        if self._due or self._deadlines:
            self._catch_up(tick)
        self.cpu.advance(tick)
        self._arm()

    def settle(self, end: int) -> None:
        """Bring the CPU to the end of the span [0, end) for a report."""
        self._catch_up(end - 1)
        self.cpu.settle_to(end)

    # ---------------------------------------------------------------- report
    def report(self, span: int, tick: float) -> dict[str, Any]:
        """``nodes.NAME`` of report.json over [0, span) (ticks)."""
        cpu = self.cpu
        self.settle(span)
        tasks: dict[str, Any] = {}
        for task in cpu.tasks:
            r = np.asarray(task.responses, dtype=float) * tick
            tasks[task.name] = {
                "jobs": task.jobs,
                "completed": task.completed,
                "response_time": None
                if r.size == 0
                else {
                    "mean": float(r.mean()),
                    "p99": float(np.quantile(r, 0.99)),
                    "max": float(r.max()),
                },
                "deadline_misses": task.misses + cpu.late_unfinished(task, span),
                "skipped": task.skipped,
                "queued": task.queued,
                "aborted": task.aborted,
                "preemptions": task.preemptions,
            }
        out = {
            "scheduler": cpu.scheduler,
            "utilization": cpu.busy_until(span) / max(span, 1),
            "clock": self.clock is not None,
            "tasks": tasks,
        }
        if self.traffic is not None:
            out["traffic"] = self.traffic.report()
        return out


class NodeRelease:
    """A loop's controller as a task on a node (the loop's ``releaser``, ``engine/loops.py``):
    each delivered sample releases a job; when the job completes, the law computes u from
    that sample and the loop actuates it (sends it to the actuator, or applies it), in the
    CPU phase of the completion tick. A skipped or aborted job gives no output: the
    plant holds its input."""

    def __init__(self, node: NodeRuntime, task: Task) -> None:
        self.node = node
        self.task = task

    def release(self, loop: Any, sample: Any, tick: int) -> None:
        self.node.release(self.task, tick, self._complete, (loop, sample))

    @staticmethod
    def _complete(job: Job, tick: int) -> None:
        loop, sample = job.payload
        loop.actuate(loop.compute(sample), sample.tau, tick)
