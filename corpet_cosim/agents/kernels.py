"""JIT-compiled inner loops (numba): the predictor integral and small matrix exponentials.

These are the measured hot spots of a run: the predictor integrates the controller's
model over the whole stored input history at every control update, and the leader
prediction needs expm(Ŝ D̂) v̂ at every update too.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numba import njit


@njit(cache=True)
def expm_apply(A: np.ndarray, v: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """expm(A) @ v by a Taylor series with scaling (accurate to ~1e-15 relative)."""
    n = A.shape[0]
    norm = 0.0
    for i in range(n):
        row = 0.0
        for j in range(n):
            row += abs(A[i, j])
        norm = max(norm, row)
    steps = max(1, int(math.ceil(norm / 0.5)))  # noqa: RUF046 - numba needs the int
    B = A / steps
    y = v.copy()
    for _ in range(steps):
        term = y.copy()
        acc = y.copy()
        for k in range(1, 30):
            term = (B @ term) / k
            acc += term
            small = 0.0
            big = 0.0
            for i in range(n):
                small = max(small, abs(term[i]))
                big = max(big, abs(acc[i]))
            if small <= 1e-17 * max(big, 1e-300):
                break
        y = acc
    return y


@njit(cache=True)
def predict_history(
    rhs: Any, x0: np.ndarray, hist: np.ndarray, head: int, count: int, first: float, dt: float
) -> np.ndarray:  # pragma: no cover - compiled
    """Integrate x' = rhs(x, u) over the stored input history with one RK4 step per sample.

    ``hist`` is a ring buffer whose newest sample sits at ``head - 1``; the ``count``
    newest samples are used, oldest first, the oldest for ``first`` seconds and the
    others for ``dt`` each (the zero-order hold of a digital controller).
    """
    n = x0.shape[0]
    cap = hist.shape[0]
    x = x0.copy()
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    y = np.empty(n)
    for j in range(count):
        u = hist[(head - count + j) % cap]
        h = first if j == 0 else dt
        rhs(x, u, k1)
        for i in range(n):
            y[i] = x[i] + 0.5 * h * k1[i]
        rhs(y, u, k2)
        for i in range(n):
            y[i] = x[i] + 0.5 * h * k2[i]
        rhs(y, u, k3)
        for i in range(n):
            y[i] = x[i] + h * k3[i]
        rhs(y, u, k4)
        for i in range(n):
            x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return x


@njit(cache=True)
def _sign(x: float) -> float:  # pragma: no cover - compiled
    return float((x > 0) - (x < 0))


@njit(cache=True)
def _sat(x: float) -> float:  # pragma: no cover - compiled
    return -1.0 if x < -1.0 else (1.0 if x > 1.0 else x)


_RHS_CACHE: dict[str, Callable[..., None]] = {}


def compile_rhs(source: str) -> Callable[..., None]:
    """JIT-compile a generated ``_rhs(x, u, out)`` (made by ``agents.model`` from checked trees)."""
    fn = _RHS_CACHE.get(source)
    if fn is None:
        namespace: dict[str, Any] = {"_m": math, "_sign": _sign, "_sat": _sat}
        exec(compile(source, "<corpet model>", "exec"), namespace)  # generated code only
        fn = njit(namespace["_rhs"])
        _RHS_CACHE[source] = fn
    return fn
