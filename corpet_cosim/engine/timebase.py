"""The exact integer time base of the kernel.

All instants are integer multiples of one tick (default 1 µs), so periodic sampling
instants ``phase + k * period`` never drift and simultaneous events compare equal.
Events at the same instant run in a fixed order of phases (see :class:`Phase`); within
a phase, in the order they were scheduled, which is fixed by the scenario.
"""

from __future__ import annotations

from collections.abc import Callable
from decimal import Decimal
from enum import IntEnum
from typing import Any

import simpy
from simpy.events import Event, EventPriority


class Phase(IntEnum):
    """Order of simultaneous events (SimPy priority; lower runs first)."""

    SAMPLE = 1  # sampling instants: the sender evaluates its trigger and transmits
    DELIVER = 2  # deliveries reach the receivers; the shared media decide (frame ends, arbitration)
    CPU = 3  # the computing nodes' wake-ups: their jobs' completions (docs/nodes.md)
    CONTROL = 4  # controllers read their plant output and compute U_i(t)
    PLANT = 5  # delayed inputs are released to the plant FMUs
    RECORD = 6  # signals are recorded


class TimeBase:
    """Conversion between seconds and integer ticks."""

    def __init__(self, tick: float = 1e-6) -> None:
        if not tick > 0:
            raise ValueError(f"tick must be positive, got {tick}")
        self.tick = float(tick)
        #: decimals of the tick (1e-6 → 6, 2.5e-6 → 7): a time on the base, to that many decimals
        self.decimals = len(format(Decimal(repr(self.tick)).normalize(), "f").partition(".")[2])

    def ticks(self, seconds: float) -> int:
        """The nearest tick count to ``seconds`` (callers validate exact multiples)."""
        return round(seconds / self.tick)

    def seconds(self, ticks: int) -> float:
        return ticks * self.tick

    def round(self, seconds: float) -> float:
        """``seconds`` to the tick's decimals, for display and reports: 31669 ticks of 1 ms
        are 31.669 s, not ``31669 * 0.001`` = 31.668999999999997."""
        return round(float(seconds), self.decimals)

    def instants(self, period: float, phase: float, stop: float) -> range:
        """Tick counts of ``phase + k * period`` in [0, stop)."""
        p = self.ticks(period)
        return range(self.ticks(phase), self.ticks(stop), p)


#: each phase's SimPy priority (a plain int: the heap compares it at every event)
_PRIORITY = {phase: EventPriority(int(phase)) for phase in Phase}


class PhasedTimeout(Event):
    """A timeout that fires in a given phase (SimPy priority) of its instant."""

    def __init__(self, env: simpy.Environment, delay: int, phase: Phase) -> None:
        self.env = env
        self.callbacks: list[Any] = []
        self._value = None
        self._ok = True
        env.schedule(self, _PRIORITY[phase], delay)


class Scheduler:
    """Phased events on one SimPy environment, counted (for the progress display)."""

    def __init__(self, env: simpy.Environment, tb: TimeBase, stop_ticks: int) -> None:
        self.env = env
        self.tb = tb
        self.stop_ticks = stop_ticks
        self.count = 0

    def at(self, tick: int, phase: Phase) -> PhasedTimeout:
        self.count += 1
        return PhasedTimeout(self.env, tick - int(self.env.now), phase)

    def call_at(self, tick: int, phase: Phase, callback: Callable[[], None]) -> None:
        """Run ``callback`` at ``tick`` in ``phase``, unless that is at or after the stop."""
        if tick < self.stop_ticks:
            self.at(tick, phase).callbacks.append(lambda _event: callback())

    def deliver_at(self, tick: int, callback: Callable[[], None]) -> None:
        self.call_at(tick, Phase.DELIVER, callback)

    def ticks(self, seconds: float) -> int:
        return self.tb.ticks(seconds)
