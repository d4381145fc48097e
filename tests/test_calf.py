"""The CALF agent (predrl.engine.calf, docs/agents.md "CALF"): the certified critic solve
against scipy.optimize on the same problem, the nominal policies against hand-computed values,
the refusal on a system without one, and closed loops on the pendulum and the kinematic robot
that reach the goal, fall back on π₀ while the window fills, and keep the certificate along
their accepted samples (recomputed here from the logged states and the accepted weights)."""

import math
import re

import numpy as np
import pytest
from scipy.optimize import Bounds, LinearConstraint, minimize

from predrl.agents import Agent
from predrl.engine import calf
from predrl.experiment.config import ConfigError
from predrl.systems import kinematic, pendulum
from tests.conftest import make_cfg

NF = 5


def _problem(seed, ridge=1e-3):
    """A TD least squares over 12 random transitions of NF features, its statistics as the
    engine builds them, and the numpy cost ½Σe² + ½ridge Σ(AᵀA)_ii(ϑ−ϑ⁻)²."""
    rng = np.random.default_rng(seed)
    A = rng.uniform(0.0, 2.0, (12, NF))
    B = rng.uniform(0.0, 2.0, (12, NF))
    rho = rng.uniform(0.0, 3.0, 12)
    theta_prev = rng.uniform(0.5, 2.0, NF)
    H = np.triu(A.T @ A)
    C = A.T @ B
    d = A.T @ rho
    diag = np.sum(A * A, axis=0)

    def cost(t):
        e = A @ t - B @ theta_prev - rho
        return 0.5 * e @ e + 0.5 * ridge * np.sum(diag * (t - theta_prev) ** 2)

    def grad(t):
        e = A @ t - B @ theta_prev - rho
        return A.T @ e + ridge * diag * (t - theta_prev)

    return H, C, d, theta_prev, cost, grad, rng.uniform(0.1, 1.5, NF)


def _engine(H, C, d, theta_prev, phi, s_lo, s_hi, ridge=1e-3, wmin=0.0, wmax=5.0):
    out = np.empty(NF)
    ok, n = calf.certified_solve(H, C, d, theta_prev, 1.0, ridge, wmin, wmax, phi, s_lo, s_hi,
                                 np.empty(NF), out)
    return ok, out, n


def _scipy(cost, grad, phi, s_lo, s_hi, wmin=0.0, wmax=5.0):
    r = minimize(cost, np.full(NF, 0.5 * (wmin + wmax)), jac=grad, method="SLSQP",
                 bounds=Bounds(np.full(NF, wmin), np.full(NF, wmax)),
                 constraints=[LinearConstraint(phi[None, :], s_lo, s_hi)],
                 options={"ftol": 1e-12, "maxiter": 1000})
    assert r.success, r.message
    return r.x


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("where", ["upper", "lower", "inactive"])
def test_certified_solve_matches_scipy(seed, where):
    H, C, d, tp, cost, grad, phi = _problem(seed)
    free = _engine(H, C, d, tp, phi, -1e9, 1e9)[1]
    s0 = phi @ free
    lo, hi = {"upper": (0.0, 0.7 * s0), "lower": (1.3 * s0, 1e9),
              "inactive": (0.5 * s0, 2.0 * s0)}[where]
    ok, got, n = _engine(H, C, d, tp, phi, lo, hi)
    ref = _scipy(cost, grad, phi, lo, hi)
    assert ok
    assert lo <= phi @ got <= hi
    assert np.all((got >= 0.0) & (got <= 5.0))
    assert cost(got) <= cost(ref) + 1e-9 * (1.0 + abs(cost(ref)))
    np.testing.assert_allclose(got, ref, atol=1e-6)
    if where == "inactive":
        assert n == 1  # the unconstrained solve meets the constraint
    else:
        assert math.isclose(phi @ got, hi if where == "upper" else lo, rel_tol=1e-9)


def test_certified_solve_refuses_what_the_box_cannot_reach():
    H, C, d, tp, _, _, phi = _problem(7)
    smax = phi @ np.full(NF, 5.0)  # the largest φ·ϑ in the box [0, 5]
    assert not _engine(H, C, d, tp, phi, 1.01 * smax, 2.0 * smax)[0]
    assert not _engine(H, C, d, tp, phi, -2.0, -1.0)[0]  # φ·ϑ >= 0 in the box
    assert not _engine(H, C, d, tp, phi, 2.0, 1.0)[0]  # an empty interval


