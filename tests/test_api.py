"""The Python API: simulate, Result, Simulation stepping, scenarios as mappings, plug-in rules."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
import yaml
from doubles import first_order, function_plants
from pydantic import Field

import corpet_cosim as corpet
from corpet_cosim.network.trigger import Always, TriggerParams, unregister_trigger
from helpers import SCENARIOS

MATCHED = SCENARIOS / "paper_matched_delay.yaml"


def _pure(name: str = "paper_matched_delay", **kw):
    """A simulation of a paper scenario with Python ODE plants (no FMU needed)."""
    loaded = corpet.load_scenario(SCENARIOS / f"{name}.yaml", kw.pop("overrides", None))
    return corpet.Simulation(loaded, plants=function_plants(first_order()), **kw)


def test_simulate_returns_arrays_and_the_report(fmus):
    res = corpet.simulate(MATCHED, stop=2.0, overrides={"followers.defaults.delay": 0.2})
    assert res.complete and res.error is None
    assert res.report["simulated_time"] == 2.0 and res.report["stop_time"] == 2.0
    t = res.signals["t"]
    assert len(t) == 201 and t[0] == 0.0 and t[-1] == pytest.approx(2.0)  # one row per 0.01 s, both ends
    assert np.allclose(res.signals["e_f1"], res.signals["y_f1"] - res.signals["y0"], atol=1e-8)
    assert res.report["regulation"]["agents"]["f1"]["delay"] == pytest.approx(0.2)
    ev = res.events
    assert list(ev) == ["time", "kind", "from", "to", "outcome", "cause", "arrival", "bytes"]
    assert np.all(np.diff(ev["time"]) >= 0)
    n_obs = res.report["transmissions"]["observer"]["count"] + res.report["transmissions"]["self"]["count"]
    assert len(ev["time"]) == n_obs
    assert set(ev["bytes"]) == {7 * 8}  # Ŝ (4), v̂ (2), t̄ (1) as float64


def test_save_writes_what_corpet_run_streams(fmus, tmp_path):
    res = corpet.simulate(MATCHED, stop=1.5)
    saved = res.save(tmp_path / "saved", figures=False)
    streamed = corpet.run_to_folder(MATCHED, tmp_path / "streamed", stop=1.5, figures=False).out_dir
    for name in ("signals.csv", "events.csv", "scenario.resolved.yaml"):
        assert (saved / name).read_bytes() == (streamed / name).read_bytes(), name
    a = json.loads((saved / "report.json").read_text())
    b = json.loads((streamed / "report.json").read_text())
    a.pop("wall_time_s"), b.pop("wall_time_s")
    assert a == b


def test_simulate_writes_no_file(fmus, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    corpet.simulate(MATCHED, stop=0.2)
    assert os.listdir(tmp_path) == []


def test_a_mapping_is_a_scenario(fmus):
    data = yaml.safe_load(MATCHED.read_text())
    a = corpet.simulate(data, base_dir=SCENARIOS, stop=1.0)
    b = corpet.simulate(MATCHED, stop=1.0)
    assert a.report["scenario"] == b.report["scenario"]
    for k in b.signals:
        assert np.array_equal(a.signals[k], b.signals[k]), k
    assert data["time"]["stop"] == 20.0  # the caller's mapping is not changed


@pytest.mark.pure
def test_bad_input_raises_scenario_error_with_every_problem():
    with pytest.raises(corpet.ScenarioError) as err:
        corpet.simulate(MATCHED, overrides={"observer.kappa1": -1, "observer.trigger.policy": "nope"})
    text = str(err.value)
    assert "observer.kappa1" in text and "observer.trigger.policy" in text and "'petm'" in text


@pytest.mark.pure
def test_stepping_equals_one_run():
    straight = _pure(stop=3.0)
    straight.run()
    stepped = _pure(stop=3.0)
    stepped.run(until=1.0)
    assert stepped.time == pytest.approx(1.0) and not stepped.complete
    mid = stepped.followers["f1"].observer.v_hat.copy()
    assert np.linalg.norm(mid) > 0.1  # the observer has moved off its zero start
    stepped.run(until=2.5)
    stepped.run()
    assert stepped.complete
    a, b = straight.result(), stepped.result()
    for k in a.signals:
        assert np.array_equal(a.signals[k], b.signals[k]), k
    for k in a.events:
        assert np.array_equal(a.events[k], b.events[k], equal_nan=k == "arrival"), k


@pytest.mark.pure
def test_interrupt_belongs_to_one_simulation():
    a, b = _pure(stop=1.0), _pure(stop=1.0)
    a.interrupt.request()
    assert not a.run_safely()
    assert a.interrupted and a.report()["complete"] is False and a.report()["error"] == "interrupted"
    assert not b.run_safely() and b.complete and b.error is None


@pytest.mark.pure
def test_a_run_time_failure_is_a_result_naming_agent_and_time():
    sim = _pure(overrides={"followers.defaults.gain": 5.0, "followers.defaults.divergence_limit": 5.0})
    with sim:
        sim.run_safely()
        res = sim.result()
    assert not res.complete
    assert res.error is not None and "agent f" in res.error and "diverged" in res.error
    t_fail = res.report["simulated_time"]
    assert 0 < t_fail < 10.0
    assert res.signals["t"][-1] <= t_fail + 0.01  # every row computed up to the failure is there


def test_function_plant_matches_the_fmu(fmus):
    fmu = corpet.simulate(MATCHED, stop=2.0)
    sim = _pure(stop=2.0)
    with sim:
        sim.run()
        sim.finish()
        pure = sim.result()
    for k in fmu.signals:
        assert np.max(np.abs(fmu.signals[k] - pure.signals[k])) <= 1e-9, k
    assert fmu.report["transmissions"] == pure.report["transmissions"]


@pytest.mark.pure
def test_to_pandas():
    pd = pytest.importorskip("pandas")
    sim = _pure(stop=0.5)
    sim.run()
    sig, ev = sim.result().to_pandas()
    assert isinstance(sig, pd.DataFrame) and list(sig.columns)[:4] == ["t", "v1", "v2", "y0"]
    assert len(ev) == len(sim.result().events["time"])


class EveryOtherParams(TriggerParams):
    policy: str = Field("every_other", description="fire at every second sampling instant")


class EveryOther(Always):
    """A stateful test rule: fires at every second instant it is asked about."""

    def __init__(self) -> None:
        self.asked = 0

    def fires(self, tau, errors, scales):
        self.asked += 1
        return self.asked % 2 == 0


@pytest.mark.pure
def test_a_rule_registered_from_python_runs_with_one_instance_per_channel():
    from typing import Literal

    class Params(TriggerParams):
        policy: Literal["every_other"] = Field("every_other", description="every second instant")

    corpet.register_trigger("every_other", lambda params, kind: EveryOther(), Params)
    try:
        sim = _pure("paper_observer", overrides={"observer.trigger": {"policy": "every_other"}}, stop=2.0)
        sim.run()
    finally:
        unregister_trigger("every_other")
    for ch in sim.all_channels():
        k = ch.stats.samples  # the first instant always sends; then instants 2, 4, ... of the rest
        assert ch.stats.count == 1 + (k - 1) // 2, (ch.sender, ch.receiver)
    assert sim.all_channels()[0].stats.samples == 200


@pytest.mark.pure
def test_register_trigger_checks_its_schema():
    with pytest.raises(TypeError, match="Literal"):
        corpet.register_trigger("loose", lambda p, k: Always(), EveryOtherParams)


@pytest.mark.pure
def test_a_control_law_registered_from_python_replaces_the_predictor():
    """A proportional law without prediction or feed-forward, U = K (x − F v̂): the registry
    hands it each follower's gains, and the engine drives it like the paper's law."""
    from corpet_cosim.agents.laws import register_law, unregister_law

    class Proportional:
        def __init__(self, model, gains, D_hat, dt, F, config):
            self.K, self.F, self.D_hat, self.last_output = float(gains[0]), F, 0.0, 0.0

        def update(self, x, S_hat, v_hat):
            self.last_output = self.K * (float(x[0]) - float(self.F @ v_hat))
            return self.last_output

        def delayed_input(self):
            return self.last_output

    register_law("proportional", Proportional)
    try:
        sim = _pure(overrides={"controller.law": "proportional"}, stop=0.5)
        sim.run()
        res = sim.result()
    finally:
        unregister_law("proportional")
    s = res.signals
    expected = -5.0 * (s["y_f1"] - s["vhat1_f1"])
    # every recorded row but the last (at the stop time, where no control instant runs)
    assert np.allclose(s["U_f1"][:-1], expected[:-1], atol=1e-9)
    with pytest.raises(corpet.ScenarioError, match="unknown control law 'proportional'"):
        corpet.load_scenario(MATCHED, {"controller.law": "proportional"})


@pytest.mark.parametrize("compiled", [True, False])
def test_an_observers_arrays_are_updated_in_place_between_runs(fmus, compiled):
    """docs/api.md: what is read between ``run`` calls is the observer's own array, which the
    run goes on updating (both paths), so a value to keep is copied."""
    loaded = corpet.load_scenario(MATCHED)
    with corpet.Simulation(loaded, stop=2.0, compiled_control=compiled) as sim:
        sim.run(until=1.0)
        obs = sim.followers["f2"].observer
        held, kept = obs.v_hat, obs.v_hat.copy()
        sim.run()
        assert obs.v_hat is held and not np.array_equal(held, kept)
