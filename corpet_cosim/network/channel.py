"""Channels between agents: sampling clock, impairments and the transmission log.

A channel is an ordered pair (sender → receiver) with its own sampling period and
phase. Latency, jitter and loss are drawn from the channel's own seeded random
stream, so a scenario and a seed give the same outcomes whatever else runs.

Acknowledgement model (not in the paper, which has no loss): with ``ack=True`` (the
default) the sender learns at once whether a transmission was dropped, and its trigger
reference t̄ moves only on delivery, so a lost message is re-sent at the next sampling
instant where the rule still fires. With ``ack=False`` the reference moves on every
send (fire and forget).
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass, field
from typing import IO

import numpy as np

KIND_OBSERVER = "observer"
KIND_SELF = "self"
KIND_SENSOR = "sensor"
DELIVERED = "delivered"
DROPPED = "dropped"


@dataclass
class ChannelStats:
    """Counts and inter-transmission statistics of one channel."""

    kind: str
    sender: str
    receiver: str
    period: float
    periodic_count: int
    count: int = 0
    dropped: int = 0
    times: list[float] = field(default_factory=list)

    def record(self, t: float, delivered: bool) -> None:
        self.count += 1
        if not delivered:
            self.dropped += 1
        self.times.append(t)


@dataclass
class Impairments:
    latency: float = 0.0
    jitter: float = 0.0
    loss: float = 0.0


class LinkModel:
    """Draws the fate of each transmission on one channel from its own random stream."""

    def __init__(self, impairments: Impairments, seed: int, index: int) -> None:
        self.impairments = impairments
        self._rng = np.random.default_rng([seed, index])

    def draw(self) -> tuple[bool, float]:
        """(delivered?, latency in seconds) for the next transmission."""
        imp = self.impairments
        dropped = imp.loss > 0.0 and bool(self._rng.random() < imp.loss)
        delay = imp.latency + (float(self._rng.random()) * imp.jitter if imp.jitter > 0.0 else 0.0)
        return (not dropped), delay


class EventLog:
    """The transmission log, streamed as CSV rows: time, kind, from, to, outcome."""

    HEADER = ("time", "kind", "from", "to", "outcome")

    def __init__(self, stream: IO[str] | None = None) -> None:
        self._stream = stream if stream is not None else io.StringIO()
        self._writer = csv.writer(self._stream, lineterminator="\n")
        self._writer.writerow(self.HEADER)

    def write(self, t: float, kind: str, sender: str, receiver: str, outcome: str) -> None:
        self._writer.writerow((f"{t:.6f}", kind, sender, receiver, outcome))

    def flush(self) -> None:
        self._stream.flush()

    def getvalue(self) -> str:
        if isinstance(self._stream, io.StringIO):
            return self._stream.getvalue()
        raise TypeError("the log streams to a file")
