"""The critic's reproduction switches (README, "Reproduction choices"): which transitions the
TD cost sees (`agent.critic.data`, `agent.critic.pair`) and the SLSQP optimizer of rcognita
(`agent.critic.optimizer=slsqp`). The default critic (latest transitions of applied pairs,
exact least squares) runs on sliding sums in `critic.critic_update`; every other combination
rebuilds its rows from the history of pushed pairs here, at every update.

History: the pairs pushed so far, q_0 … q_{n-1} (features φ and stage costs ρ), in a ring of
`len(hphi)` rows (q_i in row i % len). A transition is (q_{j-1} → q_j).
- data=latest: the transitions j = max(1, n - M) … n - 1 (at most M = buffer_size).
- data=oldest (rcognita): a buffer of B = buffer_rows rows that starts as zeros and to which
  each push appends at the end (dropping the first row); the TD cost reads its first M rows,
  rows r - 1 → r for r = 1 … M - 1, i.e. the pairs pushed B … B - M + 1 samples ago. Rows not
  yet written are zeros: a transition between zero rows has φ = 0 and ρ = 0 and adds a
  constant to the cost; so until B - M + 2 pairs are pushed the cost does not depend on ϑ.
"""

import numpy as np
from numba import njit, objmode

from .critic import NFEAT, critic_fit, psd_project_masked

DATA_LATEST, DATA_OLDEST = 0, 1
PAIR_APPLIED, PAIR_PREVIOUS_ACTION = 0, 1
OPT_LSQ, OPT_SLSQP, OPT_SLSQP_COMPILED = 0, 1, 2  # SLSQP: scipy's | `slsqp`'s
SLSQP_EPS = float(np.sqrt(np.finfo(np.float64).eps))  # scipy SLSQP's default finite-difference step


@njit(cache=True)
def history_rows(hphi, hrho, n, data, buffer_size, buffer_rows, Phi_prev, Phi_next, rho_prev):
    """The TD rows of the current update into Phi_prev, Phi_next (rows φ(q_{j-1}), φ(q_j))
    and rho_prev (ρ(q_{j-1})), from the history of n pushed pairs; returns the number of rows
    with data (transitions between zero rows are left out: they do not depend on ϑ). The
    output arrays need buffer_size rows."""
    nh = hphi.shape[0]
    m = 0
    if data == DATA_LATEST:
        for j in range(max(1, n - buffer_size), n):
            Phi_prev[m, :] = hphi[(j - 1) % nh]
            Phi_next[m, :] = hphi[j % nh]
            rho_prev[m] = hrho[(j - 1) % nh]
            m += 1
        return m
    base = n - buffer_rows  # buffer row r holds q_{base + r}, or zeros if base + r < 0
    for r in range(1, buffer_size):
        ip = base + r - 1
        inx = base + r
        if inx < 0:
            continue  # both rows zero
        if ip < 0:
            Phi_prev[m, :] = 0.0
            rho_prev[m] = 0.0
        else:
            Phi_prev[m, :] = hphi[ip % nh]
            rho_prev[m] = hrho[ip % nh]
        Phi_next[m, :] = hphi[inx % nh]
        m += 1
    return m


@njit(cache=True, inline="always")
def sliding_sums(critic):
    """Whether the critic of `CriticSettings` is the default one (exact least squares over the
    latest transitions of applied pairs), which runs on sliding sums (`critic.critic_update`);
    every other combination of the switches refits from the history (`critic_refit`)."""
    return (critic.optimizer == OPT_LSQ and critic.data == DATA_LATEST
            and critic.pair == PAIR_APPLIED)


@njit(cache=True)
def td_cost(theta, Phi_prev, Phi_next, rho_prev, theta_prev, gamma, G):
    """rcognita's critic cost, J_c(ϑ) = ½ Σ_j e_j², e_j = ϑ·φ_{j-1} − γ ϑ⁻·φ_j − ρ_{j-1}, over
    the given rows (no ridge); if G has NFEAT entries it receives ∇J_c = Σ_j e_j φ_{j-1}."""
    want = G.shape[0] == NFEAT
    if want:
        G[:] = 0.0
    J = 0.0
    for r in range(Phi_prev.shape[0]):
        a = 0.0
        b = 0.0
        for i in range(NFEAT):
            a += theta[i] * Phi_prev[r, i]
            b += theta_prev[i] * Phi_next[r, i]
        e = a - gamma * b - rho_prev[r]
        J += 0.5 * e * e
        if want:
            for i in range(NFEAT):
                G[i] += e * Phi_prev[r, i]
    return J


@njit(cache=True, inline="always")
def fd_step(x, dx, lo, hi):
    """The forward-difference step scipy's SLSQP takes for variable x (its `approx_derivative`,
    2-point, absolute step dx, within the bounds [lo, hi]): dx, or -dx when x + dx leaves the box
    and -dx fits, else the distance to the farther bound; dx relative to max(1, |x|) if x + dx
    rounds to x. Returns the step actually taken, (x + dx) - x."""
    if (x + dx) - x == 0.0:
        dx = 1.4901161193847656e-08 * (1.0 if x >= 0.0 else -1.0) * max(1.0, abs(x))
    xt = x + dx
    if xt < lo or xt > hi:
        lower = x - lo
        upper = hi - x
        if abs(dx) <= max(lower, upper):
            dx = -dx
        elif upper >= lower:
            dx = upper
        else:
            dx = -lower
    return dx


