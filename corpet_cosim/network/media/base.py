"""What every shared medium has: ports, per-node transmit queues, frames, accounting.

A *port* is one channel's access to the medium: it is the channel's link
(:class:`~corpet_cosim.network.link.Link`), so ``send(msg, on_delivery, on_drop)`` hands a
message to the sending node's transmit queue. The medium cuts each message into frames
(:meth:`SharedMedium.frame_sizes`), decides when each frame is on the medium, and calls back
``on_delivery(msg, tick)`` (in the DELIVER phase of the instant the last frame ends, plus the
channel's own latency and jitter, if any) or ``on_drop(msg, cause)``.

Queues (one per sending node): at most ``queue_limit`` messages, served by priority
(lower first), then in order of arrival. A full queue drops the new message
(``drop_newest``) or evicts its oldest message not yet started (``drop_oldest``), cause
``queue_full``. With ``replace_pending`` a new message evicts a wholly queued message of the
same channel (cause ``replaced``): state messages superseded by newer ones.

Loss: ``loss`` (the channel's, else the network's) is the probability that a frame is
corrupted by bit errors (independent per frame, from the channel's own seeded stream).

A subclass implements :meth:`frame_sizes`, :meth:`frame_bits` and :meth:`wake` (a node's
queue got a new message at a tick) and drives its frames with the scheduler's DELIVER-phase
callbacks, calling :meth:`start_frame`, :meth:`frame_received` and :meth:`drop`.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from corpet_cosim.network.link import (
    CHANNEL_ACCESS,
    COLLISION,
    LOSS,
    QUEUE_FULL,
    RETRY_LIMIT,
    Delivery,
    Drop,
    Impairments,
)

REPLACED = "replaced"
#: drop causes reported under ``network.medium.dropped`` (every medium)
DROP_CAUSES = (LOSS, COLLISION, RETRY_LIMIT, QUEUE_FULL, REPLACED, CHANNEL_ACCESS)
#: drops that say the medium could not carry what was offered (``overloaded``)
CAPACITY_CAUSES = (QUEUE_FULL, CHANNEL_ACCESS)
#: events.csv outcome of a message still wholly in its node's transmit queue at the stop
QUEUED = "queued"
#: bins of the utilization series in the report (over the stop time)
UTILIZATION_BINS = 200


@dataclass(eq=False, slots=True)
class Pending:
    """A message in a node's transmit queue."""

    msg: Any
    on_delivery: Delivery
    on_drop: Drop
    port: Port
    priority: int
    seq: int
    frames: list[int]  # data bytes of each frame
    durations: list[int]  # ticks of each frame on the medium (SharedMedium.frame_ticks)
    airtime: int  # their sum: the airtime the message offers
    received: int = 0  # frames received intact so far
    started: bool = False  # a frame of it went on the medium: it can no longer be evicted
    retries: int = 0  # retransmissions of the current frame (csma)
    sending: int = 0  # index of the frame being sent (csma: a retransmission repeats it)
    done: bool = False  # delivered or dropped


@dataclass(eq=False)
class Node:
    """A sending node: its transmit queue (sorted by priority, then arrival) and the
    per-medium state of its transmitter."""

    name: str
    index: int
    items: list[Pending] = field(default_factory=list)
    max_length: int = 0
    area: int = 0  # ∫ queue length dt, in message·ticks
    last_tick: int = 0
    offered_ticks: int = 0
    # transmitter state (used by the media that need it)
    on_air: bool = False
    wake_at: int | None = None
    current: Pending | None = None
    nb: int = 0
    be: int = 0
    rng: Any = None

    def head(self) -> Pending | None:
        return self.items[0] if self.items else None

    def _account(self, tick: int) -> None:
        self.area += len(self.items) * max(0, tick - self.last_tick)
        self.last_tick = max(self.last_tick, tick)

    def add(self, p: Pending, tick: int) -> None:
        self._account(tick)
        key = (p.priority, p.seq)
        k = len(self.items)
        while k > 0 and (self.items[k - 1].priority, self.items[k - 1].seq) > key:
            k -= 1
        self.items.insert(k, p)
        self.max_length = max(self.max_length, len(self.items))

    def remove(self, p: Pending, tick: int) -> None:
        if p in self.items:
            self._account(tick)
            self.items.remove(p)


