"""Actor objectives against a hand-written numpy rollout, and gradients against finite
differences, for MPC, RQL and SQL. The references take the predictor step s·δ from the config
(`pred_step_of`), never from the agent under test."""

import numpy as np
import pytest

from predrl.agents import Agent
from predrl.engine import actor, objective
from tests.conftest import make_cfg, random_actions, random_state

R = np.array([1.0, 10.0, 1.0, 0.0, 0.0, 0.0, 0.0])
IU = np.triu_indices(7)


def q_hand(theta, x, u):
    z = np.concatenate([x, u])
    return theta @ np.outer(z, z)[IU]


def rho_hand(x, u):
    z = np.concatenate([x, u])
    return z @ (R * z)


def rollout(x, U, h, method):
    X = [np.asarray(x, float)]
    for i in range(len(U) - 1):
        xi, u = X[-1], U[i]

        def f(z, u=u):
            return np.array([z[3] * np.cos(z[2]), z[3] * np.sin(z[2]), z[4],
                             u[0] / 10.0, u[1] / 1.0])

        if method == "euler":
            X.append(xi + h * f(xi))
        else:
            k1 = f(xi)
            k2 = f(xi + h / 2 * k1)
            k3 = f(xi + h / 2 * k2)
            k4 = f(xi + h * k3)
            X.append(xi + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4))
    return X


def pred_step_of(cfg) -> float:
    """The paper's predictor step s·δ, from the config's step_multiplier and sampling_time."""
    return float(cfg.step_multiplier) * float(cfg.sampling_time)


def j_hand(agent, theta, x, U, method, gamma, h):
    X = rollout(x, U, h, method)
    N = len(U)
    if agent.name == "mpc":
        return sum(gamma**i * rho_hand(X[i], U[i]) for i in range(N))
    if agent.name == "rql":
        return (sum(gamma**i * rho_hand(X[i], U[i]) for i in range(N - 1))
                + q_hand(theta, X[N - 1], U[N - 1]))
    return sum(q_hand(theta, X[i], U[i]) for i in range(N))


CASES = [(a, m, n) for a in ("mpc", "rql", "sql") for m in ("euler", "rk4") for n in (1, 3, 6)]


