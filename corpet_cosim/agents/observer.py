"""The periodic event-triggered adaptive distributed observer (PETM-A), paper eqs. (6)-(8).

For follower i, between events:

    Ŝ_i' = κ1 Σ_j a_ij ( Ŝ_j(t̄^ij) − Ŝ_i(t̄^ii) )                     (6)
    v̂_i' = Ŝ_i v̂_i + κ2 Σ_j a_ij ( v̄_j(t, t̄^ij) − v̄_i(t, t̄^ii) )   (7)
    v̄_j(t, t̄) = expm( Ŝ_j(t̄) (t − t̄) ) v̂_j(t̄)                       (8)

with Ŝ_0 ≡ S and v̄_0 ≡ v(t). The right-hand side changes only at events (a delivery
to i, or i's own self-channel broadcast); in between, Ŝ_i is linear in t (exact) and
v̂_i is integrated with the classical RK4 method in equal steps no longer than
``max_step``. Each extrapolation v̄ is propagated exactly by cached matrix
exponentials ``expm(Ŝ_j(t̄) h)``, so the only discretisation error is RK4's, O(h^4)
(tests compare against a fine ``solve_ivp`` reference).

Pure numerics: no SimPy, no FMI. Times are in seconds; the kernel calls
:meth:`advance_to` before every read and before every change of the right-hand side.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from corpet_cosim.agents.kernels import expm_apply, expm_matrix, observer_steps_into

Array = NDArray[np.float64]


@dataclass
class Broadcast:
    """What one transmission carries: Ŝ_j(t̄), v̂_j(t̄) and the instant t̄ (paper eq. (8))."""

    S_hat: Array
    v_hat: Array
    t_bar: float
    _cache: dict[float, Array] = field(default_factory=dict, repr=False)

    def propagator(self, h: float) -> Array:
        """expm(Ŝ_j(t̄) h), cached by step length."""
        key = round(h, 12)
        phi = self._cache.get(key)
        if phi is None:
            phi = np.asarray(expm_matrix(self.S_hat * h))
            if len(self._cache) < 64:
                self._cache[key] = phi
        return phi

    def extrapolate(self, t: float) -> Array:
        """v̄_j(t, t̄) = expm(Ŝ_j(t̄) (t − t̄)) v̂_j(t̄)."""
        return np.asarray(expm_apply(self.S_hat * (t - self.t_bar), self.v_hat))


class DistributedObserver:
    """Ŝ_i, v̂_i of one follower (paper eqs. (6)-(7))."""

    def __init__(
        self,
        nv: int,
        kappa1: float,
        kappa2: float,
        neighbours: dict[str, float],
        *,
        S_hat0: Array | None = None,
        v_hat0: Array | None = None,
        max_step: float = 1e-3,
    ) -> None:
        self.nv = nv
        self.kappa1 = float(kappa1)
        self.kappa2 = float(kappa2)
        self.max_step = float(max_step)
        self.t = 0.0
        self.S_hat = np.zeros((nv, nv)) if S_hat0 is None else np.array(S_hat0, dtype=float)
        self.v_hat = np.zeros(nv) if v_hat0 is None else np.array(v_hat0, dtype=float)
        self.degree = float(sum(neighbours.values()))
        # one track per in-neighbour, the follower's own last broadcast last; before anything
        # is delivered, a neighbour's data is taken as zero (Ŝ_j = 0, v̂_j = 0)
        self._index = {j: k for k, j in enumerate(neighbours)}
        zero = Broadcast(np.zeros((nv, nv)), np.zeros(nv), 0.0)
        self._broadcasts: list[Broadcast] = [zero] * len(neighbours)
        self._broadcasts.append(Broadcast(self.S_hat.copy(), self.v_hat.copy(), 0.0))
        self._signs = np.array([*neighbours.values(), -self.degree], dtype=float)
        self._weights = np.abs(self._signs)
        m = len(self._broadcasts)
        self._values = np.array([b.extrapolate(0.0) for b in self._broadcasts]).reshape(m, nv)
        self._props: dict[float, tuple[Array, Array]] = {}
        self._last_h = -1.0
        self._last_props: tuple[Array, Array] = (np.zeros(0), np.zeros(0))
        self._dS = np.zeros((nv, nv))
        self._work = np.empty((10, nv))  # the observer step's scratch
        self._refresh_rate()

    # ---------------------------------------------------------------- events
    def _set_track(self, k: int, message: Broadcast) -> None:
        self._broadcasts[k] = message
        self._values[k] = message.extrapolate(self.t)
        self._props.clear()
        self._last_h = -1.0
        self._refresh_rate()

    def receive(self, sender: str, message: Broadcast) -> None:
        """A transmission from in-neighbour ``sender`` arrives (at the observer's time)."""
        self._set_track(self._index[sender], message)

    def broadcast(self) -> Broadcast:
        """Ŝ_i(t), v̂_i(t) and t, as a transmission would carry them."""
        return Broadcast(self.S_hat.copy(), self.v_hat.copy(), self.t)

    def set_self_broadcast(self, message: Broadcast) -> None:
        """Record i's own last broadcast (the self channel i → i, t̄^ii)."""
        self._set_track(len(self._broadcasts) - 1, message)

    @property
    def self_broadcast(self) -> Broadcast:
        return self._broadcasts[-1]

    def _refresh_rate(self) -> None:
        # eq. (6): the right-hand side of Ŝ_i is constant between events
        acc = np.zeros((self.nv, self.nv))
        for sign, b in zip(self._signs, self._broadcasts, strict=True):
            acc += sign * b.S_hat
        np.multiply(self.kappa1, acc, out=self._dS)  # in place: compiled control holds a view

    # ----------------------------------------------------------- integration
    def _propagators(self, h: float) -> tuple[Array, Array]:
        if h == self._last_h:
            return self._last_props
        key = round(h, 12)
        props = self._props.get(key)
        if props is None:
            half = np.array([b.propagator(0.5 * h) for b in self._broadcasts])
            full = np.array([b.propagator(h) for b in self._broadcasts])
            props = (half, full)
            if len(self._props) < 16:
                self._props[key] = props
        self._last_h = h
        self._last_props = props
        return props

    def advance_to(self, t: float) -> None:
        """Integrate eqs. (6)-(7) from the current time to ``t``."""
        span = t - self.t
        if span <= 0.0:
            return
        n = max(1, math.ceil(span / self.max_step - 1e-9))
        h = span / n
        half, full = self._last_props if h == self._last_h else self._propagators(h)
        # in place (compiled control keeps views of S_hat and v_hat: engine/compiled_control.py)
        observer_steps_into(
            self._values, half, full, self._signs, self.S_hat, self._dS, self.v_hat, self.kappa2, h, n,
            self._work,
        )  # fmt: skip
        self.t = t

    def self_extrapolation(self, t: float) -> Array:
        """v̄_i(t, t̄^ii): i's own last broadcast extrapolated to ``t`` (used by PETM-B)."""
        return self.self_broadcast.extrapolate(t)


#: up to this order the Lyapunov equation is solved by SciPy as it is (LAPACK's unblocked
#: ``trsyl``: O(N³) at about 1 GFlop/s, 7 s for N = 1024); above, by blocks (:func:`_lyapunov`)
LYAPUNOV_BLOCK = 128


def _lyapunov(a: Array, q: Array) -> Array:
    """X with a X + X aᵀ = q (real), as ``scipy.linalg.solve_continuous_lyapunov`` solves it
    (Bartels–Stewart: real Schur form a = U R Uᵀ, then R Y + Y Rᵀ = Uᵀ q U), with the
    triangular equation solved recursively by blocks (:func:`_triangular_sylvester`), whose
    updates are matrix products: ≈ 1 s instead of 8 s for N = 1024. Up to
    :data:`LYAPUNOV_BLOCK` (and when a block needs LAPACK's scaling against overflow) it is
    SciPy's solve itself."""
    from scipy.linalg import schur, solve_continuous_lyapunov

    if a.shape[0] <= LYAPUNOV_BLOCK:
        return np.asarray(solve_continuous_lyapunov(a, q))
    r, u = schur(a, output="real")
    f = u.T @ q @ u
    y = _triangular_sylvester(r, r, f)
    if y is None:
        return np.asarray(solve_continuous_lyapunov(a, q))
    return np.asarray(u @ y @ u.T)


def _split(R: Array) -> int:
    """An index near the middle of a quasi-triangular R that does not cut a 2×2 block."""
    k = R.shape[0] // 2
    return k + 1 if R[k, k - 1] != 0.0 else k


def _triangular_sylvester(A: Array, B: Array, C: Array) -> Array | None:
    """X with A X + X Bᵀ = C for upper quasi-triangular A, B (real Schur forms): halve the
    larger of the two and solve the halves one after the other, the coupling moved into the
    right-hand side; LAPACK's ``trsyl`` on blocks of order ≤ 64 (None if one needed scaling)."""
    from scipy.linalg.lapack import dtrsyl

    m, n = C.shape
    if m <= 64 and n <= 64:
        x, scale, info = dtrsyl(A, B, C, trana="N", tranb="T")
        return x if info == 0 and scale == 1.0 else None
    if m >= n:  # A = [[A11, A12], [0, A22]], X = [X1; X2]
        k = _split(A)
        x2 = _triangular_sylvester(A[k:, k:], B, C[k:])
        if x2 is None:
            return None
        x1 = _triangular_sylvester(A[:k, :k], B, C[:k] - A[:k, k:] @ x2)
        return None if x1 is None else np.vstack((x1, x2))
    k = _split(B)  # B = [[B11, B12], [0, B22]], X = [X1, X2]
    x2 = _triangular_sylvester(A, B[k:, k:], C[:, k:])
    if x2 is None:
        return None
    x1 = _triangular_sylvester(A, B[:k, :k], C[:, :k] - x2 @ B[:k, k:].T)
    return None if x1 is None else np.hstack((x1, x2))


def theorem1_bound(H: Array) -> dict[str, float]:
    """Theorem 1's M = min(M1, M2, M3) (paper Appendix A) for the graph matrix H.

    H = L + diag(a_i0) is the N×N matrix of the follower graph (L the Laplacian among
    followers, a_i0 the leader weights); A1 = H ⊗ I, Q solves Q A1 + A1ᵀ Q = 2I, and
    A_i1 is the i-th block row of A1. The condition κT ≤ M is sufficient and very
    conservative.
    """
    N = H.shape[0]
    A1 = H
    # Q A1 + A1ᵀ Q = 2I  ⇔  A1ᵀ Q + Q A1 = 2I: a X + X aᵀ = q with a = A1ᵀ
    Q = _lyapunov(A1.T, 2.0 * np.eye(N))
    norm_A1 = float(np.linalg.norm(A1, 2))
    # Q e_i A_i1 is the outer product of Q's i-th column and A1's i-th row: its 2-norm is
    # ‖Q e_i‖ ‖A_i1‖ (one product of vector norms instead of an SVD per row: O(N²), not O(N⁴))
    row_sq = np.sum(A1 * A1, axis=1)  # ‖A_i1‖²
    col_sq = np.sum(Q * Q, axis=0)  # ‖Q e_i‖²
    sum_QA = float(col_sq @ row_sq)
    sum_A = float(row_sq.sum())
    M1 = 1.0 / (8.0 * (2 * N + 5) * norm_A1**2)
    M2 = 1.0 / (3.0 * N * sum_QA) if sum_QA > 0 else math.inf
    M3 = math.sqrt(1.0 / (3.0 * (2 * N + 5) * sum_A)) if sum_A > 0 else math.inf
    return {"M1": M1, "M2": M2, "M3": M3, "M": min(M1, M2, M3)}
