"""Shared fixtures: the project's FMUs (built once per session) and scenario helpers."""

from __future__ import annotations

from pathlib import Path

import pytest

from corpet_cosim.fmu.build import build_all

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
FMUS = ROOT / "fmus"


@pytest.fixture(scope="session")
def fmus() -> Path:
    build_all(ROOT)
    return FMUS


@pytest.fixture(scope="session")
def paper(fmus: Path) -> Path:
    return SCENARIOS
