"""The controller's known model f_i, its reference trajectory and feed-forward R_i.

State equations in the shape of paper Appendix F (strict-feedback; a chain of
integrators when only the last f is given, the paper's scalar case when n = 1):

    x_k' = x_{k+1} + f_k(x_1..x_k),  k < n
    x_n' = f_n(x_1..x_n) + u

The reference state that makes y = x_1 follow y0 = F v, and the input that keeps it
there (the regulator equations along v' = S v):

    X*_1(v) = F v,  X*_{k+1}(v) = L_S X*_k(v) − f_k(X*(v)),  R(v, S) = L_S X*_n(v) − f_n(X*(v))

with L_S g(v) = ∇g(v)·S v. For n = 1 this is the paper's R_i(v, S) = F S v − f_i(F v);
for a chain of integrators X*_k = F S^{k−1} v and R = F S^n v − f_n(X*) exactly. Only
when some f_k (k < n) is given is L_S evaluated numerically, by a central difference
along the exact flow expm(±S h) v.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from corpet_cosim.agents.kernels import compile_rhs
from corpet_cosim.scenario import expressions

Array = NDArray[np.float64]
_LIE_STEP = 1e-4


class ControllerModel:
    """f_1..f_n from scenario expressions, with the predictor's JIT right-hand side."""

    def __init__(self, texts: Sequence[str], n: int, scheme: str = "rk4") -> None:
        self.n = n
        self.scheme = scheme
        names = expressions.state_names(n)
        parsed = [expressions.parse(t, names) for t in texts]
        if n > 1 and len(parsed) == 1:  # chain of integrators: only f_n given
            self.f: list[expressions.Expression | None] = [None] * (n - 1) + [parsed[0]]
        else:
            self.f = list(parsed)
        self.chain = all(fk is None for fk in self.f[:-1])
        scalar = None
        if n == 1:
            f1 = self.f[0]
            scalar = f"def _rhs1(_a0, u):\n    return {f1.body if f1 is not None else '0.0'} + u\n"
        self.rhs, self.predict_history, self.control, self._reference = compile_rhs(
            self._rhs_source(names), scalar, self._reference_source(), scheme
        )

    def _f_source(self, k: int) -> str:
        """``_f{k+1}(x)``: f_{k+1} of the state vector x (0.0 where no f is given)."""
        fk = self.f[k]
        lines = [f"def _f{k + 1}(x):"] + [f"    _a{j} = x[{j}]" for j in range(self.n)]
        lines.append(f"    return {fk.body if fk is not None else '0.0'}")
        return "\n".join(lines) + "\n"

    def _reference_source(self) -> str:
        """``_reference(v, S, F) -> (X*, R)`` compiled from the model (see the module doc):
        exact powers of S for a chain of integrators, else the Lie-derivative recursion
        unrolled into one function per state, g_1 .. g_n, with central differences along
        the exact flow expm(±S h) v."""
        n = self.n
        parts = [self._f_source(k) for k in range(n)]
        if self.chain:
            parts.append(
                f"""def _reference(v, S, F):
    nv = v.shape[0]
    X = np.empty({n})
    w = v.copy()
    w2 = np.empty(nv)
    for k in range({n}):
        X[k] = np.dot(F, w)
        _matvec(S, w, w2)
        w[:] = w2
    return X, np.dot(F, w) - _f{n}(X)
"""
            )
            return "\n".join(parts)
        parts.append("def _g1(w, F, fwd, bwd):\n    return np.dot(F, w)\n")
        for k in range(1, n):
            prev = "".join(f"    x[{j}] = _g{j + 1}(w, F, fwd, bwd)\n" for j in range(k))
            parts.append(
                f"""def _g{k + 1}(w, F, fwd, bwd):
    a = np.empty(w.shape[0])
    b = np.empty(w.shape[0])
    _matvec(fwd, w, a)
    _matvec(bwd, w, b)
    lie = (_g{k}(a, F, fwd, bwd) - _g{k}(b, F, fwd, bwd)) / {2 * _LIE_STEP!r}
    x = np.zeros({n})
{prev}    return lie - _f{k}(x)
"""
            )
        rows = "".join(f"    X[{k}] = _g{k + 1}(v, F, fwd, bwd)\n" for k in range(n))
        parts.append(
            f"""def _reference(v, S, F):
    fwd = expm_matrix(S * {_LIE_STEP!r})
    bwd = expm_matrix(-S * {_LIE_STEP!r})
    X = np.empty({n})
{rows}    a = np.empty(v.shape[0])
    b = np.empty(v.shape[0])
    _matvec(fwd, v, a)
    _matvec(bwd, v, b)
    lie = (_g{n}(a, F, fwd, bwd) - _g{n}(b, F, fwd, bwd)) / {2 * _LIE_STEP!r}
    return X, lie - _f{n}(X)
"""
        )
        return "\n".join(parts)

    def _rhs_source(self, names: Sequence[str]) -> str:
        lines = ["def _rhs(x, u, out):"]
        lines += [f"    _a{k} = x[{k}]" for k in range(len(names))]
        for k, fk in enumerate(self.f):
            term = fk.body if fk is not None else "0.0"
            if k < self.n - 1:
                lines.append(f"    out[{k}] = x[{k + 1}] + {term}")
            else:
                lines.append(f"    out[{k}] = {term} + u")
        return "\n".join(lines) + "\n"

    def f_value(self, k: int, x: Array) -> float:
        fk = self.f[k]
        return 0.0 if fk is None else float(fk.func(*x[: self.n]))

    def reference(self, v: Array, S: Array, F: Array) -> tuple[Array, float]:
        """(X*(v), R(v, S)): the reference state and the feed-forward input (compiled)."""
        X, R = self._reference(v, S, F)
        return X, float(R)

    def derivative_bound(self, span: float, samples: int = 401) -> float:
        """ℓ ≈ sup |∂f_n/∂x_1| over |x_1| ≤ span (scalar case: sup |f'|), for the gain check."""
        xs = np.linspace(-span, span, samples)
        h = 1e-6
        worst = 0.0
        for x in xs:
            point = np.zeros(self.n)
            point[0] = x + h
            up = self.f_value(self.n - 1, point)
            point[0] = x - h
            down = self.f_value(self.n - 1, point)
            worst = max(worst, abs(up - down) / (2 * h))
        return worst
