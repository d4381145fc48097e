"""The speed choices (docs/speed.md): `agent.hessian=modified` (the fast solver's exact Hessian
made positive-definite by its spectrum instead of the Gauss–Newton fallback) against scipy on
RL objectives near the goal, and `agent.critic.eigen=jacobi` (the projection's eigen-solver)
against numpy's eigh; both choices' defaults keep the config hash."""

import numpy as np
import pytest
from scipy.optimize import minimize

from predrl.agents import Agent
from predrl.engine import actor, critic, spectral
from predrl.episode import start_angle
from predrl.experiment.config import config_hash, load_config
from predrl.systems import from_config


def _random_symmetric(rng, n, spectrum):
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    return (Q * spectrum) @ Q.T


def test_jacobi_eigh_against_numpy():
    rng = np.random.default_rng(0)
    spectra = [rng.normal(size=7) * 10.0 ** rng.uniform(-3, 4, size=7),
               np.array([0.0, 0.0, 1e-13, 1e3, 1e3, 1e3, 5.0]),  # a clipped critic's
               np.array([-2e5, 3.0, 3.0, 3.0, 0.0, 1e-9, 7e6])]
    for spectrum in spectra:
        A = _random_symmetric(rng, 7, spectrum)
        ev = np.empty(7)
        V = np.empty((7, 7))
        A0 = A.copy()
        sweeps = spectral.jacobi_eigh(A, ev, V)
        assert np.array_equal(A, A0) and 1 <= sweeps < 50
        scale = np.abs(spectrum).max()
        np.testing.assert_allclose(np.sort(ev), np.linalg.eigvalsh(A0), rtol=0,
                                   atol=1e-13 * scale)
        np.testing.assert_allclose(V.T @ V, np.eye(7), rtol=0, atol=1e-13)
        np.testing.assert_allclose((V * ev) @ V.T, A0, rtol=0, atol=1e-13 * scale)


def test_psd_project_jacobi_is_the_lapack_projection_to_rounding():
    rng = np.random.default_rng(1)
    for _ in range(20):
        theta = rng.normal(size=critic.NFEAT) * 10.0 ** rng.uniform(0, 5)
        a, b = theta.copy(), theta.copy()
        critic.psd_project(a, 1e3)
        critic.psd_project_jacobi(b, 1e3)
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-11 * max(1e3, np.abs(a).max()))


def test_modify_spectrum_is_v_abs_lambda_vt_with_a_floor():
    rng = np.random.default_rng(2)
    spectrum = np.array([-3.0, -1e-9, 0.0, 2.0, 5e7, 1e-11, 4.0, -7e2, 1.0, 1e3])
    A = _random_symmetric(rng, 10, spectrum)
    ev, V = np.linalg.eigh(A)
    floor = spectral.MODIFIED_FLOOR * np.abs(ev).max()
    ref = (V * np.maximum(np.abs(ev), floor)) @ V.T
    out = A.copy()
    lowest = spectral.modify_spectrum(out, np.empty((10, 10)))
    assert lowest == ev[0]
    np.testing.assert_allclose(out, ref, rtol=0, atol=1e-14 * 5e7)
    np.linalg.cholesky(out)  # positive-definite as computed


@pytest.fixture(scope="module")
def near_goal():
    """RQL's and SQL's learned critic weights after 40 s of run 0 and its states, from one
    closed loop each (RQL's robot is then near the goal)."""
    out = {}
    for name in ("rql", "sql"):
        cfg = load_config([f"agent={name}", "experiment.t_final=40", "log.interval=0"])
        x0 = from_config(cfg).start_state(start_angle(cfg.experiment.seed, 0))
        agent = Agent(cfg)
        res = agent.system.engine.loop.episode(x0, *agent.settings(cfg))
        # the log: t, the state, the action, ρ, cost so far (every step logged)
        out[name] = np.array(res.weights), np.array(res.log[:res.n_rows, 1:6])
    return out


def _scipy_best(agent, x, starts):
    """The lowest J that L-BFGS-B (tight tolerances, the analytic gradient) finds over the box
    from each of `starts` (scaled plans)."""
    c, r = agent.center, agent.radius

    def fun(w):
        U = c + r * w.reshape(-1, agent.nu)
        return agent.objective(x, U), (agent.gradient(x, U) * r).ravel()

    best = np.inf
    for w0 in starts:
        res = minimize(fun, w0.ravel(), jac=True, method="L-BFGS-B",
                       bounds=[(-1.0, 1.0)] * w0.size,
                       options={"ftol": 1e-15, "gtol": 1e-12, "maxiter": 5000})
        best = min(best, float(res.fun))
    return best


@pytest.mark.parametrize("name", ["rql", "sql"])
def test_modified_hessian_plans_are_optimal(near_goal, name):
    """RQL near the goal: the exact Hessian is indefinite on the free set (the exact model's
    QP fails); the modified solver's plans are as good as scipy's best, and take fewer
    iterations than the Gauss–Newton fallback's. SQL (run 0 is still 1.9 m away at 40 s,
    its exact Hessian rarely indefinite): as good as scipy's best."""
    theta, states = near_goal[name]
    if name == "rql":
        assert np.hypot(states[-1, 0], states[-1, 1]) < 0.5  # near the goal
    iters = {}
    failed_qps = 0
    for hessian in ("fallback", "modified"):
        agent = Agent(load_config([f"agent={name}", f"agent.hessian={hessian}"]))
        agent.weights = theta
        iters[hessian] = []
        for x in states[-50::5]:
            U = agent.plan(x)
            s = agent.last_solve
            iters[hessian].append(s["iterations"])
            if hessian == "fallback":
                continue
            failed_qps += s["qp_failed"]
            J = s["objective"]
            w = (U - agent.center) / agent.radius
            ref = _scipy_best(agent, x, [w, np.zeros_like(w)])
            assert J <= ref + 1e-8 * (1.0 + abs(ref)), (J, ref)
    if name == "rql":
        assert failed_qps > 0  # the indefinite case was met
        assert np.mean(iters["modified"]) < np.mean(iters["fallback"]), iters


def test_speed_choices_at_their_default_keep_the_config_hash():
    base = load_config(["agent=rql"])
    assert base.agent.hessian == "fallback" and base.agent.critic.eigen == "lapack"
    h = config_hash(base)
    assert h == "bee20a4e2f"  # the hash of this config before the choices existed (c667d6b)
    assert config_hash(load_config(["agent=rql", "agent.hessian=modified"])) != h
    assert config_hash(load_config(["agent=rql", "agent.critic.eigen=jacobi"])) != h
    assert actor.HESSIAN_FALLBACK == 0 and critic.EIGEN_LAPACK == 0
