"""The reproduction switches and profiles (README, "Reproduction choices"): composition,
validation, hashing, and each rcognita behaviour against an independent reference (scipy's
RK45, scipy's SLSQP, a numpy model of rcognita's buffer, the sampling rule written out)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import RK45
from scipy.optimize import Bounds, minimize
from scipy.optimize._numdiff import approx_derivative

import predrl
from predrl.agents.parts import mpc_stages
from predrl.engine import critic_variants as V
from predrl.engine.critic import NFEAT, features
from predrl.engine.rk45 import rk45_step
from predrl.experiment.config import CHOICES, ConfigError, config_hash
from tests.conftest import make_cfg

RCOGNITA = {  # conf/profile/rcognita.yaml, key by key (README, "Reproduction choices")
    "agent.solver": "slsqp", "agent.warm_start": False, "agent.max_iter": 300,
    "agent.fallback": False, "agent.predictor_start": "stale",
    "agent.slsqp.gradient": "numerical", "agent.slsqp.variables": "physical",
    "agent.slsqp.ftol": 1e-7, "agent.critic.optimizer": "slsqp",
    "agent.critic.slsqp.restart": "initial", "agent.critic.slsqp.tol": 1e-7,
    "agent.critic.slsqp.max_iter": 200, "agent.critic.slsqp.gradient": "numerical",
    "agent.critic.weight_min": 0.0, "agent.critic.weight_max": 1000.0,
    "agent.critic.ridge": 0.0, "agent.critic.psd_projection": False,
    "agent.critic.data": "oldest", "agent.critic.buffer_size": 50,
    "agent.critic.buffer_rows": 200, "agent.critic.pair": "previous_action",
    "plant.integrator": "rk45", "plant.clock": "rcognita", "plant.cost": "integrator",
}


def _get(cfg, key):
    node = cfg
    for part in key.split("."):
        node = node[part]
    return node


def test_profiles_compose_and_hash():
    paper = make_cfg("agent=rql")
    rc = make_cfg("agent=rql", "profile=rcognita")
    assert paper.profile == "paper" and rc.profile == "rcognita"
    # the keys of rcognita's SLSQP critic and its buffer apply only under its switches, so
    # their defaults are rcognita's values; every other key differs between the profiles
    shared = {"agent.critic.slsqp.restart", "agent.critic.slsqp.tol",
              "agent.critic.slsqp.max_iter", "agent.critic.slsqp.gradient",
              "agent.critic.buffer_size", "agent.critic.buffer_rows"}
    for key, value in RCOGNITA.items():
        assert _get(rc, key) == value, key
        assert (_get(paper, key) == value) == (key in shared), key
    # later overrides win over the profile, and the profile is part of the hash
    mixed = make_cfg("agent=rql", "profile=rcognita", "agent.critic.psd_projection=true")
    assert mixed.agent.critic.psd_projection is True
    assert len({config_hash(paper), config_hash(rc), config_hash(mixed)}) == 3


@pytest.mark.parametrize("key", sorted(CHOICES))
def test_unknown_switch_value_names_the_allowed_ones(key):
    with pytest.raises(ConfigError) as e:
        make_cfg(f"{key}=bogus")
    msg = str(e.value)
    assert key in msg and "bogus" in msg and all(v in msg for v in CHOICES[key])
    assert "\n" not in msg


def test_unknown_profile_rejected():
    with pytest.raises(Exception) as e:
        make_cfg("profile=nonsense")
    assert "profile" in str(e.value) and "rcognita" in str(e.value)


# ----------------------------------------------------------------------------- plant, clock


def test_rk45_matches_scipy_step_by_step_with_its_fsal_stage():
    """The compiled RK45 takes scipy's steps, including the first stage of a step reusing the
    derivative of the previous step's end, computed under the action held then."""
    m, inertia = 10.0, 1.0
    act = np.zeros(2)

    def fun(t, y):
        return np.array([y[3] * np.cos(y[2]), y[3] * np.sin(y[2]), y[4], act[0] / m,
                         act[1] / inertia])

    y0 = np.array([3.0, -4.0, 2.2, 0.0, 0.0])
    ref = RK45(fun, 0.0, y0, 3.0, max_step=0.005, first_step=1e-6, rtol=1e-3, atol=1e-5)
    t, y, f, h = 0.0, y0.copy(), fun(0.0, y0), 1e-6
    K, yn, fn = np.empty((7, 5)), np.empty(5), np.empty(5)
    rng = np.random.default_rng(3)
    n = 0
    while ref.status == "running":
        if n % 3 == 1:
            act[:] = rng.uniform([-300, -100], [300, 100])
        ref.step()
        t, h, ok = rk45_step(t, y, f, h, act.copy(), np.array([m, inertia]), 0.005, 1e-3, 1e-5,
                             3.0, K, yn, fn)
        y, f = yn.copy(), fn.copy()
        assert ok and t == pytest.approx(ref.t, abs=1e-14)
        np.testing.assert_allclose(y, ref.y, rtol=1e-12, atol=1e-12)
        n += 1
    assert n > 500


