"""CALF, the critic as a Lyapunov function (regelum-control's `CALFScenario` and `CriticCALF`,
docs/agents.md, "CALF"): the agent's own state in the closed loop, the certified critic solve
and the nominal policy it falls back on.

The agent's state (`CalfWork`): the last accepted critic weights ϑ† (the critic's own
`CriticWork.theta`, which CALF never changes otherwise), the last-good state x† and
V̂† = V̂_ϑ†(x†). At sample k the critic solves its TD least squares (`critic.critic_solve`, the
same statistics, discount 1 as regelum's `CriticCALF` has it) under the certificate

    lb · Σ_{j=k−M+1..k−1} ‖x_j‖² + ε  ≤  V̂_ϑ(x_k)  ≤  V̂†  − δ ν − ε,     w_min ≤ ϑ ≤ w_max

(ε = 1e-8, M = agent.critic.buffer_size, δ the sampling time). Both constraints are linear in
ϑ and act on one scalar s = φ(x_k)·ϑ, so the problem is the box least squares plus one
two-sided constraint on s (`certified_solve`: a scalar multiplier μ found by bracketing and
the Illinois rule, each trial one `critic_solve`). A feasible solution is accepted: ϑ† := ϑ̃,
x† := x_k, V̂† := s, and the actor (RPV with ϑ̃) acts. Otherwise (no full window of M
transitions yet, ‖x_k‖ at or below the norm threshold, or the certificate infeasible) the
nominal policy π₀(x_k) of the system is applied (`nominal_action`) and ϑ stays ϑ†.
"""

import math
from collections import namedtuple

import numpy as np
from numba import njit

from .critic import critic_solve, critic_update, features_masked
from .model import NU, NX
from .system import nominal_policy

# The certificate's settings (`ActorSettings.calf`): on (bool: the agent is CALF), the decay
# rate ν [1/s] (the certified decrease per sample is δν), the lower-bound factor lb, the
# norm threshold (at or below it π₀ acts), the margin ε of both constraints.
CalfSettings = namedtuple("CalfSettings", [
    "on", "decay", "lower_bound", "norm_threshold", "margin"])
CALF_OFF = CalfSettings(False, 0.0, 0.0, 0.0, 1e-8)
# the critic period that makes `critic_update` keep its sums without solving (CALF solves
# its own problem at every sample)
PERIOD_SUMS_ONLY = 2 ** 62

# The agent's state over a run: x† (x_good), V̂† (v_good[0]), the ring of ‖x_j‖² (sq, row
# j % len, as the critic's buffer), φ(x_k) (phi), scratch for the shifted statistics (d_mu)
# and the trial weights (trial), the counts (CALF_*), and the weights accepted at each sample
# (history: row k, NaN where π₀ acted; no rows unless the agent is CALF).
CalfWork = namedtuple("CalfWork", ["x_good", "v_good", "sq", "phi", "d_mu", "trial",
                                   "counts", "history"])
CALF_ACCEPTED, CALF_FALLBACKS, CALF_INFEASIBLE, CALF_TRIALS = range(4)
MAX_TRIALS = 200  # critic solves per certified solve, at most


@njit(cache=True)
def calf_work(calf, critic, x0, theta, max_samples):
    """The `CalfWork` at the start of a run from x0 with the critic weights theta: x† = x0,
    V̂† = V̂_theta(x0) (regelum: the first observation is the first last-good one); the history
    has max_samples rows if calf.on."""
    nf = theta.shape[0]
    phi = np.empty(nf)
    u0 = np.zeros(NU)
    features_masked(x0, u0, critic.features, phi)
    v = 0.0
    for i in range(nf):
        v += phi[i] * theta[i]
    history = np.full((max_samples if calf.on else 0, nf), np.nan)
    return CalfWork(x0.copy(), np.array([v]), np.zeros(critic.buffer_size + 2), phi,
                    np.empty(nf), np.empty(nf), np.zeros(4, dtype=np.int64), history)


@njit(cache=True, inline="always")
def _dot(a, b):
    acc = 0.0
    for i in range(a.shape[0]):
        acc += a[i] * b[i]
    return acc


@njit(cache=True)
def _solve_at(mu, H, C, d, theta_prev, gamma, ridge, wmin, wmax, phi, d_mu, out):
    """The box least squares with μ s added to its cost (d − μφ in place of d): returns
    (solved, s = φ·ϑ(μ))."""
    for i in range(d.shape[0]):
        d_mu[i] = d[i] - mu * phi[i]
    ok = critic_solve(H, C, d_mu, theta_prev, gamma, ridge, wmin, wmax, out)
    return ok, _dot(phi, out)