class Port:
    """One channel's link into a shared medium."""

    def __init__(self, medium: SharedMedium, node: Node, priority: int, impairments: Impairments, rng: Any):
        self.medium = medium
        self.node = node
        self.priority = priority
        self.loss = impairments.loss
        self.latency = impairments.latency
        self.jitter = impairments.jitter
        self._rng = rng
        #: message size → (data bytes of each frame, ticks of each frame, their sum)
        self._frames: dict[int, tuple[list[int], list[int], int]] = {}

    def send(self, msg: Any, on_delivery: Delivery, on_drop: Drop) -> None:
        medium = self.medium
        shape = self._frames.get(msg.nbytes)
        if shape is None:
            frames = medium.frame_sizes(msg.nbytes)
            durations = [medium.frame_ticks(s) for s in frames]
            shape = self._frames[msg.nbytes] = (frames, durations, sum(durations))
        medium.seq += 1
        pending = Pending(msg, on_delivery, on_drop, self, self.priority, medium.seq, *shape)
        medium.offer(pending, msg.tick)

    def corrupted(self) -> bool:
        """Whether a frame of this channel is hit by bit errors (drawn per frame)."""
        return self.loss > 0.0 and bool(self._rng.random() < self.loss)

    def extra_latency(self) -> float:
        """The channel's own latency and jitter after its last frame (s)."""
        if self.jitter > 0.0:
            return self.latency + float(self._rng.random()) * self.jitter
        return self.latency


