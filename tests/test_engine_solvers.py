"""The compiled actor solver against the scipy SLSQP reference on the same objective, and the
critic least squares against scipy.optimize.lsq_linear."""

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from predrl.agents import Agent
from predrl.engine import critic, linalg
from predrl.engine import critic_variants as V
from tests.conftest import make_cfg, random_state


def psd_weights(rng):
    """Critic weights of a positive semi-definite Q(z) = zᵀPz, as a cost-to-go is: P = S B Bᵀ S
    with B random and S scaling actions to the size of the state."""
    S = np.diag([1, 1, 1, 1, 1, 1 / 300, 1 / 100])
    B = rng.normal(size=(7, 7))
    P = S @ B @ B.T @ S
    a, b = np.triu_indices(7)
    return np.where(a == b, 1.0, 2.0) * P[a, b]


@pytest.mark.parametrize("name", ["mpc", "rql", "sql"])
def test_fast_solver_reaches_slsqp_objective(name):
    common = [f"agent={name}", "horizon=5", "agent.warm_start=false", "agent.max_iter=300",
              "agent.tol=1e-9"]  # both solvers run to a tight tolerance here
    fast = Agent(make_cfg(*common, "agent.solver=fast"))
    ref = Agent(make_cfg(*common, "agent.solver=slsqp"))
    rng = np.random.default_rng(42)
    if name != "mpc":
        theta = psd_weights(rng)
        fast.weights = theta
        ref.weights = theta
    n, as_good, worst = 200, 0, 0.0
    for _ in range(n):
        x = random_state(rng)
        jf = fast.objective(x, fast.plan(x))
        jr = ref.objective(x, ref.plan(x))
        assert np.isfinite(jf)
        as_good += jf <= jr + 1e-6 * (1.0 + abs(jr))
        worst = max(worst, (jf - jr) / (1.0 + abs(jr)))
    assert as_good >= 0.99 * n, f"fast as good as slsqp in {as_good}/{n}"
    assert worst <= 1e-3, f"fast worse than slsqp by {worst:.2e} (relative)"


def critic_reference(Phi_prev, Phi_next, rho, theta_prev, gamma, ridge, lo, hi):
    """The documented critic problem, posed to lsq_linear as one stacked least squares."""
    A = Phi_prev
    c = rho + gamma * Phi_next @ theta_prev
    d = np.einsum("ij,ij->j", A, A)
    used = d > 0
    mu = np.sqrt(ridge * d[used])
    A_aug = np.vstack([A[:, used], np.diag(mu)])
    c_aug = np.concatenate([c - A[:, ~used] @ np.clip(theta_prev[~used], lo, hi),
                            mu * theta_prev[used]])
    res = lsq_linear(A_aug, c_aug, bounds=(lo, hi), method="bvls", tol=1e-14)
    theta = np.clip(theta_prev, lo, hi).copy()
    theta[used] = res.x
    return theta


def critic_cost(theta, Phi_prev, Phi_next, rho, theta_prev, gamma, ridge):
    e = Phi_prev @ theta - gamma * Phi_next @ theta_prev - rho
    d = np.einsum("ij,ij->j", Phi_prev, Phi_prev)
    return 0.5 * e @ e + 0.5 * ridge * np.sum(d * (theta - theta_prev) ** 2)


@pytest.mark.parametrize("bounds", [(0.0, 1e3), (-np.inf, np.inf), (0.0, 0.5)])
@pytest.mark.parametrize("seed", range(4))
def test_critic_least_squares_matches_lsq_linear(bounds, seed):
    rng = np.random.default_rng(seed)
    m = 50
    Z = rng.normal(size=(m + 1, 7)) * [2, 2, 1, 1, 1, 30, 10]
    if seed == 3:
        Z[:, 4] = 0.0  # omega never moves: its features are zero on every row
    Phi = np.empty((m + 1, 28))
    for i in range(m + 1):
        critic.features(Z[i, :5], Z[i, 5:], Phi[i])
    rho = rng.uniform(0.0, 50.0, m)
    theta_prev = rng.uniform(0.0, 1.0, 28)
    lo, hi = bounds
    ridge = 1e-3
    out = np.empty(28)
    assert critic.critic_fit(Phi[:-1], Phi[1:], rho, theta_prev, 0.98, ridge, lo, hi, out)
    ref = critic_reference(Phi[:-1], Phi[1:], rho, theta_prev, 0.98, ridge, lo, hi)
    args = (Phi[:-1], Phi[1:], rho, theta_prev, 0.98, ridge)
    j_ours, j_ref = critic_cost(out, *args), critic_cost(ref, *args)
    assert j_ours <= j_ref * (1 + 1e-9) + 1e-9
    assert np.all(out >= lo) and np.all(out <= hi)
    np.testing.assert_allclose(out, ref, rtol=1e-5, atol=1e-6 * (1 + np.abs(ref).max()))
    if seed == 3:
        zero = np.einsum("ij,ij->j", Phi[:-1], Phi[:-1]) == 0
        assert zero.any()
        np.testing.assert_array_equal(out[zero], np.clip(theta_prev[zero], lo, hi))


