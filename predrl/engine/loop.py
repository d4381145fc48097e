"""The closed loop: one compiled run of the agent on the plant, its settings and its results as
named records (namedtuples, which numba passes in and builds in nopython mode)."""

from collections import namedtuple

import numpy as np
from numba import njit

from predrl.engine.actor import MPC, actor_step
from predrl.engine.critic import critic_matrix, critic_state, critic_update, features
from predrl.engine.model import (
    NU,
    NX,
    NZ,
    STATUS_DIVERGED,
    STATUS_OK,
    is_parked,
    plant_step,
    runaway,
)
from predrl.engine.objective import stage_cost, stage_weights

# The run's settings: control steps (int), log every log_every-th step (int), the goal test
# (park_radius [m], park_angle [rad]) and the runaway bound max_state_norm (floats).
RunSettings = namedtuple("RunSettings", [
    "n_steps", "log_every", "park_radius", "park_angle", "max_state_norm"])

# The solver and critic statistics of a run (ints).
EpisodeStats = namedtuple("EpisodeStats", [
    "solves", "iterations_sum", "iterations_max", "not_converged", "failed",
    "critic_updates", "critic_failed"])
# their positions in the loop's counter array
(STAT_SOLVES, STAT_ITERATIONS_SUM, STAT_ITERATIONS_MAX, STAT_NOT_CONVERGED, STAT_FAILED,
 STAT_CRITIC_UPDATES, STAT_CRITIC_FAILED) = range(7)

# What `episode` returns: the logged rows (n_rows × 10: t, x, y, α, v, ω, F, M, ρ, cost so
# far), n_rows, status (STATUS_OK, STATUS_DIVERGED), control steps done, total cost Σ ρ δ, the
# first parked step (-1 if none), parked at the last step, the stats (EpisodeStats), the final
# critic weights.
EpisodeResult = namedtuple("EpisodeResult", [
    "log", "n_rows", "status", "steps", "total_cost", "k_park", "parked_at_end", "stats",
    "weights"])
LOG_WIDTH = 10


@njit(cache=True)
def episode(x0, plant, actor, critic, run):
    """One closed-loop run of run.n_steps control steps from x0 (records: `PlantSettings`,
    `ActorSettings`, `CriticSettings`, `RunSettings`).

    Step k: observe x_k; update the critic (RQL, SQL) from the TD terms of the transitions
    seen so far (then, if psd_projection, clip the critic matrix's spectrum to
    [0, eigenvalue_max]); solve the actor (warm-started from the previous plan shifted by one
    step, or from init_action); apply u_k = u_{1|k} on [kδ, (k+1)δ) through the exact plant.
    Returns an `EpisodeResult`."""
    dt, mass, inertia = plant.dt, plant.mass, plant.inertia
    kind, solver, method = actor.kind, actor.solver, actor.method
    warm_start, init_action, lo, hi = actor.warm_start, actor.init_action, actor.lo, actor.hi
    R, gamma, max_iter, tol = actor.R, actor.gamma, actor.max_iter, actor.tol
    N, pred_step = actor.horizon, actor.pred_step
    buf_size, critic_period, ridge = critic.buffer_size, critic.period, critic.ridge
    wmin, wmax, initial_weight = critic.weight_min, critic.weight_max, critic.initial_weight
    psd, emax = critic.psd_projection, critic.eigenvalue_max
    n_steps, log_every, max_norm = run.n_steps, run.log_every, run.max_state_norm
    park_radius, park_angle = run.park_radius, run.park_angle
    center = np.empty(NU)
    radius = np.empty(NU)
    for a in range(NU):
        center[a] = 0.5 * (hi[a] + lo[a])
        radius[a] = 0.5 * (hi[a] - lo[a])
    w_init = np.empty(NU)
    for a in range(NU):
        w_init[a] = (init_action[a] - center[a]) / radius[a]
    max_rows = n_steps // log_every + 2
    log = np.empty((max_rows, LOG_WIDTH))
    n_rows = 0
    x = x0.copy()
    xn = np.empty(NX)
    u = np.empty(NU)
    plan = np.empty((N, NU))  # previous plan (scaled)
    for i in range(N):
        plan[i, :] = w_init
    P = np.empty((N, NZ, NZ))
    PQ = np.zeros((NZ, NZ))
    use_critic = kind != MPC
    bphi, brho, H, C, d, theta, theta_new = critic_state(buf_size, initial_weight)
    nb = bphi.shape[0]
    critic_matrix(theta, PQ)
    stage_weights(kind, R, PQ, gamma, P)
    stats = np.zeros(7, dtype=np.int64)  # indexed by STAT_*
    total = 0.0
    k_park = -1
    parked_now = False
    status = STATUS_OK
    steps = 0
    for k in range(n_steps):
        # --- critic
        if use_critic:
            updated, ok = critic_update(k, bphi, brho, H, C, d, buf_size, critic_period, theta,
                                        theta_new, gamma, ridge, wmin, wmax, psd, emax)
            if updated:
                stats[STAT_CRITIC_UPDATES] += 1
                if not ok:
                    stats[STAT_CRITIC_FAILED] += 1
                critic_matrix(theta, PQ)
                stage_weights(kind, R, PQ, gamma, P)
        # --- actor
        it, conv, failed, _ = actor_step(x, plan, P, pred_step, mass, inertia, method, center,
                                         radius, w_init, warm_start, solver, max_iter, tol)
        stats[STAT_SOLVES] += 1
        stats[STAT_ITERATIONS_SUM] += it
        stats[STAT_ITERATIONS_MAX] = max(stats[STAT_ITERATIONS_MAX], it)
        if not conv:
            stats[STAT_NOT_CONVERGED] += 1
        if failed:
            stats[STAT_FAILED] += 1
        for a in range(NU):
            u[a] = center[a] + radius[a] * plan[0, a]
        # --- bookkeeping for row k
        rho = stage_cost(x, u, R)
        total += rho * dt
        parked_now = is_parked(x, park_radius, park_angle)
        if parked_now and k_park < 0:
            k_park = k
        if use_critic:
            features(x, u, bphi[k % nb])
            brho[k % nb] = rho
        # --- plant
        plant_step(x, u, dt, mass, inertia, xn)
        steps = k + 1
        last = k == n_steps - 1
        bad = runaway(xn, max_norm)
        if k % log_every == 0 or last or bad:
            row = log[n_rows]
            row[0] = k * dt
            row[1:6] = x
            row[6:8] = u
            row[8] = rho
            row[9] = total
            n_rows += 1
        if bad:
            status = STATUS_DIVERGED
            break
        x[:] = xn
    named = EpisodeStats(stats[0], stats[1], stats[2], stats[3], stats[4], stats[5], stats[6])
    return EpisodeResult(log[:n_rows], n_rows, status, steps, total, k_park, parked_now, named,
                         theta)
