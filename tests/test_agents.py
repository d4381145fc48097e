"""The agents as parts (predrl.agents): the config's choices are the engine's codes, the stage
tables of the built-in agents by hand, and the new agents' objectives (RPV: stage costs and a
state value of the last predicted state; RQL with the critic "quadratic without mixed terms")
against a numpy rollout of ENDI written out in tests/test_engine_objectives.py, their
gradients against central finite differences of that reference; and a closed loop of each new
agent on each built-in system that reaches the goal."""

import math

import numpy as np
import pytest

from predrl.agents import Agent, choices, parts
from predrl.agents.spec import BUILTIN
from predrl.engine import actor, critic, critic_variants, model
from predrl.episode import run_episode
from tests.conftest import make_cfg, random_actions, random_state
from tests.test_engine_objectives import pred_step_of, rollout

R7 = np.array([1.0, 10.0, 1.0, 0.1, 0.2, 0.001, 0.01])


def test_every_choice_is_the_engines_code():
    pairs = [(choices.Solver, {"fast": actor.FAST, "slsqp": actor.SLSQP}),
             (choices.Predictor, {"euler": model.EULER, "rk4": model.RK4}),
             (choices.PredictorStart, {"current": actor.PREDICT_FROM_CURRENT,
                                       "stale": actor.PREDICT_FROM_STALE}),
             (choices.CriticOptimizer, {"lsq": critic_variants.OPT_LSQ,
                                        "slsqp": critic_variants.OPT_SLSQP}),
             (choices.CriticData, {"latest": critic_variants.DATA_LATEST,
                                   "oldest": critic_variants.DATA_OLDEST}),
             (choices.CriticPair, {"applied": critic_variants.PAIR_APPLIED,
                                   "previous_action": critic_variants.PAIR_PREVIOUS_ACTION}),
             (choices.Integrator, {"exact": model.PLANT_EXACT, "rk45": model.PLANT_RK45}),
             (choices.Clock, {"exact": model.CLOCK_EXACT, "rcognita": model.CLOCK_RCOGNITA}),
             (choices.Cost, {"control": model.COST_CONTROL,
                             "integrator": model.COST_INTEGRATOR}),
             (choices.Hessian, {"fallback": actor.HESSIAN_FALLBACK,
                                "modified": actor.HESSIAN_MODIFIED}),
             (choices.CriticEigen, {"lapack": critic.EIGEN_LAPACK,
                                    "jacobi": critic.EIGEN_JACOBI})]
    for enum, engine in pairs:
        assert {m.name: int(m) for m in enum} == engine, enum.__name__
    assert set(choices.CODED.values()) == {e for e, _ in pairs}
    # the schema allows exactly the enums' names
    from predrl.experiment.config import CHOICES, PREDICTORS
    from predrl.studies.baseline import SOLVERS

    assert SOLVERS == choices.names(choices.Solver)
    assert PREDICTORS == choices.names(choices.Predictor)
    for key, enum in choices.CODED.items():
        if key in CHOICES:
            assert CHOICES[key] == choices.names(enum), key


def test_stage_tables_by_hand():
    g = 0.9
    np.testing.assert_array_equal(parts.mpc_stages(3, g), [[1, 0], [g, 0], [g * g, 0]])
    np.testing.assert_array_equal(parts.rql_stages(3, g), [[1, 0], [g, 0], [0, 1]])
    np.testing.assert_array_equal(parts.sql_stages(3, g), [[0, 1]] * 3)
    np.testing.assert_array_equal(parts.rpv_stages(3, g), [[1, 0], [g, 0], [0, g * g]])
    np.testing.assert_array_equal(parts.rql_stages(1, g), [[0, 1]])
    assert not BUILTIN["mpc"].uses_critic(5, g) and BUILTIN["rpv"].uses_critic(2, g)


PAIRS = [(a, b) for a in range(7) for b in range(a, 7)]
DIAG = np.array([a == b for a, b in PAIRS])
STATE_DIAG = np.array([a == b and a < 5 for a, b in PAIRS])


def test_feature_masks_by_hand():
    np.testing.assert_array_equal(BUILTIN["rql"].mask(5, 2), np.ones(28))
    np.testing.assert_array_equal(BUILTIN["rql_diag"].mask(5, 2), DIAG)
    np.testing.assert_array_equal(BUILTIN["rpv"].mask(5, 2), STATE_DIAG)
    # the pendulum: one state pair (θ, ω), one action
    np.testing.assert_array_equal(BUILTIN["rpv"].mask(2, 1), [1, 0, 0, 1, 0, 0])


