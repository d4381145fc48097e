"""The critic's n-step TD target (`agent.critic.td_n`, engine.critic.critic_update): the TD
terms, their cost and the box-constrained ridge least squares of every update over a logged
trajectory against a reference written here in numpy and solved by scipy's lsq_linear; n = 1
the one-step critic as it was (its reference from before td_n existed); the settings refused
in one line before anything runs; the key in the config hash only when it is not 1. (The
closed loops of the built-in rql_td that reach the goal on every built-in system:
tests/test_agents.py.)"""

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from predrl import ConfigError
from predrl.engine import critic
from predrl.engine import critic_variants as V
from predrl.episode import run_episode
from predrl.experiment.config import config_hash
from tests.conftest import make_cfg
from tests.test_engine_solvers import critic_replay_reference
from tests.test_robustness import all_files, one_line_exit_2, predrl_cli

R7 = np.array([1.0, 10.0, 1.0, 0.1, 0.2, 0.001, 0.01])
IU = np.triu_indices(7)  # the monomials z_a z_b, a <= b, row by row
DIAG = np.array([float(a == b) for a, b in zip(*IU, strict=True)])


def phi(x, u, mask):
    z = np.r_[x, u]
    return np.outer(z, z)[IU] * mask


def logged_pairs(t_final=0.4):
    """The applied pairs (x_k, u_k) of a short RQL closed loop on ENDI (every step logged)."""
    df, _ = run_episode(make_cfg("agent=rql", f"experiment.t_final={t_final}",
                                 "log.interval=0"), 0)
    return (df[["x", "y", "alpha", "v", "omega"]].to_numpy(),
            df[["F", "M"]].to_numpy())


def nstep_rows(Phi, rho, k, n, M, gamma):
    """The TD terms of the update at step k, built by hand: for j = max(n, k - M) .. k - 1,
    the rows φ_{j-n}, φ_j and the targets G_j = Σ_{m<n} γ^m ρ_{j-n+m}."""
    js = np.arange(max(n, k - M), k)
    G = np.array([sum(gamma ** m * rho[j - n + m] for m in range(n)) for j in js])
    return Phi[js - n], Phi[js], G


def box_ridge(A, b, theta_prev, ridge, wmin, wmax):
    """min over wmin <= ϑ <= wmax of ½|Aϑ - b|² + ½ ridge Σ_i (AᵀA)_ii (ϑ_i - ϑ⁻_i)², by
    lsq_linear on the stacked problem in the variables D ϑ (D = sqrt diag AᵀA); a weight
    whose column is zero keeps ϑ⁻ (clipped to the box)."""
    dd = np.einsum("ij,ij->j", A, A)
    live = dd > 1e-14 * dd.max()
    out = np.clip(theta_prev, wmin, wmax)
    D = np.sqrt(dd[live])
    As = A[:, live] / D
    bs = b - A[:, ~live] @ out[~live]
    K = np.r_[As, np.sqrt(ridge) * np.eye(live.sum())]
    rhs = np.r_[bs, np.sqrt(ridge) * D * theta_prev[live]]
    res = lsq_linear(K, rhs, bounds=(wmin * D, wmax * D), method="bvls", tol=1e-14)
    out[live] = np.clip(res.x / D, wmin, wmax)
    return out


def replay_reference(Xs, Us, n, M, gamma, ridge, wmin, wmax, mask, period=1):
    """Every critic update of a replay (`critic.critic_replay`, no projection), by hand."""
    Phi = np.array([phi(x, u, mask) for x, u in zip(Xs, Us, strict=True)])
    rho = np.array([np.r_[x, u] @ (R7 * np.r_[x, u]) for x, u in zip(Xs, Us, strict=True)])
    theta = np.where(mask != 0, 1.0, 0.0)
    for k in range(n + 1, Xs.shape[0]):
        if k % period:
            continue
        A, Bn, G = nstep_rows(Phi, rho, k, n, M, gamma)
        theta = box_ridge(A, gamma ** n * Bn @ theta + G, theta, ridge, wmin, wmax)
    return theta


