"""End-to-end: the `corpet` command line, the run folder and the report.json contract."""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
from pathlib import Path

import pytest

from helpers import SCENARIOS, scenario_copy

ROOT = SCENARIOS.parent


def corpet(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "corpet_cosim.cli", *args],
        check=False,
        capture_output=True,
        text=True,
        cwd=cwd or ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )


def _short_scenario(tmp_path: Path, text_edit=None, name: str = "paper_petm_b") -> Path:
    return scenario_copy(tmp_path, name, 2.0, text_edit, filename="short.yaml")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory, fmus):
    tmp = tmp_path_factory.mktemp("cli")
    scenario = _short_scenario(tmp)
    out = tmp / "run"
    result = corpet("run", str(scenario), "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert "report:" in result.stdout and "observer transmissions" in result.stdout
    return out


def test_report_json_has_every_contract_key(run_dir):
    r = json.loads((run_dir / "report.json").read_text())
    assert r["complete"] is True and r["stop_time"] == 2.0 and isinstance(r["wall_time_s"], float)
    for kind in ("observer", "self", "sensor"):
        e = r["transmissions"][kind]
        assert isinstance(e["count"], int) and isinstance(e["periodic_count"], int)
        assert e["ratio"] == pytest.approx(e["count"] / e["periodic_count"])
        for ch in e["channels"]:
            assert {"from", "to", "period", "count", "periodic_count", "min_interval"} <= set(ch)
    obs = r["transmissions"]["observer"]
    assert obs["periodic_count"] == 200 + 100 + 100 + 200
    assert r["transmissions"]["sensor"]["periodic_count"] == 4 * 200
    for name in ("f1", "f2", "f3", "f4"):
        reg = r["regulation"]["agents"][name]
        assert {"max_abs_error", "tail_max_abs_error", "iae"} <= set(reg)
        assert 0 <= reg["tail_max_abs_error"] <= reg["max_abs_error"]
        assert isinstance(r["observer_error"]["agents"][name]["tail_max_norm"], float)


def test_events_csv_matches_the_counts(run_dir):
    r = json.loads((run_dir / "report.json").read_text())
    lines = (run_dir / "events.csv").read_text().splitlines()
    assert lines[0] == "time,kind,from,to,outcome,cause,arrival,bytes"
    kinds = [ln.split(",")[1] for ln in lines[1:]]
    for kind in ("observer", "self", "sensor"):
        assert kinds.count(kind) == r["transmissions"][kind]["count"]


def _png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", data[16:24])


def test_figures_exist_and_are_not_blank(run_dir):
    import matplotlib.image as mpimg

    names = sorted(p.name for p in (run_dir / "figures").glob("*.png"))
    assert names == [
        "cumulative_transmissions.png",
        "events.png",
        "inter_event.png",
        "observer.png",
        "outputs.png",
        "sensor_events.png",
        "transmissions.png",
    ]
    for name in names:
        w, h = _png_size(run_dir / "figures" / name)
        assert w > 300 and h > 200
        img = mpimg.imread(run_dir / "figures" / name)
        assert img[..., :3].std() > 0.05  # drawn content, not a blank canvas


def test_report_rerenders_identical_json(run_dir):
    before = (run_dir / "report.json").read_text()
    result = corpet("report", str(run_dir))
    assert result.returncode == 0, result.stderr
    assert (run_dir / "report.json").read_text() == before
    assert "## Transmissions" in (run_dir / "report.md").read_text()


def test_bad_scenario_exits_2_with_message(tmp_path):
    bad = _short_scenario(tmp_path, lambda s: s.replace("kappa1: 3", "kapa1: 3"))
    result = corpet("run", str(bad), "--out", str(tmp_path / "out"))
    assert result.returncode == 2
    assert (
        f"{bad}:18: observer.kapa1: unknown key 'kapa1' (did you mean 'kappa1' or 'kappa2'?)" in result.stderr
    )
    assert "Traceback" not in result.stderr


def test_missing_fmu_exits_2_naming_the_scenario_line(tmp_path):
    bad = _short_scenario(tmp_path, lambda s: s.replace("FirstOrderNonlinear.fmu", "Missing.fmu"))
    result = corpet("check", str(bad))
    assert result.returncode == 2
    assert f"{bad}:23: followers.agents.f1.plant.fmu:" in result.stderr and "does not exist" in result.stderr
    assert "Traceback" not in result.stderr


def test_failing_fmu_exits_1_and_keeps_partial_results(tmp_path, fmus):
    def faulty(s: str) -> str:
        s = s.replace("FirstOrderNonlinear.fmu", "FaultyPlant.fmu")
        return s.replace("parameters: {a: 1.0, b: 0.1}", "parameters: {a: -1.0, failAt: 1.0, failMode: 2}")

    scenario = _short_scenario(tmp_path, faulty)
    out = tmp_path / "out"
    result = corpet("run", str(scenario), "--out", str(out), "--quiet")
    assert result.returncode == 1
    assert "simulation failed: agent f1, FMU FaultyPlant.fmu, t = 0.99" in result.stderr
    assert "fmi2DoStep returned error" in result.stderr
    assert "Traceback" not in result.stderr
    r = json.loads((out / "report.json").read_text())
    assert r["complete"] is False and 0.9 <= r["simulated_time"] < 1.0
    rows = (out / "signals.csv").read_text().splitlines()
    assert len(rows) >= 90  # rows up to the failure are kept
    assert not list(out.glob("*.part"))


def test_check_reports_theorem1_and_warnings(fmus):
    result = corpet("check", str(SCENARIOS / "paper_matched_delay.yaml"))
    assert result.returncode == 0, result.stderr
    assert "Theorem 1: κT = 0.06" in result.stdout and "does not hold" in result.stdout


def test_check_flags_wrong_sign_filter_gain(tmp_path, fmus):
    p = _short_scenario(tmp_path, lambda s: s.replace("L: -5", "L: 5"))
    result = corpet("check", str(p))
    assert result.returncode == 0
    assert "sensor.L = 5: the PETM-B filter gain L_i must be negative" in result.stdout


def test_fmu_info(fmus):
    result = corpet("fmu", "info", str(fmus / "SecondOrderNonlinear.fmu"))
    assert result.returncode == 0
    assert "CoSimulation" in result.stdout and "ModelExchange" in result.stdout
    assert "x1" in result.stdout and "input" in result.stdout and "linux64" in result.stdout


def test_usage_error_exits_2():
    result = corpet("run")
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "example" in corpet("run", "--help").stdout


def test_stop_override_and_bad_output_folder(tmp_path, fmus):
    scenario = _short_scenario(tmp_path)
    out = tmp_path / "o"
    result = corpet("run", str(scenario), "--out", str(out), "--stop", "0.5", "--quiet", "--no-figures")
    assert result.returncode == 0, result.stderr
    assert json.loads((out / "report.json").read_text())["stop_time"] == 0.5
    assert "stop: 0.5" in (out / "scenario.resolved.yaml").read_text()
    bad = corpet("run", str(scenario), "--out", str(out), "--stop", "-1", "--quiet")
    # issue 12: the bad value is --stop's, not the file's (main blamed `short.yaml:3: time.stop`)
    assert bad.returncode == 2 and "--stop: must be a positive number of seconds, got -1" in bad.stderr
    assert f"{scenario}:" not in bad.stderr
    off_tick = corpet("run", str(scenario), "--out", str(out), "--stop", "0.5000001", "--quiet")
    assert off_tick.returncode == 2 and f"{scenario}:" not in off_tick.stderr
    assert "the value 0.5000001 comes from the override time.stop, not from short.yaml" in off_tick.stderr
    blocker = tmp_path / "file"
    blocker.write_text("")
    nowrite = corpet("run", str(scenario), "--out", str(blocker / "run"), "--quiet")
    assert nowrite.returncode == 2 and "Not a directory" in nowrite.stderr
    assert "Traceback" not in bad.stderr + nowrite.stderr


def test_fmu_that_cannot_be_instantiated_exits_1_cleanly(tmp_path, fmus):
    import zipfile

    broken = tmp_path / "Broken.fmu"
    with zipfile.ZipFile(fmus / "FirstOrderNonlinear.fmu") as zin, zipfile.ZipFile(broken, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = data.replace(b"{6f1c2a40-corpet-first-order-nonlinear-v1}", b"{another-guid}")
            zout.writestr(item, data)
    scenario = _short_scenario(
        tmp_path, lambda s: s.replace(f"{ROOT / 'fmus'}/FirstOrderNonlinear.fmu", str(broken))
    )
    out = tmp_path / "out"
    result = corpet("run", str(scenario), "--out", str(out), "--quiet")
    assert result.returncode == 1
    assert "agent f1, FMU Broken.fmu" in result.stderr and "could not be instantiated" in result.stderr
    assert "Traceback" not in result.stderr
    assert not list(out.glob("*.part"))


def test_the_command_runs_its_exit_handlers_and_flushes_its_output(tmp_path, fmus):
    """`corpet` ends with os._exit after main (cli.entry): the exit handlers still run — the
    FMU extraction folder is removed — and a piped stdout gets the whole summary."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    scenario = _short_scenario(tmp_path)
    done = subprocess.run(
        [sys.executable, "-m", "corpet_cosim.cli", "run", str(scenario), "--out", str(tmp_path / "run")],
        check=False,
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT), "TMPDIR": str(tmp)},
    )
    assert done.returncode == 0, done.stderr
    assert "transmissions" in done.stdout and done.stdout.endswith("\n")
    assert list(tmp.iterdir()) == []
    bad = corpet("run", str(tmp_path / "missing.yaml"), "--out", str(tmp_path / "x"))
    assert bad.returncode == 2 and "missing.yaml" in bad.stderr