def _rcognita_sample_times(dt, t_final, first_step=1e-6):
    """rcognita's sampling rule written out: the integrator's grid (first step 1e-6, growing
    tenfold up to δ/2), a sample whenever t − clock ≥ δ."""
    t, h, clock, out = 0.0, first_step, 0.0, []
    while t < t_final:
        hs = min(h, dt / 2, t_final - t)
        t = t + hs
        h = min(10 * h, dt / 2)
        if t - clock >= dt:
            clock = t
            out.append(t)
    return np.array(out)


def test_rcognita_clock_samples_on_the_integrator_grid():
    cfg = make_cfg("plant.clock=rcognita", "experiment.t_final=3", "log.interval=0")
    df, s = predrl.run_episode(cfg, 0)
    ref = _rcognita_sample_times(0.01, 3.0)
    np.testing.assert_array_equal(df.t.to_numpy(), ref)
    gaps = np.round(np.diff(ref), 9)
    assert set(gaps) == {0.01, 0.015}  # rounding on the δ/2 grid
    assert s["steps"] == len(ref) and s["t_end"] == pytest.approx(3.0)
    # before the first sample the initial action is held
    assert df.t.iloc[0] > 0.01


def test_exact_plant_agrees_with_rk45_plant_to_its_tolerance():
    a = predrl.run_episode(make_cfg("experiment.t_final=2", "log.interval=0"), 1)[0]
    b = predrl.run_episode(make_cfg("experiment.t_final=2", "log.interval=0",
                                    "plant.integrator=rk45", "plant.rtol=1e-10",
                                    "plant.atol=1e-12"), 1)[0]
    np.testing.assert_allclose(b[["x", "y", "alpha"]].to_numpy()[:20],
                               a[["x", "y", "alpha"]].to_numpy()[:20], atol=1e-6)


def test_cost_bookkeeping_per_integrator_step_is_about_twice_the_integral():
    """rcognita adds ρ·δ after every integrator step of δ/2: about 2 ∫ρ dt."""
    s = predrl.run_episode(make_cfg("plant.clock=rcognita", "plant.cost=integrator",
                                    "experiment.t_final=4"), 0)[1]
    assert s["total_cost"] / s["cost_integral"] == pytest.approx(2.0, rel=0.05)
    d = predrl.run_episode(make_cfg("experiment.t_final=4"), 0)[1]
    assert d["total_cost"] == d["cost_integral"]  # exact clock, control bookkeeping


