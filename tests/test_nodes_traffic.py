"""Interfering traffic led by the CAN bus (``CanBus.adopt``, docs/nodes.md): the bus plays a
top-priority source's arrivals and frames without an event per arrival and frame; every
frame, frames.csv row, queue statistic, count and signal is the one the source gives with
an event per arrival and per frame (the same run with adoption refused)."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

import corpet_cosim as corpet
from corpet_cosim.engine import simulation
from corpet_cosim.network.media.can import CanBus
from tests.helpers import set_dotted

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "truetime_servo.yaml"


def servo(stop: float, **overrides: Any) -> dict[str, Any]:
    sc = yaml.safe_load(SCENARIO.read_text(encoding="utf-8"))
    sc["loops"]["servo"]["plant"]["fmu"] = str(SCENARIO.parent / sc["loops"]["servo"]["plant"]["fmu"])
    sc["time"]["stop"] = stop
    return set_dotted(sc, overrides)


def without_wall_time(report: dict[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(report)
    out.pop("wall_time_s", None)
    return out


def run(sc: dict[str, Any], monkeypatch: pytest.MonkeyPatch, *, lead: bool) -> tuple[Any, list[bool]]:
    """The run, and for each CAN bus built whether it led a traffic source."""
    led: list[bool] = []
    original = simulation.Simulation.finish

    def finish(self: Any) -> None:
        if isinstance(self.medium, CanBus) and not self.finished:
            led.append(self.medium._lead is not None)
        original(self)

    with monkeypatch.context() as m:
        m.setattr(simulation.Simulation, "finish", finish)
        if not lead:
            m.setattr(CanBus, "adopt", lambda self, source: False)
        res = corpet.simulate(copy.deepcopy(sc))
    return res, led


def assert_same(a: Any, b: Any) -> None:
    assert without_wall_time(a.report) == without_wall_time(b.report)
    assert a.frames == b.frames
    assert a.signals.keys() == b.signals.keys()
    for key in a.signals:
        np.testing.assert_array_equal(a.signals[key], b.signals[key])
    for key in a.events:
        np.testing.assert_array_equal(a.events[key], b.events[key])


CASES = {
    # the scenario as shipped (Poisson, 30 % of the bus), stopped in the middle of a frame
    "poisson 0.3": ({}, 0.7531),
    # periodic arrivals that collide with the loop's messages, most of the bus
    "periodic 0.6": ({"nodes.noise.traffic.arrivals": "periodic", "nodes.noise.traffic.share": 0.6}, 0.5),
    # more than the bus carries: the queues fill up and drop (the oldest waiting message)
    "overload, drop_oldest": (
        {
            "nodes.noise.traffic.share": 0.95,
            "network.medium.queue_limit": 2,
            "network.medium.queue_policy": "drop_oldest",
        },
        0.6,
    ),
    # state messages superseded by newer ones, one-byte frames
    "replace_pending": (
        {
            "nodes.noise.traffic.share": 0.8,
            "nodes.noise.traffic.bytes": 20,
            "network.medium.replace_pending": True,
        },
        0.4,
    ),
    # loss on the network: the loop's frames are corrupted, the traffic's are not
    "lossy loop frames": ({"network.loss": 0.2, "nodes.noise.traffic.share": 0.5}, 0.5),
}


@pytest.mark.parametrize("case", list(CASES))
def test_led_traffic_is_the_traffic_of_an_event_per_arrival_and_frame(
    case: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    overrides, stop = CASES[case]
    sc = servo(stop, **overrides)
    led, led_flags = run(sc, monkeypatch, lead=True)
    events, event_flags = run(sc, monkeypatch, lead=False)
    assert led_flags == [True] and event_flags == [False]
    traffic = led.report["nodes"]["noise"]["traffic"]
    assert traffic["messages"] > 10 and traffic["delivered"] > 0  # the case has traffic to compare
    assert_same(led, events)


def test_the_bus_leads_only_a_source_nothing_can_tell_from_events(monkeypatch: pytest.MonkeyPatch) -> None:
    # a priority below the loop's sensor (2): its frames lose arbitrations, it stays events
    _, flags = run(servo(0.2, **{"nodes.noise.traffic.priority": 5}), monkeypatch, lead=True)
    assert flags == [False]
    # the controller's node (it also sends the actuator) interfering: one queue, stays events
    sc = servo(0.2)
    sc["nodes"]["ecu"]["traffic"] = sc["nodes"].pop("noise")["traffic"]
    res, flags = run(sc, monkeypatch, lead=True)
    assert flags == [False]
    assert res.report["nodes"]["ecu"]["traffic"]["messages"] > 0


@pytest.mark.parametrize(("phase", "order"), [("SAMPLE", ["a", "b", "c"]), ("CPU", ["a", "c", "b"])])
def test_a_cpu_phase_offer_at_a_frame_end_waits_for_the_next_decision(phase: str, order: list[str]) -> None:
    """docs/nodes.md, Time and order: the bus decides in the DELIVER phase, a CPU's jobs
    send in the later CPU phase. Frame a ends at d; c (low priority) is queued meanwhile; b
    (the highest priority) is offered at d — in the SAMPLE phase it takes part in the
    arbitration at d and wins it, in the CPU phase (a job completing at d) it waits for c."""
    import simpy

    from corpet_cosim.engine.timebase import Phase, Scheduler, TimeBase
    from corpet_cosim.network.link import Impairments
    from corpet_cosim.scenario.schema import MediumConfig

    env = simpy.Environment()
    tb = TimeBase(1e-6)
    sched = Scheduler(env, tb, 100_000)
    bus = CanBus(MediumConfig.model_validate({"kind": "can", "bitrate": 125000}), sched, tb.tick, 100_000)
    priorities = {"a": 5, "b": 1, "c": 9}
    ports = {n: bus.port(n, prio, Impairments(), 1, k) for k, (n, prio) in enumerate(priorities.items())}
    sent: list[str] = []

    def send(name: str) -> None:
        msg = type("M", (), {"tick": int(env.now), "nbytes": 8, "channel": None})()
        ports[name].send(msg, lambda m, t, n=name: sent.append(n), lambda m, cause: None)

    d = bus.frame_ticks(8)
    sched.call_at(0, Phase.SAMPLE, lambda: send("a"))
    sched.call_at(1, Phase.SAMPLE, lambda: send("c"))
    sched.call_at(d, Phase[phase], lambda: send("b"))
    env.run(until=100_000)
    assert sent == order


@pytest.mark.parametrize(("fail_at", "mode"), [(0.250641, 2.0), (0.4113, 3.0), (0.12, 1.0)])
def test_a_run_that_fails_keeps_the_led_traffic_up_to_the_failure(
    fail_at: float, mode: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The plant fails mid-run (an FMI error, a discard, a NaN output): the report and
    frames.csv of what was simulated are the same with the bus leading the traffic as with
    an event per arrival and frame — the led traffic is played to where the kernel's
    events ran (the failure's own instant included), not to the report's span."""
    from tests.helpers import FMUS

    sc = servo(1.0)
    sc["loops"]["servo"]["plant"] = {
        "fmu": str(FMUS / "FaultyPlant.fmu"),
        "inputs": ["u"],
        "outputs": ["x"],
        "start": {"x": 1.0},
        "parameters": {"a": -1.0, "failAt": fail_at, "failMode": mode},
    }
    led, flags = run(sc, monkeypatch, lead=True)
    events, _ = run(sc, monkeypatch, lead=False)
    assert flags == [True] and led.report["error"] is not None and not led.report["complete"]
    assert led.report["nodes"]["noise"]["traffic"]["messages"] > 5
    assert_same(led, events)


def test_a_stepped_run_reports_the_led_traffic_as_far_as_it_ran(monkeypatch: pytest.MonkeyPatch) -> None:
    """``Simulation.run(until)`` then ``report()``: the medium's counts cover every event
    the kernel ran (instants ≤ until), as with an event per frame."""

    def stepped(lead: bool) -> list[Any]:
        out = []
        with monkeypatch.context() as m:
            if not lead:
                m.setattr(CanBus, "adopt", lambda self, source: False)
            with corpet.Simulation(corpet.load_scenario(servo(0.5))) as sim:
                for until in (0.0731, 0.198029, 0.3):
                    sim.run_safely(until)
                    out.append((without_wall_time(sim.report()), sim.recorder.frames()))
        return out

    led, events = stepped(True), stepped(False)
    assert led == events
    assert led[1][0]["network"]["medium"]["frames"] > led[0][0]["network"]["medium"]["frames"] > 0
