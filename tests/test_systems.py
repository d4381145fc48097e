"""The built-in systems other than ENDI (kinematic robot, inverted pendulum), each against
independent references: the plant against scipy's DOP853, the actor objective against a numpy
rollout of dynamics written out here, its gradient against finite differences, the exact
Hessian of the fast solver against finite differences of the gradient, fast vs SLSQP plans,
and one MPC closed loop at the system's defaults that reaches its goal."""

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.integrate import solve_ivp

from predrl.agents import Agent
from predrl.episode import run_episode
from predrl.experiment.config import load_config
from predrl.systems import from_config

ROOT = Path(__file__).resolve().parent.parent


def f_kinematic(x, u):
    return np.array([u[0] * math.cos(x[2]), u[0] * math.sin(x[2]), u[1]])


def f_pendulum(x, u, m=1.0, g=9.8, ll=1.0):
    return np.array([x[1], g / ll * math.sin(x[0]) + u[0] / (m * ll * ll)])


RHS = {"kinematic": f_kinematic, "pendulum": f_pendulum}


def random_state(name, rng):
    if name == "kinematic":
        return np.array([*rng.uniform(-5, 5, 2), rng.uniform(-math.pi, math.pi)])
    return np.array([rng.uniform(-math.pi, math.pi), rng.uniform(-4, 4)])


def random_action(sysm, rng):
    return rng.uniform(sysm.lo, sysm.hi)


@pytest.fixture(scope="module", params=["kinematic", "pendulum"])
def system(request):
    cfg = load_config([f"system={request.param}"])
    return request.param, cfg, from_config(cfg)


def test_plant_matches_dop853(system):
    name, _, sysm = system
    rng = np.random.default_rng(1)
    worst = 0.0
    for dt in (0.001, 0.01, 0.02, 0.1):
        for _ in range(10):
            x = random_state(name, rng)
            u = random_action(sysm, rng)
            ref = solve_ivp(lambda t, z, u=u: RHS[name](z, u), (0.0, dt), x, method="DOP853",
                            rtol=1e-12, atol=1e-12).y[:, -1]
            out = np.empty_like(x)
            sysm.engine.model.plant_step(x, u, dt, sysm.params, out)
            worst = max(worst, float(np.max(np.abs(out - ref))))
    assert worst <= 1e-8, worst


def numpy_mpc_objective(name, x0, U, R, h):
    """Σ ρ(x̂_i, u_i) over the Euler prediction x̂_{i+1} = x̂_i + h f(x̂_i, u_i)."""
    x = x0.copy()
    J = 0.0
    for u in U:
        z = np.concatenate([x, u])
        J += float(z @ (R * z))
        x = x + h * RHS[name](x, u)
    return J


def test_objective_and_gradient(system):
    name, cfg, sysm = system
    ag = Agent(cfg)
    rng = np.random.default_rng(2)
    for _ in range(5):
        x = random_state(name, rng)
        U = np.array([random_action(sysm, rng) for _ in range(ag.horizon)])
        # the reference's R and predictor step s·δ from the config, not from the agent
        want = numpy_mpc_objective(name, x, U, np.array(cfg.cost.R, float),
                                   cfg.step_multiplier * cfg.sampling_time)
        assert ag.objective(x, U) == pytest.approx(want, rel=1e-12)
        G = ag.gradient(x, U)
        fd = np.empty_like(U)
        for i in range(U.shape[0]):
            for a in range(U.shape[1]):
                e = 1e-6 * (sysm.hi[a] - sysm.lo[a])
                Up, Um = U.copy(), U.copy()
                Up[i, a] += e
                Um[i, a] -= e
                fd[i, a] = (ag.objective(x, Up) - ag.objective(x, Um)) / (2 * e)
        np.testing.assert_allclose(G, fd, rtol=1e-5, atol=1e-6 * (1 + np.abs(fd).max()))