def test_stale_prediction_start_enters_only_the_predictor():
    """J with predictor_start=stale: stage 1 at the current state, x̂_2 = Φ(stale, u_1)."""
    from predrl.engine import objective as O
    from predrl.engine.model import EULER
    rng = np.random.default_rng(0)
    x = np.array([1.0, -2.0, 0.3, 0.5, -0.2])
    xs = x + rng.normal(0, 0.1, 5)
    U = rng.uniform([-300, -100], [300, 100], (4, 2))
    R = np.array([1.0, 10.0, 1.0, 0.1, 0.2, 1e-3, 1e-3])
    P = np.empty((4, 7, 7))
    O.stage_weights(mpc_stages(4, 1.0), R, np.zeros((7, 7)), P)
    h = 0.02

    def phi(z, u):
        return z + h * np.array([z[3] * np.cos(z[2]), z[3] * np.sin(z[2]), z[4], u[0] / 10.0,
                                 u[1] / 1.0])

    X = [x, phi(xs, U[0])]
    for i in range(1, 3):
        X.append(phi(X[-1], U[i]))
    ref = sum(float(np.concatenate([X[i], U[i]]) @ (R * np.concatenate([X[i], U[i]])))
              for i in range(4))
    G = np.empty((4, 2))
    got = O.objective(x, xs, U, P, h, np.array([10.0, 1.0]), EULER, G)
    assert got == pytest.approx(ref, rel=1e-13)
    fd = np.empty((4, 2))
    for i in range(4):
        for a in range(2):
            e = 1e-4 * (300 if a == 0 else 100)
            Up, Um = U.copy(), U.copy()
            Up[i, a] += e
            Um[i, a] -= e
            fd[i, a] = (O.objective(x, xs, Up, P, h, np.array([10.0, 1.0]), EULER, np.empty((0, 0)))
                        - O.objective(x, xs, Um, P, h, np.array([10.0, 1.0]), EULER,
                                      np.empty((0, 0)))) / (2 * e)
    np.testing.assert_allclose(G, fd, rtol=1e-5, atol=1e-9)


# ----------------------------------------------------------------------------- critic


def _phi(z):
    out = np.empty(NFEAT)
    features(z[:5], z[5:], out)
    return out