@pytest.mark.parametrize("bounds", [(-np.inf, np.inf), (-5.0, 5.0)])
def test_critic_solve_minimiser_zeroes_the_projected_gradient_of_critic_cost(bounds):
    """The engine's td_error and critic_cost equal the formulas written with numpy here, and
    critic_fit's weights are a minimiser of critic_cost over the box: the central-difference
    gradient vanishes on the free weights and points out of the box on the bound ones."""
    rng = np.random.default_rng(11)
    m = 60
    Z = rng.normal(size=(m + 1, 7)) * [2, 2, 1, 1, 1, 30, 10]
    Phi = np.empty((m + 1, 28))
    for i in range(m + 1):
        critic.features(Z[i, :5], Z[i, 5:], Phi[i])
    rho = rng.uniform(0.0, 50.0, m)
    theta_prev = rng.uniform(0.0, 1.0, 28)
    gamma, ridge = 0.98, 1e-3
    args = (Phi[:-1], Phi[1:], rho, gamma)
    th = rng.normal(size=28)
    e = Phi[:-1] @ th - gamma * Phi[1:] @ theta_prev - rho
    np.testing.assert_allclose(critic.td_error(th, theta_prev, *args), e, rtol=1e-12,
                               atol=1e-12 * np.abs(e).max())
    ref = critic_cost(th, Phi[:-1], Phi[1:], rho, theta_prev, gamma, ridge)
    np.testing.assert_allclose(critic.critic_cost(th, theta_prev, *args, ridge), ref, rtol=1e-12)
    lo, hi = bounds
    out = np.empty(28)
    assert critic.critic_fit(Phi[:-1], Phi[1:], rho, theta_prev, gamma, ridge, lo, hi, out)

    def grad(t):
        g = np.empty(28)
        for i in range(28):
            eps = 1e-4 * max(1.0, abs(t[i]))
            tp, tm = t.copy(), t.copy()
            tp[i] += eps
            tm[i] -= eps
            g[i] = (critic.critic_cost(tp, theta_prev, *args, ridge)
                    - critic.critic_cost(tm, theta_prev, *args, ridge)) / (2 * eps)
        return g

    g, scale = grad(out), np.abs(grad(theta_prev)).max()
    # at a bound up to the rounding of the scaled solve (ϑ = (D ϑ) / D)
    at_lo, at_hi = out <= lo + 1e-12 * abs(lo), out >= hi - 1e-12 * abs(hi)
    free = ~(at_lo | at_hi)
    assert free.sum() >= 3 and (np.isinf(lo) or (~free).sum() >= 3)
    assert np.abs(g[free]).max() <= 1e-6 * scale
    assert np.all(g[at_lo] >= -1e-6 * scale) and np.all(g[at_hi] <= 1e-6 * scale)
    if np.isinf(lo):
        assert free.all()


def test_box_qp_against_lsq_linear_on_random_problems():
    rng = np.random.default_rng(7)
    for _ in range(30):
        n = rng.integers(2, 28)
        A = rng.normal(size=(n + 5, n))
        b = rng.normal(size=n + 5) * 3
        lo, hi = -rng.uniform(0, 1, n), rng.uniform(0, 1, n)
        x = np.zeros(n)
        _, ok = linalg.box_qp(A.T @ A, A.T @ b, lo, hi, x)
        assert ok
        ref = lsq_linear(A, b, bounds=(lo, hi), method="bvls", tol=1e-14).x
        np.testing.assert_allclose(x, ref, atol=1e-9)


