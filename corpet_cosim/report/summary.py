"""Build ``report.json`` from a finished (or stopped) simulation.

Keys follow the contract in docs/run-folder.md: ``complete``, ``stop_time``, ``wall_time_s``,
``transmissions.{observer,self,sensor}`` (count, periodic_count, ratio, channels),
``regulation.agents.<name>`` (max_abs_error, tail_max_abs_error, iae) and
``observer_error.agents.<name>`` (tail_max_norm). "tail" means t ≥ stop/2.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable
from typing import Any

import numpy as np

from corpet_cosim.network.channel import ChannelStats
from corpet_cosim.report.network import network_report
from corpet_cosim.report.schedule import nodes_report, schedule_report

SCHEMA_VERSION = 1
# The verdict thresholds are scenario fields, ``report.tolerance.{regulation,observer}``
# (defaults in ``scenario/schema.py``); report.json states the one each verdict used.


def _finite(x: float | None) -> float | None:
    return float(x) if x is not None and math.isfinite(x) else None


def _stats(values: list[float] | np.ndarray, quantile: float | None = None) -> dict[str, float] | None:
    arr = np.asarray(values, dtype=float)
    if arr.size == 0:
        return None
    out = {"mean": float(arr.mean()), "min": float(arr.min()), "median": float(np.median(arr))}
    if quantile is not None:
        out["p99"] = float(np.quantile(arr, quantile))
    out["max"] = float(arr.max())
    return out


def channel_entry(stats: ChannelStats) -> dict[str, Any]:
    """One channel's counts over the simulated span (``periodic_count``: its sampling
    instants that were simulated)."""
    times = np.asarray(stats.times, dtype=float)
    intervals = np.diff(times) if times.size > 1 else np.zeros(0)
    inter = _stats(intervals)
    latency = _stats(stats.latencies, quantile=0.99)
    entry: dict[str, Any] = {
        "from": stats.sender,
        "to": stats.receiver,
        "period": stats.period,
        "count": stats.count,
        "periodic_count": stats.periodic_count,
        "ratio": stats.count / stats.periodic_count if stats.periodic_count else None,
        "dropped": stats.dropped,
        "stale": stats.stale,
        "dropped_by_cause": dict(sorted(stats.drop_causes.items())),
        "min_interval": inter["min"] if inter else None,
        "mean_interval": inter["mean"] if inter else None,
        "max_interval": inter["max"] if inter else None,
        "inter_event": {k: inter[k] for k in ("mean", "min", "median", "max")} if inter else None,
        "latency": {k: latency[k] for k in ("mean", "p99", "max")} if latency else None,
    }
    if intervals.size:
        multiples = Counter(round(x / stats.period) for x in intervals)
        entry["intervals_by_period_multiple"] = {str(k): multiples[k] for k in sorted(multiples)}
    else:
        entry["intervals_by_period_multiple"] = {}
    return entry


def kind_entry(channels: Iterable[ChannelStats]) -> dict[str, Any]:
    entries = [channel_entry(c) for c in channels]
    count = sum(e["count"] for e in entries)
    periodic = sum(e["periodic_count"] for e in entries)
    return {
        "count": count,
        "periodic_count": periodic,
        "ratio": count / periodic if periodic else None,
        "dropped": sum(e["dropped"] for e in entries),
        "channels": entries,
    }


def worst(values: Iterable[float | None]) -> float | None:
    """The largest value, or None when any is unknown (a window the run never reached)."""
    vals = list(values)
    if not vals or any(v is None for v in vals):
        return None
    return max(v for v in vals if v is not None)


def build_report(sim: Any, *, wall_time_s: float, error: str | None = None) -> dict[str, Any]:
    """The report of a simulation (``engine.simulation.Simulation``), complete or not.

    Everything is over the simulated span: counts and ratios over the sampling instants
    that were simulated; tail metrics (t ≥ stop/2) are ``None`` when the run never reached
    the tail window, and a verdict ``converged`` is true only for a complete run whose tail
    metric is within the tolerance it names.
    """
    settle = getattr(sim, "settle_medium", None)
    if settle is not None:  # the led traffic played to where the kernel's events have run
        settle()
    stop = sim.stop
    complete = bool(sim.complete)
    tolerance = sim.sc.report.tolerance
    regulation: dict[str, Any] = {}
    observer_error: dict[str, Any] = {}
    for name, f in sim.followers.items():
        m = f.metrics
        tail = _finite(m.tail_max_abs_error)
        regulation[name] = {
            "max_abs_error": _finite(m.max_abs_error) if m.samples else None,
            "tail_max_abs_error": tail,
            "iae": _finite(m.iae) if m.samples else None,
            "ise": _finite(m.ise) if m.samples else None,
            "final_error": _finite(m.last_error),
            "settling_time": m.settle_candidate if m.samples else None,
            "delay": f.delay_ticks * sim.tb.tick,
            "delay_estimate": f.controller.D_hat,
            "converged": complete and tail is not None and tail <= tolerance.regulation,
        }
        tail_v = _finite(m.observer_tail_v)
        observer_error[name] = {
            "tail_max_norm": tail_v,
            "tail_max_norm_S": _finite(m.observer_tail_S),
            "converged": complete and tail_v is not None and tail_v <= tolerance.observer,
        }
    report: dict[str, Any] = {
        "schema_version": SCHEMA_VERSION,
        "scenario": sim.sc.name,
        "complete": complete,
        "stop_time": stop,
        "simulated_time": sim.simulated_time,
        "tail_start": stop / 2,
        "wall_time_s": round(wall_time_s, 3),
        "transmissions": {
            "observer": kind_entry(c.stats for c in sim.channels),
            "self": kind_entry(c.stats for c in sim.self_channels.values()),
            "sensor": kind_entry(c.stats for c in sim.sensor_channels.values()),
        },
        "regulation": {
            "agents": regulation,
            "worst_tail_max_abs_error": worst(r["tail_max_abs_error"] for r in regulation.values()),
            "tolerance": tolerance.regulation,
            "not_converged": [n for n, r in regulation.items() if not r["converged"]],
        },
        "observer_error": {
            "agents": observer_error,
            "tolerance": tolerance.observer,
            "not_converged": [n for n, r in observer_error.items() if not r["converged"]],
        },
    }
    report["network"] = network_report(sim)  # the medium and the clocks (report/network.py)
    # how each plant was stepped (docs/run-folder.md): "direct" (FMI 2.0 Co-Simulation, raw C
    # calls), "fmpy" (the general path: FMI 3.0, Model Exchange), "python" (a stand-in plant);
    # and how its control instants ran: "compiled" (engine/compiled_control.py) or why not
    paths = getattr(sim, "control_paths", {})
    report["plants"] = {
        name: {"path": getattr(f.plant, "path", "python"), "control": paths.get(name, "python")}
        for name, f in sim.followers.items()
        if hasattr(f, "plant")
    }
    if not sim.complete:  # where each plant stands after a failure (docs/run-folder.md)
        for name, f in sim.followers.items():
            t = getattr(getattr(f, "plant", None), "time", None)
            if isinstance(t, float) and name in report["plants"]:
                report["plants"][name]["time"] = t
    add_trigger_metrics(
        report["transmissions"],
        {
            "observer": [c.stats for c in sim.channels],
            "self": [c.stats for c in sim.self_channels.values()],
            "sensor": [c.stats for c in sim.sensor_channels.values()],
        },
        tail_start=stop / 2,
        simulated=sim.simulated_time,
        clocks=getattr(sim, "clocks", None),
    )
    for structure in getattr(sim, "structures", []):  # loops, agents (report/structures.py)
        key, block = structure.report()
        report[key] = block
    nodes = nodes_report(sim)  # computing nodes and the recorded schedule (report/schedule.py)
    if nodes is not None:
        report["nodes"] = nodes
    schedule = schedule_report(sim)
    if schedule is not None:
        report["schedule"] = schedule
    if error is not None:
        report["error"] = error
    return report


# ------------------------------------------------ the metrics of triggering rules (docs/triggers.md)
def degenerate(times: np.ndarray, period: float, tail_start: float, simulated: float) -> bool | None:
    """Whether a channel transmitted at every one of its sampling instants over the tail
    window [tail_start, simulated): its rule has degenerated to periodic sampling. None when
    the run never reached the tail window."""
    if simulated <= tail_start:
        return None
    tail = times[times >= tail_start]
    slack = period * (1 + 1e-6)
    if tail.size == 0 or tail[0] - tail_start >= slack or simulated - tail[-1] > slack:
        return False
    return bool(np.all(np.rint(np.diff(tail) / period) == 1))


def trigger_channel_metrics(
    entry: dict[str, Any], stats: ChannelStats, tail_start: float, simulated: float, clock: Any = None
) -> np.ndarray:
    """Add a channel's rule metrics to its entry; return its inter-event intervals (s).
    The figures in sampling periods (``min_inter_event_periods``, ``degenerate``) are in the
    sender's own periods: on its local clock ``clock``, if it has one (docs/network.md)."""
    times = np.asarray(stats.times, dtype=float)
    intervals = np.diff(times) if times.size > 1 else np.zeros(0)
    own, own_tail, own_end = times, tail_start, simulated
    if clock is not None and len(stats.local_times) == stats.count:
        own = np.asarray(stats.local_times, dtype=float)
        own_tail, own_end = clock.local(tail_start), clock.local(simulated)
    own_intervals = np.diff(own) if own.size > 1 else np.zeros(0)
    entry["average_inter_event"] = simulated / stats.count if stats.count and simulated > 0 else None
    entry["min_inter_event_periods"] = (
        round(float(own_intervals.min()) / stats.period, 6) if own_intervals.size else None
    )
    entry["tail_count"] = int(np.sum(times >= tail_start)) if simulated > tail_start else None
    entry["degenerate"] = degenerate(own, stats.period, own_tail, own_end) if simulated > tail_start else None
    return intervals


