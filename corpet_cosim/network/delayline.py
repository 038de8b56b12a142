"""The actuator channel: U_i(t) computed by the controller reaches the plant D_i later."""

from __future__ import annotations

from collections import deque


class DelayLine:
    """A FIFO of (release tick, value); values come out exactly ``delay`` ticks later.

    Before anything is released the plant sees ``initial`` (the paper's U(t) = 0, t < 0).
    """

    def __init__(self, delay_ticks: int, initial: float = 0.0) -> None:
        if delay_ticks < 0:
            raise ValueError("the delay must be non-negative")
        self.delay_ticks = delay_ticks
        self.current = initial
        self._queue: deque[tuple[int, float]] = deque()

    def push(self, now: int, value: float) -> int:
        """Queue a value computed at tick ``now``; return its release tick."""
        release = now + self.delay_ticks
        self._queue.append((release, value))
        return release

    def release(self, now: int) -> float:
        """Apply every value due at or before ``now``; return the value in force."""
        q = self._queue
        while q and q[0][0] <= now:
            self.current = q.popleft()[1]
        return self.current
