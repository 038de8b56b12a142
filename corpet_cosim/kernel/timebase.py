"""The exact integer time base of the kernel.

All instants are integer multiples of one tick (default 1 µs), so periodic sampling
instants ``phase + k * period`` never drift and simultaneous events compare equal.
Events at the same instant run in a fixed order of phases (see :class:`Phase`); within
a phase, in the order they were scheduled, which is fixed by the scenario.
"""

from __future__ import annotations

from enum import IntEnum


class Phase(IntEnum):
    """Order of simultaneous events (SimPy priority; lower runs first)."""

    SAMPLE = 1  # sampling instants: the sender evaluates its trigger and transmits
    DELIVER = 2  # zero-latency deliveries reach the receivers
    CONTROL = 3  # controllers read their plant output and compute U_i(t)
    PLANT = 4  # delayed inputs are released to the plant FMUs
    RECORD = 5  # signals are recorded


class TimeBase:
    """Conversion between seconds and integer ticks."""

    def __init__(self, tick: float = 1e-6) -> None:
        if not tick > 0:
            raise ValueError(f"tick must be positive, got {tick}")
        self.tick = float(tick)

    def ticks(self, seconds: float) -> int:
        """The nearest tick count to ``seconds`` (callers validate exact multiples)."""
        return round(seconds / self.tick)

    def seconds(self, ticks: int) -> float:
        return ticks * self.tick

    def instants(self, period: float, phase: float, stop: float) -> range:
        """Tick counts of ``phase + k * period`` in [0, stop)."""
        p = self.ticks(period)
        return range(self.ticks(phase), self.ticks(stop), p)