@pytest.mark.parametrize("agent", ["mpc", "rql"])
def test_exact_hessian_matches_finite_differences(system, agent):
    name, _, sysm = system
    cfg = load_config([f"system={name}", f"agent={agent}"])
    ag = Agent(cfg)
    h = cfg.step_multiplier * cfg.sampling_time  # the predictor step s·δ of the config
    A, O = sysm.engine.actor, sysm.engine.objective
    rng = np.random.default_rng(3)
    N, nu = ag.horizon, ag.nu
    n = N * nu
    for _ in range(3):
        x = random_state(name, rng)
        W = rng.uniform(-0.8, 0.8, (N, nu))
        B = np.empty((n, n))
        Cv = np.empty((n, n))
        assert A.model_hessian(x, x, W, ag.actor_settings._replace(pred_step=h),
                               ag.work._replace(params=ag.params), B, Cv)
        H = B + Cv

        def grad(w, x=x):
            G = np.empty((N, nu))
            O.objective_scaled(x, x, w.reshape(N, nu), ag._P, h, ag.params,
                               ag.method, ag.center, ag.radius, G)
            return G.reshape(-1)

        fd = np.empty((n, n))
        eps = 1e-6
        for j in range(n):
            e = np.zeros(n)
            e[j] = eps
            fd[:, j] = (grad(W.reshape(-1) + e) - grad(W.reshape(-1) - e)) / (2 * eps)
        np.testing.assert_allclose(H, fd, rtol=1e-5, atol=1e-5 * (1 + np.abs(fd).max()))


def test_fast_and_slsqp_plans_agree(system):
    name, _, sysm = system
    rng = np.random.default_rng(4)
    for _ in range(4):
        x = random_state(name, rng)
        J = {}
        for solver in ("fast", "slsqp"):
            ag = Agent(load_config([f"system={name}", f"agent.solver={solver}",
                                    "agent.max_iter=500", "agent.tol=1e-7"]))
            U = ag.plan(x)
            assert np.all(U >= sysm.lo - 1e-12) and np.all(U <= sysm.hi + 1e-12)
            J[solver] = ag.objective(x, U)
        # the same local problem: objectives within 1e-6 relative (both tolerances are tight)
        assert J["fast"] <= J["slsqp"] * (1 + 1e-6) + 1e-9
        assert J["slsqp"] <= J["fast"] * (1 + 1e-4) + 1e-9


def test_mpc_reaches_the_goal_at_defaults(system):
    name, _, sysm = system
    cfg = load_config([f"system={name}", "experiment.t_final=30", "log.interval=0"])
    df, s = run_episode(cfg, 1)
    assert s["status"] == "ok" and s["parked"], s
    assert list(df.columns) == ["t", *sysm.state_names, *sysm.action_names, "stage_cost",
                                "cost"]
    # the goal test checked independently on the logged state at t_park
    row = df[np.isclose(df.t, s["t_park"])].iloc[0]
    if name == "kinematic":
        assert math.hypot(row.x, row.y) <= 0.5
        assert abs(math.remainder(row.alpha, 2 * math.pi)) <= math.radians(5)
    else:
        assert abs(math.remainder(row.theta, 2 * math.pi)) <= math.radians(5)
        assert abs(row.omega) <= 0.1


def test_start_states_follow_the_seeded_draw(system):
    name, cfg, sysm = system
    from predrl.episode import start_angle
    th = start_angle(0, 3)
    x0 = sysm.start_state(th)
    if name == "kinematic":
        np.testing.assert_allclose(x0, [5 * math.cos(th), 5 * math.sin(th), th])
    else:
        assert -math.pi < x0[0] <= math.pi and x0[1] == 0.0
        assert math.isclose(math.remainder(x0[0] - th, 2 * math.pi), 0.0, abs_tol=1e-12)


def test_bench_times_the_other_systems(tmp_path):
    """`make bench`'s other-systems table: every agent at N = 5 on each system, timed on the
    system's own engine (a pendulum run of 30 s, its STUDY_SIZE)."""
    from predrl.tools import bench
    out = tmp_path / "bench"
    assert bench.main(["--window", "0.2", "--long", "0.2", "--horizons", "2", "--agents",
                       "mpc", "rql", "--systems", "pendulum", "--out", str(out)]) == 0
    sy = pd.read_csv(out / "systems.csv")
    assert list(sy["system"]) == ["pendulum", "pendulum"] and list(sy["agent"]) == ["mpc", "rql"]
    assert (sy["fast_us"] > 0).all() and (sy["t_long_s"] == 30.0).all()
    # the whole 30 s run it timed is the committed study's run 0: same parking outcome
    runs = pd.read_parquet(ROOT / "results" / "paper" / "pendulum" / "horizon" / "runs.parquet")
    for r in sy.itertuples():
        ref = runs[(runs.agent == r.agent) & (runs.horizon == 5) & (runs.run == 0)].iloc[0]
        assert bool(r.parked_long) == bool(ref.parked)
