"""Cold start: the shared kernels compiled in a second process.

With an empty JIT cache a run compiles, one after another, the leader's exponential
(``expm_apply``), the model's ``_states`` with everything it calls, and the channels'
comparison. The observer step, the observer's errors and the channels' comparison do
not depend on the model, so while this process compiles the first, a helper process
(``python -m corpet_cosim.agents.warm``) compiles those into numba's disk cache, where
this process then finds them (numba looks in its cache before compiling a function for
a new signature). Nothing waits for the helper: whatever it has not finished in time is
compiled here as before. A marker in the cache folder (:func:`cache.cache_dir`)
records that it ran, so a warm cache starts no helper.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from importlib import metadata
from pathlib import Path

from corpet_cosim.agents.cache import cache_dir

_PACKAGE = Path(__file__).resolve().parents[1]
_SOURCES = ("agents/kernels.py", "agents/warm.py")
_started = False


def marker() -> Path | None:
    """The marker of a warmed kernel cache (None: no writable cache folder)."""
    folder = cache_dir()
    if folder is None:
        return None
    stamp = hashlib.sha256()
    for name in _SOURCES:
        stamp.update((_PACKAGE / name).read_bytes())
    where = os.environ.get("NUMBA_CACHE_DIR", "")
    stamp.update(f"{metadata.version('numba')}|{sys.version}|{where}".encode())
    return folder / f"kernels-{stamp.hexdigest()[:20]}.warm"


def start_helper() -> subprocess.Popen[bytes] | None:
    """Start the helper once per process if the kernels' cache is not warm yet."""
    global _started
    if _started:
        return None
    _started = True
    done = marker()
    if done is None or done.exists():
        return None
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(_PACKAGE.parent), env.get("PYTHONPATH", "")) if p)
    try:
        proc = subprocess.Popen(
            [sys.executable, "-m", "corpet_cosim.agents.warm"],
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        if hasattr(os, "fork"):  # it detaches at once (the work goes on in its own child)
            proc.wait(timeout=30)
    except (OSError, subprocess.TimeoutExpired):  # pragma: no cover - then all compiles here
        return None
    return proc


def warm_kernels() -> None:
    """Compile the model-independent kernels with the engine's argument types."""
    import numpy as np

    from corpet_cosim.agents import kernels
    from corpet_cosim.agents.kernels import (
        estimate_errors,
        observer_compare,
        observer_decide,
        observer_decide_all,
    )

    S = np.zeros((2, 2))
    v = np.zeros(2)
    props = np.zeros((2, 2, 2))
    work = np.zeros((10, 2))
    # in the order a run needs them: the observer step and errors inside the model's state
    # pass, then the channels' decisions (at the second sampling instant: the first transmits
    # without deciding)
    kernels.observer_steps_into(np.zeros((2, 2)), props, props, np.ones(2), S, S, v, 1.0, 1e-3, 1, work)
    estimate_errors(S, S, v, v)
    rows = np.zeros(1, dtype=np.int64)
    off = np.zeros(2, dtype=np.int64)
    kernels.observers_step(np.zeros((2, 2)), off, props, props, v, props, props, S, v, rows, rows, v, 0, work)
    fires = np.zeros(1, dtype=np.bool_)
    observer_decide_all(props, S, S, v, rows, props, S, v, 0.0, S, S, 1e-15, rows, fires, np.zeros(4))
    observer_decide(S, v, S, v, 0.0, 0.0, v, v, 1e-15, np.zeros(4))
    observer_compare(S, v, S, v, 0.0, np.zeros(4))
    kernels.leader_states(S, v, np.zeros(1), np.zeros((1, 2)))


def main() -> None:
    if hasattr(os, "fork"):  # detach: the starting process neither waits nor reaps us
        if os.fork() > 0:
            os._exit(0)
        os.setsid()
    warm_kernels()
    done = marker()
    if done is not None:
        done.write_text("")


if __name__ == "__main__":
    main()
