"""The solver's scratch-taking kernels (objective_scaled_into, hessian_into, box_qp_into) give
the right answers whatever their scratch held before: scratch pre-filled with NaN, results
against finite differences and scipy, and the same scratch reused for a second point."""

import numpy as np
from scipy.optimize import lsq_linear

from predrl.agents import Agent
from predrl.engine import actor, linalg, objective
from predrl.engine.model import NU, NX, NZ
from tests.conftest import make_cfg, random_state


def _scratch(N):
    n = N * NU
    return {"U": np.full((N, NU), np.nan), "X": np.full((N, NX), np.nan),
            "Ds": np.full((N, NX, NZ), np.nan), "work": np.full((16, NZ), np.nan),
            "Sall": np.full((N, NX, n), np.nan), "sb": np.full((2, NZ, n), np.nan),
            "H": np.full((n, n), np.nan), "C": np.full((n, n), np.nan)}


def test_objective_and_hessian_into_on_dirty_scratch_against_finite_differences():
    """Gradient against central differences of J; Gauss–Newton + curvature (Euler) against
    central differences of the gradient, i.e. the exact Hessian; scratch reused for a second
    random point must not carry anything over."""
    N = 4
    ag = Agent(make_cfg("agent=mpc", f"horizon={N}", "sampling_time=0.05", "step_multiplier=2",
                        "cost.R=[1,10,1,0.1,0.2,0.001,0.01]"))
    rng = np.random.default_rng(11)
    n = N * NU
    sc = _scratch(N)
    nog = np.empty((0, 0))

    def J(wf, x):
        return objective.objective_scaled(x, x, wf.reshape(N, NU), ag._P, ag.pred_step,
                                          ag.params, ag.method, ag.center, ag.radius, nog)

    def grad(wf, x):
        G = np.empty((N, NU))
        objective.objective_scaled_into(x, x, wf.reshape(N, NU), ag._P, ag.pred_step,
                                        ag.params, ag.method, ag.center, ag.radius, G,
                                        np.empty((N, NU)), np.empty((N, NX)),
                                        np.empty((N, NX, NZ)), np.empty((16, NZ)))
        return G.ravel()

    for _ in range(2):  # the second point reuses the first one's scratch
        x = random_state(rng)
        W = rng.uniform(-1.0, 1.0, (N, NU))
        G = np.full((N, NU), np.nan)
        val = objective.objective_scaled_into(x, x, W, ag._P, ag.pred_step, ag.params,
                                              ag.method, ag.center, ag.radius, G, sc["U"],
                                              sc["X"], sc["Ds"], sc["work"])
        eps = 1e-6
        fdg = np.empty(n)
        fdh = np.empty((n, n))
        for j in range(n):
            e = np.zeros(n)
            e[j] = eps
            fdg[j] = (J(W.ravel() + e, x) - J(W.ravel() - e, x)) / (2 * eps)
            fdh[:, j] = (grad(W.ravel() + e, x) - grad(W.ravel() - e, x)) / (2 * eps)
        assert val == J(W.ravel(), x)
        np.testing.assert_allclose(G.ravel(), fdg, rtol=1e-6, atol=1e-7)
        exact = actor.hessian_into(x, sc["U"], sc["X"], sc["Ds"], ag.actor_settings, ag.work,
                                   sc["H"], sc["C"], sc["Sall"], sc["sb"], sc["work"])
        assert exact
        np.testing.assert_allclose(sc["H"] + sc["C"], fdh, rtol=1e-5, atol=1e-6)
        # the Gauss–Newton part alone is positive semi-definite for MPC's diagonal P_i
        assert np.linalg.eigvalsh(sc["H"]).min() > -1e-10


def test_box_qp_into_on_dirty_scratch_against_lsq_linear():
    rng = np.random.default_rng(3)
    nmax = 24
    ibuf = np.full(2 * nmax, -7, dtype=np.int64)
    fbuf = np.full(nmax * nmax + nmax, np.nan)
    for _ in range(20):  # one scratch for problems of every size
        n = int(rng.integers(2, nmax + 1))
        A = rng.normal(size=(n + 4, n))
        b = rng.normal(size=n + 4) * 3
        lo, hi = -rng.uniform(0, 1, n), rng.uniform(0, 1, n)
        x = np.zeros(n)
        _, ok = linalg.box_qp_into(A.T @ A, A.T @ b, lo, hi, x, ibuf, fbuf)
        assert ok
        ref = lsq_linear(A, b, bounds=(lo, hi), method="bvls", tol=1e-14).x
        np.testing.assert_allclose(x, ref, atol=1e-9)
