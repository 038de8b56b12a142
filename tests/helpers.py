"""Small helpers shared by the scenario-level tests."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from corpet_cosim.kernel.engine import Simulation
from corpet_cosim.network.channel import EventLog
from corpet_cosim.scenario.loader import load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"


def simulate(name: str, overrides: dict[str, Any] | None = None, stop: float | None = None) -> Simulation:
    """Run a scenario of scenarios/ in memory and return the finished simulation."""
    loaded = load_scenario(SCENARIOS / f"{name}.yaml", overrides)
    sim = Simulation(loaded, stop=stop, events=EventLog())
    try:
        sim.run()
    finally:
        sim.close()
    return sim


def tails(sim: Simulation) -> dict[str, float]:
    return {n: f.metrics.tail_max_abs_error for n, f in sim.followers.items()}


def observer_counts(sim: Simulation) -> tuple[int, int]:
    return (sum(c.stats.count for c in sim.channels), sum(c.stats.periodic_count for c in sim.channels))