def test_pendulum_nominal_by_hand():
    out = np.empty(1)
    p = np.array([1.0, 9.8, 1.0])
    for x, u in (([0.3, -1.0], -20.0 * (0.3 - 0.1)), ([0.0, 2.0], -4.0),
                 ([2 * math.pi + 0.5, 0.0], -10.0),  # wrapped: 0.5 rad from upright
                 ([-3.0, 1.0], -20.0 * (-3.0 + 0.1))):
        pendulum.nominal_policy(np.array(x), p, out)
        assert math.isclose(out[0], u, rel_tol=1e-12, abs_tol=1e-12), (x, out[0], u)


def test_kinematic_nominal_by_hand():
    out = np.empty(2)
    p = np.empty(0)
    cases = [
        # heading away from the origin along the polar angle: reverse at -K sqrt(r)
        ([3.0, 4.0, math.atan2(4.0, 3.0)], [-3.0 * math.sqrt(5.0), 0.0]),
        # the same heading plus 2π (predrl's starts go up to 2π): wrapped, still aligned
        ([-3.0, -4.0, math.atan2(-4.0, -3.0) + 2 * math.pi], [-3.0 * math.sqrt(5.0), 0.0]),
        # misaligned by +0.25 rad: turn, ω = -K sqrt(0.25)
        ([1.0, 0.0, 0.25], [0.0, -1.5]),
        # misaligned by -0.25 rad
        ([0.0, 2.0, math.pi / 2 - 0.25], [0.0, 1.5]),
        # at the origin, heading 0.64 rad: turn back, ω = -K sqrt(0.64)
        ([0.0005, -0.0005, 0.64], [0.0, -2.4]),
        # at the origin heading 0: stop
        ([0.0, 0.0, 0.0], [0.0, 0.0]),
    ]
    for x, u in cases:
        kinematic.nominal_policy(np.array(x), p, out)
        np.testing.assert_allclose(out, u, rtol=1e-12, atol=1e-12, err_msg=str(x))


def test_calf_on_a_system_without_a_nominal_policy_is_refused():
    with pytest.raises(ConfigError, match="agent calf needs a nominal policy; system endi "
                                          "has none"):
        make_cfg("agent=calf")  # ENDI


def test_calf_refuses_a_critic_it_is_not_built_on():
    with pytest.raises(ConfigError, match="agent.critic.period"):
        make_cfg("system=pendulum", "agent=calf", "agent.critic.period=2")
    with pytest.raises(ConfigError, match="agent.calf.decay"):
        make_cfg("system=pendulum", "agent=calf", "agent.calf.decay=-1")


def _loop(system, *over):
    cfg = make_cfg(f"system={system}", "agent=calf", "log.interval=0", *over)
    ag = Agent(cfg)
    sysm = ag.system
    x0 = sysm.start_state(2.0)
    res = sysm.engine.loop.episode(x0, *ag.settings(cfg, 0))
    return cfg, ag, res


