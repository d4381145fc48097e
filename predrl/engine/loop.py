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

from collections import namedtuple

import numpy as np
from numba import njit

from .actor import (
    MPC,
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
from .critic import critic_matrix, critic_push, critic_update, critic_work
from .critic_variants import (
    PAIR_APPLIED,
    PAIR_PREVIOUS_ACTION,
    critic_refit,
    history_push,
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
# iterations, failed QPs; SLSQP's own evaluations are not counted).
EpisodeStats = namedtuple("EpisodeStats", [
    "solves", "iterations_sum", "iterations_max", "not_converged", "failed",
    "critic_updates", "critic_failed", "integrator_steps", "objectives", "hessians", "qps",
    "qp_iterations", "qp_failed"])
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
# stats (EpisodeStats), the final critic weights.
EpisodeResult = namedtuple("EpisodeResult", [
    "log", "n_rows", "status", "steps", "total_cost", "cost_integral", "cost_control",
    "cost_integrator", "k_park", "t_park", "parked_at_end", "t_end", "stats", "weights"])
LOG_WIDTH = NZ + 3



# The run's settings in one record, as the loop's steps take them. The steps are inlined
# into `episode` (numba's inline="always"): called, each would take the records through a
# call and be optimized again with everything it calls (numba links and re-optimizes every
# callee into each caller's module), which made the loop about 2x slower for MPC at N = 5
# and its compilation about 1.5x longer (measured on this refactoring).
LoopSettings = namedtuple("LoopSettings", ["plant", "actor", "critic", "run", "world"])

# The loop's state between its steps (`loop_state`): the plant's state x, the next one xn and
# the one an integrator step older x_stale; the held action u and the one the plant receives
# ua (u itself without a disturbance); the noisy state the agent sees x_obs and its stale one
# xp_obs; the actor's plan (N × NU, scaled) and the critic matrix PQ; the integrator's stored
# derivative f, the next one fn and its stages Kst (RK45); the log (rows of LOG_WIDTH) and the
# last sample's row (rcognita's clock); the counters stats (STAT_*) and tally (actor.TALLY_*);
# the running floats acc (ACC_*) and ints counts (COUNT_*); the actor's workspace
# (`actor.ActorWork`) and the critic's (`critic.CriticWork`).
LoopState = namedtuple("LoopState", [
    "x", "xn", "x_stale", "u", "ua", "x_obs", "xp_obs", "plan", "PQ", "f", "fn", "Kst", "log",
    "last_row", "stats", "tally", "acc", "counts", "actor", "critic"])
# acc: the cost sums (Σ_k ρ_k δ per sample, ρ δ after every integrator step, the integral
# ∫ρ dt), the time of the first sample at the goal (-1: none), the integrator's next step size
ACC_COST_CONTROL, ACC_COST_INTEGRATOR, ACC_INTEGRAL, ACC_T_PARK, ACC_STEP = range(5)
# counts: logged rows, pairs pushed onto the critic's history, the first sample at the goal
# (-1: none), at the goal at the last sample (0, 1), control steps done
COUNT_ROWS, COUNT_PUSHED, COUNT_K_PARK, COUNT_PARKED, COUNT_STEPS = range(5)


@njit(cache=True)
def loop_state(x0, s):
    """The `LoopState` of a run from x0 under the settings s (`LoopSettings`) at its start:
    the plan is the scaled initial action in every row; the held action the initial one (zero
    under rcognita's clock: its plant holds a zero action over its first integrator step,
    before the controller first answers); the actor's stage matrices those of the initial
    critic."""
    plant, actor = s.plant, s.actor
    exact_clock = plant.clock == CLOCK_EXACT
    max_samples = s.run.n_steps if exact_clock else int(s.run.t_final / plant.dt) + 2
    log = np.empty((max_samples // s.run.log_every + 3, LOG_WIDTH))
    x = x0.copy()
    u = actor.init_action.copy()
    if not exact_clock:
        u[:] = 0.0
    # the action the plant receives: the held one, plus the disturbance from the first sample
    ua = u.copy() if s.world.disturbance.shape[0] > 0 else u
    aw = actor_work(actor, s.world.model_params)
    plan = np.empty((actor.horizon, NU))
    for i in range(actor.horizon):
        plan[i, :] = aw.w_init
    cw = critic_work(s.critic)
    PQ = np.zeros((NZ, NZ))
    critic_matrix(cw.theta, PQ)
    stage_weights(actor.kind, actor.R, PQ, actor.gamma, aw.P)
    f = np.empty(NX)
    dynamics(x, ua, plant.params, f)
    acc = np.zeros(5)
    acc[ACC_T_PARK] = -1.0
    acc[ACC_STEP] = plant.first_step
    counts = np.zeros(5, dtype=np.int64)
    counts[COUNT_K_PARK] = -1
    return LoopState(x, np.empty(NX), x0.copy(), u, ua, np.empty(NX), np.empty(NX), plan, PQ,
                     f, np.empty(NX), np.empty((7, NX)), log, np.zeros(LOG_WIDTH),
                     np.zeros(8, dtype=np.int64), np.zeros(NTALLY, dtype=np.int64), acc,
                     counts, aw, cw)


@njit(cache=True, inline="always")
def _observe(k, ls, s):
    """What the agent sees at sample k: the state and the one its prediction starts from
    (the stale one under predictor_start=stale), plus the measurement noise of sample k."""
    noise = s.world.noise
    xpo = ls.x_stale if s.actor.predictor_start == PREDICT_FROM_STALE else ls.x
    if noise.shape[0] == 0:
        return ls.x, xpo
    for i in range(NX):
        ls.x_obs[i] = ls.x[i] + noise[k, i]
        ls.xp_obs[i] = xpo[i] + noise[k, i]
    return ls.x_obs, ls.xp_obs


@njit(cache=True, inline="always")
def _learn(k, xo, ls, s):
    """The critic's part of sample k (RQL, SQL, unless learning is off), at the observed state
    xo: the default critic's sliding update (`critic.critic_update`), or under the other
    switches a refit from the history every `period` samples (`critic_variants.critic_refit`,
    after pushing the previous action's pair under pair=previous_action); then the actor's
    stage matrices from the new weights."""
    actor, critic, cw, stats = s.actor, s.critic, ls.critic, ls.stats
    if actor.kind == MPC or not critic.learning:
        return
    sliding = sliding_sums(critic)
    if sliding:
        updated, ok = critic_update(k, critic, cw, actor.gamma)
    else:
        if critic.pair == PAIR_PREVIOUS_ACTION:
            ls.counts[COUNT_PUSHED] = history_push(ls.counts[COUNT_PUSHED], xo, ls.u,
                                                   stage_cost(xo, ls.u, actor.R), cw)
        updated = False
        ok = True
        if k % critic.period == 0:
            updated, ok = critic_refit(ls.counts[COUNT_PUSHED], critic, cw, actor.gamma)
    if updated:
        stats[STAT_CRITIC_UPDATES] += 1
        if not ok:
            stats[STAT_CRITIC_FAILED] += 1
    if updated or not sliding:
        critic_matrix(cw.theta, ls.PQ)
        stage_weights(actor.kind, actor.R, ls.PQ, actor.gamma, ls.actor.P)


@njit(cache=True, inline="always")
def _sample(k, t, ls, s):
    """Sample k, at time t, at the plant state ls.x: the agent observes (`_observe`), its
    critic learns (`_learn`), its actor solves (`actor.actor_step`, warm-started from the
    previous plan); u_k = u_{1|k} is held in ls.u (the plant receives ls.ua: plus the
    disturbance of sample k). Records the sample's stage cost, goal test and (RQL, SQL) the
    pair the critic learns from, at the state it saw. Returns ρ(x_k, u_k)."""
    actor, critic, world, stats, x, u = s.actor, s.critic, s.world, ls.stats, ls.x, ls.u
    aw, counts = ls.actor, ls.counts
    xo, xpo = _observe(k, ls, s)
    _learn(k, xo, ls, s)
    it, conv, failed, _ = actor_step(xo, xpo, ls.plan, actor, aw, ls.tally)
    stats[STAT_SOLVES] += 1
    stats[STAT_ITERATIONS_SUM] += it
    stats[STAT_ITERATIONS_MAX] = max(stats[STAT_ITERATIONS_MAX], it)
    if not conv:
        stats[STAT_NOT_CONVERGED] += 1
    if failed:
        stats[STAT_FAILED] += 1
    for a in range(NU):
        u[a] = aw.center[a] + aw.radius[a] * ls.plan[0, a]
    if world.disturbance.shape[0] > 0:
        for a in range(NU):
            ls.ua[a] = u[a] + world.disturbance[k, a]
    rho = stage_cost(x, u, actor.R)
    # the stage cost the critic learns from: at the state it saw
    rho_seen = stage_cost(xo, u, actor.R) if world.noise.shape[0] > 0 else rho
    ls.acc[ACC_COST_CONTROL] += rho * s.plant.dt
    parked = goal(x, s.run.goal)
    counts[COUNT_PARKED] = 1 if parked else 0
    if parked and counts[COUNT_K_PARK] < 0:
        counts[COUNT_K_PARK] = k
        ls.acc[ACC_T_PARK] = t
    if actor.kind != MPC and critic.learning:
        if sliding_sums(critic):
            critic_push(k, xo, u, rho_seen, ls.critic)
        elif critic.pair == PAIR_APPLIED:
            counts[COUNT_PUSHED] = history_push(counts[COUNT_PUSHED], xo, u, rho_seen,
                                                ls.critic)
    counts[COUNT_STEPS] = k + 1
    return rho


@njit(cache=True, inline="always")
def _log_row(row, t, rho, ls, plant):
    """The logged row of the sample at time t into row: t, the state, the action, ρ, the cost
    so far (the sum `plant.cost` selects)."""
    row[0] = t
    row[1:1 + NX] = ls.x
    row[1 + NX:1 + NZ] = ls.u
    row[1 + NZ] = rho
    cost = ACC_COST_INTEGRATOR if plant.cost == COST_INTEGRATOR else ACC_COST_CONTROL
    row[2 + NZ] = ls.acc[cost]


@njit(cache=True, inline="always")
def _advance_exact(k, rho, ls, s):
    """The plant over [kδ, (k+1)δ) under the held action (exact clock), from ls.x into ls.xn:
    exactly (`model.plant_step`) or by RK45 steps ending at (k+1)δ; adds to the cost sums
    (rho = ρ(x_k, u_k)). Returns False if RK45's step size fell below its floor."""
    plant, R, stats, acc = s.plant, s.actor.R, ls.stats, ls.acc
    x, xn, xs, u, ua, dt = ls.x, ls.xn, ls.x_stale, ls.u, ls.ua, plant.dt
    if plant.integrator == PLANT_EXACT:
        if s.actor.predictor_start == PREDICT_FROM_STALE:
            xs[:] = x
        plant_step(x, ua, dt, plant.params, xn)
        acc[ACC_INTEGRAL] += rho * dt
        stats[STAT_INTEGRATOR_STEPS] += 1
        acc[ACC_COST_INTEGRATOR] += stage_cost(xn, u, R) * dt
        return True
    t_bound = (k + 1) * dt
    xn[:] = x
    ts = k * dt
    okstep = True
    while ts < t_bound:
        xs[:] = xn
        t_new, acc[ACC_STEP], okstep = rk45_step(ts, xs, ls.f, acc[ACC_STEP], ua, plant.params,
                                                 plant.max_step, plant.rtol, plant.atol,
                                                 t_bound, ls.Kst, xn, ls.fn)
        ls.f[:] = ls.fn
        stats[STAT_INTEGRATOR_STEPS] += 1
        acc[ACC_INTEGRAL] += stage_cost(xs, u, R) * (t_new - ts)
        ts = t_new
        acc[ACC_COST_INTEGRATOR] += stage_cost(xn, u, R) * dt
        if not okstep:
            break
    return okstep


@njit(cache=True, inline="always")
def _run_exact(ls, s):
    """The exact clock: sample k at t_k = kδ, u_k held over [kδ, (k+1)δ) (`_advance_exact`);
    a row logged every log_every-th sample, at the last one and when the run diverges (the
    integrator fails or the next state runs away). Returns the run's status."""
    run, dt = s.run, s.plant.dt
    for k in range(run.n_steps):
        rho = _sample(k, k * dt, ls, s)
        ok = _advance_exact(k, rho, ls, s)
        bad = runaway(ls.xn, run.max_state_norm) or not ok
        if k % run.log_every == 0 or k == run.n_steps - 1 or bad:
            _log_row(ls.log[ls.counts[COUNT_ROWS]], k * dt, rho, ls, s.plant)
            ls.counts[COUNT_ROWS] += 1
        if bad:
            return STATUS_DIVERGED
        ls.x[:] = ls.xn
    return STATUS_OK


@njit(cache=True, inline="always")
def _advance_rcognita(t, ls, s):
    """One integrator step of rcognita's clock from time t under the held action (exact
    plant: the step min(h, max_step, t_final - t), the next h ten times longer up to
    max_step; or one RK45 step ending by t_final); adds ρ at its start times its length to
    the integral. After the first step the initial action is held. Returns (its end time,
    the integrator succeeded)."""
    plant, run, acc, x, xn = s.plant, s.run, ls.acc, ls.x, ls.xn
    if plant.integrator == PLANT_EXACT:
        hs = min(acc[ACC_STEP], plant.max_step, run.t_final - t)
        plant_step(x, ls.ua, hs, plant.params, xn)
        t_new = t + hs
        acc[ACC_STEP] = min(10.0 * acc[ACC_STEP], plant.max_step)
        okstep = True
    else:
        t_new, acc[ACC_STEP], okstep = rk45_step(t, x, ls.f, acc[ACC_STEP], ls.ua, plant.params,
                                                 plant.max_step, plant.rtol, plant.atol,
                                                 run.t_final, ls.Kst, xn, ls.fn)
        ls.f[:] = ls.fn
    ls.stats[STAT_INTEGRATOR_STEPS] += 1
    acc[ACC_INTEGRAL] += stage_cost(x, ls.u, s.actor.R) * (t_new - t)
    ls.x_stale[:] = x
    x[:] = xn
    if t == 0.0:
        ls.u[:] = s.actor.init_action
        if s.world.disturbance.shape[0] > 0:
            ls.ua[:] = s.actor.init_action
    return t_new, okstep


@njit(cache=True, inline="always")
def _run_rcognita(ls, s):
    """rcognita's clock: the plant advances one integrator step at a time under the held
    action (`_advance_rcognita`), and a sample comes whenever t − (time of the last sample)
    ≥ δ (none at t = 0); between samples ρ δ is added after every integrator step. Every
    log_every-th sample is logged, and the last one. Returns (status, time at the end)."""
    run, dt, acc = s.run, s.plant.dt, ls.acc
    t = 0.0
    clock = 0.0
    k = 0
    logged_last = False
    status = STATUS_OK
    while not t >= run.t_final:
        t, ok = _advance_rcognita(t, ls, s)
        if not ok or runaway(ls.x, run.max_state_norm):
            status = STATUS_DIVERGED
            break
        if not t - clock >= dt:
            acc[ACC_COST_INTEGRATOR] += stage_cost(ls.x, ls.u, s.actor.R) * dt
            continue
        clock = t
        rho = _sample(k, t, ls, s)
        acc[ACC_COST_INTEGRATOR] += rho * dt
        _log_row(ls.last_row, t, rho, ls, s.plant)
        logged_last = k % run.log_every == 0
        if logged_last:
            ls.log[ls.counts[COUNT_ROWS], :] = ls.last_row
            ls.counts[COUNT_ROWS] += 1
        k += 1
    if k > 0 and not logged_last:
        ls.log[ls.counts[COUNT_ROWS], :] = ls.last_row
        ls.counts[COUNT_ROWS] += 1
    return status, t


@njit(cache=True)
def episode(x0, plant, actor, critic, run, world):
    """One closed-loop run from x0 (records: `PlantSettings`, `ActorSettings`,
    `CriticSettings`, `RunSettings`, `Uncertainty`).

    Sample k: observe x_k; update the critic (RQL, SQL) from the TD terms of the transitions
    seen so far (then, if psd_projection, clip the critic matrix's spectrum to
    [0, eigenvalue_max]); solve the actor (warm-started from the previous plan shifted by one
    step, or from init_action); apply u_k = u_{1|k} until the next sample through the plant
    (`_sample`; the clocks: `_run_exact`, `_run_rcognita`). With measurement noise
    (`Uncertainty`) the critic and the actor see x_k + noise_k; with a disturbance the plant
    runs under u_k + disturbance_k; the actor predicts with the model parameters of `world`.
    Returns an `EpisodeResult`."""
    s = LoopSettings(plant, actor, critic, run, world)
    ls = loop_state(x0, s)
    if plant.clock == CLOCK_EXACT:
        status = _run_exact(ls, s)
        t_end = ls.counts[COUNT_STEPS] * plant.dt
    else:
        status, t_end = _run_rcognita(ls, s)
    return _result(ls, s, status, t_end)


@njit(cache=True, inline="always")
def _result(ls, s, status, t_end):
    """The `EpisodeResult` of the loop state ls at the end of a run."""
    stats, tally, acc, counts = ls.stats, ls.tally, ls.acc, ls.counts
    named = EpisodeStats(stats[0], stats[1], stats[2], stats[3], stats[4], stats[5], stats[6],
                         stats[7], tally[TALLY_OBJECTIVES], tally[TALLY_HESSIANS],
                         tally[TALLY_QPS], tally[TALLY_QP_ITERATIONS], tally[TALLY_QP_FAILED])
    cost_ctl, cost_int = acc[ACC_COST_CONTROL], acc[ACC_COST_INTEGRATOR]
    total = cost_int if s.plant.cost == COST_INTEGRATOR else cost_ctl
    n_rows = counts[COUNT_ROWS]
    return EpisodeResult(ls.log[:n_rows], n_rows, status, counts[COUNT_STEPS], total,
                         acc[ACC_INTEGRAL], cost_ctl, cost_int, counts[COUNT_K_PARK],
                         acc[ACC_T_PARK], counts[COUNT_PARKED] != 0, t_end, named,
                         ls.critic.theta)