def test_oldest_rows_of_a_zero_buffer_as_rcognita_pushes_them():
    """data=oldest reads rows 0..M-1 of a B-row buffer that starts as zeros and to which every
    push appends a row at the end (np.vstack([buf[1:], row]), rcognita's push_vec)."""
    rng = np.random.default_rng(5)
    B, M, nh = 12, 5, 14
    R = np.array([1.0, 10.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    buf_z = np.zeros((B, 7))
    hphi, hrho = np.zeros((nh, NFEAT)), np.zeros(nh)
    P0, P1, r0 = np.empty((M, NFEAT)), np.empty((M, NFEAT)), np.empty(M)
    for n in range(1, 30):
        z = rng.normal(size=7)
        buf_z = np.vstack([buf_z[1:], z])
        hphi[(n - 1) % nh] = _phi(z)
        hrho[(n - 1) % nh] = float(z @ (R * z))
        m = V.history_rows(hphi, hrho, n, V.DATA_OLDEST, M, B, P0, P1, r0)
        ref = [(buf_z[r - 1], buf_z[r]) for r in range(1, M) if buf_z[r].any()]
        assert m == len(ref)
        for i, (zp, zn) in enumerate(ref):
            np.testing.assert_array_equal(P0[i], _phi(zp))
            np.testing.assert_array_equal(P1[i], _phi(zn))
            assert r0[i] == float(zp @ (R * zp))
    assert n - B + 1 >= M  # the window filled up


def test_critic_slsqp_is_scipys_slsqp_on_the_td_cost():
    rng = np.random.default_rng(2)
    m = 20
    P0 = rng.normal(size=(m, NFEAT))
    P1 = rng.normal(size=(m, NFEAT))
    r0 = rng.uniform(0, 5, m)
    tp = np.ones(NFEAT)

    def jc(w):
        e = P0 @ w - 0.9 * (P1 @ tp) - r0
        return 0.5 * float(e @ e)

    # scipy's SLSQP left to its own finite differences on the same compiled cost: the compiled
    # differences reproduce scipy's, so the iterates are identical
    def cost(w):
        return V.td_cost(w, P0, P1, r0, tp, 0.9, np.empty(0))

    ref = minimize(cost, np.ones(NFEAT), method="SLSQP", tol=1e-7,
                   bounds=Bounds(np.zeros(NFEAT), np.full(NFEAT, 1e3), keep_feasible=True),
                   options={"maxiter": 200})
    out = np.empty(NFEAT)
    status = V.critic_slsqp(P0, P1, r0, tp, np.ones(NFEAT), 0.9, 0.0, 1e3, 1e-7, 200, True, out)
    assert status == ref.status
    np.testing.assert_array_equal(out, np.clip(ref.x, 0, 1e3))
    G = np.empty(NFEAT)
    assert V.td_cost(out, P0, P1, r0, tp, 0.9, G) == pytest.approx(jc(out), rel=1e-12)
    e = P0 @ out - 0.9 * (P1 @ tp) - r0
    np.testing.assert_allclose(G, P0.T @ e, rtol=1e-9, atol=1e-9)


def test_frozen_critic_keeps_its_initial_weights():
    s = predrl.run_episode(make_cfg("agent=rql", "agent.critic.learning=false",
                                    "experiment.t_final=2"), 0)[1]
    assert s["critic"]["updates"] == 0
    assert s["critic"]["final_weights"] == [1.0] * NFEAT


def test_generic_critic_path_reproduces_the_sliding_one():
    """The row-rebuilding critic (used by every non-default switch) computes what the sliding
    sums compute when given the default choices: pair=previous_action off, data=latest; the
    only difference is summation order, so the runs agree closely over a short horizon."""
    base = predrl.run_episode(make_cfg("agent=rql", "experiment.t_final=0.3",
                                       "log.interval=0"), 0)
    # data=oldest with B = M + 1 and one row more in the window is the latest-M rule shifted
    # by nothing: rows 0..M-1 of a buffer of M+1 rows are the pairs pushed 1..M samples ago
    alt = predrl.run_episode(make_cfg("agent=rql", "experiment.t_final=0.3", "log.interval=0",
                                      "agent.critic.data=oldest", "agent.critic.buffer_size=51",
                                      "agent.critic.buffer_rows=51"), 0)
    np.testing.assert_allclose(alt[0].to_numpy(), base[0].to_numpy(), rtol=1e-6, atol=1e-9)


# ----------------------------------------------------------------------------- against rcognita

# rcognita's ENDI preset run unchanged (critic: 28 quadratic features, stack 50, buffer 200;
# δ = 0.01, s = 2) from predrl's runs 0 and 1 for 8 s: ∫ρ dt and the first parked sample time
# (issue 10; ../shared/REFERENCE.md). (agent, N, run) -> (cost, park time or None)
RCOGNITA_CELLS = {
    ("mpc", 3, 0): (629.0, None), ("mpc", 3, 1): (391.0, None),
    ("mpc", 5, 0): (149.0, 1.90), ("mpc", 5, 1): (162.0, 2.29),
    ("rql", 3, 0): (4.57e3, None), ("rql", 3, 1): (1.16e3, None),
    ("rql", 5, 0): (494.0, 7.24), ("rql", 5, 1): (178.0, 5.60),
    ("sql", 3, 0): (9.26e3, None), ("sql", 3, 1): (9.49e3, None),
    ("sql", 5, 0): (1.12e4, None), ("sql", 5, 1): (1.98e4, None),
}
# The tolerances: costs within 1.5x (MPC, RQL) and 3x (SQL), park times within 0.3 s;
# held per cell for MPC, and for parked / not parked in every cell. RQL and SQL meet them in 5
# of their 8 cells; they are held to them on the geometric mean over their cells, and per cell
# to the spread of rcognita against itself (4x, 1.5 s). Their actors stop SLSQP at ftol after
# 30-85 iterations, where it stops moves with the last bits of the objective (this run and
# rcognita's own agree to 1e-12 for three samples, then differ by 1e-2 N m), and the closed
# loop amplifies it: rcognita's own code run here (scipy 1.17) gave 434.7 and no parking
# within 8 s for RQL N = 5, run 0 (494 and 7.24 s above), and 1.67e4 for SQL N = 3, run 0
# (9.26e3 above) (README, "Reproduction choices").
COST_FACTOR = {"mpc": 1.5, "rql": 1.5, "sql": 3.0}
RL_CELL_FACTOR = 4.0
RL_PARK_TOL = 1.5


# the cells run with the compiled SLSQP (agent.slsqp_impl=compiled), which takes scipy's
# iterates bit for bit (docs/rcognita-speed.md) at a fifth of the time; that the scipy-driven
# profile gives the same 8 s closed loop is checked on one cell below
# (test_rcognita_cell_is_the_same_with_scipys_slsqp), and tests/test_slsqp.py and the trace test
# below run the scipy-driven path too
def _rcognita_cell(agent, N, run, impl="compiled"):
    cfg = predrl.load_config([f"agent={agent}", f"horizon={N}", "profile=rcognita",
                              "experiment.t_final=8", f"agent.slsqp_impl={impl}"])
    return predrl.run_episode(cfg, run)[1]


@pytest.fixture(scope="module")
def rcognita_cells():
    """The 12 cells under profile=rcognita, with the compiled SLSQP, in this process."""
    return {cell: _rcognita_cell(*cell) for cell in sorted(RCOGNITA_CELLS)}


SCIPY_CELL = ("sql", 5, 0)


def test_rcognita_cell_is_the_same_with_scipys_slsqp(rcognita_cells):
    """One cell of the 12 through scipy's SLSQP (agent.slsqp_impl=scipy):
    the same run summary as with the compiled SLSQP, bit for bit, for all 8 s."""
    a = _rcognita_cell(*SCIPY_CELL, impl="scipy")
    b = rcognita_cells[SCIPY_CELL]
    assert a["critic"]["updates"] > 100 and a["solver"]["solves"] > 500
    drop = ("wall_time_s",)
    assert {k: v for k, v in a.items() if k not in drop} == \
        {k: v for k, v in b.items() if k not in drop}


@pytest.mark.parametrize("cell", sorted(RCOGNITA_CELLS), ids=lambda c: f"{c[0]}-N{c[1]}-run{c[2]}")
def test_rcognita_profile_matches_rcognita(cell, rcognita_cells):
    agent, N, run = cell
    cost, t_park = RCOGNITA_CELLS[cell]
    s = rcognita_cells[cell]
    assert s["status"] == "ok"
    assert s["parked"] == (t_park is not None)
    f = COST_FACTOR[agent] if agent == "mpc" else RL_CELL_FACTOR
    assert cost / f <= s["cost_integral"] <= cost * f, (s["cost_integral"], cost)
    if t_park is not None:
        tol = 0.3 if agent == "mpc" else RL_PARK_TOL
        assert abs(s["t_park"] - t_park) <= tol, (s["t_park"], t_park)


@pytest.mark.parametrize("agent", ["rql", "sql"])
def test_rcognita_profile_matches_rcognita_on_average(agent, rcognita_cells):
    ratios = [rcognita_cells[c]["cost_integral"] / RCOGNITA_CELLS[c][0]
              for c in RCOGNITA_CELLS if c[0] == agent]
    gm = float(np.exp(np.mean(np.log(ratios))))
    assert 1 / COST_FACTOR[agent] <= gm <= COST_FACTOR[agent], ratios


TRACE = Path(__file__).resolve().parent / "data" / "rcognita_trace.json"


@pytest.mark.parametrize("impl", ["scipy", "compiled"])
@pytest.mark.parametrize("cell", ["mpc_N5_run0", "rql_N5_run0", "sql_N5_run0"])
def test_rcognita_profile_follows_rcognitas_own_trace(cell, impl):
    """The first samples of rcognita's own run (recorded from its code, tests/data): the same
    sample times, observations and actions, until the two SLSQP actors first stop at
    different points inside their tolerance (after a few samples; from then on the runs
    differ as any two implementations of a chaotic closed loop do); with scipy's SLSQP and
    with the compiled one (agent.slsqp_impl)."""
    import json
    ref = json.loads(TRACE.read_text())["cells"][cell]
    agent, n, run = cell.split("_")
    t = np.array([float.fromhex(v) for v in ref["t"]])
    obs = np.array([[float.fromhex(v) for v in r] for r in ref["observation"]])
    act = np.array([[float.fromhex(v) for v in r] for r in ref["action"]])
    cfg = make_cfg(f"agent={agent}", f"horizon={n[1:]}", "profile=rcognita", "log.interval=0",
                   f"agent.slsqp_impl={impl}", f"experiment.t_final={t[-1] + 0.004}")
    df = predrl.run_episode(cfg, int(run[3:]))[0]
    k = len(t)
    np.testing.assert_allclose(df.t.to_numpy()[:k], t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(df[["x", "y", "alpha", "v", "omega"]].to_numpy()[:k], obs,
                               rtol=0, atol=1e-7)
    # actions to 1e-5 N, N m (3e-8 of their half-range)
    np.testing.assert_allclose(df[["F", "M"]].to_numpy()[:k], act, rtol=0, atol=1e-5)


@pytest.mark.parametrize("start", ["ones", "random", "at_bounds"])
def test_compiled_differences_are_scipys(start):
    """The compiled forward differences (critic and actor) equal scipy's approx_derivative as
    SLSQP calls it (2-point, absolute step sqrt(eps), one-sided inside the bounds)."""
    from predrl.engine import actor as A
    from predrl.engine import objective as O
    from predrl.engine.model import EULER
    rng = np.random.default_rng(7)
    P0, P1 = rng.normal(size=(25, NFEAT)), rng.normal(size=(25, NFEAT))
    r0, tp = rng.uniform(0, 3, 25), rng.uniform(0, 2, NFEAT)
    w = {"ones": np.ones(NFEAT), "random": rng.uniform(0, 1e3, NFEAT),
         "at_bounds": np.r_[np.zeros(10), np.full(NFEAT - 10, 1e3)]}[start]
    ref = approx_derivative(lambda v: V.td_cost(v, P0, P1, r0, tp, 1.0, np.empty(0)), w,
                            method="2-point", abs_step=V.SLSQP_EPS,
                            bounds=(np.zeros(NFEAT), np.full(NFEAT, 1e3)))
    G = np.empty(NFEAT)
    V.td_cost_fd(w, P0, P1, r0, tp, 1.0, 0.0, 1e3, V.SLSQP_EPS, G)
    np.testing.assert_array_equal(G, ref)
    N = 4
    x = np.array([1.0, -2.0, 0.3, 0.5, -0.2])
    P = np.empty((N, 7, 7))
    O.stage_weights(mpc_stages(N, 1.0), np.array([1.0, 10, 1, 0.1, 0, 0, 0]), np.zeros((7, 7)),
                     P)
    c, r = np.zeros(2), np.array([300.0, 100.0])
    lo, hi = np.tile(c - r, N), np.tile(c + r, N)
    u = {"ones": np.tile([-30.0, -10.0], N), "random": rng.uniform(lo, hi),
         "at_bounds": np.r_[hi[:2], lo[2:4], rng.uniform(lo[4:], hi[4:])]}[start]

    def J(v):
        W = ((v - np.tile(c, N)) / np.tile(r, N)).reshape(N, 2)
        return O.objective_scaled(x, x, W, P, 0.02, np.array([10.0, 1.0]), EULER, c, r,
                                  np.empty((0, 0)))

    ref = approx_derivative(J, u, method="2-point", abs_step=V.SLSQP_EPS, bounds=(lo, hi))
    G = np.empty(2 * N)
    A.objective_fd(u, x, x, P, 0.02, np.array([10.0, 1.0]), EULER, c, r, True, V.SLSQP_EPS, G)
    np.testing.assert_array_equal(G, ref)
