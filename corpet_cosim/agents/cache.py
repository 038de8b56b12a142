"""Where compiled models and JIT caches are kept (no numba import: the CLI asks early)."""

from __future__ import annotations

import os
from pathlib import Path


def cache_dir() -> Path | None:
    """Where compiled models are kept across runs: $CORPET_CACHE_DIR, else the user cache
    folder; None when it cannot be written (models are then compiled in every process)."""
    root = os.environ.get("CORPET_CACHE_DIR")
    base = (
        Path(root)
        if root
        else Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "corpet_cosim"
    )
    folder = base / "jit"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f".probe-{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except OSError:
        return None
    return folder
