"""The cold-start helper (agents/warm.py): it compiles the shared kernels into numba's
disk cache in a process of its own, marks the cache warm, and is not started again."""

from __future__ import annotations

import subprocess
import sys
import time

import pytest

from corpet_cosim.agents import warm

pytestmark = pytest.mark.pure


def test_a_cold_cache_starts_the_helper_once_and_it_fills_the_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("CORPET_CACHE_DIR", str(tmp_path / "corpet"))
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "numba"))
    monkeypatch.setattr(warm, "_started", False)
    done = warm.marker()
    assert done is not None and not done.exists()
    assert warm.start_helper() is not None
    assert warm.start_helper() is None  # once per process
    deadline = time.monotonic() + 300
    while not done.exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    assert done.exists()
    cached = {p.name.split("-")[0] for p in (tmp_path / "numba").rglob("*.nbi")}
    assert {"kernels.observer_steps_into", "kernels.estimate_errors", "kernels.observer_compare"} <= cached
    # a process that finds the cache warm starts no helper
    code = "from corpet_cosim.agents import warm; print(warm.start_helper() is None)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "True"