def test_cholesky_lower_against_numpy_and_its_pivot_test():
    rng = np.random.default_rng(21)
    for n in (1, 3, 7, 28):
        B = rng.normal(size=(n + 2, n))
        A = np.zeros((n + 3, n + 3))  # A[:n, :n] is read, the rest ignored
        A[:n, :n] = B.T @ B
        L, ok = linalg._cholesky_lower(A, n, 1e-14)
        assert ok
        np.testing.assert_allclose(L, np.linalg.cholesky(A[:n, :n]), rtol=1e-12, atol=1e-12)
        b = rng.normal(size=n + 3)
        x, A0 = b.copy(), A.copy()
        assert linalg._cholesky_solve(A, x, n)
        np.testing.assert_allclose(x[:n], np.linalg.solve(A0[:n, :n], b[:n]), rtol=1e-8)
        assert np.array_equal(A, A0) and np.array_equal(x[n:], b[n:])  # A left as it is
    S = np.diag([4.0, 1.0, -1e-3])  # indefinite
    assert not linalg._cholesky_lower(S, 3, 0.0)[1]
    S = np.diag([4.0, 1.0, 1e-20])  # positive-definite, a pivot below 1e-14 · max(1, |A_jj|)
    assert linalg._cholesky_lower(S, 3, 0.0)[1] and not linalg._cholesky_lower(S, 3, 1e-14)[1]
    assert not linalg._cholesky_solve(S, np.ones(3), 3)


def test_psd_projection_clips_the_critic_spectrum():
    rng = np.random.default_rng(5)
    a, b = np.triu_indices(7)
    for _ in range(10):
        theta = rng.uniform(0.0, 50.0, 28)
        P = np.zeros((7, 7))
        P[a, b] = np.where(a == b, 1.0, 0.5) * theta
        P = P + np.triu(P, 1).T
        ev, V = np.linalg.eigh(P)
        assert ev.min() < 0  # non-negative weights, yet an indefinite critic
        ref = V @ np.diag(np.clip(ev, 0.0, 60.0)) @ V.T
        out = theta.copy()
        critic.psd_project(out, 60.0)
        np.testing.assert_allclose(out, np.where(a == b, 1.0, 2.0) * ref[a, b], atol=1e-9)


def test_psd_projection_leaves_a_critic_inside_the_box_unchanged():
    rng = np.random.default_rng(6)
    a, b = np.triu_indices(7)
    B = rng.normal(size=(7, 7))
    P = B @ B.T + 0.1 * np.eye(7)
    theta = np.where(a == b, 1.0, 2.0) * P[a, b]
    out = theta.copy()
    critic.psd_project(out, 1e3)
    assert np.array_equal(out, theta)
    out = theta.copy()
    critic.psd_project(out, 0.5 * np.linalg.eigvalsh(P).max())  # top eigenvalue clipped
    assert not np.array_equal(out, theta)


@pytest.mark.parametrize("psd", [True, False])
def test_closed_loop_critic_spectrum_with_and_without_projection(psd):
    from predrl.episode import simulate, start_state

    box = [] if psd else ["agent.critic.weight_min=0", "agent.critic.weight_max=1e3"]
    cfg = make_cfg("agent=rql", "experiment.t_final=1", f"agent.critic.psd_projection={psd}",
                   *box)
    _, s = simulate(cfg, start_state(5.0, 0.3))
    P = np.zeros((7, 7))
    critic.critic_matrix(np.array(s["critic"]["final_weights"]), P)
    ev = np.linalg.eigvalsh(P)
    if psd:
        assert ev.min() >= -1e-9 * max(1.0, ev.max()) and ev.max() <= 1e3 * (1 + 1e-12)
    else:
        assert ev.min() < 0  # the box [0, 1e3] alone leaves the critic indefinite


def critic_replay_reference(Xs, Us, R, initial_weight, gamma, M, period, ridge, mask=None):
    """The critic's updates over a sequence of applied pairs, each least squares rebuilt from
    scratch with numpy: at step k ≥ 2 (every `period` steps) the transitions
    j = max(1, k - M) .. k - 1, ridge towards the previous weights, unbounded, unprojected;
    with a feature mask, over the monomials z_a z_b it keeps (written out here)."""
    n = len(Xs)
    mask = np.ones(28) if mask is None else mask
    Z = np.c_[Xs, Us]
    Phi = np.array([[z[a] * z[b] for a in range(7) for b in range(a, 7)] for z in Z]) * mask
    rho = np.einsum("ij,j,ij->i", Z, R, Z)
    theta = np.full(28, initial_weight) * mask
    for k in range(2, n):
        if k % period:
            continue
        js = np.arange(max(1, k - M), k)
        A, b = Phi[js - 1], gamma * Phi[js] @ theta + rho[js - 1]
        d = np.einsum("ij,ij->j", A, A)
        w = np.sqrt(ridge * d)
        theta = np.linalg.lstsq(np.r_[A, np.diag(w)], np.r_[b, w * theta], rcond=None)[0]
    return theta


