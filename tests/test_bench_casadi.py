"""The benchmark's CasADi + IPOPT anchor is predrl's MPC: its symbolic objective equals the
engine's objective of MPC's stage table, and in a closed loop its plans are those of predrl's
fast solver."""

import numpy as np
import pytest

try:
    import casadi  # noqa: F401
except ImportError as exc:  # the optional extra `.[bench]` (also in `.[dev]`)
    pytest.skip(f"casadi cannot be imported ({exc}); pip install -e '.[bench]'",
                allow_module_level=True)

from predrl.agents import Agent
from predrl.agents.parts import mpc_stages
from predrl.engine.model import EULER
from predrl.engine.objective import objective, stage_weights
from predrl.episode import start_angle, start_state
from predrl.experiment.config import load_config
from predrl.tools.bench_casadi import CasadiMPC


def _cfg(N, *extra):
    return load_config(["agent=mpc", f"horizon={N}", "sampling_time=0.01",
                        "step_multiplier=2", *extra])


@pytest.mark.parametrize("N,extra", [(3, ()), (5, ()), (10, ()),
                                     (4, ("step_multiplier=5", "agent.gamma=0.9",
                                          "cost.R=[1,10,1,0.5,0.2,0.01,0.03]",
                                          "system.params.mass=7", "system.params.inertia=2.5"))])
def test_objective_equals_the_engine(N, extra):
    cfg = _cfg(N, *extra)
    c = CasadiMPC(cfg)
    rng = np.random.default_rng(N)
    for _ in range(20):
        x = rng.normal(scale=[3, 3, 2, 1, 1])
        W = rng.uniform(-1, 1, (N, 2))
        U = np.ascontiguousarray(c.center + c.radius * W)
        params = np.array([float(cfg.system.params.mass), float(cfg.system.params.inertia)])
        P = np.empty((N, 7, 7))
        stage_weights(mpc_stages(N, float(cfg.agent.gamma)), np.array(cfg.cost.R, float),
                      np.zeros((7, 7)), P)
        ref = objective(x, x, U, P, float(cfg.step_multiplier) * 0.01, params, EULER, U[:0])
        got = float(c.objective(x, W.ravel()))
        assert abs(got - ref) <= 1e-10 * abs(ref)


def test_unsupported_settings_are_refused():
    with pytest.raises(ValueError, match="agent.predictor=euler only, got 'rk4'"):
        CasadiMPC(_cfg(3, "agent.predictor=rk4"))
    with pytest.raises(ValueError, match="agent=mpc only, got 'rql'"):
        CasadiMPC(load_config(["agent=rql"]))


@pytest.mark.parametrize("N", [3, 5])
@pytest.mark.parametrize("run", [0, 1])
def test_closed_loop_plans_match_the_fast_solver(N, run):
    """1 s of CasADi's closed loop (100 samples); at each sample predrl's fast solver starts
    from the same shifted plan. Both at tight tolerances (fast: steps ≤ 1e-8 in the scaled
    actions; IPOPT tol 1e-10): the applied actions agree to 1e-6 of their half-range, the
    slack of IPOPT's interior point, which keeps an action at its bound ~1e-8 inside it (seen:
    ≤ 1.2e-7), and the objectives to 1e-9 relative. The 1e-4 tolerance of the paper's fast
    solver would allow 1e-4; at N = 10 the two solvers can end in different local minima
    (nonconvex J), so the comparison stops at N = 5."""
    cfg = _cfg(N, "agent.tol=1e-8", "experiment.t_final=1")
    c = CasadiMPC(cfg, tol=1e-10)
    x0 = start_state(5.0, start_angle(cfg.experiment.seed, run))
    res = c.loop(x0, 100)
    assert res["failures"] == {} and (res["iters"] >= 1).all()
    agent = Agent(cfg)
    w_prev = np.tile(c.w_init, (N, 1))
    for k in range(100):
        agent._plan = w_prev.copy()  # the engine shifts it, as IPOPT's start is shifted
        plan = agent.plan(res["states"][k])
        assert agent.last_solve["converged"] and not agent.last_solve["failed"]
        np.testing.assert_allclose((plan[0] - res["actions"][k]) / c.radius, 0, atol=1e-6)
        w_cas = (res["plans"][k] - c.center) / c.radius
        J_cas = float(c.objective(res["states"][k], w_cas.ravel()))
        assert abs(agent.last_solve["objective"] - J_cas) <= 1e-9 * J_cas
        w_prev = w_cas
    # between samples the plant holds the action: v and ω grow by F δ / m and M δ / I
    X, U = res["states"], res["actions"]
    np.testing.assert_allclose(np.diff(X[:, 3]), U[:-1, 0] * 0.01 / 10.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.diff(X[:, 4]), U[:-1, 1] * 0.01 / 1.0, rtol=0, atol=1e-12)