def _certificate_holds(cfg, ag, res):
    """V̂_k = ϑ̃_k·φ(x_k) from the logged states and the accepted weights: each accepted
    sample's V̂ is below the previous accepted one's by δν, and above lb Σ‖x_j‖² over the
    M − 1 states before it."""
    nx = ag.nx
    X = np.asarray(res.log[:res.steps, 1:1 + nx])
    W = np.asarray(res.certified_weights)
    acc = np.flatnonzero(~np.isnan(W[:, 0]))
    diag = [a * (2 * (nx + ag.nu) - a + 1) // 2 for a in range(nx)]  # φ index of x_a²
    V = np.array([W[k, diag] @ X[k] ** 2 for k in acc])
    dv = float(cfg.sampling_time) * float(cfg.agent.calf.decay)
    assert np.all(np.diff(V) <= -dv + 1e-9), np.max(np.diff(V) + dv)
    M = int(cfg.agent.critic.buffer_size)
    sq = np.sum(X ** 2, axis=1)
    lb = np.array([float(cfg.agent.calf.lower_bound) * sq[k - M + 1:k].sum() for k in acc])
    assert np.all(V >= lb), np.min(V - lb)
    assert np.all(W[acc] >= 0.0)
    return acc


@pytest.mark.parametrize("system", ["pendulum", "kinematic"])
def test_calf_closed_loop_reaches_the_goal_under_its_certificate(system):
    cfg, ag, res = _loop(system, "experiment.t_final=20")
    st = res.stats
    assert res.status == 0 and res.k_park >= 0, (res.status, res.k_park)
    M = int(cfg.agent.critic.buffer_size)
    assert st.fallbacks >= M + 1  # π₀ acts until the window holds M transitions
    assert st.certified > 0 and st.certified + st.fallbacks == res.steps
    assert st.solves == st.certified  # the actor solves only at certified samples
    # the critic solved at every sample with a full window; the infeasible ones failed
    assert st.critic_updates == res.steps - (M + 1)
    assert st.critic_updates - st.critic_failed == st.certified
    acc = _certificate_holds(cfg, ag, res)
    assert acc.size == st.certified and acc[0] > M
    with pytest.raises(AttributeError, match="certificate"):  # no replay without the loop
        ag.critic_replay(np.zeros((3, ag.nx)), np.zeros((3, ag.nu)))


def test_calf_is_listed_where_the_system_has_a_nominal_policy():
    from predrl.agents.spec import names_on
    from predrl.systems import endi
    from predrl.tools import bench

    assert "calf" in names_on(pendulum) and "calf" in names_on(kinematic)
    assert "calf" not in names_on(endi)
    assert "calf" not in bench.default_agents()  # the main table is ENDI's
    assert bench._on_system(bench.default_agents(), "pendulum")[-1] == "calf"
    assert "calf" not in bench._on_system(bench.default_agents(), "endi")


MYCALF = ("from predrl.agents.parts import rpv_stages as stages\n"
          "NAME = 'mycalf'\nFEATURES = 'diagonal'\nVALUE = True\nMIN_HORIZON = 2\n")


def test_an_agent_module_can_declare_the_certificate(tmp_path):
    """An agent of your own composed of calf's parts with CERTIFICATE = True runs the certified
    loop: on the pendulum its closed loop is calf's, step for step."""
    f = tmp_path / "mycalf.py"
    f.write_text(MYCALF + "CERTIFICATE = True\n")
    _, _, built_in = _loop("pendulum", "experiment.t_final=5")
    cfg, ag, own = _loop("pendulum", "experiment.t_final=5", f"agent.module={f}",
                         "agent.name=mycalf")
    assert ag.spec.certificate and ag.spec.module == str(f)
    assert own.steps == built_in.steps and own.stats.certified == built_in.stats.certified > 0
    assert own.stats.fallbacks == built_in.stats.fallbacks
    np.testing.assert_array_equal(own.log[:own.steps], built_in.log[:built_in.steps])
    _certificate_holds(cfg, ag, own)
    # without the certificate the same parts are an RPV-like agent: no fallback, other actions
    _, _, plain = _loop("pendulum", "experiment.t_final=5",
                           f"agent.module={_write(tmp_path, 'mycalf2.py', MYCALF)}",
                           "agent.name=mycalf")
    assert plain.stats.fallbacks == 0 and plain.stats.certified == 0


def _write(d, name, text):
    f = d / name
    f.write_text(text)
    return f


@pytest.mark.parametrize("text, system, says", [
    (MYCALF + "CERTIFICATE = 1\n", "pendulum", "CERTIFICATE = 1: must be True or False"),
    (MYCALF.replace("VALUE = True", "VALUE = False") + "CERTIFICATE = True\n", "pendulum",
     "CERTIFICATE = True needs VALUE = True"),
    (MYCALF + "CERTIFICATE = True\n", "endi",
     "agent mycalf needs a nominal policy; system endi has none"),
])
def test_a_bad_certificate_declaration_is_one_line(tmp_path, text, system, says):
    f = _write(tmp_path, "mycalf.py", text)
    with pytest.raises(ConfigError, match=re.escape(says)) as e:
        make_cfg(f"system={system}", "agent=calf", f"agent.module={f}", "agent.name=mycalf")
    assert "\n" not in str(e.value)