def add_trigger_metrics(
    transmissions: dict[str, Any],
    channels: dict[str, list[ChannelStats]],
    *,
    tail_start: float,
    simulated: float,
    clocks: dict[str, Any] | None = None,
) -> None:
    """Per channel: average inter-event time (simulated time / events), the observed minimum
    inter-event time in sampling periods, events in the tail window and the ``degenerate``
    flag; per kind: transmissions per second, pooled ``inter_event`` statistics, the
    smallest inter-event time in periods and the degenerate channels."""
    for kind, stats_list in channels.items():
        entry = transmissions[kind]
        pooled = [
            trigger_channel_metrics(ch, st, tail_start, simulated, (clocks or {}).get(st.sender))
            for ch, st in zip(entry["channels"], stats_list, strict=True)
        ]
        intervals = np.concatenate(pooled) if pooled else np.zeros(0)
        inter = _stats(intervals)
        periods = [ch["min_inter_event_periods"] for ch in entry["channels"]]
        known = [p for p in periods if p is not None]
        entry["per_second"] = entry["count"] / simulated if simulated > 0 else None
        entry["inter_event"] = {k: inter[k] for k in ("mean", "min", "median", "max")} if inter else None
        entry["min_inter_event_periods"] = min(known) if known else None
        entry["degenerate_channels"] = [
            f"{ch['from']}->{ch['to']}" for ch in entry["channels"] if ch["degenerate"]
        ]
