"""The ``corpet`` command line.

Exit codes: 0 ok, 1 the simulation failed, 2 bad input (scenario, FMU or usage),
130 interrupted. Errors are one clear message on stderr; ``--debug`` shows tracebacks.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from corpet_cosim import __version__
from corpet_cosim.errors import CorpetError, ScenarioError

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130

EXAMPLES = """examples:
  corpet run scenarios/paper_matched_delay.yaml --out runs/matched
  corpet check scenarios/paper_petm_b.yaml
  corpet fmu build
  corpet fmu info fmus/FirstOrderNonlinear.fmu
  corpet report runs/matched
"""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> Any:  # usage errors exit 2 with one line, like bad input
        self.print_usage(sys.stderr)
        print(f"corpet: error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="corpet",
        description="Co-simulate networked multi-agent control: SimPy network kernel + FMI 2.0 plant FMUs.",
        epilog=EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--version", action="version", version=f"corpet {__version__}")
    p.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    run = sub.add_parser(
        "run",
        help="run a scenario into a run folder",
        epilog="example:\n  corpet run scenarios/paper_matched_delay.yaml --out runs/matched",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    run.add_argument("scenario", type=Path)
    run.add_argument("--out", type=Path, required=True, help="run folder to write")
    run.add_argument("--stop", type=float, help="override the stop time (s)")
    run.add_argument("--quiet", action="store_true", help="no progress and no summary")
    run.add_argument("--no-figures", action="store_true", help="skip rendering figures")

    check = sub.add_parser(
        "check",
        help="pre-flight of a scenario and its FMUs",
        epilog="example:\n  corpet check scenarios/paper_observer.yaml",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    check.add_argument("scenario", type=Path)

    fmu = sub.add_parser("fmu", help="build or inspect plant FMUs")
    fsub = fmu.add_subparsers(dest="fmu_command", required=True, parser_class=_Parser)
    build = fsub.add_parser("build", help="build the project's FMUs from fmus/src")
    build.add_argument("--force", action="store_true", help="rebuild even when sources are unchanged")
    build.add_argument("--quiet", action="store_true")
    info = fsub.add_parser("info", help="variables, causality and capabilities of an FMU")
    info.add_argument("fmu", type=Path)
    info.add_argument("--json", action="store_true", help="print JSON")

    report = sub.add_parser("report", help="re-render report.md and figures of a run folder")
    report.add_argument("run_dir", type=Path)
    return p


class Progress:
    """A one-line progress display on stderr: simulated time, rate, ETA."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled and sys.stderr.isatty()
        self.start = time.perf_counter()
        self.last = 0.0

    def __call__(self, t: float, stop: float) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self.last < 0.2 and t < stop:
            return
        self.last = now
        elapsed = now - self.start
        if elapsed < 1.0:
            return
        rate = t / elapsed if elapsed > 0 else 0.0
        eta = (stop - t) / rate if rate > 0 else float("inf")
        sys.stderr.write(f"\r  t = {t:7.2f} / {stop:g} s   {rate:6.2f} sim-s/s   ETA {eta:5.1f} s ")
        sys.stderr.flush()

    def done(self) -> None:
        if self.enabled and time.perf_counter() - self.start >= 1.0:
            sys.stderr.write("\n")


def _summary(report: dict[str, Any], out: Path) -> str:
    tx = report["transmissions"]
    lines = [
        f"{report['scenario']}: {'complete' if report['complete'] else 'INCOMPLETE'}, "
        f"{report['simulated_time']:g} s simulated in {report['wall_time_s']:.2f} s"
    ]
    for kind in ("observer", "self", "sensor"):
        e = tx[kind]
        if e["periodic_count"]:
            lines.append(
                f"  {kind:8s} transmissions: {e['count']} of {e['periodic_count']} periodic "
                f"({100 * e['ratio']:.1f} %, {100 * (1 - e['ratio']):.1f} % saved)"
            )
    worst = report["regulation"]["worst_tail_max_abs_error"]
    lines.append(f"  worst tail |e_i| (t ≥ stop/2): {worst:.3g}")
    for w in report.get("preflight", {}).get("warnings", []):
        lines.append(f"  warning: {w}")
    lines.append(f"  report: {out / 'report.md'}")
    return "\n".join(lines)


