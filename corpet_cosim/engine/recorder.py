"""Recorders: where the numeric rows of a run go.

The engine hands a recorder numbers — one signal row per ``record_interval`` and one
settled transmission at a time, in send order — and never formats anything. A
:class:`CsvRecorder` streams ``signals.csv`` and ``events.csv`` (the run-folder contract,
``docs/run-folder.md``); an :class:`ArrayRecorder` keeps numpy arrays for the Python API.
Both format through :func:`signal_cells` and :func:`event_cells`, so a saved array
recording is byte for byte what streaming would have written.

On a CAN bus a recorder with a ``frame(values)`` method (both have one) is also told of every
frame, at its start on the bus, with the bytes it carried (:class:`FrameLog`): the
``frames.csv`` of the run folder, from which ``corpet export --format can-log`` writes a CAN
log. Other recorders need not have it.
"""

from __future__ import annotations

import csv
import math
from array import array
from collections.abc import Sequence
from typing import IO, Any, Protocol

import numpy as np

from corpet_cosim.network.channel import Message
from corpet_cosim.network.media.can import encode

#: events.csv columns (docs/run-folder.md)
EVENT_COLUMNS = ("time", "kind", "from", "to", "outcome", "cause", "arrival", "bytes")
#: frames.csv columns (CAN runs only; docs/run-folder.md)
FRAME_COLUMNS = ("time", "id", "kind", "from", "to", "sent", "frame", "frames", "dlc", "data", "outcome")


def signal_cells(row: Sequence[float]) -> list[str]:
    """A signal row as CSV cells: t with 6 decimals, every other value to 9 digits."""
    return [f"{row[0]:.6f}", *(f"{x:.9g}" for x in row[1:])]


def event_values(msg: Message, seconds: Any) -> tuple[float, str, str, str, str, str, float, int]:
    arrival = seconds(msg.arrival) if msg.arrival is not None else float("nan")
    ch = msg.channel
    return (seconds(msg.tick), ch.kind, ch.sender, ch.receiver, msg.outcome, msg.cause, arrival, msg.nbytes)


def event_cells(values: Sequence[Any]) -> list[str]:
    time, kind, sender, receiver, outcome, cause, arrival, nbytes = values
    arr = "" if math.isnan(arrival) else f"{arrival:.6f}"  # NaN: not delivered
    return [f"{time:.6f}", kind, sender, receiver, outcome, cause, arr, str(int(nbytes))]


class FrameLog:
    """A CAN bus's ``on_frame``: each frame (``p`` a queued message, ``network/media/base.py``'s
    ``Pending``) handed to ``sink`` as the values of a frames.csv row — its start, identifier
    (the channel's priority), channel, the message's send time, index and count of frames,
    data length and data (hex), outcome. A message is encoded once for all its frames, a
    constant payload (``constant``: traffic's no data) once per message size."""

    def __init__(self, sink: Any, seconds: Any, encoding: str, tick: float, rows: Any = None) -> None:
        self._sink = sink
        self._rows = rows  # the sink for several rows at once (a recorder's frame_rows), if any
        self._seconds = seconds
        self._encoding = encoding
        self._tick = tick
        #: the last message seen and the parts of its rows: (it, its channel's kind, sender
        #: and receiver, its send time in s, the hex data of each of its frames, its frames)
        self._last: tuple[Any, ...] = (None,)
        #: message size → (a constant payload, the hex data of its frames): encoded once (a
        #: message's frames on one bus depend on its size only)
        self._constant: dict[int, tuple[Any, list[str]]] = {}

    def _message(self, p: Any) -> tuple[Any, ...]:
        msg = p.msg
        last = self._last
        if last[0] is not msg:
            payload = msg.payload
            hit = self._constant.get(msg.nbytes)
            if hit is not None and hit[0] is payload:
                data = hit[1]  # a constant payload in as many bytes again (traffic's no data)
            else:
                hexed = encode(payload, self._encoding, self._tick, msg.nbytes).hex().upper()
                data = []
                first = 0
                for size in p.frames:  # two hex digits per byte
                    data.append(hexed[2 * first : 2 * (first + size)])
                    first += size
                if getattr(payload, "constant", False):
                    self._constant[msg.nbytes] = (payload, data)
            ch = msg.channel
            last = (msg, ch.kind, ch.sender, ch.receiver, self._seconds(msg.tick), data, p.frames)
            self._last = last
        return last

    def _frame_rows(self, p: Any, start: int, index: int, count: int, outcome: str) -> list[tuple[Any, ...]]:
        """The rows of ``count`` frames of ``p`` from ``index`` on, back to back from ``start``."""
        _, kind, sender, receiver, sent, data, frames = self._message(p)
        durations, seconds = p.durations, self._seconds
        n, prio = len(frames), p.priority
        rows = []
        for k in range(index, index + count):
            row = (seconds(start), prio, kind, sender, receiver, sent, k, n, frames[k], data[k], outcome)
            rows.append(row)
            start += durations[k]
        return rows

    def __call__(self, p: Any, start: int, index: int, outcome: str) -> None:
        self._sink(self._frame_rows(p, start, index, 1, outcome)[0])

    def received(self, p: Any, start: int, index: int, count: int) -> None:
        """``count`` frames of ``p`` from ``index`` on, back to back from ``start``, received
        (what as many calls would log; handed to the sink's ``rows`` at once if it has one)."""
        rows = self._frame_rows(p, start, index, count, "received")
        if self._rows is not None:
            self._rows(rows)
        else:
            for row in rows:
                self._sink(row)


