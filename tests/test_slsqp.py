"""The compiled SLSQP (predrl.engine.slsqp) against scipy 1.15's SLSQP on the same problems:
iterations, exit modes, function evaluations and iterates; against hand-derived solutions of
bounded quadratics; on the actor's and the critic's objectives against `actor.solve_slsqp` and
`critic_variants.critic_slsqp`; and in the closed loop (agent.slsqp_impl=compiled) against the
scipy-driven loop (and, in tests/test_profiles.py, against the stored rcognita trace)."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest
from scipy.optimize import Bounds, minimize

import predrl
from predrl.agents.spec import BUILTIN
from predrl.engine import actor as A
from predrl.engine import critic_variants as V
from predrl.engine import objective as O
from predrl.engine import slsqp as S
from predrl.engine.critic import NFEAT, critic_matrix, features
from predrl.engine.model import EULER, RK4
from predrl.experiment.config import config_hash, to_plain
from tests.conftest import make_cfg


def drive(fun, grad, x0, lo, hi, acc, max_iter):
    """The compiled SLSQP driven from Python as scipy drives Kraft's code (x clipped into the
    bounds for every evaluation). Returns (x, mode, iterations, evaluations of J, augmented
    iterations)."""
    fw, iw = S.workspace(x0.size)
    x = np.clip(x0, lo, hi).astype(float)
    f, g = fun(x), grad(x)
    nfev = 1
    mode = S.slsqp_start(fw, iw, x, lo, hi, f, g, acc, max_iter)
    while mode in (S.NEED_F, S.NEED_G):
        xc = np.clip(x, lo, hi)
        if mode == S.NEED_F:
            f = fun(xc)
            nfev += 1
        else:
            g = grad(xc)
        mode = S.slsqp_step(fw, iw, x, lo, hi, f, g, mode)
    return x, mode, S.iterations(iw), nfev, S.augmented(iw)


def scipy_slsqp(fun, grad, x0, lo, hi, acc, max_iter):
    return minimize(fun, x0, jac=grad, method="SLSQP", bounds=Bounds(lo, hi),
                    options={"maxiter": max_iter, "ftol": acc})


def test_bounded_quadratics_reach_their_hand_derived_solutions():
    # f = x1² + x2² + x1 x2 - 3 x1 on [0, 1]²: the free minimum (2, -1) is outside; at (1, 0)
    # ∂f/∂x1 = 2 + 0 - 3 = -1 < 0 at the upper bound, ∂f/∂x2 = 0 + 1 = 1 > 0 at the lower: KKT
    def f2(x):
        return x[0] ** 2 + x[1] ** 2 + x[0] * x[1] - 3 * x[0]

    def g2(x):
        return np.array([2 * x[0] + x[1] - 3, 2 * x[1] + x[0]])

    x, mode, it, _, _ = drive(f2, g2, np.array([0.5, 0.5]), np.zeros(2), np.ones(2), 1e-12, 100)
    assert mode == S.CONVERGED
    np.testing.assert_allclose(x, [1.0, 0.0], atol=1e-10)
    assert f2(x) == pytest.approx(-2.0, abs=1e-10)
    # separable: ½ Σ d_i (x_i - c_i)² on a box: the solution is c clipped into the box
    d = np.array([1.0, 4.0, 0.5, 2.0, 10.0, 3.0])
    c = np.array([2.0, -3.0, 0.3, -0.2, 5.0, -0.9])
    lo, hi = np.full(6, -1.0), np.full(6, 1.0)
    x, mode, _, _, _ = drive(lambda v: 0.5 * np.sum(d * (v - c) ** 2), lambda v: d * (v - c),
                             np.zeros(6), lo, hi, 1e-12, 100)
    assert mode == S.CONVERGED
    np.testing.assert_allclose(x, np.clip(c, lo, hi), atol=1e-10)


def _random_problem(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 12))
    M = rng.normal(size=(n, n))
    H = M @ M.T + 0.1 * np.eye(n)
    c = rng.normal(size=n) * 3
    q = rng.normal(size=n) * 0.3

    def fun(x):
        return 0.5 * x @ H @ x + c @ x + (q @ x) ** 4 + 0.3 * np.sum(np.cos(x))

    def grad(x):
        return H @ x + c + 4 * (q @ x) ** 3 * q - 0.3 * np.sin(x)

    lo, hi = -rng.uniform(0.1, 2, n), rng.uniform(0.1, 2, n)
    return fun, grad, rng.uniform(lo, hi), lo, hi


@pytest.mark.parametrize("seed", range(12))
def test_same_iterates_as_scipy_on_bounded_problems(seed):
    fun, grad, x0, lo, hi = _random_problem(seed)
    ref = scipy_slsqp(fun, grad, x0, lo, hi, 1e-10, 100)
    x, mode, it, nfev, _ = drive(fun, grad, x0, lo, hi, 1e-10, 100)
    assert (mode, it, nfev) == (ref.status, ref.nit, ref.nfev)
    np.testing.assert_allclose(x, ref.x, rtol=0, atol=1e-10)


def test_iteration_limit_and_the_augmented_subproblem_as_scipy():
    fun, grad, x0, lo, hi = _random_problem(3)
    ref = scipy_slsqp(fun, grad, x0, lo, hi, 1e-14, 3)
    x, mode, it, _, _ = drive(fun, grad, x0, lo, hi, 1e-14, 3)
    assert ref.status == mode == 9 and ref.nit == it
    np.testing.assert_allclose(x, ref.x, rtol=0, atol=1e-10)
    # a steep linear cost from x = 1 on [0, 1e3]^23: the first subproblem's least distance
    # problem is numerically incompatible, the augmented one is solved (as in scipy)
    rng = np.random.default_rng(381)
    n = int(rng.integers(2, 30))
    scale = 10.0 ** rng.uniform(0, 9)
    c = rng.uniform(0.2, 1, n) * scale * rng.choice([-1, 1], n, p=[0.1, 0.9])
    M = rng.normal(size=(n, n)) * rng.uniform(0, 1)

    def f(v):
        return c @ v + 0.5 * np.sum((M @ v) ** 2)

    def g(v):
        return c + M.T @ (M @ v)

    lo, hi = np.zeros(n), np.full(n, 1e3)
    ref = minimize(f, np.ones(n), jac=g, method="SLSQP", bounds=Bounds(lo, hi), tol=1e-7,
                   options={"maxiter": 200})
    x, mode, it, _, aug = drive(f, g, np.ones(n), lo, hi, 1e-7, 200)
    assert aug >= 1
    assert (mode, it) == (ref.status, ref.nit)
    np.testing.assert_allclose(x, ref.x, rtol=1e-12, atol=1e-9)


def _actor_problem(seed, kind, N):
    rng = np.random.default_rng(seed)
    theta = rng.uniform(0, 10, NFEAT)
    PQ = np.empty((7, 7))
    critic_matrix(theta, PQ)
    P = np.empty((N, 7, 7))
    O.stage_weights(BUILTIN[kind].table(N, 1.0), np.array([10.0, 10, 1, 0, 0, 0, 0]), PQ, P)
    x = rng.normal(size=5) * np.array([3, 3, 1, 1, 1])
    return x, x + rng.normal(size=5) * 1e-3, P


@pytest.mark.parametrize("kind,numerical,physical", itertools.product(
    ["mpc", "rql", "sql"], [False, True], [False, True]))
def test_actor_solver_is_scipys(kind, numerical, physical):
    params, c, r = np.array([10.0, 1.0]), np.zeros(2), np.array([300.0, 100.0])
    for seed, N, method in ((1, 3, EULER), (2, 5, EULER), (3, 4, RK4)):
        x, xp, P = _actor_problem(seed, kind, N)
        W_ref = np.tile([-0.1, -0.1], (N, 1))
        W = W_ref.copy()
        actor = A.ActorSettings(BUILTIN[kind].table(N, 1.0), A.SLSQP, method, True,
                                np.zeros(2), c - r, c + r,
                                np.zeros(7), 1.0, 300, 1e-6, N, 0.02, 0, True, 1e-7,
                                numerical, physical, A.HESSIAN_FALLBACK)
        ref = A.solve_slsqp(x, xp, W_ref, actor, A.ActorWork(P, params, c, r, np.zeros(2)))
        got = S.slsqp_actor(x, xp, W, P, 0.02, params, method, c, r, 300, 1e-7, numerical,
                            physical)
        assert got[:2] == ref[:2]
        np.testing.assert_allclose(W, W_ref, rtol=0, atol=1e-10)
        assert got[2] == pytest.approx(ref[2], rel=1e-12, abs=1e-12)


def _critic_rows(seed):
    """TD rows of a trajectory-like sequence of pairs: features φ(z) and stage costs."""
    rng = np.random.default_rng(seed)
    m = int(rng.integers(10, 50))
    Z = rng.normal(size=(m + 1, 7)) * np.array([3, 3, 2, 1, 1, 50, 20])
    Phi = np.empty((m + 1, NFEAT))
    for j in range(m + 1):
        features(Z[j, :5].copy(), Z[j, 5:].copy(), Phi[j])
    rho = (Z ** 2) @ np.array([10.0, 10, 1, 0, 0, 0, 0])
    return Phi[:-1].copy(), Phi[1:].copy(), rho[:-1].copy()


@pytest.mark.parametrize("numerical", [True, False])
def test_critic_solver_is_scipys(numerical):
    # seed 27: converged; 2, 16: stopped as incompatible after moving; 0: at its first step
    statuses = set()
    for seed, gamma in ((27, 1.0), (2, 1.0), (16, 0.9), (0, 1.0)):
        P0, P1, r0 = _critic_rows(seed)
        tp = np.random.default_rng(seed).uniform(0.5, 2, NFEAT)
        ref, out = np.empty(NFEAT), np.empty(NFEAT)
        st_ref = V.critic_slsqp(P0, P1, r0, tp, np.ones(NFEAT), gamma, 0.0, 1e3, 1e-7, 200,
                                numerical, ref)
        st = S.slsqp_critic(P0, P1, r0, tp, np.ones(NFEAT), gamma, 0.0, 1e3, 1e-7, 200,
                            numerical, out)
        assert st == st_ref
        statuses.add(st)
        np.testing.assert_allclose(out, ref, rtol=1e-12, atol=1e-9)
    assert len(statuses) >= 2


def test_slsqp_impl_does_not_enter_the_hash():
    import hashlib
    from dataclasses import asdict

    from omegaconf import OmegaConf

    from predrl.experiment.config import (
        NOT_AFFECTING_RESULTS,
        PATH_KEYS,
        SPEED_DEFAULTS,
        TD_DEFAULTS,
        CalfConfig,
        _drop,
    )
    from predrl.experiment.uncertainty import without_effect

    cfg = make_cfg("agent=rql", "profile=rcognita")
    assert cfg.agent.slsqp_impl == "compiled"  # profile=rcognita's
    scipy_driven = make_cfg("agent=rql", "profile=rcognita", "agent.slsqp_impl=scipy")
    # the hash of the config without the key (as before the key existed), computed as
    # config_hash computes it
    d = without_effect(to_plain(scipy_driven))
    _drop(d, "agent.slsqp_impl")
    for k in (*NOT_AFFECTING_RESULTS, *PATH_KEYS):
        _drop(d, k)
    for k, default in {**SPEED_DEFAULTS, **TD_DEFAULTS}.items():
        if OmegaConf.select(scipy_driven, k) == default:
            _drop(d, k)
    if d["agent"].get("calf") == asdict(CalfConfig()):
        _drop(d, "agent.calf")
    blob = json.dumps(d, sort_keys=True, separators=(",", ":"))
    assert config_hash(scipy_driven) == hashlib.sha256(blob.encode()).hexdigest()[:10]
    assert config_hash(cfg) == config_hash(scipy_driven)


def test_compiled_loop_is_the_scipy_driven_one():
    """SQL under profile=rcognita for 2.2 s: the critic's SLSQP runs from step 150 on (its
    buffer's oldest rows filled), the actor's at every sample; both implementations give the
    same closed loop."""
    over = ["agent=sql", "profile=rcognita", "log.interval=1", "experiment.t_final=2.2"]
    a = predrl.run_episode(make_cfg(*over, "agent.slsqp_impl=scipy"), 0)
    b = predrl.run_episode(make_cfg(*over, "agent.slsqp_impl=compiled"), 0)
    assert a[1]["critic"]["updates"] > 10
    np.testing.assert_allclose(b[0].to_numpy(), a[0].to_numpy(), rtol=1e-9, atol=1e-9)
    assert b[1]["critic"]["final_weights"] == pytest.approx(a[1]["critic"]["final_weights"],
                                                           rel=1e-9)


@pytest.mark.parametrize("seed", range(6))
def test_nnls_is_scipys(seed):
    """The NNLS of the subproblem (columns kept in active-set order) against scipy's nnls on
    random problems, some with a solution on the boundary (columns removed on the way)."""
    from scipy.optimize import nnls as scipy_nnls

    rng = np.random.default_rng(seed)
    M, N = int(rng.integers(3, 12)), int(rng.integers(2, 25))
    A = rng.normal(size=(M, N))
    b = rng.normal(size=M) * 3
    ref, rnorm = scipy_nnls(A, b)
    x, w, z, t = np.empty(N), np.empty(N), np.empty(M), np.empty(N)
    mode, rn = S.nnls(A.copy(), b.copy(), x, w, z, np.empty(N, dtype=np.int64), t)
    assert mode == 1
    np.testing.assert_allclose(x, ref, rtol=1e-9, atol=1e-10)
    assert rn == pytest.approx(rnorm, rel=1e-9, abs=1e-10)


def test_bound_rows_are_the_inverse_rows():
    """G = ±eₖᵀ E⁻¹ and h = bound ∓ G f for the finite bounds (lower ones first), against
    numpy's inverse of the triangular E."""
    rng = np.random.default_rng(5)
    n = 9
    E = np.triu(rng.normal(size=(n, n))) + 4 * np.eye(n)
    f = rng.normal(size=n)
    lo, hi = -rng.uniform(0.1, 2, n), rng.uniform(0.1, 2, n)
    lo[3], hi[5] = -np.inf, np.inf
    G, h = np.zeros((2 * n, n)), np.zeros(2 * n)
    mg = S._bound_rows(E, f, lo, hi, G, h, np.empty(n * (n + 2)))
    Einv = np.linalg.inv(E)
    low, up = np.isfinite(lo), np.isfinite(hi)
    G_ref = np.vstack([Einv[low], -Einv[up]])
    h_ref = np.r_[lo[low] - Einv[low] @ f, -hi[up] + Einv[up] @ f]
    assert mg == low.sum() + up.sum() == 2 * n - 2
    np.testing.assert_allclose(G[:mg], G_ref, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(h[:mg], h_ref, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("kind,method,physical", itertools.product(
    ["mpc", "rql", "sql"], [EULER, RK4], [False, True]))
def test_actor_differences_from_the_prefix_are_the_full_ones(kind, method, physical):
    """The actor's forward differences that recompute only the prediction after the perturbed
    action equal, bit for bit, those that recompute the whole objective (`actor.objective_fd`,
    itself scipy's), inside the box and at its bounds."""
    N = 5
    x, xp, P = _actor_problem(11, kind, N)
    params, c, r = np.array([10.0, 1.0]), np.zeros(2), np.array([300.0, 100.0])
    lo = np.tile(c - r, N) if physical else -np.ones(2 * N)
    hi = np.tile(c + r, N) if physical else np.ones(2 * N)
    rng = np.random.default_rng(3)
    for v in (rng.uniform(lo, hi), np.r_[hi[:3], lo[3:6], rng.uniform(lo[6:], hi[6:])]):
        vc, g, G = np.empty(2 * N), np.empty(2 * N), np.empty((N, 2))
        scratch = (np.empty((N, 2)), np.empty((N, 5)), np.empty((N, 5, 7)), np.empty((N, 0, 0)),
                   np.empty((16, 7)))
        fd = (np.empty((N, 2)), np.empty((N, 5)), np.empty(N), np.empty((N, 5)), np.empty(N))
        args = (v, lo, hi, vc, x, xp, np.empty((N, 2)), P, 0.02, params, method, c, r,
                physical, True, G, g, scratch, fd)
        f = S._actor_eval(S.NEED_F, 0.0, *args)
        assert S._actor_eval(S.NEED_G, f, *args) == f
        ref = np.empty(2 * N)
        A.objective_fd(v, x, xp, P, 0.02, params, method, c, r, physical, V.SLSQP_EPS, ref)
        np.testing.assert_array_equal(g, ref)
        W = ((v - np.tile(c, N)) / np.tile(r, N)).reshape(N, 2) if physical else v.reshape(N, 2)
        assert f == O.objective_scaled(x, xp, W, P, 0.02, params, method, c, r, np.empty((0, 0)))


def test_critic_differences_over_all_rows_are_td_cost_fd():
    """The critic's cost and forward differences computed over all rows at once equal
    `td_cost` and `td_cost_fd` (scipy's differences) bit for bit."""
    P0, P1, r0 = _critic_rows(4)
    m = P0.shape[0]
    tp = np.random.default_rng(4).uniform(0.5, 2, NFEAT)
    c = np.array([0.9 * sum(tp[i] * P1[r, i] for i in range(NFEAT)) for r in range(m)])
    theta = np.r_[np.zeros(4), np.full(4, 1e3), np.random.default_rng(8).uniform(0, 1e3, 20)]
    x, xc, g = theta.copy(), np.empty(NFEAT), np.empty(NFEAT)
    args = (x, xc, np.ascontiguousarray(P0.T), P0, P1, r0, tp, 0.9, 0.0, 1e3, True, g, c,
            np.empty((NFEAT, m)), np.empty(m))
    f = S._critic_eval(S.NEED_F, 0.0, *args)
    assert f == V.td_cost(theta, P0, P1, r0, tp, 0.9, np.empty(0))
    S._critic_eval(S.NEED_G, f, *args)
    ref = np.empty(NFEAT)
    V.td_cost_fd(theta, P0, P1, r0, tp, 0.9, 0.0, 1e3, V.SLSQP_EPS, ref)
    np.testing.assert_array_equal(g, ref)
