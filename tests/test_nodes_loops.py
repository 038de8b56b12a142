"""A loop's controller as a task on a computing node (docs/nodes.md): a constant response
time R is exactly an actuator channel of latency R; the control delay is the job's response
time; the schedule and the nodes report name the task LOOP.controller; bad input."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

import corpet_cosim as corpet
from corpet_cosim.agents.loop_laws import StateFeedback, register_loop_law
from corpet_cosim.cli import main
from corpet_cosim.errors import ScenarioError
from tests.helpers import FMUS, set_dotted

K = [[1.0, -4.0]]


def planar(stop: float = 2.0, **extra: Any) -> dict[str, Any]:
    """Tabuada's planar loop, sampled and sent every 10 ms (periodic rule)."""
    sc: dict[str, Any] = {
        "name": "planar-node",
        "time": {"stop": stop, "record_interval": 0.001},
        "loops": {
            "planar": {
                "plant": {
                    "fmu": str(FMUS / "Planar.fmu"),
                    "inputs": ["u"],
                    "outputs": ["x1", "x2"],
                    "start": {"x1": 1.0, "x2": -0.5},
                },
                "sensor": {"period": 0.01, "trigger": {"policy": "periodic"}},
                "controller": {"law": "state_feedback", "K": K},
                "cost": {"Q": [[1.0, 0.0], [0.0, 1.0]], "R": [[1.0]]},
            }
        },
    }
    return set_dotted(sc, extra)


def loop_columns(res: Any) -> dict[str, np.ndarray]:
    return {k: v for k, v in res.signals.items() if k.startswith("planar.") or k == "t"}


def sensor_rows(res: Any) -> list[tuple[Any, ...]]:
    ev = res.events
    keep = ev["kind"] == "loop_sensor"
    return list(zip(*(ev[c][keep].tolist() for c in ("time", "outcome", "arrival")), strict=True))


@pytest.mark.parametrize(
    "nodes, controller",
    [
        ({"ecu": {"tasks": {}}}, {"execution_time": 0.003, "priority": 1}),
        # a higher-priority task released with every sample: R = 1 ms + 2 ms, every time
        (
            {"ecu": {"tasks": {"hp": {"period": 0.01, "execution_time": 0.001, "priority": 1}}}},
            {"execution_time": 0.002, "priority": 2},
        ),
        ({"ecu": {"scheduler": "edf", "tasks": {}}}, {"execution_time": 0.003}),
    ],
    ids=["alone", "preempted", "edf"],
)
def test_constant_response_time_is_an_actuator_latency(
    nodes: dict[str, Any], controller: dict[str, Any]
) -> None:
    latency = corpet.simulate(planar(**{"loops.planar.actuator": {"latency": 0.003}}))
    on_node = planar(nodes=nodes)
    on_node["loops"]["planar"]["controller"].update({"node": "ecu", **controller})
    timed = corpet.simulate(on_node)
    a, b = loop_columns(latency), loop_columns(timed)
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    assert sensor_rows(latency) == sensor_rows(timed)
    la, lb = latency.report["loops"]["planar"], timed.report["loops"]["planar"]
    assert la["state"] == lb["state"] and la["cost"] == lb["cost"]
    assert la["control_delay"] == lb["control_delay"]
    assert lb["control_delay"]["max"] == pytest.approx(0.003, abs=1e-12)
    task = timed.report["nodes"]["ecu"]["tasks"]["planar.controller"]
    assert task["jobs"] == task["completed"] == 200
    assert task["response_time"]["max"] == pytest.approx(0.003, abs=1e-12)
    assert task["response_time"]["mean"] == pytest.approx(0.003, abs=1e-12)


def test_control_delay_is_the_jobs_response_time() -> None:
    sc = planar(
        stop=3.0,
        nodes={"ecu": {"tasks": {"hp": {"period": 0.007, "execution_time": 0.002, "priority": 1}}}},
    )
    sc["loops"]["planar"]["controller"].update(
        {"node": "ecu", "execution_time": {"uniform": [0.001, 0.003]}, "priority": 2}
    )
    res = corpet.simulate(sc)
    delay = res.report["loops"]["planar"]["control_delay"]
    task = res.report["nodes"]["ecu"]["tasks"]["planar.controller"]
    assert delay == pytest.approx(task["response_time"], abs=1e-12)
    assert task["preemptions"] > 0 and delay["max"] > 0.003  # preempted by hp at times
    assert delay["max"] <= 0.003 + 2 * 0.002 + 1e-12  # at most two hp jobs in a 7 ms window
    runs = res.report["schedule"]["cpus"]["ecu"]["runs"]
    assert {t for _, _, t in runs} == {"hp", "planar.controller"}