def j_hand(name, w, x, U, gamma, h, method):
    """The new agents' objectives written out: w are the weights of z_a² (a state value
    V̂(x) = Σ_a w_a x_a² for rpv, Q̂(z) = Σ_a w_a z_a² for rql_diag)."""
    X = rollout(x, U, h, method)
    N = len(U)
    stages = sum(gamma**i * rho_hand_R(X[i], U[i]) for i in range(N - 1))
    if name == "rpv":
        return stages + gamma ** (N - 1) * np.sum(w[:5] * X[N - 1] ** 2)
    z = np.concatenate([X[N - 1], U[N - 1]])
    return stages + np.sum(w * z * z)


def rho_hand_R(x, u):
    z = np.concatenate([x, u])
    return z @ (R7 * z)


CASES = [(a, m, n) for a in ("rpv", "rql_diag") for m in ("euler", "rk4") for n in (2, 3, 6)]


def _agent(name, method, N, gamma):
    cfg = make_cfg(f"agent={name}", f"agent.predictor={method}", f"horizon={N}",
                   f"agent.gamma={gamma}", "sampling_time=0.05", "step_multiplier=2",
                   f"cost.R=[{','.join(map(str, R7))}]")
    ag = Agent(cfg)
    rng = np.random.default_rng(N)
    w = rng.uniform(0.5, 3.0, 7)
    theta = np.zeros(28)
    theta[DIAG] = w
    theta[BUILTIN[name].mask(5, 2) == 0] = 0.0
    ag.weights = theta
    return ag, w, pred_step_of(cfg), rng


def central_differences(J, U):
    """∂J/∂U by central differences, steps 1e-4 of ENDI's half-ranges (300 N, 100 N m)."""
    fd = np.empty_like(U)
    for i, a in np.ndindex(*U.shape):
        e = 1e-4 * (300.0, 100.0)[a]
        Up, Um = U.copy(), U.copy()
        Up[i, a] += e
        Um[i, a] -= e
        fd[i, a] = (J(Up) - J(Um)) / (2 * e)
    return fd


@pytest.mark.parametrize("name,method,N", CASES)
def test_new_objective_and_gradient_match_the_reference(name, method, N):
    """J against its equation to 1e-12; ∂J/∂u against central differences of the reference."""
    ag, w, h, rng = _agent(name, method, N, 0.95)
    for _ in range(4):
        x = random_state(rng)
        U = random_actions(rng, N)
        assert ag.objective(x, U) == pytest.approx(j_hand(name, w, x, U, 0.95, h, method),
                                                   rel=1e-12, abs=1e-12)
        G = ag.gradient(x, U)
        fd = central_differences(lambda V, x=x: j_hand(name, w, x, V, 0.95, h, method), U)
        scale = np.abs(fd).max() + 1e-12
        np.testing.assert_allclose(G, fd, rtol=1e-6, atol=1e-7 * scale)
        if name == "rpv":  # the last action does not enter J: V̂ is of the state alone
            assert np.all(G[N - 1] == 0.0)


def test_weights_outside_the_feature_map_are_refused():
    ag, _, _, _ = _agent("rql_diag", "euler", 3, 1.0)
    with pytest.raises(ValueError, match="must be 0"):
        ag.weights = np.ones(28)
    with pytest.raises(ValueError, match="shape"):
        ag.weights = np.ones(7)


def test_rpv_is_defined_from_two_predicted_states():
    from predrl import ConfigError

    with pytest.raises(ConfigError, match="horizon=1: must be >= 2 for agent rpv"):
        make_cfg("agent=rpv", "horizon=1")


def _at_goal(system, row) -> bool:
    """The built-in systems' goals, written out: ENDI and the kinematic robot within 0.5 m of
    the origin heading within 5°, the pendulum within 5° of upright turning below 0.1 rad/s."""
    if system == "pendulum":
        return (abs(math.remainder(row.theta, 2 * math.pi)) <= math.radians(5)
                and abs(row.omega) <= 0.1)
    return (math.hypot(row.x, row.y) <= 0.5
            and abs(math.remainder(row.alpha, 2 * math.pi)) <= math.radians(5))


@pytest.mark.parametrize("system", ["endi", "kinematic", "pendulum"])
@pytest.mark.parametrize("name", ["rpv", "rql_diag", "rql_td"])
def test_new_agent_reaches_the_goal_on_every_builtin_system(name, system):
    cfg = make_cfg(f"system={system}", f"agent={name}", "experiment.t_final=30",
                   "log.interval=0")
    df, s = run_episode(cfg, 1)
    assert s["status"] == "ok" and s["parked"], s
    assert s["critic"]["updates"] > 0
    row = df[np.isclose(df.t, s["t_park"])].iloc[0]
    assert _at_goal(system, row)
