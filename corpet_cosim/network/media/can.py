"""``kind: can``: one classic CAN bus (11-bit identifiers), priority arbitration.

A message of b bytes is sent as ⌈b/8⌉ frames of 8 data bytes (the last one shorter). A frame
with s data bytes occupies, with worst-case bit stuffing (Davis, Burns, Bril, Lukkien 2007,
eq. (1) with g = 34 bits of stuffable overhead and 13 bits of unstuffed trailer and
inter-frame space)

    C(s) = g + 8s + 13 + ⌊(g + 8s − 1) / 4⌋   bit times,

or its nominal length ``g + 8s + 13`` with ``stuffing: none``. Arbitration is
non-preemptive and happens at every frame boundary: when the bus falls idle, the frame with
the lowest priority number among all pending frames of all nodes wins (ties: the earlier
message); a frame on the bus is never interrupted. Frames queued at the very instant the bus
falls idle take part. Every frame is assumed to arbitrate as the analysis assumes: each
node offers its own best frame (a priority-ordered transmit buffer, no priority inversion).

What a frame carries (``frames.csv``, ``corpet export --format can-log``): the message's
values as :func:`encode` lays them out — Ŝ row by row, v̂, t̄ (an observer broadcast) or φ (a
sensor sample), little-endian IEEE floats of ``network.medium.encoding`` (float32: t̄ as an
unsigned 32-bit count of ticks, as a node would send its stamp), cut into the frames' data
bytes in order. Recording them changes nothing the bus decides.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import Any

import numpy as np

from corpet_cosim.network.media.base import Node, Pending, SharedMedium

#: stuffable overhead bits of a classic frame with an 11-bit identifier
OVERHEAD_BITS = 34
#: CRC delimiter, ACK, end of frame and inter-frame space (not stuffed)
TRAILER_BITS = 13
DATA_BYTES = 8


def frame_bits(data_bytes: int, *, stuffing: bool = True) -> int:
    """Bit times of one classic CAN frame with ``data_bytes`` (0..8) of data."""
    stuffable = OVERHEAD_BITS + 8 * data_bytes
    bits = stuffable + TRAILER_BITS
    return bits + (stuffable - 1) // 4 if stuffing else bits


def frame_sizes(nbytes: int) -> list[int]:
    """⌈b/8⌉ frames of 8 data bytes, the last one with the rest."""
    full, rest = divmod(nbytes, DATA_BYTES)
    return [DATA_BYTES] * full + ([rest] if rest else []) or [0]


#: a value's struct format per ``network.medium.encoding`` (``"I"``: the float32 stamp in ticks)
VALUE_FORMAT = {"float64": "d", "float32": "f"}
STAMP_FORMAT = {"float64": "d", "float32": "I"}


def value_layout(kind: str, nv: int, encoding: str) -> list[tuple[str, str]]:
    """(name, struct format) of each value a message of channel ``kind`` carries, in order:
    ``S_hat_IJ`` row by row, ``v_hat_I``, ``t_bar`` (observer and self channels) or ``phi``
    (a sensor sample); indices from 1."""
    if kind == "sensor":
        return [("phi", VALUE_FORMAT[encoding])]
    fmt = VALUE_FORMAT[encoding]
    idx = range(1, nv + 1)
    names = [f"S_hat_{i}{j}" if nv < 10 else f"S_hat_{i}_{j}" for i in idx for j in idx]
    names += [f"v_hat_{i}" for i in idx]
    return [(n, fmt) for n in names] + [("t_bar", STAMP_FORMAT[encoding])]


def payload_values(payload: Any) -> list[float]:
    """The values of a payload in :func:`value_layout` order."""
    if hasattr(payload, "phi"):
        return [float(payload.phi)]
    if hasattr(payload, "values"):  # a loop's or an agent's vector
        return [float(v) for v in payload.values]
    return [*map(float, payload.S_hat.ravel()), *map(float, payload.v_hat), float(payload.t_bar)]


def encode(payload: Any, encoding: str, tick: float, nbytes: int) -> bytes:
    """The ``nbytes`` a message carries on the bus: its values little-endian as
    :func:`value_layout` says (the float32 stamp a tick count modulo 2³², as a 32-bit counter
    wraps), zero-padded or cut to the message size (``message_bytes``)."""
    fmt = "<" + VALUE_FORMAT[encoding]
    if hasattr(payload, "phi"):
        raw = struct.pack(fmt, payload.phi)
    elif hasattr(payload, "values"):  # a loop's or an agent's vector (network/structure_channels.py)
        values = payload.values
        if encoding == "float64":  # struct's bytes are numpy's: IEEE doubles, little-endian
            raw = struct.pack(f"<{len(values)}d", *values)
        else:  # float32 through numpy: a value beyond its range is inf (struct would refuse it)
            raw = np.asarray(values, dtype=float).astype(fmt).tobytes()
    else:
        stamp = payload.t_bar if encoding == "float64" else round(payload.t_bar / tick) % 2**32
        values = np.concatenate((np.ravel(payload.S_hat), np.ravel(payload.v_hat)))
        raw = values.astype(fmt).tobytes() + struct.pack("<" + STAMP_FORMAT[encoding], stamp)
    return raw[:nbytes].ljust(nbytes, b"\0")


#: ``on_frame(pending, start_tick, index, outcome)``: outcome ``received``, ``corrupted`` or
#: ``in_flight`` (still on the bus when the run ended)
FrameSink = Callable[[Pending, int, int, str], None]


class CanBus(SharedMedium):
    """The bus; see the module docstring. It may also *lead* one interfering traffic source
    (``nodes/traffic.py``, :meth:`adopt`): a source whose every frame wins the arbitration
    it takes part in is driven by the bus itself, without an event per message or frame."""

    kind = "can"

    def __init__(self, *args: object, **kw: object) -> None:
        super().__init__(*args, **kw)  # type: ignore[arg-type]
        self._stuffing = self.cfg.stuffing == "worst"
        self._busy = False
        self._arbitration_due = False
        #: told of every frame once its fate is known (frames.csv); None: nothing recorded
        self.on_frame: FrameSink | None = None
        self._on_bus: tuple[Pending, int] | None = None
        #: the leading traffic source (:meth:`adopt`), the end of its frame on the bus (None:
        #: none), and whether its arrivals are being taken into its queue
        self._lead: Any = None
        self._lead_end: int | None = None
        self._admitting = False

    def frame_sizes(self, nbytes: int) -> list[int]:
        return frame_sizes(nbytes)

    def frame_bits(self, data_bytes: int) -> int:
        return frame_bits(data_bytes, stuffing=self._stuffing)

    def wake(self, node: Node, tick: int) -> None:
        if self._busy or self._arbitration_due or self._admitting:
            return  # arbitrated when the frame on the bus ends, or later in this instant
        lead = self._lead
        if lead is not None:
            arrival, end = lead.next_tick, self._lead_end
            if (arrival is not None and arrival < tick) or (end is not None and end < tick):
                self._lead_to(tick)  # (otherwise it has nothing to play)
            if self._lead_end is not None:  # the leading source's frames hold the bus: the
                self._lead_run()  # message is arbitrated at their end
                return
        self._arbitration_due = True
        self.schedule.deliver_at(tick, lambda: self._arbitrate(tick))

    def _arbitrate(self, tick: int) -> None:
        self._arbitration_due = False
        if self._busy:  # a message queued while a frame ended (a loop's actuator, sent from a
            return  # delivery) was already arbitrated by that frame's end: one frame at a time
        lead = self._lead
        if lead is not None:
            self._admit(tick)
        best: Pending | None = None
        for node in self.nodes.values():
            items = node.items  # node.head(), inlined: once per node and frame
            if items:
                p = items[0]  # the lowest (priority, seq) wins, compared without tuples
                if (
                    best is None
                    or p.priority < best.priority
                    or (p.priority == best.priority and p.seq < best.seq)
                ):
                    best = p
        if best is None:
            return  # idle (the leading source's next arrival is played when the bus is next looked at)
        p = best
        if lead is not None and p.port is lead.port:
            self._lead_frame(p, tick)
            for node in self.nodes.values():
                if node.items and node is not p.port.node:  # someone waits for the bus
                    self._lead_run()
                    break
            return
        self._busy = True
        end = self.start_frame(p, tick, p.durations[p.received])
        self._on_bus = (p, tick)
        self.schedule.deliver_at(end, lambda: self._frame_end(p, end))

    def _frame_end(self, p: Pending, tick: int) -> None:
        self._busy = False
        corrupted = p.port.corrupted()
        if self.on_frame is not None and self._on_bus is not None:
            self.on_frame(p, self._on_bus[1], p.received, "corrupted" if corrupted else "received")
        self._on_bus = None
        if corrupted:
            self.lost(p, tick)  # its remaining frames are withdrawn
        else:
            self.frame_received(p, tick)
        self._arbitrate(tick)

    def flush_frames(self) -> None:
        """Tell ``on_frame`` of the frame still on the bus when the run ends (``in_flight``)."""
        if self.on_frame is not None and self._on_bus is not None:
            p, start = self._on_bus
            self.on_frame(p, start, p.received, "in_flight")
        self._on_bus = None

    # ------------------------------------------------------- leading traffic
    # A source whose port has a priority above every other port's, sends from a node of its
    # own, and has no loss, latency or jitter, wins every arbitration it takes part in: from
    # the instant one of its frames wins until its queue is empty, its frames follow each
    # other back to back whatever else is offered, and none of them is seen by anything but
    # the report and frames.csv. The bus then plays its arrivals and frames itself, when it
    # is next looked at: another channel's offer (``wake``: what happened at earlier ticks is
    # played first), an arbitration (its arrivals at that tick are taken in before the
    # decision, as SAMPLE-phase offers would be), or the report (``settle``). An event is
    # needed only while another message waits for the bus: one at the end of the source's
    # queued frames (the run; arrivals meanwhile extend it), where the bus arbitrates in the
    # DELIVER phase as at a frame's end. Every frame, queue statistic, frames.csv row and
    # count is the one an event per arrival and frame gives (tests/test_nodes_traffic.py);
    # the bus's other decisions are taken at the same instants, in the same phase.

    def adopt(self, source: Any) -> bool:
        """Lead ``source`` (its ``port``, ``next_tick`` and ``offer_next()``) if it qualifies
        (see above) and no other source is led; False: its arrivals stay events."""
        port = source.port
        if self._lead is not None or port.loss > 0.0 or port.latency > 0.0 or port.jitter > 0.0:
            return False
        for other in self.ports:
            if other is not port and (other.node is port.node or other.priority <= port.priority):
                return False
        self._lead = source
        return True

    def _admit(self, limit: int) -> None:
        """The leading source's arrivals at ticks ≤ ``limit`` enter its queue, in order."""
        lead = self._lead
        self._admitting = True
        while lead.next_tick is not None and lead.next_tick <= limit:
            lead.offer_next()
        self._admitting = False

    def _lead_to(self, tick: int) -> None:
        """Play the leading source at the ticks before ``tick`` (the bus carries no other
        frame): its frame ends, and each arrival at an idle bus starts a frame (the source
        wins the arbitration at that instant whatever else is offered)."""
        lead = self._lead
        while True:
            if self._lead_end is not None:
                self._play_lead(tick - 1)
                if self._lead_end is not None:
                    return  # its frame on the bus ends at ``tick`` or later
            arrival = lead.next_tick
            if arrival is None or arrival >= tick:
                return
            self._admit(arrival)
            self._lead_frame(lead.port.node.items[0], arrival)

    def _lead_frame(self, p: Pending, start: int) -> None:
        self._lead_end = self.start_frame(p, start, p.durations[p.received])
        self._on_bus = (p, start)

    def _lead_run(self) -> None:
        """An event at the end of the leading source's queued frames (the run's end, unless
        arrivals meanwhile extend it), where the bus arbitrates: another message waits."""
        assert self._lead_end is not None
        self._busy = True
        node = self._lead.port.node
        assert self._on_bus is not None
        head = self._on_bus[0]  # its frame on the bus ends at _lead_end
        end = self._lead_end
        for q in node.items:
            if q is head:
                end += sum(q.durations[q.received + 1 :])
            else:  # a queued message: its frames not yet received (all of them, mostly)
                end += q.airtime if q.received == 0 else sum(q.durations[q.received :])
        self.schedule.deliver_at(end, lambda: self._lead_run_end(end))

    def _play_lead(self, limit: int) -> None:
        """The leading source's arrivals and frame ends up to ``limit``, in tick order (at one
        tick an arrival first); each frame end starts its queue's next frame, if any. The
        frames of a message that end by ``limit`` are played at once: its node's queue
        changes only at the message's last frame end, so the arrivals until then are taken
        in first."""
        lead = self._lead
        items = lead.port.node.items
        on_frame = self.on_frame
        log_run = getattr(on_frame, "received", None)
        bulk = on_frame is None or log_run is not None
        while self._lead_end is not None and self._lead_end <= limit:
            p, start = self._on_bus  # type: ignore[misc]
            index = p.received  # the frame on the bus, ending at _lead_end
            durations = p.durations
            first_end = end = self._lead_end
            k = index + 1  # frames index .. k − 1 end by ``limit``
            if bulk:
                n = len(durations)
                while k < n and end + durations[k] <= limit:
                    end += durations[k]
                    k += 1
            self._admit(end)
            if log_run is not None:
                log_run(p, start, index, k - index)
            elif on_frame is not None:
                on_frame(p, start, index, "received")
            if k - index > 1:
                self.start_frames(p, first_end, index + 1, k - index - 1)
            p.received = k - 1
            self._on_bus = None
            self._lead_end = None
            self.frame_received(p, end)  # frame k − 1: the message is delivered if it was its last
            if items:
                self._lead_frame(items[0], end)
        if self._lead_end is not None:
            self._admit(limit)  # arrivals during the frame on the bus: they queue

    def _lead_run_end(self, tick: int) -> None:
        self._play_lead(tick)
        if self._lead_end is not None:  # arrivals during the run: it goes on
            self._lead_run()
            return
        self._busy = False
        self._arbitrate(tick)

    def settle(self, end: int) -> None:
        """Play the leading source's arrivals and frames at ticks before ``end``."""
        if self._lead is None or end <= 0:
            return
        if self._on_bus is not None and self._on_bus[0].port is not self._lead.port:
            self._admit(end - 1)  # another channel's frame on the bus: its arrivals queue
        else:
            self._lead_to(end)