def frame_cells(values: Sequence[Any]) -> list[str]:
    time, prio, kind, sender, receiver, sent, index, frames, dlc, data, outcome = values
    head = [f"{time:.6f}", str(prio), kind, sender, receiver, f"{sent:.6f}"]
    return [*head, str(index), str(frames), str(dlc), data, outcome]


class Recorder(Protocol):
    def start(self, columns: list[str], seconds: Any) -> None:
        """The signal columns (``t`` first) and the tick → seconds conversion."""
        ...

    def signal(self, row: list[float]) -> None: ...

    def event(self, msg: Message) -> None: ...

    def flush(self) -> None: ...


class CsvRecorder:
    """Streams the two CSV files (flushed when asked and when the run ends)."""

    def __init__(self, signals: IO[str], events: IO[str], frames: IO[str] | None = None) -> None:
        self._sig_fh = signals
        self._ev_fh = events
        self._sig = csv.writer(signals, lineterminator="\n")
        self._ev = csv.writer(events, lineterminator="\n")
        self._fr_fh = frames
        self._fr = csv.writer(frames, lineterminator="\n") if frames is not None else None
        self._seconds: Any = None

    def start(self, columns: list[str], seconds: Any) -> None:
        self._seconds = seconds
        self._sig.writerow(columns)
        self._ev.writerow(EVENT_COLUMNS)
        if self._fr is not None:
            self._fr.writerow(FRAME_COLUMNS)

    def frame(self, values: Sequence[Any]) -> None:
        """A CAN frame (:class:`FrameLog`); ignored without a frames file."""
        if self._fr is not None:
            self._fr.writerow(frame_cells(values))

    def frame_rows(self, rows: Sequence[Sequence[Any]]) -> None:
        """Several frames in order (what as many :meth:`frame` calls write)."""
        if self._fr is not None:
            self._fr.writerows(frame_cells(values) for values in rows)

    def signal(self, row: list[float]) -> None:
        self._sig.writerow(signal_cells(row))

    def event(self, msg: Message) -> None:
        self._ev.writerow(event_cells(event_values(msg, self._seconds)))

    def flush(self) -> None:
        self._sig_fh.flush()
        self._ev_fh.flush()
        if self._fr_fh is not None:
            self._fr_fh.flush()