def replay_settings(M, period, mask):
    """The default critic's settings (ridge 1e-3, a wide box, no projection) of buffer M,
    update period and feature mask."""
    return critic.CriticSettings(
        buffer_size=M, period=period, ridge=1e-3, weight_min=-1e9, weight_max=1e9,
        initial_weight=1.0, psd_projection=False, eigenvalue_max=1e3, learning=True,
        optimizer=V.OPT_LSQ, data=V.DATA_LATEST, buffer_rows=M, pair=V.PAIR_APPLIED,
        slsqp_restart_initial=False, slsqp_tol=1e-6, slsqp_max_iter=100,
        slsqp_numerical=False, features=mask, eigen=critic.EIGEN_LAPACK)


@pytest.mark.parametrize("period", [1, 3])
def test_critic_replay_matches_least_squares_rebuilt_every_step(period):
    rng = np.random.default_rng(period)
    n, M = 40, 8
    Xs = rng.normal(size=(n, 5))
    Us = rng.normal(size=(n, 2)) * [30, 10]
    R = np.array([1.0, 10.0, 1.0, 0.5, 0.2, 1e-3, 1e-2])
    ours = critic.critic_replay(Xs, Us, R, 0.9, replay_settings(M, period, np.ones(28)))
    ref = critic_replay_reference(Xs, Us, R, 1.0, 0.9, M, period, 1e-3)
    np.testing.assert_allclose(ours, ref, rtol=1e-7, atol=1e-9 * np.abs(ref).max())


# the masks of the built-in critics, written out: diagonal (z_a² only), state value (monomials
# of x only), state value without mixed terms (x_a² only)
PAIRS = [(a, b) for a in range(7) for b in range(a, 7)]
MASKS = {"diagonal": np.array([float(a == b) for a, b in PAIRS]),
         "value": np.array([float(b < 5) for a, b in PAIRS]),
         "value_diagonal": np.array([float(a == b and b < 5) for a, b in PAIRS])}


@pytest.mark.parametrize("mask", MASKS)
def test_a_masked_critic_is_the_least_squares_over_its_own_features(mask):
    """The critic of a feature mask (predrl.agents.parts) against numpy's least squares over
    the features it keeps; the masked weights stay exactly 0."""
    rng = np.random.default_rng(7)
    # one update, at the last step (period n - 1), over M = 25 transitions: more rows than
    # features (the TD recursion over random pairs, without the projection, diverges)
    n, M = 30, 25
    Xs = rng.normal(size=(n, 5))
    Us = rng.normal(size=(n, 2)) * [30, 10]
    R = np.array([1.0, 10.0, 1.0, 0.5, 0.2, 1e-3, 1e-2])
    m = MASKS[mask]
    ours = critic.critic_replay(Xs, Us, R, 0.9, replay_settings(M, n - 1, m))
    ref = critic_replay_reference(Xs, Us, R, 1.0, 0.9, M, n - 1, 1e-3, m)
    np.testing.assert_allclose(ours, ref, rtol=1e-7, atol=1e-9 * np.abs(ref).max())
    assert np.all(ours[m == 0] == 0.0) and np.all(ours[m == 1] != 0.0)


@pytest.mark.parametrize("agent", ["rql", "sql"])
def test_critic_replay_reproduces_the_closed_loop_weights(agent):
    """The benchmark's critic replay, run on a closed loop's applied pairs, ends with the
    very weights the closed loop ended with."""
    from predrl.episode import simulate, start_state

    cfg = make_cfg(f"agent={agent}", "experiment.t_final=1.5", "log.interval=0",
                   "agent.critic.buffer_size=20")
    df, s = simulate(cfg, start_state(5.0, 0.3))
    theta = Agent(cfg).critic_replay(df[["x", "y", "alpha", "v", "omega"]].to_numpy(),
                                     df[["F", "M"]].to_numpy())
    np.testing.assert_array_equal(theta, s["critic"]["final_weights"])
