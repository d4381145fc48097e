"""The closed loop: one compiled run of the agent on the plant, its settings and its results as
named records (namedtuples, which numba passes in and builds in nopython mode).

Two clocks drive it (`plant.clock`). The exact clock (the paper's sample-and-hold setting)
samples at t_k = kδ and holds u_k on [kδ, (k+1)δ), over which the plant is integrated exactly
(`model.plant_step`) or by RK45 steps ending at (k+1)δ. rcognita's clock advances the plant one
integrator step at a time and samples whenever t − (time of the last sample) ≥ δ: its first
sample comes at the first grid time ≥ δ (the initial action is held until then) and rounding
makes the gaps δ or 1.5δ on a δ/2 grid. The control step itself, `_control_step` (critic,
actor, stage cost), is the same under both.
"""

import math
from collections import namedtuple

import numpy as np
from numba import njit

from .actor import (
    NTALLY,
    PREDICT_FROM_STALE,
    TALLY_HESSIANS,
    TALLY_OBJECTIVES,
    TALLY_QP_FAILED,
    TALLY_QP_ITERATIONS,
    TALLY_QPS,
    actor_step,
    actor_work,
)
from .calf import (
    CALF_ACCEPTED,
    CALF_FALLBACKS,
    CALF_INFEASIBLE,
    calf_sample,
    calf_work,
    nominal_action,
)
from .critic import critic_matrix, critic_update, critic_work, features_masked
from .critic_variants import (
    PAIR_APPLIED,
    PAIR_PREVIOUS_ACTION,
    critic_refit,
    sliding_sums,
)
from .model import (
    CLOCK_EXACT,
    COST_INTEGRATOR,
    NU,
    NX,
    NZ,
    PLANT_EXACT,
    STATUS_DIVERGED,
    STATUS_NOT_FINITE,
    STATUS_OK,
    dynamics,
    goal,
    plant_step,
    runaway,
)
from .objective import stage_cost, stage_weights
from .rk45 import rk45_step

# The run's settings: control steps of the exact clock (int) and the run's length t_final [s]
# (float, rcognita's clock), log every log_every-th sample (int), the goal test's
# parameters (float array, the system's `goal_params`) and the runaway bound max_state_norm.
RunSettings = namedtuple("RunSettings", [
    "n_steps", "t_final", "log_every", "goal", "max_state_norm"])

# What separates the agent's world from the plant (docs/beyond-the-paper.md): the predictor's
# model parameters (float array in the system's order; the plant keeps `PlantSettings.params`),
# the measurement noise added to the state the agent sees at sample k (row k of a K × NX array)
# and the actuator disturbance added to the action the plant receives over sample k's interval
# (row k of a K × NU array). K = 0 switches either off; otherwise K covers every sample of the
# run. The stage cost, the goal test and the log use the plant's state and the commanded action.
Uncertainty = namedtuple("Uncertainty", ["model_params", "noise", "disturbance"])

# The solver and critic statistics of a run (ints), and the actor's work over the run
# (`actor.TALLY_*`: objective evaluations, Hessian builds, box QPs, their active-set
# iterations, failed QPs; SLSQP's own evaluations are not counted), and the CALF agent's
# samples (`engine.calf`): certified (the actor acted) and fallbacks (π₀ acted); 0 for the
# other agents.
EpisodeStats = namedtuple("EpisodeStats", [
    "solves", "iterations_sum", "iterations_max", "not_converged", "failed",
    "critic_updates", "critic_failed", "integrator_steps", "objectives", "hessians", "qps",
    "qp_iterations", "qp_failed", "certified", "fallbacks"])
# their positions in the loop's counter array
(STAT_SOLVES, STAT_ITERATIONS_SUM, STAT_ITERATIONS_MAX, STAT_NOT_CONVERGED, STAT_FAILED,
 STAT_CRITIC_UPDATES, STAT_CRITIC_FAILED, STAT_INTEGRATOR_STEPS) = range(8)