class ArrayRecorder:
    """Keeps the rows in memory; :meth:`signals` and :meth:`events` give numpy arrays."""

    def __init__(self) -> None:
        self.columns: list[str] = []
        #: the signal rows' values, row after row, as C doubles: no Python object per row
        #: stays alive (20 000 rows of lists made each run a long-lived pile the garbage
        #: collector kept walking through)
        self._values = array("d")
        self._count = 0
        self._events: list[tuple[Any, ...]] = []
        self._frames: list[tuple[Any, ...]] = []
        self._seconds: Any = None

    def start(self, columns: list[str], seconds: Any) -> None:
        self.columns = list(columns)
        self._seconds = seconds

    def signal(self, row: list[float]) -> None:
        self._values.extend(row)
        self._count += 1

    def event(self, msg: Message) -> None:
        self._events.append(event_values(msg, self._seconds))

    def frame(self, values: Sequence[Any]) -> None:
        self._frames.append(tuple(values))

    def frame_rows(self, rows: Sequence[tuple[Any, ...]]) -> None:
        self._frames.extend(rows)  # FrameLog's rows are tuples already

    def flush(self) -> None:
        """Nothing to flush: the rows are in memory."""

    def frames(self) -> list[tuple[Any, ...]]:
        """The CAN frames (:class:`FrameLog`), in order of their start on the bus."""
        return list(self._frames)

    def signals(self) -> dict[str, np.ndarray]:
        data = np.array(self._values, dtype=float).reshape(self._count, len(self.columns))
        return {name: data[:, k].copy() for k, name in enumerate(self.columns)}

    def events(self) -> dict[str, np.ndarray]:
        cols = list(zip(*self._events, strict=True)) if self._events else [()] * len(EVENT_COLUMNS)
        out: dict[str, np.ndarray] = {}
        for name, values in zip(EVENT_COLUMNS, cols, strict=True):
            if name in ("time", "arrival"):
                out[name] = np.array(values, dtype=float)
            elif name == "bytes":
                out[name] = np.array(values, dtype=np.int64)
            else:
                out[name] = np.array(values, dtype=str) if values else np.array([], dtype=str)
        return out


def write_signals_csv(fh: IO[str], signals: dict[str, np.ndarray]) -> None:
    """Write arrays from :meth:`ArrayRecorder.signals` as ``signals.csv``."""
    writer = csv.writer(fh, lineterminator="\n")
    columns = list(signals)
    writer.writerow(columns)
    if not columns:
        return
    data = np.column_stack([signals[c] for c in columns])
    for row in data.tolist():
        writer.writerow(signal_cells(row))


def write_events_csv(fh: IO[str], events: dict[str, np.ndarray]) -> None:
    """Write arrays from :meth:`ArrayRecorder.events` as ``events.csv``."""
    writer = csv.writer(fh, lineterminator="\n")
    writer.writerow(EVENT_COLUMNS)
    cols = [events[c].tolist() for c in EVENT_COLUMNS]
    for values in zip(*cols, strict=True):
        writer.writerow(event_cells(values))


def write_frames_csv(fh: IO[str], frames: Sequence[Sequence[Any]]) -> None:
    """Write :meth:`ArrayRecorder.frames` as ``frames.csv``."""
    writer = csv.writer(fh, lineterminator="\n")
    writer.writerow(FRAME_COLUMNS)
    for values in frames:
        writer.writerow(frame_cells(values))


def read_signals_csv(fh: IO[str]) -> dict[str, np.ndarray]:
    """``signals.csv`` as the arrays :meth:`ArrayRecorder.signals` gives (at the file's
    precision: t to 6 decimals, every other value to 9 digits)."""
    reader = csv.reader(fh)
    columns = next(reader, [])
    rows = [[float(x) for x in row] for row in reader]
    data = np.array(rows, dtype=float).reshape(len(rows), len(columns))
    return {name: data[:, k].copy() for k, name in enumerate(columns)}


def read_events_csv(fh: IO[str]) -> dict[str, np.ndarray]:
    """``events.csv`` as the arrays :meth:`ArrayRecorder.events` gives (an empty arrival:
    NaN, not delivered)."""
    reader = csv.reader(fh)
    next(reader, None)
    recorder = ArrayRecorder()
    recorder._events = [
        (float(t), kind, s, r, outcome, cause, float(arrival) if arrival else float("nan"), int(nbytes))
        for t, kind, s, r, outcome, cause, arrival, nbytes in reader
    ]
    return recorder.events()
