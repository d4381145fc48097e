"""Plant and predictors against independent references (scipy DOP853, hand-written steps)."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from predrl.engine import model
from predrl.episode import simulate, start_state
from tests.conftest import make_cfg

M_, I_ = 10.0, 1.0
PAR = np.array([M_, I_])  # ENDI's parameters (mass, inertia)


def rhs(t, x, u):
    return [x[3] * np.cos(x[2]), x[3] * np.sin(x[2]), x[4], u[0] / M_, u[1] / I_]


def reference_propagation(x0, actions, dt):
    """solve_ivp(DOP853, rtol=atol=1e-12) over each hold interval, chained."""
    xs = [np.asarray(x0, float)]
    for u in actions:
        sol = solve_ivp(rhs, (0.0, dt), xs[-1], method="DOP853", rtol=1e-12, atol=1e-12,
                        args=(u,))
        xs.append(sol.y[:, -1])
    return np.array(xs)


def test_closed_loop_states_match_dop853_within_1e8():
    # 20 s of MPC from the 5 m circle: saturated, switching actions (logged every step)
    cfg = make_cfg("experiment.t_final=20", "log.interval=0")
    df, summary = simulate(cfg, start_state(5.0, 0.3))
    assert summary["steps"] == 2000 and len(df) == 2000
    F, M = df["F"].to_numpy(), df["M"].to_numpy()
    assert np.isclose(np.abs(F).max(), 300.0) and np.abs(M).max() > 20.0  # force saturates
    assert np.sum(np.diff(np.sign(F[:200])) != 0) >= 2  # the force switches sign
    states = df[["x", "y", "alpha", "v", "omega"]].to_numpy()
    ref = reference_propagation(states[0], df[["F", "M"]].to_numpy()[:-1], 0.01)
    assert np.max(np.abs(ref - states)) < 1e-8


def test_plant_fast_rotation_bang_bang_matches_dop853():
    # large angular speeds force the quadrature onto many sub-intervals
    rng = np.random.default_rng(3)
    dt = 0.02
    actions = np.column_stack([rng.choice([-300.0, 300.0], 400), rng.choice([-100.0, 100.0], 400)])
    x = np.array([1.0, -2.0, 0.5, 3.0, 40.0])
    ours = [x]
    out = np.empty(5)
    for u in actions:
        model.plant_step(ours[-1], u, dt, PAR, out)
        ours.append(out.copy())
    ref = reference_propagation(x, actions, dt)
    assert np.max(np.abs(np.array(ours) - ref)) < 1e-8


def test_plant_is_exact_for_velocity_heading_polynomials():
    x = np.array([0.0, 0.0, 0.2, 1.5, -0.7])
    u = np.array([120.0, -35.0])
    out = np.empty(5)
    t = 0.37
    model.plant_step(x, u, t, PAR, out)
    assert out[3] == pytest.approx(1.5 + 12.0 * t, abs=1e-15)
    assert out[4] == pytest.approx(-0.7 - 35.0 * t, abs=1e-15)
    assert out[2] == pytest.approx(0.2 - 0.7 * t - 17.5 * t * t, abs=1e-15)


def euler_hand(x, u, h):
    return np.array([x[0] + h * x[3] * np.cos(x[2]), x[1] + h * x[3] * np.sin(x[2]),
                     x[2] + h * x[4], x[3] + h * u[0] / M_, x[4] + h * u[1] / I_])


def rk4_hand(x, u, h):
    f = lambda z: np.array(rhs(0.0, z, u))  # noqa: E731
    k1 = f(x)
    k2 = f(x + h / 2 * k1)
    k3 = f(x + h / 2 * k2)
    k4 = f(x + h * k3)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


@pytest.mark.parametrize("method,hand", [(model.EULER, euler_hand), (model.RK4, rk4_hand)])
def test_predictor_step_and_jacobian(method, hand):
    rng = np.random.default_rng(1)
    work = np.empty((12, 7))
    for _ in range(20):
        x = rng.normal(size=5) * [3, 3, 2, 2, 2]
        u = rng.uniform(-1, 1, 2) * [300, 100]
        h = rng.uniform(0.001, 0.1)
        out = np.empty(5)
        D = np.empty((5, 7))
        model.predict_step(x, u, h, PAR, method, out, D, work)
        np.testing.assert_allclose(out, hand(x, u, h), rtol=1e-13, atol=1e-13)
        # Jacobian vs central differences of the hand-written step
        z = np.concatenate([x, u])
        eps = 1e-6 * np.maximum(1.0, np.abs(z))
        for j in range(7):
            zp, zm = z.copy(), z.copy()
            zp[j] += eps[j]
            zm[j] -= eps[j]
            fd = (hand(zp[:5], zp[5:], h) - hand(zm[:5], zm[5:], h)) / (2 * eps[j])
            np.testing.assert_allclose(D[:, j], fd, rtol=1e-6, atol=1e-8)


def test_euler_predictor_matches_the_paper_formula_over_a_horizon():
    # x̂_{i+1} = x̂_i + s δ f(x̂_i, u_i), starting from x̂_1 = x_k
    cfg = make_cfg("horizon=4", "step_multiplier=3", "sampling_time=0.02")
    from predrl.agents import Agent

    ag = Agent(cfg)
    assert ag.pred_step == pytest.approx(0.06)
    rng = np.random.default_rng(2)
    x = rng.normal(size=5)
    U = rng.uniform(-1, 1, (4, 2)) * [300, 100]
    X = [x]
    for i in range(3):
        X.append(euler_hand(X[-1], U[i], 0.06))
    R = np.array([1, 10, 1, 0, 0, 0, 0.0])
    expected = sum(np.concatenate([X[i], U[i]]) @ (R * np.concatenate([X[i], U[i]]))
                   for i in range(4))
    assert ag.objective(x, U) == pytest.approx(expected, rel=1e-13)
