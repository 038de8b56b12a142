"""Computing nodes: their cost in run time, and the servo sweep of the README (docs/nodes.md).

    .venv/bin/python benchmarks/nodes_bench.py [--repeat N] [--stop T]   # target: ≤ 1.3×
    .venv/bin/python benchmarks/nodes_bench.py --instructions [--stop T] # the same, in instructions
    .venv/bin/python benchmarks/nodes_bench.py --sweep                   # the README's table
    .venv/bin/python benchmarks/nodes_bench.py --rta                     # RTA and EDF tables

The ratio times the in-process simulation of ``scenarios/truetime_servo.yaml`` (a loop on
CAN, its controller a job on ``ecu`` beside a higher-priority task, the interfering node's
traffic) and of the same without the traffic against the same scenario without ``nodes``
(the controller acting at the delivery, no CPU, no interfering traffic), alternating,
best of N, in process CPU time, and the events each run schedules. ``--instructions``
counts instead the instructions each simulation executes (valgrind's callgrind, in a
process of its own per variant: a run of T minus a run of 0.01 s, which leaves the
simulation's own count): repeatable to a fraction of a percent whatever else the machine
does, where CPU times on a shared machine move by tens of percent (it takes a few minutes;
valgrind must be installed). ``--sweep`` runs the scenario over the interfering node's bus
share and prints the control cost, the control delay and the bus load per share (the same
points as ``corpet sweep scenarios/truetime_servo.yaml --set
nodes.noise.traffic.share=...``). ``--rta`` prints, for the task sets of
``tests/test_nodes.py``, the Joseph–Pandya response times against the largest simulated
ones (synchronous release, two hyperperiods), and EDF's deadline misses below and above
U = 1. Not part of the test suite.
"""

from __future__ import annotations

import argparse
import copy
import re
import shutil
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from corpet_cosim.api import simulate  # noqa: E402

SCENARIO = ROOT / "scenarios" / "truetime_servo.yaml"
SHARES = (0.01, 0.2, 0.4, 0.5, 0.6, 0.7, 0.8)


def scenarios() -> tuple[dict[str, Any], dict[str, Any]]:
    """(with nodes, the same without them)."""
    data = yaml.safe_load(SCENARIO.read_text(encoding="utf-8"))
    plain = copy.deepcopy(data)
    del plain["nodes"]
    ctrl = plain["loops"]["servo"]["controller"]
    for key in ("node", "execution_time", "priority"):
        del ctrl[key]
    return data, plain


def timed(
    sc: dict[str, Any], stop: float | None, overrides: dict[str, Any] | None = None
) -> tuple[float, Any]:
    t0 = time.process_time()  # CPU time: less disturbed by the other processes of a shared machine
    res = simulate(sc, stop=stop, overrides=overrides, base_dir=SCENARIO.parent)
    return time.process_time() - t0, res


def variants() -> dict[str, dict[str, Any]]:
    """The scenario without nodes, with the CPU's tasks only, and with all its nodes."""
    with_nodes, plain = scenarios()
    cpu_only = copy.deepcopy(with_nodes)
    del cpu_only["nodes"]["noise"]  # the CPU's tasks only: no interfering traffic on the bus
    return {"without nodes": plain, "CPU nodes (no traffic)": cpu_only, "all nodes": with_nodes}


def ratio(repeat: int, stop: float) -> None:
    runs = variants()
    with_nodes = runs["all nodes"]
    timed(with_nodes, 0.5)  # load the FMU code and warm caches
    best = dict.fromkeys(runs, float("inf"))
    for _ in range(repeat):
        for key, sc in runs.items():
            wall, _res = timed(sc, stop)
            best[key] = min(best[key], wall)
    base = best["without nodes"]
    parts = [f"{key} {t:.3f} s ({t / base:.2f}×)" for key, t in best.items()]
    print(f"{stop:g} s simulated, CPU time, best of {repeat}: " + ", ".join(parts))
    counts = [f"{key} {events(sc, stop):,}" for key, sc in runs.items()]
    print(f"events the kernel scheduled in {stop:g} s: " + ", ".join(counts))


def events(sc: dict[str, Any], stop: float) -> int:
    """The events one run of ``sc`` schedules (``Simulation.events_scheduled``)."""
    from corpet_cosim.api import Simulation
    from corpet_cosim.scenario.loader import load_scenario

    loaded = load_scenario(sc, {"time.stop": stop}, base_dir=SCENARIO.parent)
    with Simulation(loaded) as sim:
        sim.run()
        return sim.events_scheduled


SETUP_STOP = 0.01  # the run whose count is the set-up's (imports, loading, warm-up)


def _child(variant: str, stop: float) -> None:
    """One variant's simulation after the same warm-up (the process callgrind counts)."""
    runs = variants()
    timed(runs["all nodes"], 0.05)
    timed(runs[variant], stop)


def _count(variant: str, stop: float) -> int:
    cmd = [
        "valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null",
        sys.executable, __file__, "--child", variant, "--stop", repr(stop),
    ]  # fmt: skip
    out = subprocess.run(cmd, capture_output=True, text=True, check=False)
    found = re.search(r"Collected : (\d+)", out.stderr)
    if out.returncode != 0 or found is None:
        raise SystemExit(f"callgrind run of {variant!r} failed:\n{out.stderr[-2000:]}")
    return int(found.group(1))


