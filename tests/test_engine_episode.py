"""Closed loop: start states, parking, wrapping, divergence, logging and determinism."""

import math

import numpy as np
import pytest

import predrl
from predrl.engine import model
from predrl.episode import COLUMNS, simulate, start_angle, start_state
from predrl.systems import endi
from tests.conftest import make_cfg


def test_mpc_parks_from_theta_03_within_20_s():
    cfg = make_cfg("agent=mpc", "horizon=5", "step_multiplier=2", "sampling_time=0.01",
                   "experiment.t_final=20")
    df, s = simulate(cfg, start_state(5.0, 0.3))
    assert s["status"] == "ok" and s["parked"] and s["t_park"] <= 20.0
    assert s["parked_at_end"]
    last = df.iloc[-1]
    assert math.hypot(last.x, last.y) <= 0.5


def test_start_state_on_circle_heading_away_and_seeded_per_run():
    th = [start_angle(0, j) for j in range(30)]
    assert len(set(th)) == 30 and all(0 <= t < 2 * math.pi for t in th)
    assert start_angle(0, 7) == start_angle(0, 7) != start_angle(1, 7)
    x = start_state(5.0, th[3])
    assert math.hypot(x[0], x[1]) == pytest.approx(5.0)
    # heading away: the unit heading vector points along the radius
    assert np.dot([math.cos(x[2]), math.sin(x[2])], x[:2] / 5.0) == pytest.approx(1.0)
    assert x[3] == x[4] == 0.0
    df, s = predrl.run_episode(make_cfg("experiment.t_final=0.05"), 3)
    assert s["start_angle"] == th[3] and df.iloc[0].x == pytest.approx(5.0 * math.cos(th[3]))


@pytest.mark.parametrize("a", [0.0, 1.0, -1.0, math.pi, -math.pi, 3 * math.pi, -3 * math.pi,
                               7.5, -7.5, 2 * math.pi, 1e3])
def test_wrap_angle_into_minus_pi_pi(a):
    w = endi.wrap_angle(a)
    assert -math.pi < w <= math.pi
    assert math.cos(w) == pytest.approx(math.cos(a), abs=1e-12)
    assert math.sin(w) == pytest.approx(math.sin(a), abs=1e-12)


def test_parking_rule_on_constructed_states():
    tol = math.radians(5.0)
    park = lambda x, y, a: endi.goal(np.array([x, y, a, 0.0, 0.0]), np.array([0.5, tol]))  # noqa: E731
    assert park(0.3, 0.3, 0.0)
    assert not park(0.36, 0.36, 0.0)  # 0.509 m
    assert park(0.0, 0.49, math.radians(4.9))
    assert not park(0.0, 0.0, math.radians(5.1))
    assert park(0.1, 0.0, 2 * math.pi + math.radians(3.0))  # wrapped heading
    assert park(0.1, 0.0, -2 * math.pi - math.radians(3.0))
    assert not park(0.1, 0.0, math.pi)


def test_trajectory_table_semantics_every_step():
    cfg = make_cfg("experiment.t_final=3", "log.interval=0")
    df, s = simulate(cfg, start_state(5.0, 1.0))
    assert list(df.columns) == list(COLUMNS) and len(df) == 300 and s["steps"] == 300
    np.testing.assert_allclose(df.t, np.arange(300) * 0.01)
    R = np.array([1, 10, 1, 0, 0, 0, 0.0])
    chi = df[["x", "y", "alpha", "v", "omega", "F", "M"]].to_numpy()
    np.testing.assert_allclose(df.stage_cost, (chi**2) @ R, rtol=1e-13)
    np.testing.assert_allclose(df.cost, np.cumsum(df.stage_cost) * 0.01, rtol=1e-12)
    assert s["total_cost"] == pytest.approx(df.cost.iloc[-1], rel=1e-14)
    # first parked row, recomputed from the table
    r = np.hypot(df.x, df.y)
    wrapped = np.angle(np.exp(1j * df.alpha))
    parked = (r <= 0.5) & (np.abs(wrapped) <= math.radians(5.0))
    if parked.any():
        assert s["t_park"] == pytest.approx(df.t[parked.idxmax()])
    else:
        assert s["t_park"] is None and not s["parked"]
    assert s["parked_at_end"] == bool(parked.iloc[-1])


def test_logging_decimation_keeps_last_step():
    full, _ = simulate(make_cfg("experiment.t_final=2.05", "log.interval=0"),
                       start_state(5.0, 2.0))
    dec, s = simulate(make_cfg("experiment.t_final=2.05", "log.interval=0.5"),
                      start_state(5.0, 2.0))
    assert s["steps"] == 205
    np.testing.assert_allclose(dec.t, [0.0, 0.5, 1.0, 1.5, 2.0, 2.04])
    idx = [0, 50, 100, 150, 200, 204]
    np.testing.assert_array_equal(dec.to_numpy(), full.iloc[idx].to_numpy())


def test_runaway_ends_with_diverged_and_keeps_cost():
    # MPC at N = 1 is flat: it applies the initial guess u_min/10 forever and drives away
    cfg = make_cfg("horizon=1", "experiment.t_final=60", "experiment.max_state_norm=50",
                   "log.interval=0")
    df, s = simulate(cfg, start_state(5.0, 0.0))
    assert s["status"] == "diverged" and 0 < s["steps"] < 6000
    assert len(df) == s["steps"]
    assert s["total_cost"] == pytest.approx(df.cost.iloc[-1]) and s["total_cost"] > 0
    assert not s["parked_at_end"]
    # the state after the last logged step is beyond the threshold, the ones before are not
    last = df[["x", "y", "alpha", "v", "omega"]].to_numpy()[-1]
    nxt = np.empty(5)
    model.plant_step(last, np.array([-30.0, -10.0]), 0.01, np.array([10.0, 1.0]), nxt)
    norm = lambda z: math.hypot(z[0], z[1], z[3], z[4])  # noqa: E731
    assert norm(last) <= 50.0 < norm(nxt)
    np.testing.assert_allclose(df.F, -30.0)
    np.testing.assert_allclose(df.M, -10.0)


def test_non_finite_start_is_diverged_not_a_crash():
    df, s = simulate(make_cfg("experiment.t_final=1"), np.array([np.nan, 0, 0, 0, 0.0]))
    assert s["status"] == "diverged" and s["steps"] == 1


@pytest.mark.parametrize("agent", ["mpc", "rql", "sql"])
def test_episode_is_deterministic(agent):
    cfg = make_cfg(f"agent={agent}", "experiment.t_final=5", "log.interval=0")
    a, sa = simulate(cfg, start_state(5.0, 0.7))
    b, sb = simulate(cfg, start_state(5.0, 0.7))
    np.testing.assert_array_equal(a.to_numpy(), b.to_numpy())
    assert sa == sb


def test_slsqp_closed_loop_runs_through_the_same_loop():
    cfg = make_cfg("agent=rql", "agent.solver=slsqp", "experiment.t_final=0.2", "horizon=3")
    df, s = simulate(cfg, start_state(5.0, 0.3))
    assert s["steps"] == 20 and s["solver"]["solves"] == 20
    assert s["critic"]["updates"] == 18  # from k = 2 on
    fast, sf = simulate(make_cfg("agent=rql", "experiment.t_final=0.2", "horizon=3"),
                        start_state(5.0, 0.3))
    # same objective, different optimizer: the first applied action agrees closely
    np.testing.assert_allclose(df[["F", "M"]].iloc[0], fast[["F", "M"]].iloc[0], atol=1e-3)