def test_actuator_is_sent_by_the_controllers_node_on_a_shared_medium() -> None:
    sc = planar(
        nodes={"ecu": {"tasks": {}}},
        network={"medium": {"kind": "can", "bitrate": 125000}},
    )
    sc["loops"]["planar"]["controller"].update({"node": "ecu", "execution_time": 0.001, "priority": 1})
    sc["loops"]["planar"]["actuator"] = {}
    res = corpet.simulate(sc)
    queues = res.report["network"]["medium"]["queues"]
    assert set(queues) == {"planar", "ecu"}  # the sensor's node and the controller's node
    labels = {ch for _, _, ch in res.report["schedule"]["medium"]["frames"]}
    assert labels == {"planar sensor", "planar actuator"}
    # delay = sensor frames (2 × 8 bytes: 2 frames of 1.08 ms) + 1 ms job + 1 actuator frame
    delay = res.report["loops"]["planar"]["control_delay"]
    assert delay["max"] == pytest.approx(2 * 0.00108 + 0.001 + 0.00108, abs=1e-9)


def _problems(sc: dict[str, Any]) -> str:
    with pytest.raises(ScenarioError) as exc:
        corpet.load_scenario(sc)
    return str(exc.value)


def test_bad_controller_on_a_node() -> None:
    sc = planar(nodes={"ecu": {"tasks": {"hp": {"period": 0.01, "execution_time": 0.001, "priority": 1}}}})
    ctrl = sc["loops"]["planar"]["controller"]
    bad = copy.deepcopy(sc)
    bad["loops"]["planar"]["controller"].update({"node": "ecu2", "execution_time": 0.001, "priority": 2})
    assert "unknown node 'ecu2' (nodes: ecu)" in _problems(bad)
    bad = copy.deepcopy(sc)
    bad["loops"]["planar"]["controller"].update({"node": "ecu", "priority": 2})
    assert "a controller on a node needs an execution_time" in _problems(bad)
    bad = copy.deepcopy(sc)
    bad["loops"]["planar"]["controller"].update({"node": "ecu", "execution_time": 0.001, "priority": 1})
    assert "priority 1 is also the priority of task 'hp' on node 'ecu'" in _problems(bad)
    bad = copy.deepcopy(sc)
    bad["loops"]["planar"]["controller"].update({"node": "ecu", "execution_time": 0.001})
    assert "task 'planar.controller' needs a priority under fixed_priority" in _problems(bad)
    bad = copy.deepcopy(sc)
    bad["loops"]["planar"]["controller"].update({"execution_time": 0.001})
    assert "execution_time times the controller on a node, but controller.node is not set" in _problems(bad)
    bad = copy.deepcopy(sc)
    bad["loops"]["planar"]["controller"].update(
        {"node": "ecu", "priority": 2, "execution_time": {"uniform": [0.0, 1]}}
    )
    assert "greater than 0" in _problems(bad)
    assert ctrl == {"law": "state_feedback", "K": K}


def test_a_law_that_cannot_be_timed_is_refused_on_a_node() -> None:
    def analog(cfg: Any, n_in: int, n_out: int) -> StateFeedback:
        return StateFeedback(np.array(K))

    analog.timed = False  # type: ignore[attr-defined]
    register_loop_law("analog_feedback", analog)
    sc = planar(nodes={"ecu": {"tasks": {}}})
    sc["loops"]["planar"]["controller"] = {
        "law": "analog_feedback",
        "node": "ecu",
        "execution_time": 0.001,
        "priority": 1,
    }
    assert "the law 'analog_feedback' cannot be timed as a job on a CPU" in _problems(sc)
    del sc["loops"]["planar"]["controller"]["node"]
    del sc["loops"]["planar"]["controller"]["execution_time"]
    del sc["loops"]["planar"]["controller"]["priority"]
    assert corpet.simulate(sc, stop=0.05).complete  # without a node it runs