class SharedMedium:
    """Base of the shared media: see the module docstring for what subclasses add."""

    kind = ""

    def __init__(self, cfg: Any, schedule: Any, tick: float, stop_ticks: int) -> None:
        self.cfg = cfg
        self.schedule = schedule
        self.tick = tick
        self.stop_ticks = stop_ticks
        self.bitrate = float(cfg.resolved_bitrate)
        self.nodes: dict[str, Node] = {}
        self.ports: list[Port] = []  # every channel's port (and every traffic source's), in order
        self.seq = 0
        self.frames = 0
        self.collisions = 0
        self.retries = 0
        self.dropped: Counter[str] = Counter()
        self.offered_ticks = 0
        self.busy_ticks = 0
        self._covered = 0  # busy time is the union of transmissions, counted up to here
        self.bin_ticks = max(1, math.ceil(stop_ticks / UTILIZATION_BINS))
        #: busy ticks per bin (ints: exact sums; the report divides by the bin)
        self.bins = [0] * (math.ceil(stop_ticks / self.bin_ticks) if stop_ticks else 0)
        self._frame_ticks: dict[int, int] = {}
        #: (start, end, channel stats) of every frame that meets ``trace_window`` (ticks),
        #: kept for the schedule figure when the run records a schedule (docs/nodes.md)
        self.trace: list[tuple[int, int, Any]] | None = None
        self.trace_window = (0, 0)

    # ---------------------------------------------------------------- set-up
    def node(self, name: str) -> Node:
        node = self.nodes.get(name)
        if node is None:
            node = self.nodes[name] = Node(name, len(self.nodes))
            self.new_node(node)
        return node

    def new_node(self, node: Node) -> None:
        """A subclass's set-up of a node's transmitter state."""

    def port(self, node: str, priority: int, impairments: Impairments, seed: int, index: int) -> Port:
        """The link of one channel sent by ``node`` (random stream ``[seed, index]``, as the
        ideal medium's links)."""
        port = Port(self, self.node(node), priority, impairments, np.random.default_rng([seed, index]))
        self.ports.append(port)
        return port

    # --------------------------------------------------------- what differs
    def frame_sizes(self, nbytes: int) -> list[int]:
        """Data bytes of each frame a message of ``nbytes`` is sent as."""
        raise NotImplementedError

    def frame_bits(self, data_bytes: int) -> int:
        """Bits one frame with ``data_bytes`` of data occupies on the medium."""
        raise NotImplementedError

    def wake(self, node: Node, tick: int) -> None:
        """``node``'s queue got a message at ``tick`` (called in the SAMPLE phase)."""
        raise NotImplementedError

    # -------------------------------------------------------------- common
    def frame_ticks(self, data_bytes: int) -> int:
        """Duration of one frame in ticks (at least one)."""
        d = self._frame_ticks.get(data_bytes)
        if d is None:
            d = self._frame_ticks[data_bytes] = self.ticks(self.frame_bits(data_bytes) / self.bitrate)
        return d

    def ticks(self, seconds: float) -> int:
        return max(1, round(seconds / self.tick))

    def offer(self, p: Pending, tick: int) -> None:
        """A message enters its node's queue (or is refused)."""
        node = p.port.node
        offered = p.airtime
        self.offered_ticks += offered
        node.offered_ticks += offered
        cfg = self.cfg
        if cfg.replace_pending:
            for old in node.items:
                if old.port is p.port and not old.started:
                    self.drop(old, REPLACED, tick)
                    break
        if len(node.items) >= cfg.queue_limit:
            victim = None
            if cfg.queue_policy == "drop_oldest":
                waiting = [q for q in node.items if not q.started]
                victim = min(waiting, key=lambda q: q.seq) if waiting else None
            if victim is None:
                self.drop(p, QUEUE_FULL, tick)
                return
            self.drop(victim, QUEUE_FULL, tick)
        node.add(p, tick)
        self.wake(node, tick)

    def start_frame(self, p: Pending, start: int, duration: int) -> int:
        """A frame of ``p`` goes on the medium at ``start``; returns its end tick."""
        p.started = True
        self.frames += 1
        end = start + duration
        if self.trace is not None and start < self.trace_window[1] and end > self.trace_window[0]:
            self.trace.append((start, end, p.msg.channel.stats))
        self.occupy(start, end)
        return end

    def start_frames(self, p: Pending, start: int, first: int, count: int) -> int:
        """Frames ``first`` .. ``first + count − 1`` of ``p`` go on the medium back to back
        from ``start`` (what as many :meth:`start_frame` calls do); returns their end."""
        durations = p.durations
        end = start + sum(durations[first : first + count])
        self.frames += count
        if self.trace is not None:
            lo, hi = self.trace_window
            stats = p.msg.channel.stats
            t = start
            for k in range(first, first + count):
                e = t + durations[k]
                if t < hi and e > lo:
                    self.trace.append((t, e, stats))
                t = e
        self.occupy(start, end)  # adjacent frames: one interval
        return end

    def occupy(self, start: int, end: int) -> None:
        """The medium carries a signal in [start, end) (overlaps counted once)."""
        covered = self._covered
        lo = start if start > covered else covered
        if end > covered:
            self._covered = end
        hi = end if end < self.stop_ticks else self.stop_ticks
        if hi <= lo:
            return
        self.busy_ticks += hi - lo
        width = self.bin_ticks
        b = lo // width
        bins = self.bins
        while lo < hi:
            edge = min((b + 1) * width, hi)
            bins[b] += edge - lo
            lo = edge
            b += 1

    def frame_received(self, p: Pending, tick: int) -> None:
        """A frame of ``p`` reached the receiver intact at ``tick``; the last one delivers."""
        p.received += 1
        if p.received < len(p.frames) or p.done:
            return
        p.done = True
        p.port.node.remove(p, tick)
        extra = p.port.extra_latency()
        if extra == 0.0:
            p.on_delivery(p.msg, tick)
            return
        arrival = tick + round(extra / self.tick)
        self.schedule.deliver_at(arrival, lambda: p.on_delivery(p.msg, arrival))

    def drop(self, p: Pending, cause: str, tick: int) -> None:
        if p.done:
            return
        p.done = True
        p.port.node.remove(p, tick)
        self.dropped[cause] += 1
        p.on_drop(p.msg, cause)

    def lost(self, p: Pending, tick: int) -> None:
        self.drop(p, LOSS, tick)

    def settle(self, end: int) -> None:
        """Bring what the medium decides without events up to the ticks [0, end) the kernel
        has run (before a report, ``Simulation.settle_medium``): nothing, unless a subclass
        drives messages itself (CAN's led traffic)."""

    # -------------------------------------------------------------- report
    def report(self, simulated: float) -> dict[str, Any]:
        """``network.medium`` of report.json over the simulated span (s)."""
        span = max(1, min(self.stop_ticks, round(simulated / self.tick)))
        for node in self.nodes.values():
            node._account(span)
        offered = self.offered_load(span)
        return {
            "kind": self.kind,
            "bitrate": self.bitrate,
            "utilization": self.busy_ticks / span,
            "offered_load": offered,
            "frames": self.frames,
            "collisions": self.collisions,
            "retries": self.retries,
            "dropped": {c: int(self.dropped.get(c, 0)) for c in DROP_CAUSES},
            "overloaded": self.overloaded(offered),
            "queues": {
                n.name: {
                    "max": n.max_length,
                    "mean": n.area / span,
                    "final": len(n.items),
                    "offered_load": self.node_load(n, span),
                }
                for n in self.nodes.values()
            },
            "utilization_series": {
                "interval": self.bin_ticks * self.tick,
                "values": [float(v) / self.bin_ticks for v in self.bins],
            },
        }

    def overloaded(self, offered: float) -> bool:
        """The medium did not carry what was offered: the offered airtime exceeds its capacity,
        or messages were dropped for want of it — a full queue, a channel found busy too
        often (CSMA), or retransmissions given up after collisions (CSMA ``retry_limit`` in a
        run with collisions; bit errors alone are not overload)."""
        dropped = self.dropped
        contention = dropped.get(RETRY_LIMIT, 0) > 0 and self.collisions > 0
        return bool(offered > 1.0 or any(dropped.get(c, 0) > 0 for c in CAPACITY_CAUSES) or contention)

    def mark_queued(self) -> None:
        """At the stop: every message still wholly in a transmit queue (no frame of it on the
        medium) gets the outcome ``queued`` instead of ``in_flight``."""
        for node in self.nodes.values():
            for p in node.items:
                if not p.started and not p.done:
                    p.msg.outcome = QUEUED

    def node_load(self, node: Node, span: int) -> float:
        """The airtime a node offered over the capacity it has (the whole medium)."""
        return node.offered_ticks / span

    def offered_load(self, span: int) -> float:
        """Offered airtime over capacity (> 1: the medium cannot carry what is offered)."""
        return self.offered_ticks / span