@pytest.mark.parametrize("name,method,N", CASES)
def test_objective_matches_paper_definition(name, method, N):
    gamma = 0.9
    cfg = make_cfg(f"agent={name}", f"agent.predictor={method}", f"horizon={N}",
                   f"agent.gamma={gamma}", "sampling_time=0.02", "step_multiplier=3")
    ag = Agent(cfg)
    h = pred_step_of(cfg)
    assert h == pytest.approx(0.06)
    rng = np.random.default_rng(N)
    theta = rng.uniform(0.0, 2.0, 28)
    if name != "mpc":
        ag.weights = theta
    for _ in range(5):
        x = random_state(rng)
        U = random_actions(rng, N)
        assert ag.objective(x, U) == pytest.approx(j_hand(ag, theta, x, U, method, gamma, h),
                                                   rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("name,method,N", CASES)
def test_gradient_matches_finite_differences(name, method, N):
    ag = Agent(make_cfg(f"agent={name}", f"agent.predictor={method}", f"horizon={N}",
                        "agent.gamma=0.95", "sampling_time=0.05", "step_multiplier=2",
                        "cost.R=[1,10,1,0.1,0.2,0.001,0.01]"))
    rng = np.random.default_rng(10 + N)
    if name != "mpc":
        ag.weights = rng.uniform(0.0, 2.0, 28)
    for _ in range(5):
        x = random_state(rng)
        U = random_actions(rng, N)
        G = ag.gradient(x, U)
        fd = np.empty_like(U)
        for i in range(N):
            for a in range(2):
                e = 1e-4 * (300.0 if a == 0 else 100.0)
                Up, Um = U.copy(), U.copy()
                Up[i, a] += e
                Um[i, a] -= e
                fd[i, a] = (ag.objective(x, Up) - ag.objective(x, Um)) / (2 * e)
        scale = np.abs(fd).max() + 1e-12
        np.testing.assert_allclose(G, fd, rtol=1e-6, atol=1e-7 * scale)


HESS_CASES = [(a, m, n) for a in ("mpc", "rql", "sql") for m in ("euler", "rk4")
              for n in (1, 4)]


@pytest.mark.parametrize("name,method,N", HESS_CASES)
def test_model_hessian_against_finite_differences(name, method, N):
    """The Gauss–Newton part Σ S_iᵀ 2P_i S_i against sensitivities S_i = ∂z_i/∂w taken by
    finite differences of the hand-written rollout; for Euler, Gauss–Newton + curvature
    against finite differences of the analytic gradient (the exact Hessian)."""
    cfg = make_cfg(f"agent={name}", f"agent.predictor={method}", f"horizon={N}",
                   "sampling_time=0.05", "step_multiplier=2", "cost.R=[1,10,1,0.1,0.2,0.001,0.01]")
    ag = Agent(cfg)
    h = pred_step_of(cfg)
    rng = np.random.default_rng(20 + N)
    if name != "mpc":
        B = rng.normal(size=(7, 7))
        P = B @ B.T
        ag.weights = np.where(IU[0] == IU[1], 1.0, 2.0) * P[IU]
    n = 2 * N
    eps = 1e-6
    for _ in range(4):
        x = random_state(rng)
        W = rng.uniform(-1.0, 1.0, (N, 2))
        H = np.empty((n, n))
        C = np.empty((n, n))
        exact = actor.model_hessian(x, x, W, ag.actor_settings._replace(pred_step=h),
                                    ag.work._replace(params=ag.params), H, C)
        assert exact == (method == "euler")

        def z_of(wf, x=x):
            U = ag.center + ag.radius * wf.reshape(N, 2)
            X = rollout(x, U, h, method)
            return np.array([np.concatenate([X[i], U[i]]) for i in range(N)])

        def grad(wf, x=x):
            G = np.empty((N, 2))
            objective.objective_scaled(x, x, wf.reshape(N, 2), ag._P, h, ag.params,
                                       ag.method, ag.center, ag.radius, G)
            return G.ravel()

        S = np.empty((N, 7, n))
        fd = np.empty((n, n))
        for j in range(n):
            e = np.zeros(n)
            e[j] = eps
            S[:, :, j] = (z_of(W.ravel() + e) - z_of(W.ravel() - e)) / (2 * eps)
            fd[:, j] = (grad(W.ravel() + e) - grad(W.ravel() - e)) / (2 * eps)
        gn = sum(S[i].T @ (2 * ag._P[i]) @ S[i] for i in range(N))
        np.testing.assert_allclose(H, gn, rtol=1e-5, atol=1e-6 * np.abs(gn).max())
        if exact:
            np.testing.assert_allclose(H + C, fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())


def test_mpc_short_horizons_are_flat_and_return_the_start():
    # with R = diag(1, 10, 1, 0, 0, 0, 0) the action reaches the cost from x̂_3 on
    for N in (1, 2):
        ag = Agent(make_cfg("agent=mpc", f"horizon={N}", "agent.warm_start=false"))
        rng = np.random.default_rng(N)
        x = random_state(rng)
        assert np.all(ag.gradient(x, random_actions(rng, N)) == 0.0)
        U = ag.plan(x)
        np.testing.assert_array_equal(U, np.tile([-30.0, -10.0], (N, 1)))
        assert ag.last_solve["converged"] and ag.last_solve["iterations"] == 0
        assert not ag.last_solve["failed"]


def test_weights_reach_the_objective_and_are_validated():
    ag = Agent(make_cfg("agent=sql", "horizon=2"))
    rng = np.random.default_rng(0)
    x, U = random_state(rng), random_actions(rng, 2)
    j1 = ag.objective(x, U)
    ag.weights = 2.0 * ag.weights
    assert ag.objective(x, U) == pytest.approx(2.0 * j1, rel=1e-13)
    with pytest.raises(ValueError, match="shape"):
        ag.weights = np.ones(5)
    with pytest.raises(AttributeError):
        Agent(make_cfg("agent=mpc")).weights  # noqa: B018


@pytest.mark.parametrize("N", [1, 2, 5])
@pytest.mark.parametrize("seed", range(3))
def test_named_agent_objectives_match_a_numpy_euler_rollout(N, seed):
    """J_MPC, J_RQL, J_SQL as the engine's objective of their stage tables
    (predrl.agents.parts), against the paper's sums over an Euler prediction written out
    here."""
    from predrl.agents import parts
    from predrl.engine import critic
    from predrl.engine.model import EULER

    def named(stages, PQ):
        P = np.empty((N, 7, 7))
        objective.stage_weights(stages(N, gamma), R, PQ, P)
        return objective.objective(x, x, U, P, h, np.array([10.0, 1.0]), EULER, U[:0])

    rng = np.random.default_rng(100 + seed)
    x = random_state(rng)
    U = np.ascontiguousarray(random_actions(rng, N))
    theta = rng.uniform(-1.0, 1.0, 28)
    PQ = np.zeros((7, 7))
    critic.critic_matrix(theta, PQ)
    gamma, h = 0.9, 0.02
    X = rollout(x, U, h, "euler")
    want_mpc = sum(gamma**i * rho_hand(X[i], U[i]) for i in range(N))
    want_rql = (sum(gamma**i * rho_hand(X[i], U[i]) for i in range(N - 1))
                + q_hand(theta, X[N - 1], U[N - 1]))
    want_sql = sum(q_hand(theta, X[i], U[i]) for i in range(N))
    got_mpc = named(parts.mpc_stages, np.zeros((7, 7)))
    got_rql = named(parts.rql_stages, PQ)
    got_sql = named(parts.sql_stages, PQ)
    np.testing.assert_allclose(got_mpc, want_mpc, rtol=1e-12)
    np.testing.assert_allclose(got_rql, want_rql, rtol=1e-10, atol=1e-9 * abs(want_mpc))
    np.testing.assert_allclose(got_sql, want_sql, rtol=1e-10, atol=1e-9 * abs(want_mpc))
    if N > 1:
        assert got_rql != got_mpc  # the last stage is the critic's, not ρ


@pytest.mark.parametrize("name", ["mpc", "rql"])
def test_the_closed_loop_predicts_with_s_delta(name):
    """The closed loop's actor (engine.loop, given the agent's settings) plans with the same
    predictor step as the agent, whose objective the tests above tie to the config's s·δ: the
    first action the loop applies is the agent's plan at the start state, and an agent that
    predicts with δ alone plans another action."""
    from predrl.episode import run_episode

    over = (f"agent={name}", "sampling_time=0.02", "step_multiplier=3", "horizon=4",
            "experiment.t_final=0.04", "log.interval=0",
            "cost.R=[1,10,1,0.1,0.2,0.001,0.01]")  # action costs: a plan inside the bounds
    cfg = make_cfg(*over)
    df, _ = run_episode(cfg, 0)
    ag = Agent(cfg)
    x0 = df[list(ag.system.state_names)].iloc[0].to_numpy()
    u0 = df[list(ag.system.action_names)].iloc[0].to_numpy()
    np.testing.assert_allclose(u0, ag.plan(x0)[0], rtol=1e-9, atol=1e-9)
    delta_only = make_cfg(*(o for o in over if not o.startswith("step_multiplier")),
                          "step_multiplier=1")
    assert pred_step_of(delta_only) == pytest.approx(0.02)
    assert np.all(np.abs(u0) < [300.0, 100.0])
    assert np.abs(Agent(delta_only).plan(x0)[0] - u0).max() > 0.1
