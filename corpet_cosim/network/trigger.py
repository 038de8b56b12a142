"""Trigger policies: when a sampling instant becomes a transmission.

``petm`` is the paper's periodic event-triggered mechanism, eq. (9), evaluated by the
sender at each sampling instant τ of a channel against its last transmission t̄:

    h_S = ‖Ŝ_j(τ) − Ŝ_j(t̄)‖ − δ_S e^{−γ_S τ}
    h_v = ‖v̂_j(τ) − v̄_j(τ, t̄)‖ − δ_v e^{−γ_v τ}

and a transmission happens when h_S > 0 or h_v > 0. The sensor rule of Section V-A,
``|φ(τ) − φ(τ̄)| > δ_φ e^{−γ_φ τ}``, has the same shape. ``periodic`` transmits at
every sampling instant (the sampled-data baseline). Norms are Euclidean (vectors) and
spectral (matrices).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from corpet_cosim.agents.kernels import spectral_norm

Array = NDArray[np.float64]


class ObserverTrigger(Protocol):
    def fires(self, tau: float, S_now: Array, S_ref: Array | None, v_now: Array, v_ref: Array | None) -> bool:
        """Whether the sampling instant tau transmits (refs are None before any transmission)."""
        ...


def threshold(delta: float, gamma: float, tau: float) -> float:
    """δ e^{−γ τ}, the decaying threshold of eq. (9)."""
    return delta * math.exp(-gamma * tau)


@dataclass(frozen=True)
class PetmTrigger:
    """Paper eq. (9) (PETM-A)."""

    delta_S: float
    delta_v: float
    gamma_S: float
    gamma_v: float

    def h_S(self, tau: float, S_now: Array, S_ref: Array) -> float:
        return spectral_norm(S_now - S_ref) - threshold(self.delta_S, self.gamma_S, tau)

    def h_v(self, tau: float, v_now: Array, v_ref: Array) -> float:
        return math.sqrt(float((v_now - v_ref) @ (v_now - v_ref))) - threshold(
            self.delta_v, self.gamma_v, tau
        )

    def fires(self, tau: float, S_now: Array, S_ref: Array | None, v_now: Array, v_ref: Array | None) -> bool:
        if S_ref is None or v_ref is None:
            return True
        return self.h_S(tau, S_now, S_ref) > 0.0 or self.h_v(tau, v_now, v_ref) > 0.0


@dataclass(frozen=True)
class PeriodicTrigger:
    """Transmit at every sampling instant."""

    def fires(self, tau: float, S_now: Array, S_ref: Array | None, v_now: Array, v_ref: Array | None) -> bool:
        return True


@dataclass(frozen=True)
class SensorTrigger:
    """Paper Section V-A, PETM-B: |φ(τ_p) − φ(τ̄_q)| > δ_φ e^{−γ_φ τ_p}; periodic if ``always``."""

    delta_phi: float
    gamma_phi: float
    always: bool = False

    def h_phi(self, tau: float, phi_now: float, phi_ref: float) -> float:
        return abs(phi_now - phi_ref) - threshold(self.delta_phi, self.gamma_phi, tau)

    def fires(self, tau: float, phi_now: float, phi_ref: float | None) -> bool:
        if self.always or phi_ref is None:
            return True
        return self.h_phi(tau, phi_now, phi_ref) > 0.0
