"""A node's interfering traffic on the shared medium (``nodes.NAME.traffic``, docs/nodes.md):
frames that take a configurable share of the bus, as TrueTime's interference node does.

A message of ``bytes`` data bytes is offered every ``period`` = airtime / ``share`` (the
airtime of its frames on this medium, in ticks: so the offered load is ``share`` to the
tick's rounding), or at exponentially distributed intervals of that mean (``arrivals:
poisson``, from the stream ``[network.seed, 27, *utf8("NODE/traffic")]``), from the
node's own transmit queue with the given ``priority``. Offers are SAMPLE-phase events (or
played by a CAN bus that leads the source: ``CanBus.adopt``), as a
channel's transmissions are. The frames load the medium and appear in the schedule; they
are not rows of events.csv (they carry no data): ``nodes.NAME.traffic`` counts them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from corpet_cosim.engine.timebase import Phase, Scheduler
from corpet_cosim.network.channel import ChannelStats
from corpet_cosim.network.link import Impairments
from corpet_cosim.nodes.process import task_stream

KIND_TRAFFIC = "traffic"
#: random-stream index of node k's traffic port (loss on the medium, if any)
TRAFFIC_STREAM_OFFSET = 30_000


class _Owner:
    """What a medium and its frame log ask of a message's channel: its statistics (the
    schedule's label) and its kind, sender and receiver (frames.csv)."""

    def __init__(self, stats: ChannelStats) -> None:
        self.stats = stats
        self.kind = stats.kind
        self.sender = stats.sender
        self.receiver = stats.receiver


@dataclass(frozen=True)
class _NoData:
    """The payload of an interfering message: no values (its bytes on the bus are zeros).
    ``constant``: every message of a source carries this one object, so a frame log may
    encode it once (``engine/recorder.py``)."""

    values: tuple[float, ...] = ()
    constant: bool = True


NO_DATA = _NoData()


@dataclass(eq=False, slots=True)
class TrafficMessage:
    channel: _Owner
    tick: int
    nbytes: int
    previous: Any = None
    payload: _NoData = NO_DATA
    outcome: str | None = None  # ``queued`` when still wholly queued at the stop (the medium's)


class Traffic:
    """One node's interfering messages on the shared medium.

    Its arrivals are pulled: :attr:`next_tick` is the next one (None: none before the stop)
    and :meth:`offer_next` offers it. A medium that can drive the messages itself
    (``adopt``: a CAN bus, when nothing else can tell, ``network/media/can.py``) pulls them
    when it decides; otherwise each arrival is a SAMPLE-phase event of its own.
    """

    def __init__(self, node: str, cfg: Any, medium: Any, schedule: Scheduler, seed: int, index: int) -> None:
        self.node = node
        self.cfg = cfg
        self.medium = medium
        self.schedule = schedule
        self.port = medium.port(node, cfg.priority, Impairments(), seed, TRAFFIC_STREAM_OFFSET + index)
        airtime = sum(medium.frame_ticks(s) for s in medium.frame_sizes(cfg.bytes))
        self.period = max(1, round(airtime / cfg.share))
        self.owner = _Owner(ChannelStats(KIND_TRAFFIC, node, node, schedule.tb.seconds(self.period)))
        self.rng = task_stream(seed, node, "traffic") if cfg.arrivals == "poisson" else None
        self._gaps: list[int] = []
        self.next_tick: int | None = None
        self.sent = 0
        self.delivered = 0
        self.dropped = 0
        self._on_delivery: Callable[[Any, int], None] = self._delivered
        self._on_drop: Callable[[Any, str], None] = self._lost

    def start(self) -> None:
        self.next_tick = self._within(self._gap() if self.rng is not None else 0)
        adopt = getattr(self.medium, "adopt", None)
        if adopt is None or not adopt(self):
            self._next()

    def _within(self, tick: int) -> int | None:
        return tick if tick < self.schedule.stop_ticks else None

    def _gap(self) -> int:
        if self.rng is None:
            return self.period
        if not self._gaps:  # drawn 256 at a time: the same values as one at a time
            draws = np.maximum(np.rint(self.rng.exponential(self.period, size=256)), 1)
            self._gaps = draws.astype(np.int64).tolist()[::-1]
        return self._gaps.pop()

    def offer_next(self) -> None:
        """Offer the message arriving at :attr:`next_tick` to the node's transmit queue."""
        tick = self.next_tick
        assert tick is not None
        self.sent += 1
        self.port.send(TrafficMessage(self.owner, tick, self.cfg.bytes), self._on_delivery, self._on_drop)
        self.next_tick = self._within(tick + self._gap())

    def _next(self) -> None:
        if self.next_tick is not None:
            self.schedule.call_at(self.next_tick, Phase.SAMPLE, self._offer)

    def _offer(self) -> None:
        self.offer_next()
        self._next()

    def _delivered(self, msg: Any, tick: int) -> None:
        self.delivered += 1

    def _lost(self, msg: Any, cause: str) -> None:
        self.dropped += 1

    def report(self) -> dict[str, Any]:
        return {
            "share": self.cfg.share,
            "bytes": self.cfg.bytes,
            "priority": self.cfg.priority,
            "arrivals": self.cfg.arrivals,
            "period": self.schedule.tb.seconds(self.period),
            "messages": self.sent,
            "delivered": self.delivered,
            "dropped": self.dropped,
        }