def _cmd_run(args: argparse.Namespace) -> int:
    from corpet_cosim.runner import run_scenario

    progress = Progress(not args.quiet)
    outcome = run_scenario(
        args.scenario, args.out, stop=args.stop, progress=progress, figures=not args.no_figures
    )
    progress.done()
    if not args.quiet:
        print(_summary(outcome.report, outcome.out_dir))
    if outcome.interrupted:
        print(f"corpet: interrupted; partial results kept in {outcome.out_dir}", file=sys.stderr)
        return EXIT_INTERRUPTED
    if outcome.error is not None:
        print(f"corpet: simulation failed: {outcome.error}", file=sys.stderr)
        print(f"corpet: results up to the failure are in {outcome.out_dir}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def _cmd_check(args: argparse.Namespace) -> int:
    from corpet_cosim.preflight import preflight
    from corpet_cosim.scenario.loader import load_scenario

    loaded = load_scenario(args.scenario)
    result = preflight(loaded)
    sc = loaded.scenario
    print(f"{args.scenario}: OK — {len(sc.agent_names)} followers, {len(sc.network.edges)} network channels")
    th = result.facts.get("theorem1")
    if th:
        verdict = "holds" if th["holds"] else "does not hold (sufficient only)"
        print(
            f"  Theorem 1: κT = {th['kappa_T']:.4g}, M = {th['M']:.4g} (M1 {th['M1']:.3g}, "
            f"M2 {th['M2']:.3g}, M3 {th['M3']:.3g}): {verdict}"
        )
    for name, g in result.facts.get("gain_check", {}).items():
        print(f"  {name}: K + ℓ = {g['K']:g} + {g['ell']:.3g} = {g['K_plus_ell']:.3g}")
    for w in result.warnings:
        print(f"  warning: {w}")
    return EXIT_OK


def _cmd_fmu(args: argparse.Namespace) -> int:
    if args.fmu_command == "build":
        from corpet_cosim.fmu.build import build_all

        for r in build_all(force=args.force):
            if not args.quiet:
                print(f"{'built' if r.rebuilt else 'up to date'}: {r.fmu}")
        return EXIT_OK
    from corpet_cosim.fmu.archive import describe, open_fmu

    info = describe(open_fmu(args.fmu))
    if args.json:
        print(json.dumps(info, indent=2, default=str))
        return EXIT_OK
    print(
        f"{info['file']}\n  FMI {info['fmiVersion']}  model {info['modelName']}  by {info['generationTool']}"
    )
    if info["description"]:
        print(f"  {info['description']}")
    print(f"  platforms: {', '.join(info['platforms'])}")
    for label, caps in info["interfaces"].items():
        flags = ", ".join(k for k, v in caps.items() if v is True)
        print(f"  {label} ({caps['modelIdentifier']}): {flags}")
    print(f"  {'variable':24s} {'causality':12s} {'variability':12s} {'type':8s} start")
    for v in info["variables"]:
        start = "" if v["start"] is None else v["start"]
        print(f"  {v['name']:24s} {v['causality']:12s} {v['variability']:12s} {v['type']:8s} {start}")
    return EXIT_OK


def _cmd_report(args: argparse.Namespace) -> int:
    from corpet_cosim.runner import rerender

    rerender(args.run_dir)
    print(f"re-rendered {args.run_dir / 'report.md'} and {args.run_dir / 'figures'}")
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="corpet: %(message)s")
    warnings.simplefilter("default")
    handlers = {"run": _cmd_run, "check": _cmd_check, "fmu": _cmd_fmu, "report": _cmd_report}
    try:
        return handlers[args.command](args)
    except ScenarioError as exc:
        if args.debug:
            raise
        print(f"corpet: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except CorpetError as exc:
        if args.debug:
            raise
        print(f"corpet: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("corpet: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