@njit(cache=True)
def td_cost_fd(theta, Phi_prev, Phi_next, rho_prev, theta_prev, gamma, lo, hi, eps, G):
    """∇J_c by the forward differences scipy's SLSQP computes when it is given no gradient
    (absolute step eps, one-sided within the box [lo, hi]), in one compiled call: the same
    numbers as scipy's, without its per-evaluation overhead."""
    nog = G[:0]
    f0 = td_cost(theta, Phi_prev, Phi_next, rho_prev, theta_prev, gamma, nog)
    x1 = theta.copy()
    for i in range(theta.shape[0]):
        x1[i] = theta[i] + fd_step(theta[i], eps, lo, hi)
        dx = x1[i] - theta[i]
        G[i] = (td_cost(x1, Phi_prev, Phi_next, rho_prev, theta_prev, gamma, nog) - f0) / dx
        x1[i] = theta[i]


def critic_slsqp(Phi_prev, Phi_next, rho_prev, theta_prev, theta_start, gamma, wmin, wmax,
                 tol, max_iter, numerical, out):
    """scipy SLSQP on `td_cost` from theta_start within the box [wmin, wmax] (kept feasible),
    minimize's tol and maxiter, scipy's finite differences if `numerical` else the analytic
    gradient: rcognita's critic optimizer. Its result is written to out whatever its status
    (as rcognita uses it); returns scipy's status (0: converged)."""
    from scipy.optimize import Bounds, minimize

    P0 = np.ascontiguousarray(Phi_prev)
    P1 = np.ascontiguousarray(Phi_next)
    r0 = np.ascontiguousarray(rho_prev)
    tp = np.ascontiguousarray(theta_prev)
    nog = np.empty(0)
    lo = np.full(NFEAT, wmin)
    hi = np.full(NFEAT, wmax)
    if numerical:
        # scipy's own finite differences (SLSQP's default eps), computed compiled
        Gn = np.empty(NFEAT)

        def fun(w):
            return td_cost(w, P0, P1, r0, tp, gamma, nog)

        def jac(w):
            td_cost_fd(np.ascontiguousarray(w, dtype=np.float64), P0, P1, r0, tp, gamma,
                       float(wmin), float(wmax), SLSQP_EPS, Gn)
            return Gn.copy()
    else:
        G = np.empty(NFEAT)

        def fun(w):
            J = td_cost(w, P0, P1, r0, tp, gamma, G)
            return J, G.copy()
        jac = True
    res = minimize(fun, np.array(theta_start, dtype=np.float64), jac=jac, method="SLSQP",
                   bounds=Bounds(lo, hi, keep_feasible=True), tol=tol,
                   options={"maxiter": int(max_iter)})
    out[:] = np.clip(res.x, wmin, wmax)
    return int(res.status)


@njit(cache=True)
def critic_refit(n, critic, cw, gamma):
    """One critic update from the history of n pushed pairs under the reproduction switches
    (settings `CriticSettings`, state `CriticWork`, discount gamma): the TD rows of
    `agent.critic.data`, then the exact least squares or rcognita's SLSQP, then
    (psd_projection) the spectrum clip. Returns (fitted, succeeded): fitted is False when no
    row has data (the weights stay, or restart from the initial ones under SLSQP's restart
    rule, which is what SLSQP returns on a constant cost)."""
    theta, theta_new = cw.theta, cw.theta_new
    m = history_rows(cw.hphi, cw.hrho, n, critic.data, critic.buffer_size, critic.buffer_rows,
                     cw.rows_prev, cw.rows_next, cw.rows_rho)
    if m == 0:
        if critic.optimizer != OPT_LSQ and critic.slsqp_restart_initial:
            theta[:] = cw.theta_init
        return False, True
    ok = True
    if critic.optimizer == OPT_LSQ:
        ok = critic_fit(cw.rows_prev[:m], cw.rows_next[:m], cw.rows_rho[:m], theta, gamma,
                        critic.ridge, critic.weight_min, critic.weight_max, theta_new)
    else:
        start = cw.theta_init if critic.slsqp_restart_initial else theta
        P0 = cw.rows_prev[:m]
        P1 = cw.rows_next[:m]
        r0 = cw.rows_rho[:m]
        wmin, wmax = critic.weight_min, critic.weight_max
        tol, maxit, numer = critic.slsqp_tol, critic.slsqp_max_iter, critic.slsqp_numerical
        if critic.optimizer == OPT_SLSQP_COMPILED:
            status = _slsqp.slsqp_critic(P0, P1, r0, theta, start, gamma, wmin, wmax, tol,
                                         maxit, numer, theta_new)
        else:
            with objmode(status="int64"):
                status = critic_slsqp(P0, P1, r0, theta, start, gamma, wmin, wmax, tol, maxit,
                                      numer, theta_new)
        ok = status == 0  # rcognita uses the result whatever the status
    if ok or critic.optimizer != OPT_LSQ:
        theta[:] = theta_new
        if critic.psd_projection:
            psd_project_masked(theta, critic.eigenvalue_max, critic.features, critic.eigen)
    return True, ok


# the compiled SLSQP (`slsqp`) imports this module's SLSQP_EPS, fd_step and td_cost, so it is
# imported here, after them, as a module (numba resolves `_slsqp.slsqp_critic` when
# critic_refit compiles)
from . import slsqp as _slsqp  # noqa: E402