def settings(M, n, mask, ridge=1e-2, wmin=-1e9, wmax=1e9, period=1):
    return critic.CriticSettings(
        buffer_size=M, period=period, ridge=ridge, weight_min=wmin, weight_max=wmax,
        initial_weight=1.0, psd_projection=False, eigenvalue_max=1e3, learning=True,
        optimizer=V.OPT_LSQ, data=V.DATA_LATEST, buffer_rows=M, pair=V.PAIR_APPLIED,
        slsqp_restart_initial=False, slsqp_tol=1e-6, slsqp_max_iter=100,
        slsqp_numerical=False, features=mask, eigen=critic.EIGEN_LAPACK, td_n=n)


# (buffer M, steps n, mask, box, period): the window slides (terms enter and leave), is rebuilt
# every M steps, and the ring of M + n + 1 rows wraps several times over the 40 steps
CASES = {
    "n3-full": (8, 3, np.ones(28), (-1e9, 1e9), 1),
    "n3-full-box": (8, 3, np.ones(28), (0.0, 0.5), 1),
    "n7-diagonal": (8, 7, DIAG, (-1e9, 1e9), 1),
    "n2-diagonal-period3": (10, 2, DIAG, (0.0, 2.0), 3),
}


@pytest.fixture(scope="module")
def pairs():
    return logged_pairs()


@pytest.mark.parametrize("case", CASES)
def test_nstep_replay_is_the_least_squares_built_by_hand(case, pairs):
    M, n, mask, (lo, hi), period = CASES[case]
    Xs, Us = pairs[0][:40], pairs[1][:40]
    ours = critic.critic_replay(Xs, Us, R7, 0.9, settings(M, n, mask, wmin=lo, wmax=hi,
                                                          period=period))
    ref = replay_reference(Xs, Us, n, M, 0.9, 1e-2, lo, hi, mask, period)
    assert np.any(ours != 1.0)  # the critic learned
    np.testing.assert_allclose(ours, ref, rtol=1e-6, atol=1e-8 * np.abs(ref).max())
    if lo == 0.0:  # the box binds
        assert np.any(ref[mask != 0] == 0.0) or np.any(ref == hi)


def test_one_update_minimises_the_nstep_td_cost(pairs):
    """One update at step k = 20 (M = 8, n = 3) from weights ϑ⁻: the TD errors of the rows by
    hand, e_j = ϑ·φ_{j-3} − γ³ ϑ⁻·φ_j − (ρ_{j-3} + γ ρ_{j-2} + γ² ρ_{j-1}), are the engine's
    `td_error` on those rows with γ³; its cost `critic_cost` is minimal at the solution of the
    least squares (against lsq_linear's, and lower than at nearby points)."""
    Xs, Us = pairs
    gamma, n, M, k, ridge = 0.95, 3, 8, 20, 1e-2
    Phi = np.array([phi(x, u, DIAG) for x, u in zip(Xs, Us, strict=True)])
    rho = np.array([np.r_[x, u] @ (R7 * np.r_[x, u]) for x, u in zip(Xs, Us, strict=True)])
    A, Bn, G = nstep_rows(Phi, rho, k, n, M, gamma)
    js = np.arange(k - M, k)
    G_hand = rho[js - 3] + gamma * rho[js - 2] + gamma ** 2 * rho[js - 1]
    np.testing.assert_array_equal(A, Phi[k - M - 3:k - 3])
    np.testing.assert_allclose(G, G_hand, rtol=1e-15)
    rng = np.random.default_rng(3)
    prev = DIAG * rng.uniform(0.5, 2.0, 28)
    e = critic.td_error(prev * 1.1, prev, A, Bn, G, gamma ** 3)
    np.testing.assert_allclose(e, A @ (prev * 1.1) - gamma ** 3 * Bn @ prev - G_hand,
                               rtol=1e-12)
    out = np.empty(28)
    assert critic.critic_fit(A, Bn, G, prev, gamma ** 3, ridge, -1e9, 1e9, out)
    ref = box_ridge(A, gamma ** 3 * Bn @ prev + G, prev, ridge, -1e9, 1e9)
    np.testing.assert_allclose(out, ref, rtol=1e-8)
    J = critic.critic_cost(out, prev, A, Bn, G, gamma ** 3, ridge)
    for _ in range(20):
        step = DIAG * rng.normal(size=28) * 1e-3 * np.abs(out).max()
        assert critic.critic_cost(out + step, prev, A, Bn, G, gamma ** 3, ridge) > J


