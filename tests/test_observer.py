"""The distributed observer's numerics (pure, no kernel) and Theorem 1's bound."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from corpet_cosim.agents.observer import Broadcast, DistributedObserver, theorem1_bound
from corpet_cosim.network.trigger import PetmParams, make_trigger, threshold

S = np.array([[0.0, 1.0], [-1.0, 0.0]])


def test_integration_matches_fine_reference_between_events():
    """Fixed messages from a neighbour and a self broadcast: RK4 vs solve_ivp of eqs. (6)-(7)."""
    S_j = np.array([[0.1, 0.9], [-1.1, 0.0]])
    v_j = np.array([0.3, 0.8])
    S_i0 = np.array([[0.0, 0.4], [-0.2, 0.1]])
    v_i0 = np.array([0.5, -0.2])
    k1, k2 = 3.0, 3.0
    obs = DistributedObserver(2, k1, k2, {"j": 1.0}, S_hat0=S_i0, v_hat0=v_i0, max_step=1e-3)
    obs.receive("j", Broadcast(S_j, v_j, 0.0))
    own = obs.self_broadcast
    obs.advance_to(0.37)
    obs.advance_to(1.0)

    def rhs(t, z):
        Sh = z[:4].reshape(2, 2)
        vh = z[4:]
        dS = k1 * (S_j - own.S_hat)
        vbar_j = expm(S_j * t) @ v_j
        vbar_i = expm(own.S_hat * t) @ own.v_hat
        dv = Sh @ vh + k2 * (vbar_j - vbar_i)
        return np.concatenate([dS.ravel(), dv])

    sol = solve_ivp(rhs, (0, 1.0), np.concatenate([S_i0.ravel(), v_i0]), rtol=1e-12, atol=1e-13)
    assert np.max(np.abs(obs.S_hat.ravel() - sol.y[:4, -1])) <= 1e-12
    assert np.max(np.abs(obs.v_hat - sol.y[4:, -1])) <= 1e-9


def test_rk4_error_shrinks_at_fourth_order():
    def run(h):
        obs = DistributedObserver(2, 3.0, 3.0, {"leader": 1.0}, max_step=h)
        obs.receive("leader", Broadcast(S, np.array([0.0, 1.0]), 0.0))
        obs.advance_to(2.0)
        return obs.v_hat

    ref = run(1e-4)
    e1 = np.linalg.norm(run(0.04) - ref)
    e2 = np.linalg.norm(run(0.02) - ref)
    order = np.log2(e1 / e2)
    assert 3.5 <= order <= 4.5


def test_extrapolation_is_exact_for_the_leader():
    b = Broadcast(S, np.array([0.0, 1.0]), 0.5)
    t = 3.2
    assert np.allclose(b.extrapolate(t), expm(S * (t - 0.5)) @ [0.0, 1.0], atol=1e-15)


def test_theorem1_bound_for_the_paper_chain():
    H = np.array([[1.0, 0, 0, 0], [-1, 1, 0, 0], [0, 0, 1, -1], [0, -1, 0, 1]])
    b = theorem1_bound(H)
    assert b["M"] == min(b["M1"], b["M2"], b["M3"])
    # M1 = 1/(8(2N+5)‖H‖²) by hand
    assert b["M1"] == pytest.approx(1 / (8 * 13 * np.linalg.norm(H, 2) ** 2))
    # the paper's κT = 3·0.02 is far above this sufficient bound
    assert b["M"] < 3 * 0.02


@settings(max_examples=200, deadline=None)
@given(
    tau=st.floats(0, 50),
    dv=st.floats(0, 1),
    delta=st.floats(1e-6, 1),
    gamma=st.floats(0, 2),
)
def test_petm_fires_exactly_when_h_v_positive(tau, dv, delta, gamma):
    trig = make_trigger(PetmParams(delta_S=10.0, delta_v=delta, gamma_S=0.0, gamma_v=gamma), "observer")
    v_ref = np.array([0.2, -0.1])
    v_now = v_ref + np.array([dv, 0.0])
    gap = float(np.hypot(*(v_now - v_ref)))  # ‖v̂(τ) − v̄(τ, t̄)‖ as computed in floating point
    scales = np.array([1.0, 1.0])
    fires = trig.fires(tau, np.array([0.0, gap]), scales)
    assert fires == (gap > threshold(delta, gamma, tau))
    # right after a transmission the reference equals the state: never fires again at once
    assert not trig.fires(tau, np.array([0.0, 0.0]), scales)


@settings(max_examples=100, deadline=None)
@given(st.floats(0, 20), st.floats(0, 1), st.floats(0, 1))
def test_threshold_decays_monotonically(tau, extra, gamma):
    assert threshold(0.1, gamma, tau + extra) <= threshold(0.1, gamma, tau)


def test_theorem1_sums_are_those_of_the_papers_matrix_norms():
    """M2 and M3 use Σ_i ‖Q e_i A_i1‖² and Σ_i ‖A_i1‖²; the code takes the rank-one norms as
    products of vector norms. Checked against the matrix 2-norms (SVDs) of the definition."""
    from scipy.linalg import solve_continuous_lyapunov

    rng = np.random.default_rng(5)
    N = 12
    H = np.diag(rng.uniform(1.0, 2.0, N)) - 0.4 * (rng.random((N, N)) < 0.25) * rng.random((N, N))
    Q = solve_continuous_lyapunov(H.T, 2.0 * np.eye(N))
    rows = [H[i : i + 1, :] for i in range(N)]
    sum_QA = sum(np.linalg.norm(Q @ np.eye(N)[:, [i]] @ r, 2) ** 2 for i, r in enumerate(rows))
    sum_A = sum(np.linalg.norm(r, 2) ** 2 for r in rows)
    b = theorem1_bound(H)
    assert b["M2"] == pytest.approx(1.0 / (3.0 * N * sum_QA), rel=1e-12)
    assert b["M3"] == pytest.approx(math.sqrt(1.0 / (3.0 * (2 * N + 5) * sum_A)), rel=1e-12)


def _graph_matrix(rng, N):
    """H = L + diag(a_i0) of a random digraph with a spanning tree from the leader (node 0
    hears the leader), some extra edges and weights: the matrix Theorem 1 takes."""
    A = np.zeros((N, N))
    for k in range(1, N):
        A[k, rng.integers(k)] = rng.uniform(0.5, 2.0)
    for _ in range(N):
        i, j = rng.integers(N), rng.integers(N)
        if i != j:
            A[i, j] = rng.uniform(0.5, 2.0)
    H = np.diag(A.sum(axis=1)) - A
    H[0, 0] += 1.0
    return H


@pytest.mark.parametrize("N", [150, 301])
def test_the_blocked_lyapunov_solve_is_scipys(N, monkeypatch):
    """Above LYAPUNOV_BLOCK followers, Q A1 + A1ᵀ Q = 2I is solved by blocks (matrix products
    instead of LAPACK's unblocked trsyl): the same Q as SciPy's solve to round-off, residual at
    round-off, and Theorem 1's M within 1e-12 (relative) of the bound computed with SciPy's Q.
    A graph Laplacian has complex eigenvalues, so the Schur form has 2×2 blocks to keep whole."""
    from scipy.linalg import schur, solve_continuous_lyapunov

    from corpet_cosim.agents import observer

    H = _graph_matrix(np.random.default_rng(N), N)
    r, _ = schur(H.T, output="real")
    assert np.count_nonzero(np.abs(np.diag(r, -1)) > 0) > 0  # there are 2×2 blocks
    q = 2.0 * np.eye(N)
    Q = observer._lyapunov(H.T, q)
    reference = solve_continuous_lyapunov(H.T, q)
    assert np.linalg.norm(Q - reference) <= 1e-12 * np.linalg.norm(reference)
    assert np.linalg.norm(H.T @ Q + Q @ H - q) <= 1e-12 * np.linalg.norm(q) * np.linalg.norm(H)
    blocked = theorem1_bound(H)
    monkeypatch.setattr(observer, "LYAPUNOV_BLOCK", 10_000)  # SciPy's solve itself
    plain = theorem1_bound(H)
    for key in ("M1", "M2", "M3", "M"):
        assert blocked[key] == pytest.approx(plain[key], rel=1e-12)