# What `episode` returns: the logged rows (n_rows × LOG_WIDTH: t, the state, the action, ρ, cost so
# far), n_rows, status (STATUS_OK, STATUS_DIVERGED), control steps done (samples), the total
# cost (the sum `plant.cost` selects), the cost integral ∫ρ dt (left rule on the plant's grid:
# ρ(x, u) at the start of each integrator step, or sample-and-hold interval, times its
# length), both sums (cost_control: Σ_k ρ(x_k, u_k) δ per sample; cost_integrator: ρ δ after
# every integrator step, rcognita's), the first sample at the goal (-1 if none)
# and its time [s] (-1 if none), at the goal at the last sample, the time at the end [s], the
# stats (EpisodeStats), the final critic weights, and (CALF) the critic weights accepted at
# each sample (rows, NaN where the nominal policy acted; no rows for the other agents).
EpisodeResult = namedtuple("EpisodeResult", [
    "log", "n_rows", "status", "steps", "total_cost", "cost_integral", "cost_control",
    "cost_integrator", "k_park", "t_park", "parked_at_end", "t_end", "stats", "weights",
    "certified_weights"])
LOG_WIDTH = NZ + 3



@njit(cache=True)
def episode(x0, plant, actor, critic, run, world):
    """One closed-loop run from x0 (records: `PlantSettings`, `ActorSettings`,
    `CriticSettings`, `RunSettings`, `Uncertainty`).

    Sample k: observe x_k; update the critic (RQL, SQL) from the TD terms of the transitions
    seen so far (then, if psd_projection, clip the critic matrix's spectrum to
    [0, eigenvalue_max]); solve the actor (warm-started from the previous plan shifted by one
    step, or from init_action); apply u_k = u_{1|k} until the next sample through the plant.
    With measurement noise (`Uncertainty`) the critic and the actor see x_k + noise_k; with a
    disturbance the plant runs under u_k + disturbance_k; the actor predicts with the model
    parameters of `world`. Returns an `EpisodeResult`.

    One function (over 80 lines) for speed: split into named steps (one sample, one advance
    per clock, one logged row: inlined functions taking the loop's state and settings as
    records) it ran 8.3 µs per control step against 5.9 whole for MPC, 42.9 against 39.2 for
    RQL, 32.0 against 29.2 for SQL (ENDI, N = 5, 20 s; CPU time, best of 7): binding a record
    of arrays to an inlined function's parameter counts a reference to each of its arrays, at
    every call in the loop."""
    dt, params = plant.dt, plant.params
    model_params = world.model_params
    observe = world.noise.shape[0] > 0
    disturb = world.disturbance.shape[0] > 0
    stages, init_action, R, gamma = actor.stages, actor.init_action, actor.R, actor.gamma
    mask = critic.features
    N = actor.horizon
    stale = actor.predictor_start == PREDICT_FROM_STALE
    critic_period = critic.period
    n_steps, log_every, max_norm = run.n_steps, run.log_every, run.max_state_norm
    goal_params = run.goal
    exact_clock = plant.clock == CLOCK_EXACT
    exact_plant = plant.integrator == PLANT_EXACT
    cost_per_substep = plant.cost == COST_INTEGRATOR
    aw = actor_work(actor, model_params)
    center, radius, w_init, P = aw.center, aw.radius, aw.w_init, aw.P
    max_samples = n_steps if exact_clock else int(run.t_final / dt) + 2
    max_rows = max_samples // log_every + 3
    log = np.empty((max_rows, LOG_WIDTH))
    n_rows = 0
    x = x0.copy()
    xn = np.empty(NX)
    x_stale = x0.copy()  # the plant state one integrator step before the current one
    u = init_action.copy()  # the held action (the initial one until the first sample)
    if not exact_clock:
        # rcognita's plant holds a zero action over its first integrator step, before the
        # controller first answers (with its initial action, until its first sample)
        u[:] = 0.0
    # the action the plant receives: the held one, plus the disturbance from the first sample
    ua = u.copy() if disturb else u
    # the state the agent sees (and the stale one), noisy or the plant's own
    x_obs = np.empty(NX)
    xp_obs = np.empty(NX)
    plan = np.empty((N, NU))  # previous plan (scaled)
    for i in range(N):
        plan[i, :] = w_init
    PQ = np.zeros((NZ, NZ))
    has_critic_term = False
    for i in range(N):
        has_critic_term = has_critic_term or stages[i, 1] != 0.0
    use_critic = has_critic_term and critic.learning
    # the default critic slides its sums over the latest applied transitions; every other
    # combination of the switches refits from the history of pushed pairs
    fast_critic = sliding_sums(critic)
    cw = critic_work(critic)
    bphi, brho, hphi, hrho, theta = cw.bphi, cw.brho, cw.hphi, cw.hrho, cw.theta
    nb = bphi.shape[0]
    nh = hphi.shape[0]
    n_pushed = 0
    calf = actor.calf
    calf_on = calf.on
    cst = calf_work(calf, critic, x0, theta, max_samples)  # CALF's state (x†, V̂†; ϑ† is theta)
    critic_matrix(theta, PQ)
    stage_weights(stages, R, PQ, P)
    stats = np.zeros(8, dtype=np.int64)  # indexed by STAT_*
    tally = np.zeros(NTALLY, dtype=np.int64)  # indexed by actor.TALLY_*
    cost_ctl = 0.0  # Σ_k ρ(x_k, u_k) δ
    cost_int = 0.0  # ρ δ after every integrator step
    integral = 0.0
    k_park = -1
    t_park = -1.0
    parked_now = False
    status = STATUS_OK
    steps = 0
    # the integrator's state (RK45, and the grid of rcognita's clock)
    t = 0.0
    clock = 0.0
    h_int = plant.first_step
    max_step = plant.max_step
    f = np.empty(NX)
    fn = np.empty(NX)
    Kst = np.empty((7, NX))
    dynamics(x, ua, params, f)
    last_row = np.zeros(LOG_WIDTH)  # the last sample's row (rcognita's clock)
    logged_last = False
    k = 0
    while True:
        if exact_clock:
            if k >= n_steps:
                break
        else:
            # rcognita's clock: advance the plant one integrator step under the held u, then
            # sample if t - clock >= δ (no sample at t = 0)
            if t >= run.t_final:
                break
            if exact_plant:
                hs = min(h_int, max_step, run.t_final - t)
                plant_step(x, ua, hs, params, xn)
                t_new = t + hs
                h_int = min(10.0 * h_int, max_step)
                okstep = True
            else:
                t_new, h_int, okstep = rk45_step(t, x, f, h_int, ua, params, max_step,
                                                 plant.rtol, plant.atol, run.t_final, Kst, xn,
                                                 fn)
                f[:] = fn
            stats[STAT_INTEGRATOR_STEPS] += 1
            integral += stage_cost(x, u, R) * (t_new - t)
            x_stale[:] = x
            x[:] = xn
            if t == 0.0:
                u[:] = init_action
                if disturb:
                    ua[:] = init_action
            t = t_new
            if not okstep or runaway(x, max_norm):
                status = STATUS_DIVERGED
                break
            if not t - clock >= dt:
                cost_int += stage_cost(x, u, R) * dt
                continue
            clock = t
        # ------------------------------------------------------------ sample k at state x
        # what the agent sees: xo (xpo, the stale state, for the prediction)
        xo = x
        xpo = x_stale if stale else x
        if observe:
            for i in range(NX):
                x_obs[i] = x[i] + world.noise[k, i]
                xp_obs[i] = xpo[i] + world.noise[k, i]
            xo = x_obs
            xpo = xp_obs
        # --- critic (CALF: certified, or not and π₀ acts below)
        certified = False
        if calf_on:
            certified = calf_sample(k, xo, dt, critic, cw, calf, cst)
            if certified:
                critic_matrix(theta, PQ)
                stage_weights(stages, R, PQ, P)
        elif use_critic:
            if fast_critic:
                updated, ok = critic_update(k, critic, cw, gamma)
            else:
                if critic.pair == PAIR_PREVIOUS_ACTION:
                    features_masked(xo, u, mask, hphi[n_pushed % nh])
                    hrho[n_pushed % nh] = stage_cost(xo, u, R)
                    n_pushed += 1
                updated = False
                ok = True
                if k % critic_period == 0:
                    updated, ok = critic_refit(n_pushed, critic, cw, gamma)
            if updated:
                stats[STAT_CRITIC_UPDATES] += 1
                if not ok:
                    stats[STAT_CRITIC_FAILED] += 1
            if updated or not fast_critic:
                critic_matrix(theta, PQ)
                stage_weights(stages, R, PQ, P)
        # --- actor
        if calf_on and not certified:
            nominal_action(xo, model_params, center, radius, u, plan)
        else:
            it, conv, failed, J = actor_step(xo, xpo, plan, actor, aw, tally)
            stats[STAT_SOLVES] += 1
            stats[STAT_ITERATIONS_SUM] += it
            stats[STAT_ITERATIONS_MAX] = max(stats[STAT_ITERATIONS_MAX], it)
            if not conv:
                stats[STAT_NOT_CONVERGED] += 1
            if failed:
                stats[STAT_FAILED] += 1
            if not math.isfinite(J) and not runaway(xo, max_norm):
                # the actor's objective is not finite even at the shifted previous plan, at a
                # state that is: stop before applying anything (the run is reported as failed,
                # naming the sample); a state gone non-finite diverges below, as it always did
                status = STATUS_NOT_FINITE
                break
            for a in range(NU):
                u[a] = center[a] + radius[a] * plan[0, a]
        if disturb:
            for a in range(NU):
                ua[a] = u[a] + world.disturbance[k, a]
        # --- bookkeeping for sample k
        rho = stage_cost(x, u, R)
        # the stage cost the critic learns from: at the state it saw
        rho_seen = stage_cost(xo, u, R) if observe else rho
        cost_ctl += rho * dt
        parked_now = goal(x, goal_params)
        if parked_now and k_park < 0:
            k_park = k
            t_park = k * dt if exact_clock else t
        if use_critic:
            if fast_critic:
                features_masked(xo, u, mask, bphi[k % nb])
                brho[k % nb] = rho_seen
            elif critic.pair == PAIR_APPLIED:
                features_masked(xo, u, mask, hphi[n_pushed % nh])
                hrho[n_pushed % nh] = rho_seen
                n_pushed += 1
        steps = k + 1
        t_sample = k * dt if exact_clock else t
        if not exact_clock:
            cost_int += rho * dt
            last_row[0] = t_sample
            last_row[1:1 + NX] = x
            last_row[1 + NX:1 + NZ] = u
            last_row[1 + NZ] = rho
            last_row[2 + NZ] = cost_int if cost_per_substep else cost_ctl
            logged_last = k % log_every == 0
            if logged_last:
                log[n_rows, :] = last_row
                n_rows += 1
            k += 1
            continue
        # --- plant over [kδ, (k+1)δ) under the exact clock
        if exact_plant:
            if stale:
                x_stale[:] = x
            plant_step(x, ua, dt, params, xn)
            integral += rho * dt
            stats[STAT_INTEGRATOR_STEPS] += 1
            cost_int += stage_cost(xn, u, R) * dt
        else:
            t_bound = (k + 1) * dt
            xn[:] = x
            ts = k * dt
            okstep = True
            while ts < t_bound:
                x_stale[:] = xn
                t_new, h_int, okstep = rk45_step(ts, x_stale, f, h_int, ua, params,
                                                 max_step, plant.rtol, plant.atol, t_bound,
                                                 Kst, xn, fn)
                f[:] = fn
                stats[STAT_INTEGRATOR_STEPS] += 1
                integral += stage_cost(x_stale, u, R) * (t_new - ts)
                ts = t_new
                cost_int += stage_cost(xn, u, R) * dt
                if not okstep:
                    break
            if not okstep:
                status = STATUS_DIVERGED
        last = k == n_steps - 1
        bad = runaway(xn, max_norm) or status == STATUS_DIVERGED
        if k % log_every == 0 or last or bad:
            row = log[n_rows]
            row[0] = t_sample
            row[1:1 + NX] = x
            row[1 + NX:1 + NZ] = u
            row[1 + NZ] = rho
            row[2 + NZ] = cost_int if cost_per_substep else cost_ctl
            n_rows += 1
        if bad:
            status = STATUS_DIVERGED
            break
        x[:] = xn
        k += 1
    if not exact_clock and steps > 0 and not logged_last:
        log[n_rows, :] = last_row
        n_rows += 1
    t_end = steps * dt if exact_clock else t
    if calf_on:  # CALF's critic solves: certified, or infeasible (a failed update)
        stats[STAT_CRITIC_UPDATES] = cst.counts[CALF_ACCEPTED] + cst.counts[CALF_INFEASIBLE]
        stats[STAT_CRITIC_FAILED] = cst.counts[CALF_INFEASIBLE]
    named = EpisodeStats(stats[0], stats[1], stats[2], stats[3], stats[4], stats[5], stats[6],
                         stats[7], tally[TALLY_OBJECTIVES], tally[TALLY_HESSIANS],
                         tally[TALLY_QPS], tally[TALLY_QP_ITERATIONS], tally[TALLY_QP_FAILED],
                         cst.counts[CALF_ACCEPTED], cst.counts[CALF_FALLBACKS])
    total = cost_int if cost_per_substep else cost_ctl
    return EpisodeResult(log[:n_rows], n_rows, status, steps, total, integral, cost_ctl,
                         cost_int, k_park, t_park, parked_now, t_end, named, theta,
                         cst.history[:steps])
