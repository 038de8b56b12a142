"""A sampling clock's observer channels decided in one compiled call (engine/sampling.py)
against each channel sampling by itself (``Channel.sample`` in channel order, what the
batch replaces): every signal, every event and every report number must agree exactly."""

from __future__ import annotations

import numpy as np
import pytest
from test_compiled_control import RAGGED, _numbers

from corpet_cosim.api import Simulation, load_scenario
from corpet_cosim.engine import sampling
from corpet_cosim.network.trigger import Always
from helpers import SCENARIOS, event_log, run_to_end


def _one_by_one(self, tick):
    for ch in self.channels:
        ch.sample(tick)


def _run(loaded, stop, batched, monkeypatch, midway=None):
    with monkeypatch.context() as m:
        if not batched:
            m.setattr(sampling.ClockBatch, "sample", _one_by_one)
        sim = Simulation(loaded, stop=stop)
        result, error = run_to_end(sim, midway)
    return sim, result, error


def _assert_same(loaded, stop, monkeypatch, midway=None):
    (a_sim, a, a_err), (b_sim, b, b_err) = (
        _run(loaded, stop, batched, monkeypatch, midway) for batched in (False, True)
    )
    assert str(a_err) == str(b_err)
    for name, column in a.signals.items():
        np.testing.assert_array_equal(column, b.signals[name], err_msg=name)
    assert event_log(a_sim) == event_log(b_sim)
    assert _numbers(a.report) == _numbers(b.report)
    return b_sim, b


CASES = {
    "paper, lossy, no ack": ("paper_matched_delay.yaml", {"network.loss": 0.2, "network.ack": False}),
    "in-degrees 1 to 3, latency and loss": ("paper_matched_delay.yaml", RAGGED),
    "CAN bus, float32 payloads": ("can_bus.yaml", {"network.medium.encoding": "float32"}),
    "a diverging follower": ("paper_matched_delay.yaml", {"followers.agents.f2.gain": 3}),
}


@pytest.mark.parametrize("case", list(CASES))
def test_decisions_in_one_call_are_those_of_each_channel_alone(paper, monkeypatch, case):
    name, overrides = CASES[case]
    loaded = load_scenario(SCENARIOS / name, overrides)
    decided = []
    real = sampling.ClockBatch.__init__

    def spied(self, sim, channels):
        real(self, sim, channels)
        decided.append(len(self.decided))

    monkeypatch.setattr(sampling.ClockBatch, "__init__", spied)
    sim, result = _assert_same(loaded, 3.0, monkeypatch)
    # every observer channel of these scenarios is decided in the batch (8 or 11 of them)
    assert sum(decided[len(decided) // 2 :]) == len(sim.channels) + len(sim.self_channels)
    assert result.report["transmissions"]["observer"]["count"] > 0


def test_a_rule_set_on_a_channel_during_the_run_takes_the_generic_cycle(paper, monkeypatch):
    """After 1.5 s, f1 → f2 transmits at every sample (a rule set from Python): the batch
    leaves that channel to ``Channel.sample`` and decides the others."""

    def swap(sim):
        ch = next(c for c in sim.channels if (c.sender, c.receiver) == ("f1", "f2"))
        ch.trigger = Always()

    loaded = load_scenario(SCENARIOS / "paper_matched_delay.yaml")
    sim, _ = _assert_same(loaded, 3.0, monkeypatch, midway=swap)
    swapped = next(c for c in sim.channels if (c.sender, c.receiver) == ("f1", "f2"))
    assert swapped.stats.count > 1.5 / 0.02  # every sample of the second half transmitted