def test_one_step_is_the_critic_from_before_td_n():
    """td_n = 1 (the default of the settings) against the one-step reference written before
    td_n existed (tests/test_engine_solvers.py, on its random pairs), and this file's
    reference at n = 1. (Bit for bit: the reference closed loops, tests/reference_loops.py.)"""
    rng = np.random.default_rng(1)
    Xs = rng.normal(size=(40, 5))
    Us = rng.normal(size=(40, 2)) * [30, 10]
    s = settings(8, 1, np.ones(28), ridge=1e-3)
    assert s == s._replace(td_n=1) and critic.CriticSettings(*s[:-1]).td_n == 1
    ours = critic.critic_replay(Xs, Us, R7, 0.9, s)
    old = critic_replay_reference(Xs, Us, R7, 1.0, 0.9, 8, 1, 1e-3)
    np.testing.assert_allclose(ours, old, rtol=1e-6, atol=1e-8 * np.abs(old).max())
    ref = replay_reference(Xs, Us, 1, 8, 0.9, 1e-3, -1e9, 1e9, np.ones(28))
    np.testing.assert_allclose(ref, old, rtol=1e-6, atol=1e-8 * np.abs(old).max())


def test_first_nstep_update_waits_for_n_plus_one_pairs():
    """The first TD term of n steps pairs q_0 with q_n: no update before k = n + 1."""
    rng = np.random.default_rng(0)
    Xs, Us = rng.normal(size=(5, 5)), rng.normal(size=(5, 2))
    assert np.all(critic.critic_replay(Xs[:4], Us[:4], R7, 1.0, settings(8, 3, DIAG))
                  == DIAG)  # k = 0..3: no update
    assert np.any(critic.critic_replay(Xs, Us, R7, 1.0, settings(8, 3, DIAG)) != DIAG)


# ----------------------------------------------------------------------------- the config

@pytest.mark.parametrize("over,says", [
    (["agent.critic.td_n=0"], "agent.critic.td_n=0: must be an integer >= 1"),
    (["agent.critic.td_n=50"], "agent.critic.td_n=50: must be < agent.critic.buffer_size (50)"),
    (["agent=rql_td", "agent.critic.buffer_size=3"],
     "agent.critic.td_n=3: must be < agent.critic.buffer_size (3)"),
    (["agent=rql_td", "profile=rcognita"], "agent.critic.td_n=3: must be 1 with agent.critic."),
    (["agent.critic.td_n=2", "agent.critic.data=oldest"],
     "must be 1 with agent.critic.data=oldest"),
    (["agent.critic.td_n=2", "agent.critic.pair=previous_action"],
     "must be 1 with agent.critic.pair=previous_action"),
])
def test_bad_td_n_is_refused_in_one_line(over, says):
    with pytest.raises(ConfigError) as e:
        make_cfg("agent=rql", *over)
    assert "\n" not in str(e.value) and says in str(e.value), str(e.value)


def test_bad_td_n_on_the_command_line_exits_2_writing_nothing(tmp_path):
    p = predrl_cli("agent=rql_td", "agent.critic.buffer_size=2",
                   f"results_dir={tmp_path / 'res'}", cwd=tmp_path)
    one_line_exit_2(p, "agent.critic.td_n=3", "must be < agent.critic.buffer_size (2)")
    assert all_files(tmp_path) == []


def test_td_n_enters_the_hash_only_when_not_one():
    """The default config keeps the hash it had before td_n existed (docs/config-hash.md, as
    committed then), though its resolved config has the key; td_n = 3 is another hash."""
    from predrl.experiment.config import to_plain

    default = make_cfg()
    assert to_plain(default)["agent"]["critic"]["td_n"] == 1
    assert config_hash(default) == "bee20a4e2f"
    one = make_cfg("agent=rql")
    three = make_cfg("agent=rql", "agent.critic.td_n=3")
    assert config_hash(three) != config_hash(one)
    # rql_td is rql with td_n = 3: the same hash, the agent's name is in the run's path
    assert make_cfg("agent=rql_td").agent.critic.td_n == 3
    assert config_hash(make_cfg("agent=rql_td")) == config_hash(three)
