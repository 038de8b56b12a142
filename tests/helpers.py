"""Small helpers shared by the scenario-level tests."""

from __future__ import annotations

import io
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from corpet_cosim.api import Simulation, load_scenario
from corpet_cosim.engine.recorder import write_events_csv

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
FMUS = SCENARIOS.parent / "fmus"


def simulate(name: str, overrides: dict[str, Any] | None = None, stop: float | None = None) -> Simulation:
    """Run a scenario of scenarios/ in memory and return the finished simulation."""
    loaded = load_scenario(SCENARIOS / f"{name}.yaml", overrides)
    sim = Simulation(loaded, stop=stop)
    try:
        sim.run()
        sim.finish()
    finally:
        sim.close()
    return sim


def scenario_copy(
    folder: Path,
    name: str,
    stop: float | str,
    edit: Callable[[str], str] | None = None,
    *,
    filename: str | None = None,
    relative_fmus: bool = False,
) -> Path:
    """A copy of ``scenarios/NAME.yaml`` in ``folder`` with another stop time, its FMU paths
    made absolute (or kept relative to the copy), and ``edit`` applied to the text.
    The one place where tests derive a scenario file from a paper scenario."""
    text = (SCENARIOS / f"{name}.yaml").read_text().replace("stop: 20.0", f"stop: {stop}")
    folder.mkdir(parents=True, exist_ok=True)
    fmus = Path(os.path.relpath(FMUS, folder)) if relative_fmus else FMUS
    text = text.replace("../fmus/", f"{fmus}/")
    path = folder / (filename or f"{name}.yaml")
    path.write_text(edit(text) if edit is not None else text)
    return path


def export_python_fmu(tool: str, source: str, folder: Path, model: str) -> Path:
    """Build ``folder/MODEL.fmu`` from a Python slave class with an exporter package
    (``pythonfmu`` for FMI 2.0, ``pythonfmu3`` for FMI 3.0)."""
    import subprocess
    import sys

    script = folder / f"{model.lower()}.py"
    script.write_text(source)
    subprocess.run(
        [sys.executable, "-m", tool, "build", "-f", str(script), "-d", str(folder)],
        check=True,
        capture_output=True,
    )
    return folder / f"{model}.fmu"


def run_to_end(sim: Simulation, midway: Callable[[Simulation], None] | None = None) -> tuple[Any, Any]:
    """Run ``sim`` to its stop (with ``midway``: to half its stop, call it, then on), finish,
    close; (the result, the run-time error or None)."""
    from corpet_cosim.errors import CorpetError

    error = None
    try:
        if midway is not None:
            sim.run(until=sim.stop / 2)
            midway(sim)
        sim.run()
    except CorpetError as exc:
        error = exc
    sim.finish()
    result = sim.result()
    sim.close()
    return result, error


def event_log(sim: Simulation) -> str:
    """The events.csv text of a finished in-memory simulation."""
    buf = io.StringIO()
    write_events_csv(buf, sim.result().events)
    return buf.getvalue()


def tails(sim: Simulation) -> dict[str, float]:
    out = {}
    for n, f in sim.followers.items():
        tail = f.metrics.tail_max_abs_error
        assert tail is not None, f"{n}: the run never reached its tail window"
        out[n] = tail
    return out


def observer_counts(sim: Simulation) -> tuple[int, int]:
    return (sum(c.stats.count for c in sim.channels), sum(c.stats.periodic_count for c in sim.channels))


def set_dotted(sc: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """``sc`` with each ``"a.b.c": value`` of ``overrides`` set (missing levels made)."""
    for key, value in overrides.items():
        node: Any = sc
        *path, last = key.split(".")
        for part in path:
            node = node.setdefault(part, {})
        node[last] = value
    return sc
