"""The fast solver's work counters (objective evaluations, Hessian builds, box QPs and their
active-set iterations), against counts derived by hand from the algorithm on problems whose
solution path is known: a flat objective and an exactly quadratic one; and the closed loop's
totals against the per-solve counts of the same solves."""

import numpy as np
import pytest

from predrl.agents import WORK, Agent
from tests.conftest import make_cfg


def test_flat_objective_costs_one_evaluation():
    """MPC at N = 1 under a position-only R: J does not depend on the action (zero gradient),
    so the solver stops at iteration 0 after the one evaluation at the start point."""
    agent = Agent(make_cfg("agent=mpc", "horizon=1"))
    agent.plan([1.0, 0.5, 0.3, 0.2, 0.1])
    s = agent.last_solve
    assert s["iterations"] == 0 and s["converged"]
    assert [s[k] for k in WORK] == [1, 0, 0, 0, 0]


def test_quadratic_objective_takes_one_newton_step():
    """With R on v, ω, F, M only, J is exactly quadratic in the actions (v and ω are linear in
    F and M under the Euler prediction; x, y, α do not enter J), so the exact Hessian's step
    from the cold start is the minimizer: one Hessian, one QP, the start point and the full
    step evaluated (2 objectives); the next iteration's QP (on the BFGS-updated model) finds a
    step below tol and stops. The minimizer is inside the box (v, ω small), so no bound is
    active and each QP is one active-set iteration."""
    agent = Agent(make_cfg("agent=mpc", "horizon=5", "agent.warm_start=false",
                           "cost.R=[0,0,0,1,1,0.0001,0.001]"))
    plan = agent.plan([0.3, -0.2, 0.1, 0.05, -0.02])
    s = agent.last_solve
    assert np.all(np.abs(agent._scale(plan)) < 0.99)  # interior: no bound active
    assert s["iterations"] == 1 and s["converged"]
    assert {k: s[k] for k in WORK} == {"objectives": 2, "hessians": 1, "qps": 2,
                                       "qp_iterations": 2, "qp_failed": 0}


@pytest.mark.parametrize("name", ["mpc", "rql"])
def test_closed_loop_counts_are_the_solves_counts(name):
    """The loop's totals (`EpisodeStats`) equal the sum of `Agent.last_solve` over the same
    solves, replayed through `Agent.plan` on the logged states with the logged critic
    weights (critic frozen, so the weights are the initial ones at every step)."""
    over = [f"agent={name}", "horizon=4", "experiment.t_final=0.3", "log.interval=0",
            "agent.critic.learning=false"]
    cfg = make_cfg(*over)
    agent = Agent(cfg)
    x0 = agent.system.start_state(0.7)
    res = agent.system.engine.loop.episode(x0, *agent.settings(cfg))
    states = res.log[:res.n_rows, 1:1 + agent.nx]
    replay = Agent(cfg)
    totals = dict.fromkeys(WORK, 0)
    iterations = 0
    for x in states:
        replay.plan(x)
        iterations += replay.last_solve["iterations"]
        for k in WORK:
            totals[k] += replay.last_solve[k]
    assert iterations == res.stats.iterations_sum
    assert totals == {k: int(getattr(res.stats, k)) for k in WORK}
    assert totals["objectives"] >= res.steps + iterations  # the start, ≥ 1 per iteration
    assert totals["qp_iterations"] >= totals["qps"] >= totals["hessians"] >= 1