def instructions(stop: float) -> None:
    if shutil.which("valgrind") is None:
        print("--instructions needs valgrind (callgrind) on the PATH", file=sys.stderr)
        raise SystemExit(2)
    names = list(variants())
    jobs = [(v, s) for v in names for s in (stop, SETUP_STOP)]
    with ThreadPoolExecutor(max_workers=2) as pool:  # two valgrind processes at a time
        counts = dict(zip(jobs, pool.map(lambda job: _count(*job), jobs), strict=True))
    own = {v: counts[(v, stop)] - counts[(v, SETUP_STOP)] for v in names}
    base = own["without nodes"]
    parts = [f"{v} {own[v] / 1e6:.0f} M ({own[v] / base:.3f}×)" for v in names]
    head = f"{stop:g} s simulated, instructions (callgrind, a run minus a {SETUP_STOP:g} s run): "
    print(head + ", ".join(parts))


def sweep(stop: float | None) -> None:
    with_nodes, _ = scenarios()
    print(
        "| bus share of `noise` | bus utilization | control delay mean / p99 / max (ms) "
        "| J = ∫ x1² dt | ‖x1‖ in the tail |"
    )
    print("|---|---|---|---|---|")
    for share in SHARES:
        _wall, res = timed(with_nodes, stop, {"nodes.noise.traffic.share": share})
        loop = res.report["loops"]["servo"]
        d = loop["control_delay"]
        delay = " / ".join(f"{1e3 * d[k]:.1f}" for k in ("mean", "p99", "max"))
        util = res.report["network"]["medium"]["utilization"]
        tail = loop["state"]["tail_max_norm"]
        print(f"| {share:g} | {100 * util:.1f} % | {delay} | {loop['cost']:.4g} | {tail:.2g} |")


#: (C, T) in ms, priorities in list order (tests/test_nodes.py's sets)
RTA_SETS = {
    "Buttazzo Ex. 4.3": [(1, 4), (2, 6), (3, 12)],
    "four tasks": [(1, 3), (1, 5), (1, 6), (2, 10)],
    "U = 0.90": [(2, 5), (2, 7), (1.5, 14), (0.5, 35)],
    "not rate-monotonic": [(1, 10), (2, 8), (1, 4)],
    "fractional ms": [(0.25, 1), (0.7, 2.5), (1.3, 4), (0.123, 20)],
    "U = 34/35 (RM fails)": [(2, 5), (4, 7)],
}
EDF_SETS = {
    "U = 34/35": [(2, 5), (4, 7)],
    "U = 1": [(2, 5), (3, 10), (3, 10)],
    "U = 1.1": [(2, 5), (3, 10), (4, 10)],
}


def _node(spec: list[tuple[float, float]], scheduler: str, stop: float) -> dict[str, Any]:
    import simpy

    from corpet_cosim.engine.timebase import Scheduler, TimeBase
    from corpet_cosim.nodes.process import NodeRuntime
    from corpet_cosim.scenario.nodes import NodeConfig

    tasks = {
        f"t{k}": {
            "period": T * 1e-3,
            "execution_time": C * 1e-3,
            **({"priority": k} if scheduler != "edf" else {}),
        }
        for k, (C, T) in enumerate(spec)
    }
    env = simpy.Environment()
    tb = TimeBase(1e-6)
    sched = Scheduler(env, tb, tb.ticks(stop))
    node = NodeRuntime(
        "n", NodeConfig.model_validate({"scheduler": scheduler, "tasks": tasks}), sched, seed=1
    )
    node.start()
    env.run(until=tb.ticks(stop) + 1)
    return node.report(tb.ticks(stop), tb.tick)


def rta() -> None:
    from corpet_cosim.nodes import analysis

    print("| task set (C, T in ms) | task | C | T | R (Joseph–Pandya) | max simulated response | misses |")
    print("|---|---|---|---|---|---|---|")
    for name, spec in RTA_SETS.items():
        pts = [
            analysis.PeriodicTask(f"t{k}", round(C * 1000), round(T * 1000), round(T * 1000), k)
            for k, (C, T) in enumerate(spec)
        ]
        expected = analysis.response_times(pts)
        report = _node(spec, "fixed_priority", 2 * analysis.hyperperiod(pts) * 1e-6)
        for k, (C, T) in enumerate(spec):
            t = report["tasks"][f"t{k}"]
            R = expected[f"t{k}"]
            r = "> D (may miss)" if R is None else f"{R / 1000:g} ms"
            worst = 1e3 * t["response_time"]["max"]
            print(f"| {name} | t{k} | {C:g} | {T:g} | {r} | {worst:g} ms | {t['deadline_misses']} |")
    print()
    print("| task set (C, T in ms) | U | EDF deadline misses over 0.35 s | jobs |")
    print("|---|---|---|---|")
    for name, spec in EDF_SETS.items():
        report = _node(spec, "edf", 0.35)
        misses = sum(t["deadline_misses"] for t in report["tasks"].values())
        jobs = sum(t["jobs"] for t in report["tasks"].values())
        u = sum(C / T for C, T in spec)
        print(f"| {name}: {spec} | {u:.4g} | {misses} | {jobs} |")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument(
        "--stop", type=float, default=None, help="simulated time (default 20 s; --sweep: the scenario's)"
    )
    p.add_argument("--sweep", action="store_true")
    p.add_argument("--rta", action="store_true")
    p.add_argument("--instructions", action="store_true")
    p.add_argument("--child", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.child:
        _child(args.child, args.stop)
    elif args.instructions:
        instructions(args.stop if args.stop is not None else 20.0)
    elif args.rta:
        rta()
    elif args.sweep:
        sweep(args.stop)
    else:
        ratio(args.repeat, args.stop if args.stop is not None else 20.0)


if __name__ == "__main__":
    main()
