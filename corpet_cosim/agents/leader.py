"""The leader (exosystem): v' = S v, y0 = F v (paper eqs. (1)-(2)); its state is exact."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import expm

Array = NDArray[np.float64]


class Leader:
    def __init__(self, S: Array, v0: Array, F: Array) -> None:
        self.S = np.asarray(S, dtype=float)
        self.v0 = np.asarray(v0, dtype=float)
        self.F = np.asarray(F, dtype=float)
        self.nv = self.S.shape[0]

    def state(self, t: float) -> Array:
        """v(t) = expm(S t) v0, exactly."""
        return np.asarray(expm(self.S * t) @ self.v0)

    def output(self, t: float) -> float:
        return float(self.F @ self.state(t))


def marginal_stability_warning(S: Array, tol: float = 1e-9) -> str | None:
    """A message when S has eigenvalues off the imaginary axis (the paper assumes none)."""
    eig = np.linalg.eigvals(np.asarray(S, dtype=float))
    off = [complex(e) for e in eig if abs(e.real) > tol]
    if not off:
        return None
    listed = ", ".join(f"{e.real:+.3g}{e.imag:+.3g}j" for e in off)
    return (
        f"S has eigenvalues off the imaginary axis ({listed}); the paper assumes a marginally "
        "stable exosystem, so the leader's signal grows or decays"
    )
