"""JIT-compiled inner loops (numba): the predictor integral and small matrix exponentials.

These are the measured hot spots of a run: the predictor integrates the controller's
model over the whole stored input history at every control update, and the leader
prediction needs expm(Ŝ D̂) v̂ at every update too.
"""

from __future__ import annotations

import hashlib
import importlib.util
import math
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba
import numpy as np
from numba import njit


@njit(cache=True)
def _inf_norm(A: np.ndarray) -> float:  # pragma: no cover - compiled
    """The maximum absolute row sum ‖A‖∞."""
    norm = 0.0
    for i in range(A.shape[0]):
        row = 0.0
        for j in range(A.shape[1]):
            row += abs(A[i, j])
        norm = max(norm, row)
    return norm


@njit(cache=True)
def expm_matrix(A: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """expm(A) for a small matrix: Taylor series on A / 2^s, then s squarings."""
    n = A.shape[0]
    norm = _inf_norm(A)
    s = 0
    while norm > 0.25 and s < 60:
        norm *= 0.5
        s += 1
    B = A / (2.0**s)
    E = np.eye(n)
    term = np.eye(n)
    for k in range(1, 20):
        term = (term @ B) / k
        E += term
        if np.abs(term).max() <= 1e-17 * np.abs(E).max():
            break
    for _ in range(s):
        E = E @ E
    return E


@njit(cache=True)
def expm_apply(A: np.ndarray, v: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """expm(A) @ v: a Taylor series on A / s applied s times (scaling and squaring of the
    matrix when ‖A‖ is large); accurate to ~1e-15 relative."""
    n = A.shape[0]
    norm = _inf_norm(A)
    if norm > 4.0:
        return expm_matrix(A) @ v
    steps = max(1, int(math.ceil(norm / 0.5)))  # noqa: RUF046 - numba needs the int
    scale = 1.0 / steps
    y = v.copy()
    term = np.empty(n)
    nxt = np.empty(n)
    for _ in range(steps):
        for i in range(n):
            term[i] = y[i]
        for k in range(1, 30):
            small = 0.0
            big = 0.0
            for i in range(n):
                acc = 0.0
                for j in range(n):
                    acc += A[i, j] * term[j]
                nxt[i] = acc * scale / k
            for i in range(n):
                term[i] = nxt[i]
                y[i] += nxt[i]
                small = max(small, abs(nxt[i]))
                big = max(big, abs(y[i]))
            if small <= 1e-17 * max(big, 1e-300):
                break
    return y


@njit(cache=True)
def _matvec(A: np.ndarray, x: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover - compiled
    n = A.shape[0]
    for i in range(n):
        acc = 0.0
        for j in range(x.shape[0]):
            acc += A[i, j] * x[j]
        out[i] = acc


@njit(cache=True)
def _stage(
    S: np.ndarray, dS: np.ndarray, c: float, y: np.ndarray, kappa2: float, w: np.ndarray, out: np.ndarray
) -> None:  # pragma: no cover - compiled
    """out = (S + c dS) y + κ2 w."""
    n = y.shape[0]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += (S[i, j] + c * dS[i, j]) * y[j]
        out[i] = acc + kappa2 * w[i]


@njit(cache=True)
def observer_steps(
    values: np.ndarray,
    half: np.ndarray,
    full: np.ndarray,
    signs: np.ndarray,
    S_hat: np.ndarray,
    dS: np.ndarray,
    v_hat: np.ndarray,
    kappa2: float,
    h: float,
    n_steps: int,
) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    """``n_steps`` RK4 steps of paper eq. (7) with Ŝ linear (eq. (6)) and exact extrapolations.

    ``values[m]`` is the extrapolation v̄ of track m at the current time, ``half[m]`` and
    ``full[m]`` its propagators over h/2 and h, ``signs[m]`` its weight in the coupling
    (a_ij for neighbours, −Σ_j a_ij for the follower's own last broadcast).
    """
    m, nv = values.shape
    S = S_hat.copy()
    v = v_hat.copy()
    w0 = np.empty(nv)
    wm = np.empty(nv)
    w1 = np.empty(nv)
    mid = np.empty(nv)
    nxt = np.empty(nv)
    a1 = np.empty(nv)
    a2 = np.empty(nv)
    a3 = np.empty(nv)
    a4 = np.empty(nv)
    y = np.empty(nv)
    for _ in range(n_steps):
        w0[:] = 0.0
        wm[:] = 0.0
        w1[:] = 0.0
        for k in range(m):
            sk = signs[k]
            for i in range(nv):
                acc_m = 0.0
                acc_n = 0.0
                for j in range(nv):
                    acc_m += half[k, i, j] * values[k, j]
                    acc_n += full[k, i, j] * values[k, j]
                mid[i] = acc_m
                nxt[i] = acc_n
            for i in range(nv):
                w0[i] += sk * values[k, i]
                wm[i] += sk * mid[i]
                w1[i] += sk * nxt[i]
                values[k, i] = nxt[i]
        # RK4 stages of v' = Ŝ(t) v + κ2 w(t), Ŝ(t) = S + (t − t0) dS
        _stage(S, dS, 0.0, v, kappa2, w0, a1)
        for i in range(nv):
            y[i] = v[i] + 0.5 * h * a1[i]
        _stage(S, dS, 0.5 * h, y, kappa2, wm, a2)
        for i in range(nv):
            y[i] = v[i] + 0.5 * h * a2[i]
        _stage(S, dS, 0.5 * h, y, kappa2, wm, a3)
        for i in range(nv):
            y[i] = v[i] + h * a3[i]
        _stage(S, dS, h, y, kappa2, w1, a4)
        for i in range(nv):
            v[i] += (h / 6.0) * (a1[i] + 2.0 * a2[i] + 2.0 * a3[i] + a4[i])
        for i in range(nv):
            for j in range(nv):
                S[i, j] += h * dS[i, j]
    return S, v


@njit(cache=True)
def spectral_norm(A: np.ndarray) -> float:  # pragma: no cover - compiled
    """‖A‖₂, the largest singular value (sqrt of the largest eigenvalue of AᵀA)."""
    return math.sqrt(max(0.0, np.linalg.eigvalsh(A.T @ A)[-1]))


@njit(cache=True)
def _sign(x: float) -> float:  # pragma: no cover - compiled
    return float((x > 0) - (x < 0))


@njit(cache=True)
def _sat(x: float) -> float:  # pragma: no cover - compiled
    return -1.0 if x < -1.0 else (1.0 if x > 1.0 else x)


# the walk over the ring buffer of held inputs, oldest first, shared by both predictors
_RING_LOOP = """    idx = head - count
    if idx < 0:
        idx += cap
    h = first
    for _ in range(count):
        u = hist[idx]
        idx += 1
        if idx == cap:
            idx = 0
{step}
        h = dt
"""

_PREDICT_VECTOR = """
def _predict(x0, hist, head, count, first, dt):
    n = x0.shape[0]
    cap = hist.shape[0]
    x = x0.copy()
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    y = np.empty(n)
{loop}    return x
"""

_VECTOR_STEP = {
    "rk4": """
        _rhs(x, u, k1)
        for i in range(n):
            y[i] = x[i] + 0.5 * h * k1[i]
        _rhs(y, u, k2)
        for i in range(n):
            y[i] = x[i] + 0.5 * h * k2[i]
        _rhs(y, u, k3)
        for i in range(n):
            y[i] = x[i] + h * k3[i]
        _rhs(y, u, k4)
        for i in range(n):
            x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])""",
    "rk2": """
        _rhs(x, u, k1)
        for i in range(n):
            y[i] = x[i] + 0.5 * h * k1[i]
        _rhs(y, u, k2)
        for i in range(n):
            x[i] += h * k2[i]""",
}

_PREDICT_SCALAR = """
def _predict(x0, hist, head, count, first, dt):
    cap = hist.shape[0]
    x = x0[0]
{loop}    out = np.empty(1)
    out[0] = x
    return out
"""

_SCALAR_STEP = {
    "rk4": """
        k1 = _rhs1(x, u)
        k2 = _rhs1(x + 0.5 * h * k1, u)
        k3 = _rhs1(x + 0.5 * h * k2, u)
        k4 = _rhs1(x + h * k3, u)
        x += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)""",
    "rk2": """
        k1 = _rhs1(x, u)
        x += h * _rhs1(x + 0.5 * h * k1, u)""",
}

#: Integration schemes of the predictor: one step per stored sample; rk2 is the explicit
#: midpoint rule (order 2, two evaluations of f), rk4 the classical Runge-Kutta method.
SCHEMES = ("rk2", "rk4")

_CONTROL = """
def _control(x0, hist, params, S, v, F, K):
    # params = (head, count, first, dt, D_hat): one array instead of five arguments
    head = int(params[0])
    D_hat = params[4]
    P1 = _predict(x0, hist, head, int(params[1]), params[2], params[3])
    if D_hat > 0.0:
        vp = expm_apply(S * D_hat, v)
    else:
        vp = v.copy()
    X, U = _reference(vp, S, F)
    for k in range(x0.shape[0]):
        U += K[k] * (P1[k] - X[k])
    return U, P1
"""

_RHS_CACHE: dict[str, Any] = {}

_HEADER = """# Generated by corpet_cosim from a checked model expression (agents/model.py); do not edit.
import math as _m

import numpy as np
from numba import njit

from corpet_cosim.agents.kernels import _matvec, _sat, _sign, expm_apply, expm_matrix
"""


def _module_source(parts: list[str]) -> str:
    """A module of the generated functions, each JIT-compiled with numba's disk cache."""
    lines = []
    for part in parts:
        for line in part.strip("\n").split("\n"):
            if line.startswith("def "):  # every top-level function is compiled
                lines += ["", "", "@njit(cache=True)"]
            lines.append(line)
    return _HEADER + "\n".join(lines) + "\n"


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


def _load_module(source: str) -> dict[str, Any]:
    """Write the generated module to the cache folder (once) and import it, so numba can
    cache its machine code on disk; fall back to an in-memory module without a cache."""
    folder = cache_dir()
    stamp = hashlib.sha256()
    stamp.update(source.encode())
    stamp.update(Path(__file__).read_bytes())
    stamp.update(numba.__version__.encode() + sys.version.encode())
    name = f"corpet_model_{stamp.hexdigest()[:20]}"
    if folder is None:  # no disk cache: numba cannot cache functions without a file
        namespace: dict[str, Any] = {"__name__": name}
        source = source.replace("@njit(cache=True)", "@njit")
        exec(compile(source, f"<{name}>", "exec"), namespace)  # generated code only
        return namespace
    path = folder / f"{name}.py"
    if not path.is_file():
        tmp = folder / f".{name}.{os.getpid()}.tmp"
        tmp.write_text(source)
        os.replace(tmp, path)
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:  # pragma: no cover - defensive
        raise ImportError(f"cannot load the generated model module {path}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return vars(module)


def compile_rhs(
    source: str, scalar_source: str | None, reference_source: str, scheme: str = "rk4"
) -> tuple[Callable[..., Any], ...]:
    """JIT-compile a generated ``_rhs(x, u, out)`` (made by ``agents.model`` from checked
    trees) and the predictor over the stored input history specialised to it.

    The predictor integrates x' = rhs(x, u) with one step of ``scheme`` per stored sample:
    ``hist`` is a ring buffer whose newest sample sits at ``head - 1``; the ``count`` newest
    samples are used, oldest first, the oldest for ``first`` seconds and the others for
    ``dt`` (the zero-order hold of a digital controller). For a scalar model,
    ``scalar_source`` defines ``_rhs1(x, u) -> float`` and the loop runs on floats.
    ``reference_source`` defines ``_reference(v, S, F) -> (X*, R)`` (``agents.model``), and
    with it a whole control update (``agents.controller``) is compiled. The functions are cached per source
    within the process, and their machine code on disk (see :func:`cache_dir`).
    """
    if scheme not in SCHEMES:
        raise ValueError(f"unknown predictor scheme {scheme!r}; use one of {SCHEMES}")
    key = source + (scalar_source or "") + reference_source + scheme
    compiled = _RHS_CACHE.get(key)
    if compiled is None:
        parts = [source]
        if scalar_source is not None:
            parts += [
                scalar_source,
                _PREDICT_SCALAR.replace("{loop}", _RING_LOOP).replace(
                    "{step}", _SCALAR_STEP[scheme].strip("\n")
                ),
            ]
        else:
            parts.append(
                _PREDICT_VECTOR.replace("{loop}", _RING_LOOP).replace(
                    "{step}", _VECTOR_STEP[scheme].strip("\n")
                )
            )
        parts += [reference_source, _CONTROL]
        namespace = _load_module(_module_source(parts))
        compiled = tuple(namespace[k] for k in ("_rhs", "_predict", "_control", "_reference"))
        _RHS_CACHE[key] = compiled
    return compiled
