"""Robustness against bad input: a corpus of invalid scenarios, mutated scenarios, odd paths."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from corpet_cosim.cli import main
from corpet_cosim.errors import ScenarioError
from corpet_cosim.scenario.loader import load_scenario

CORPUS = sorted((Path(__file__).parent / "bad_scenarios").glob("*.yaml"))
GOOD = Path(__file__).resolve().parents[1] / "scenarios" / "paper_matched_delay.yaml"


def _expectation(path: Path) -> tuple[str, int | None]:
    text = path.read_text()
    if not text:
        return "the file is empty", None
    expect = re.search(r"^# expect: (.*)$", text, re.M)
    line = re.search(r"^# line: (\d+)$", text, re.M)
    assert expect is not None
    return expect.group(1), int(line.group(1)) if line else None


def test_corpus_is_large_enough():
    assert len(CORPUS) >= 30


@pytest.mark.parametrize("path", CORPUS, ids=[p.stem for p in CORPUS])
def test_bad_scenario_is_rejected_clearly(path, fmus, capsys):
    expect, line = _expectation(path)
    code = main(["check", str(path)])
    err = capsys.readouterr().err
    assert code == 2
    assert "Traceback" not in err
    assert expect in err
    where = f"{path}:{line}:" if line is not None else f"{path}:"
    assert where in err


def test_directory_given_as_scenario(tmp_path, capsys):
    assert main(["run", str(tmp_path), "--out", str(tmp_path / "out")]) == 2
    assert "is a directory, expected a scenario .yaml file" in capsys.readouterr().err


def test_missing_scenario(tmp_path, capsys):
    assert main(["check", str(tmp_path / "nope.yaml")]) == 2
    assert "the scenario file does not exist" in capsys.readouterr().err


def _mutations():
    scalars = st.one_of(
        st.none(),
        st.booleans(),
        st.integers(-(10**6), 10**6),
        st.floats(allow_nan=True, allow_infinity=True),
        st.text(max_size=12),
        st.lists(st.integers(-3, 3), max_size=3),
        st.dictionaries(st.text(max_size=5), st.integers(), max_size=2),
    )
    return st.lists(st.tuples(st.integers(0, 10_000), scalars), min_size=1, max_size=4)


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for k, v in enumerate(node):
            yield from _paths(v, (*prefix, k))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(_mutations())
def test_mutated_scenarios_load_or_raise_scenario_error(tmp_path, mutations):
    data = yaml.safe_load(GOOD.read_text())
    for pick, value in mutations:
        paths = [p for p in _paths(data) if p]
        path = paths[pick % len(paths)]
        node = data
        for part in path[:-1]:
            node = node[part]
        node[path[-1]] = value
    p = tmp_path / "mutated.yaml"
    p.write_text(yaml.safe_dump(data))
    try:
        load_scenario(p)
    except ScenarioError as exc:
        assert exc.problems and all(str(pr) for pr in exc.problems)