@njit(cache=True)
def certified_solve(H, C, d, theta_prev, gamma, ridge, wmin, wmax, phi, s_lo, s_hi, d_mu,
                    out):
    """The critic's TD least squares (`critic.critic_solve`: statistics H, C, d, previous
    weights theta_prev) under s_lo ≤ φ·ϑ ≤ s_hi. By the Lagrangian, the solution is the box
    least squares with μ φ·ϑ added to the cost, for the μ at which the constraint is met
    (μ = 0 if the unconstrained solution meets it; μ > 0 with s = s_hi above it; μ < 0 with
    s = s_lo below it): s(μ) is continuous and non-increasing (a strictly convex QP over a
    box, perturbed linearly), so μ is bracketed by doubling and found by the Illinois rule,
    ending on the feasible side (|s − bound| ≤ 1e-12 (1 + |bound|), or the bracket at
    rounding). Returns (feasible, critic solves); out holds the solution (or garbage when
    infeasible)."""
    if not s_lo <= s_hi:
        return False, 0
    ok, s0 = _solve_at(0.0, H, C, d, theta_prev, gamma, ridge, wmin, wmax, phi, d_mu, out)
    if not ok:
        return False, 1
    if s_lo <= s0 <= s_hi:
        return True, 1
    above = s0 > s_hi
    target = s_hi if above else s_lo
    sign = 1.0 if above else -1.0  # μ's sign
    trace = 0.0
    for i in range(H.shape[0]):
        trace += H[i, i]
    pp = _dot(phi, phi)
    if pp == 0.0:
        return False, 1
    # the unconstrained QP needs μ = (s0 − target) / φᵀH⁻¹φ <= |s0 − target| trace(H) / |φ|²
    step = abs(s0 - target) * max(trace, 1e-300) / pp
    lo_mu, f_lo = 0.0, s0 - target  # the infeasible end (f has the sign of s0 − target)
    hi_mu, f_hi, gap = step, 0.0, 0.0  # the feasible end, once bracketed
    bracketed = False
    tol = 1e-12 * (1.0 + abs(target))
    side = 0  # the end the last trial replaced (Illinois: halve the other's f if repeated)
    n = 1
    while n < MAX_TRIALS:
        if not bracketed:
            mid = hi_mu  # doubling until s(μ) crosses the bound
        else:
            if abs(gap) <= tol:
                break
            mid = (lo_mu * f_hi - hi_mu * f_lo) / (f_hi - f_lo)
            if not lo_mu < mid < hi_mu:
                mid = 0.5 * (lo_mu + hi_mu)
            if mid == lo_mu or mid == hi_mu:
                break
        ok, s = _solve_at(sign * mid, H, C, d, theta_prev, gamma, ridge, wmin, wmax, phi,
                          d_mu, out)
        n += 1
        if not ok:
            return False, n
        f = s - target
        if f * sign <= 0.0:  # feasible
            if side == 1:
                f_lo *= 0.5
            side = 1 if bracketed else 0
            hi_mu, f_hi, gap = mid, f, f
            bracketed = True
        elif not bracketed:
            if n >= MAX_TRIALS // 2:
                return False, n  # not reachable within the box
            lo_mu, f_lo = mid, f
            hi_mu = 2.0 * mid
        else:
            if side == -1:
                f_hi *= 0.5
            side = -1
            lo_mu, f_lo = mid, f
    if not bracketed:
        return False, n
    # out holds the last trial: make it the feasible end's
    ok, s = _solve_at(sign * hi_mu, H, C, d, theta_prev, gamma, ridge, wmin, wmax, phi, d_mu,
                      out)
    return ok and s_lo <= s <= s_hi, n + 1


@njit(cache=True)
def calf_sample(k, x, dt, critic, cw, calf, work):
    """CALF's critic at sample k at the state x it sees (critic `CriticSettings` with period
    PERIOD_SUMS_ONLY, its run state cw, certificate `CalfSettings`, agent state `CalfWork`):
    slide the TD statistics over the transitions up to x_{k−1} (`critic_update`, discount 1),
    then, with a full window of M = buffer_size transitions (k > M) and ‖x‖ above the norm
    threshold, solve the certified critic problem; accepted: cw.theta := ϑ̃, x† := x,
    V̂† := V̂_ϑ̃(x). Returns whether the sample is certified (the actor acts) or not (π₀ acts,
    the weights stay ϑ†)."""
    nb = work.sq.shape[0]
    sq = 0.0
    for i in range(NX):
        sq += x[i] * x[i]
    work.sq[k % nb] = sq
    critic_update(k, critic, cw, 1.0)
    M = critic.buffer_size
    if k <= M or math.sqrt(sq) <= calf.norm_threshold:
        work.counts[CALF_FALLBACKS] += 1
        return False
    u0 = np.zeros(NU)
    features_masked(x, u0, critic.features, work.phi)
    S = 0.0
    for j in range(k - M + 1, k):
        S += work.sq[j % nb]
    s_lo = calf.lower_bound * S + calf.margin
    s_hi = work.v_good[0] - dt * calf.decay - calf.margin
    ok, n = certified_solve(cw.H, cw.C, cw.d, cw.theta, 1.0, critic.ridge, critic.weight_min,
                            critic.weight_max, work.phi, s_lo, s_hi, work.d_mu, work.trial)
    work.counts[CALF_TRIALS] += n
    if not ok:
        work.counts[CALF_FALLBACKS] += 1
        work.counts[CALF_INFEASIBLE] += 1
        return False
    cw.theta[:] = work.trial
    if k < work.history.shape[0]:
        work.history[k, :] = work.trial
    work.x_good[:] = x
    work.v_good[0] = _dot(work.phi, work.trial)
    work.counts[CALF_ACCEPTED] += 1
    return True


@njit(cache=True)
def nominal_action(x, p, center, radius, u, plan):
    """The system's nominal policy π₀(x) (`nominal_policy(x, p, out)`) clipped to the action
    box, into u; every row of the plan (scaled actions) set to it, so that the actor's next
    solve starts from π₀'s action."""
    nominal_policy(x, p, u)
    for a in range(NU):
        lo = center[a] - radius[a]
        hi = center[a] + radius[a]
        u[a] = min(hi, max(lo, u[a]))
        w = (u[a] - center[a]) / radius[a]
        for i in range(plan.shape[0]):
            plan[i, a] = w
