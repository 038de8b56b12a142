"""Regulation and observer metrics, accumulated at every control instant.

Every metric is taken at the control instants (every ``control_period``), never at the
recorded rows, so a report does not depend on ``record_interval``. "Tail" means
t ≥ stop/2; a tail metric is ``None`` until the run has taken a sample in the tail window.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: |e_i| band for the settling time in the report.
SETTLE_BAND = 0.02


@dataclass
class Metrics:
    """Accumulators of one follower."""

    tail_start: float
    max_abs_error: float = 0.0
    tail_max_abs_error: float | None = None
    iae: float = 0.0
    ise: float = 0.0
    last_error: float = math.nan
    settle_candidate: float | None = 0.0
    observer_tail_v: float | None = None
    observer_tail_S: float | None = None
    samples: int = 0
    tail_samples: int = 0

    def add(self, t: float, error: float, dt: float) -> None:
        """One control instant's regulation error e_i = y_i − y0 (finite: outputs are checked)."""
        a = abs(error)
        self.max_abs_error = max(self.max_abs_error, a)
        if t >= self.tail_start:
            self.tail_samples += 1
            if self.tail_max_abs_error is None or a > self.tail_max_abs_error:
                self.tail_max_abs_error = a
        self.iae += a * dt
        self.ise += a * a * dt
        if a > SETTLE_BAND:
            self.settle_candidate = None
        elif self.settle_candidate is None:
            self.settle_candidate = t
        self.last_error = error
        self.samples += 1

    def add_observer(self, err_v: float, err_S: float) -> None:
        """The observer errors ‖v̂_i − v‖, ‖Ŝ_i − S‖ at a control instant in the tail."""
        if self.observer_tail_v is None or err_v > self.observer_tail_v:
            self.observer_tail_v = err_v
        if self.observer_tail_S is None or err_S > self.observer_tail_S:
            self.observer_tail_S = err_S


#: the accumulators of :class:`Metrics` in the order of :class:`ArrayMetrics`'s array
FIELDS = (
    "max_abs_error",
    "tail_max_abs_error",
    "iae",
    "ise",
    "last_error",
    "settle_candidate",
    "observer_tail_v",
    "observer_tail_S",
    "samples",
    "tail_samples",
)
_COUNTS = frozenset({"samples", "tail_samples"})


def _field(k: int, name: str) -> property:
    if name in _COUNTS:

        def get_count(self: ArrayMetrics) -> int:
            return int(self.values[k])

        def set_count(self: ArrayMetrics, value: int) -> None:
            self.values[k] = value

        return property(get_count, set_count)

    def get(self: ArrayMetrics) -> float | None:
        value = float(self.values[k])
        return None if math.isnan(value) else value

    def put(self: ArrayMetrics, value: float | None) -> None:
        self.values[k] = math.nan if value is None else value

    return property(get, put)


class ArrayMetrics(Metrics):
    """:class:`Metrics` kept in one float array, ``values`` (NaN for ``None``, in the order
    of :data:`FIELDS`), which compiled control (``engine/compiled_control.py``) updates in
    place; reads and :meth:`add` are those of :class:`Metrics`."""

    def __init__(self, tail_start: float) -> None:  # not the dataclass's __init__
        self.tail_start = tail_start
        self.values = np.zeros(len(FIELDS))
        self._copy(Metrics(tail_start))

    @classmethod
    def of(cls, metrics: Metrics) -> ArrayMetrics:
        """The same accumulators, kept in an array."""
        out = cls(metrics.tail_start)
        out._copy(metrics)
        return out

    def _copy(self, metrics: Metrics) -> None:
        for name in FIELDS:
            setattr(self, name, getattr(metrics, name))


for _k, _name in enumerate(FIELDS):
    setattr(ArrayMetrics, _name, _field(_k, _name))