def test_bad_input_names_file_and_line(tmp_path: Path, capsys: Any) -> None:
    sc = planar(nodes={"ecu": {"tasks": {}}})
    sc["loops"]["planar"]["controller"].update({"node": "ecux", "execution_time": 0.001, "priority": 1})
    path = tmp_path / "bad.yaml"
    text = yaml.safe_dump(sc, sort_keys=False)
    path.write_text(text)
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    line = next(k for k, row in enumerate(text.splitlines(), 1) if "node: ecux" in row)
    assert f"{path}:{line}: loops.planar.controller.node: unknown node 'ecux'" in err
    assert "Traceback" not in err


def test_truetime_servo_cost_grows_with_the_interference(fmus: Any) -> None:
    path = Path(__file__).resolve().parents[1] / "scenarios" / "truetime_servo.yaml"
    costs, delays = [], []
    for share in (0.01, 0.4, 0.7):
        res = corpet.simulate(path, overrides={"nodes.noise.traffic.share": share})
        loop = res.report["loops"]["servo"]
        costs.append(loop["cost"])
        delays.append(loop["control_delay"]["mean"])
        ecu = res.report["nodes"]["ecu"]
        assert set(ecu["tasks"]) == {"hp", "servo.controller"}
        assert ecu["tasks"]["hp"]["response_time"]["max"] == pytest.approx(0.002)  # highest priority
        assert res.report["nodes"]["noise"]["traffic"]["share"] == share
    assert costs[0] < costs[1] < costs[2] and delays[0] < delays[1] < delays[2]
    assert costs[2] > 100 * costs[0]  # the loop no longer converges


def test_an_aborted_controller_job_gives_no_output() -> None:
    sc = planar(stop=0.5, nodes={"ecu": {"tasks": {}}})
    sc["loops"]["planar"]["controller"].update(
        {"node": "ecu", "execution_time": 0.012, "priority": 1, "overrun": "abort"}
    )
    res = corpet.simulate(sc)
    task = res.report["nodes"]["ecu"]["tasks"]["planar.controller"]
    assert task["aborted"] == task["deadline_misses"] == 49  # the 50th's deadline is the stop
    assert task["completed"] == 0 and task["queued"] == 0  # each aborted at the next release
    assert res.report["loops"]["planar"]["control_delay"] is None
    assert np.all(res.signals["planar.u"] == 0.0)  # the plant holds its initial input


def test_a_skipped_sample_is_not_computed() -> None:
    sc = planar(stop=0.5, nodes={"ecu": {"tasks": {}}})
    sc["loops"]["planar"]["controller"].update(
        {"node": "ecu", "execution_time": 0.015, "priority": 1, "overlap": "skip", "deadline": 0.02}
    )
    res = corpet.simulate(sc)
    task = res.report["nodes"]["ecu"]["tasks"]["planar.controller"]
    # a job every 20 ms (the sample between is dropped): 0, 20, …, 480 ms
    assert (task["jobs"], task["skipped"], task["completed"]) == (25, 25, 25)
    delay = res.report["loops"]["planar"]["control_delay"]
    assert delay["mean"] == pytest.approx(0.015) and delay["max"] == pytest.approx(0.015)


def test_preflight_gives_worst_case_response_times() -> None:
    path = Path(__file__).resolve().parents[1] / "scenarios" / "truetime_servo.yaml"
    checks = corpet.Simulation(corpet.load_scenario(path)).checks
    ecu = checks.facts["nodes"]["ecu"]
    # hp: 2 ms every 7 ms above the controller (worst 2 ms, sporadic ≥ 10 ms apart):
    # R = 2 + ⌈R/7⌉·2 → 4 → 4 ms
    assert ecu["response_times"] == {"hp": pytest.approx(0.002), "servo.controller": pytest.approx(0.004)}
    assert ecu["worst_utilization"] == pytest.approx(2 / 7 + 2 / 10)
    assert not any("node ecu" in w for w in checks.warnings)
    sc = planar(nodes={"ecu": {"tasks": {"a": {"period": 0.005, "execution_time": 0.002, "priority": 1}}}})
    sc["loops"]["planar"]["controller"].update(
        {"node": "ecu", "execution_time": {"uniform": [0.001, 0.007]}, "priority": 2}
    )
    checks = corpet.Simulation(corpet.load_scenario(sc)).checks
    assert checks.facts["nodes"]["ecu"]["response_times"]["planar.controller"] is None
    assert any("planar.controller can miss a deadline" in w for w in checks.warnings)
