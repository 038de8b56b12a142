"""Sweep benchmark: an 8-point grid of the observer scenario on 2 dask workers vs serially.

    .venv/bin/python benchmarks/sweep_bench.py

Prints both wall times and their ratio, measured in this run, and the ratio of a point's
own wall time (report.json ``wall_time_s``) inside a worker to the same point alone. The serial baseline runs
the same eight points one after the other in this process (JIT compiled once), so the
ratio includes dask's start-up and each worker's own compilation.
"""

from __future__ import annotations

import csv
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from corpet_cosim.api import run_to_folder  # noqa: E402
from corpet_cosim.fmu.build import build_all  # noqa: E402
from corpet_cosim.sweep.grid import expand  # noqa: E402
from corpet_cosim.sweep.run import sweep  # noqa: E402

GRID = {"observer.trigger.delta_v": [0.05, 0.1, 0.2, 0.4], "observer.kappa2": [2, 3]}


def main() -> None:
    import argparse

    parser = argparse.ArgumentParser()
    parser.add_argument("--stop", type=float, default=20.0, help="simulated time of each point (s)")
    stop = parser.parse_args().stop
    build_all(ROOT)
    with tempfile.TemporaryDirectory() as tmp:
        text = (ROOT / "scenarios" / "paper_observer.yaml").read_text()
        scenario = Path(tmp) / "observer.yaml"
        text = text.replace("stop: 20.0", f"stop: {stop}")
        scenario.write_text(text.replace("../fmus/", f"{ROOT / 'fmus'}/"))
        t0 = time.perf_counter()
        alone = []
        for p in expand(GRID):
            folder = Path(tmp) / f"serial{p.index}"
            out = run_to_folder(scenario, folder, overrides=p.overrides, figures=False)
            alone.append(out.report["wall_time_s"])
        serial = time.perf_counter() - t0
        t0 = time.perf_counter()
        result = sweep(scenario, GRID, Path(tmp) / "sweep", workers=2, quiet=True)
        parallel = time.perf_counter() - t0
        with (Path(tmp) / "sweep" / "sweep.csv").open() as fh:
            inside = [float(row["wall_time_s"]) for row in csv.DictReader(fh)]
    assert result["failed"] == 0
    print(
        f"8-point sweep of paper_observer ({stop:g} s each): serial {serial:.1f} s, "
        f"2 dask workers {parallel:.1f} s, speed-up {serial / parallel:.2f}x"
    )
    # a point's own wall time (report.json wall_time_s) inside a worker vs alone, same points
    print(
        f"a point inside a dask worker / the same point alone: {sum(inside) / sum(alone):.2f} "
        f"(mean {sum(inside) / len(inside):.2f} s vs {sum(alone) / len(alone):.2f} s; target ≤ 1.1)"
    )


if __name__ == "__main__":
    main()
