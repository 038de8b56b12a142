"""The direct path of FMI 2.0 Co-Simulation plants (raw C calls) against the general path.

Both make the same FMI calls in the same order, so the trajectories must agree bit for bit;
the report names the path each plant took.
"""

from __future__ import annotations

import math

import pytest

from corpet_cosim.engine.simulation import Simulation
from corpet_cosim.errors import FmuCallError
from corpet_cosim.fmu.archive import open_fmu
from corpet_cosim.fmu.plant import Plant
from corpet_cosim.report.summary import build_report
from corpet_cosim.scenario.loader import load_scenario


def _plant(path, agent, **kw):
    archive = open_fmu(path)
    params = {"a": 1.0}
    return Plant(archive, agent=agent, inputs=["u"], outputs=["x"], start={"x": 0.7}, parameters=params, **kw)


def _general(plant: Plant) -> Plant:
    """The same plant forced onto the general path (the class's own ``_step_to``)."""
    del plant._step_to
    plant.path = "fmpy"
    return plant


def test_direct_and_general_paths_agree_bit_for_bit(fmus):
    fmu = fmus / "FirstOrderNonlinear.fmu"
    direct = _plant(fmu, "d")
    general = _general(_plant(fmu, "g"))
    assert direct.path == "direct"
    traj = {"d": [], "g": []}
    for k in range(1, 2001):  # uneven steps, an input that changes every few steps
        t = k * 1e-3 + (k % 3) * 1e-4
        u = -2.0 * math.sin(0.01 * (k // 4))
        for name, p in (("d", direct), ("g", general)):
            p.set_input(0, u)
            p.step_to(t)
            traj[name].append(p.output())
    assert traj["d"] == traj["g"]
    assert len(set(traj["d"])) > 1000  # a trajectory that moves, not a constant
    direct.close()
    general.close()


def test_model_exchange_takes_the_general_path(fmus):
    plant = _plant(fmus / "FirstOrderNonlinear.fmu", "m", interface="me")
    assert plant.path == "fmpy"
    plant.close()


def test_a_failing_step_on_either_path_is_the_same_error(fmus):
    messages = []
    for force_general in (False, True):
        plant = Plant(
            open_fmu(fmus / "FaultyPlant.fmu"),
            agent="f7",
            inputs=["u"],
            outputs=["x"],
            parameters={"failAt": 0.5, "failMode": 2.0},
        )
        if force_general:
            _general(plant)
        plant.step_to(0.25)
        with pytest.raises(FmuCallError) as info:
            plant.step_to(1.0)
        messages.append((str(info.value), info.value.status, info.value.time))
        plant.close()
    assert messages[0] == messages[1]
    assert messages[0][1] == 3 and messages[0][2] == 0.25  # fmi2Error, at the step's start


def test_report_names_each_plants_path(paper):
    sim = Simulation(load_scenario(paper / "paper_matched_delay.yaml"), stop=0.01)
    sim.run()
    report = build_report(sim, wall_time_s=0.0)
    sim.close()
    assert report["plants"] == {
        name: {"path": "direct", "control": "compiled"} for name in ("f1", "f2", "f3", "f4")
    }
