"""The actor: the model Hessian and the compiled fast solver (box SQP), the SLSQP reference
solver, and one actor update (warm start, solve, failure fallback)."""

import math
from collections import namedtuple

import numpy as np
from numba import njit, objmode

from . import slsqp as _slsqp
from .calf import CALF_OFF
from .critic_variants import SLSQP_EPS, fd_step
from .linalg import box_qp, box_qp_into  # noqa: F401
from .model import EULER, NU, NX, NZ, RK4, predict_step  # noqa: F401
from .objective import (  # noqa: F401
    _adjoint_step,
    objective_scaled,
    objective_scaled_into,
)
from .spectral import modify_spectrum
from .system import HAS_CURVATURE, euler_curvature

FAST, SLSQP, SLSQP_COMPILED = 0, 1, 2  # the actor's solvers (SLSQP: scipy's; `slsqp`'s)

# The actor's settings as they enter the compiled loop: stages (the agent's stage table, N × 2
# floats: per predicted stage the weight of the stage cost and of the critic,
# `predrl.agents.parts`), solver (FAST, SLSQP), method (EULER, RK4) (ints); warm_start
# (bool); init_action, lo, hi (the action's initial value and bounds, 2 floats each) and R
# (the 7 stage-cost weights) as float64 arrays; gamma (float), max_iter (int), tol (float),
# horizon N (int), pred_step s·δ (float).
# predictor_start (PREDICT_FROM_CURRENT, PREDICT_FROM_STALE), fallback (bool), and for SLSQP
# slsqp_ftol (float), slsqp_numerical, slsqp_physical (bools); hessian (HESSIAN_FALLBACK,
# HESSIAN_MODIFIED: the fast solver's answer to an exact Hessian that is indefinite on the
# free set, `solve_fast`); calf (`calf.CalfSettings`: the CALF agent's certificate, off for
# every other agent). The compiled functions take
# the record whole: a new agent's setting is a new field here (stages gives the objective's
# stage matrices, `objective.stage_weights`, from R and the critic).
ActorSettings = namedtuple("ActorSettings", [
    "stages", "solver", "method", "warm_start", "init_action", "lo", "hi", "R", "gamma",
    "max_iter", "tol", "horizon", "pred_step", "predictor_start", "fallback", "slsqp_ftol",
    "slsqp_numerical", "slsqp_physical", "hessian", "calf"], defaults=(CALF_OFF,))
PREDICT_FROM_CURRENT, PREDICT_FROM_STALE = 0, 1
HESSIAN_FALLBACK, HESSIAN_MODIFIED = 0, 1
# `agent.hessian=modified` also stops when the model predicts a decrease of J below
# MODIFIED_STOP · tol² · (1 + |J|): with the exact curvature in the model the remaining gap to
# the minimum is about that decrease, far below the tol² · (1 + |J|) of the optimality checks
MODIFIED_STOP = 1e-2

# The fast solver's work, counted into an int64 array of NTALLY entries (`solve_fast`,
# `actor_step`): objective evaluations (each with its gradient), Hessian builds, box QPs
# solved, their active-set iterations, and the QPs that failed (a model not positive-definite
# on the free set).
TALLY_OBJECTIVES, TALLY_HESSIANS, TALLY_QPS, TALLY_QP_ITERATIONS, TALLY_QP_FAILED = range(5)
NTALLY = 5


@njit(cache=True, inline="always")
def _zero(v):
    for i in range(v.shape[0]):
        v[i] = 0.0


# The actor's workspace over a run, made once (`actor_work`): the stage matrices P
# (N × NZ × NZ: `objective.stage_weights`, kept current by the caller as the critic learns),
# the predictor's model parameters, the action box's center and radius and the scaled
# initial action w_init (NU each).
ActorWork = namedtuple("ActorWork", ["P", "params", "center", "radius", "w_init"])

@njit(cache=True)
def actor_work(actor, params):
    """The `ActorWork` of the actor `actor` (`ActorSettings`) predicting with the model
    parameters params; P is allocated, not filled (`objective.stage_weights`)."""
    center = np.empty(NU)
    radius = np.empty(NU)
    w_init = np.empty(NU)
    for a in range(NU):
        center[a] = 0.5 * (actor.hi[a] + actor.lo[a])
        radius[a] = 0.5 * (actor.hi[a] - actor.lo[a])
        w_init[a] = (actor.init_action[a] - center[a]) / radius[a]
    return ActorWork(np.empty((actor.horizon, NZ, NZ)), params, center, radius, w_init)


@njit(cache=True)
def model_hessian(x0, xp0, W, actor, aw, Hout, Cout):
    """Hessian of the scaled objective for the solver's quadratic model, in two parts, at the
    scaled actions W (N × NU) for the actor `actor` (`ActorSettings`) on its workspace aw
    (`ActorWork`: stage matrices, model parameters, scaling, scratch).

    Hout (2N × 2N) receives the Gauss–Newton part Σ_i S_iᵀ (2 P_i) S_i, with the forward
    sensitivities S_i = ∂z_i/∂W (7 × 2N) of the prediction; it is positive semi-definite
    when every P_i is (stage costs; a critic after `psd_project`). If Cout is 2N × 2N and the
    predictor is Euler, Cout receives the curvature of Φ itself,
    Σ_i Σ_m λ_{i+1,m} ∂²Φ_m/∂z_i² contracted with S_i (λ the adjoint of the prediction, as in
    `objective`; the system's `euler_curvature`, if it has one): Hout + Cout is the exact
    Hessian, which may be indefinite. Returns whether Cout was set."""
    N = W.shape[0]
    U = np.empty((N, NU))
    X = np.empty((N, NX))
    Ds = np.empty((N, NX, NZ))
    work = np.empty((16, NZ))
    for i in range(N):
        for a in range(NU):
            U[i, a] = aw.center[a] + aw.radius[a] * W[i, a]
    X[0, :] = x0
    for i in range(N - 1):
        xi = xp0 if i == 0 else X[i]
        predict_step(xi, U[i], actor.pred_step, aw.params, actor.method, X[i + 1], Ds[i], work)
    Sall = np.empty((N, NX, N * NU))
    sb = np.empty((2, NZ, N * NU))
    return hessian_into(xp0, U, X, Ds, actor, aw, Hout, Cout, Sall, sb, work)


@njit(cache=True, inline="always")
def _hessian_stage(i, P, S, Hout, radius, Sz, PS, rowused):
    """Stage i's Gauss–Newton term of `hessian_into`: Sz = [S_i; the action rows], PS =
    (2 P_i) Sz, Hout += Szᵀ PS (upper triangle); rows as contiguous updates, zero entries
    (diagonal stage costs, the sparse action rows of Sz) skipped."""
    m = NU * (i + 1)  # x̂_i and u_i depend on u_1 .. u_i only
    for r in range(NX):
        for c in range(m):
            Sz[r, c] = S[r, c]
    for r in range(NU):
        for c in range(m):
            Sz[NX + r, c] = 0.0
        Sz[NX + r, NU * i + r] = radius[r]
    for r in range(NZ):
        for c in range(m):
            PS[r, c] = 0.0
        nz = False
        for k in range(NZ):
            p = 2.0 * P[i, r, k]
            if p != 0.0:
                nz = True
                for c in range(m):
                    PS[r, c] += p * Sz[k, c]
        rowused[r] = 1.0 if nz else 0.0
    for k in range(NZ):
        if rowused[k] == 0.0:  # a zero row of P_i adds nothing
            continue
        for r in range(m):
            sk = Sz[k, r]
            if sk != 0.0:
                for c in range(r, m):
                    Hout[r, c] += sk * PS[k, c]


@njit(cache=True)
def hessian_into(xp0, U, X, Ds, actor, aw, Hout, Cout, Sall, sb, work):
    """`model_hessian` from the prediction of the actions U (N × NU): the predicted states X
    and the predictor's Jacobians Ds (rows i < N - 1), as `objective_into` leaves them; on the
    caller's scratch Sall (N × NX × N·NU), sb (2 × NZ × N·NU), work (16 × NZ)."""
    N = U.shape[0]
    n = N * NU
    P, params, radius, method = aw.P, aw.params, aw.radius, actor.method
    lam = work[12, :NX]
    newlam = work[13, :NX]
    gz = work[14]
    z = work[15]
    rowused = work[11]  # 1.0: the row of P_i is not zero
    _zero(Sall.reshape(Sall.size))  # S_i = ∂x̂_i/∂W
    _zero(sb.reshape(sb.size))
    _zero(Hout.reshape(n * n))
    for i in range(N):
        m = NU * (i + 1)
        S = Sall[i]
        _hessian_stage(i, P, S, Hout, radius, sb[0], sb[1], rowused)
        if i < N - 1:
            D = Ds[i]
            Sn = Sall[i + 1]
            for r in range(NX):
                for k in range(NX):
                    dk = D[r, k]
                    if dk != 0.0:
                        for c in range(m):
                            Sn[r, c] += dk * S[k, c]
                for a in range(NU):
                    Sn[r, NU * i + a] += D[r, NX + a] * radius[a]
    curvature = HAS_CURVATURE and Cout.shape[0] == n and method == EULER
    if curvature:
        _zero(Cout.reshape(n * n))
        for a in range(NX):
            lam[a] = 0.0
        for i in range(N - 1, -1, -1):
            if i < N - 1:
                # λ_{i+1} weights the curvature of x̂_{i+1} = Φ(x̂_i, u_i) (the system's)
                xi = xp0 if i == 0 else X[i]
                euler_curvature(xi, U[i], params, lam, actor.pred_step, Sall[i], NU * i,
                                radius, NU * (i + 1), Cout)
            _adjoint_step(P[i], X[i], U[i], Ds[i], i < N - 1, lam, z, gz, newlam, gz[:0])
    for r in range(n):
        for c in range(r):
            Hout[r, c] = Hout[c, r]
            if curvature:
                Cout[r, c] = Cout[c, r]
    return curvature


@njit(cache=True, inline="always")
def _tally_qp(tally, iterations, ok):
    tally[TALLY_QPS] += 1
    tally[TALLY_QP_ITERATIONS] += iterations
    if not ok:
        tally[TALLY_QP_FAILED] += 1


@njit(cache=True)
def solve_fast(x0, xp0, W, G, actor, aw, tally):
    """Box-constrained quasi-Newton (sequential quadratic programming over the box
    [-1, 1]^{2N}), in place on W (the starting point on entry), for the actor `actor`
    (`ActorSettings`: max_iter, tol, the predictor) on its workspace aw (`ActorWork`: stage
    matrices, model parameters, scaling). The Hessian model B starts at the starting point as
    the exact Hessian (`model_hessian`, Euler) if the box QP can use it, else as the
    Gauss–Newton Hessian with Levenberg–Marquardt damping (raised until the QP succeeds). It
    is rebuilt so whenever the QP on the current model fails, and otherwise refined by damped
    BFGS updates (Powell), which keep it positive-definite. Each iteration minimizes
    gᵀd + ½ dᵀBd over the box with the active-set method `box_qp`, then searches along d
    (Armijo backtracking).

    With `actor.hessian` HESSIAN_MODIFIED (`agent.hessian=modified`), an exact Hessian that
    the box QP cannot use is made positive-definite by its spectrum (each eigenvalue λ
    becomes max(|λ|, a floor), `spectral.modify_spectrum`) instead of the Gauss–Newton
    fallback and rebuilt so at the next accepted point (Newton, no BFGS update of a modified
    model; an exact Hessian that is positive-definite is refined by BFGS as today), and the
    solve also stops when the model predicts a decrease of J below MODIFIED_STOP · tol² · (1 + |J|).

    Converged when the projected gradient max|w - clip(w - ∇J)| is zero, or when the model's
    step moves no scaled action by more than tol (the actions are then known to tol of their
    half-range, whatever the size of J). A flat
    objective (zero gradient, e.g. MPC at N = 1, 2 under a position-only R) is converged at
    iteration 0 and returns the starting point unchanged.
    G (N × NU) receives the gradient at the returned W; the work done is added to tally
    (TALLY_*). Returns (iterations, converged, J, J at the starting point).

    One function (over 80 lines) for speed: split into named steps (model, box-QP step,
    direction, line search, BFGS update as inlined functions on a scratch record) it took
    20.1 µs per actor update against 15.9 µs whole (ENDI, MPC, N = 5, an update of 5
    objective evaluations, 1 Hessian, 6 box QPs; CPU time, best of 7 × 20000): binding a
    record of arrays to an inlined function's parameter counts a reference to each of its
    arrays, at every call in the iteration."""
    P, pred_step, params, method = aw.P, actor.pred_step, aw.params, actor.method
    center, radius, max_iter, tol = aw.center, aw.radius, actor.max_iter, actor.tol
    N = W.shape[0]
    n = N * NU
    w = W.reshape(n)
    for i in range(n):
        w[i] = min(1.0, max(-1.0, w[i]))
    g = G.reshape(n)
    # scratch: the model B and the curvature part of the exact Hessian; nine vectors of n;
    # two predictions (actions U, states X, Jacobians Ds: the current point's and the line
    # search's trial, swapped on acceptance), kept for the Hessian; the Hessian's
    # sensitivities; the box QP's
    mats = np.empty((2, n, n))
    buf = np.empty(9 * n)
    Us = np.empty((2, N, NU))
    Xs = np.empty((2, N, NX))
    Dss = np.empty((2, N, NX, NZ))
    work = np.empty((16, NZ))
    Sall = np.empty((N, NX, n))
    sb = np.empty((2, NZ, n))
    fqp = np.empty(n * n + n)
    iqp = np.empty(2 * n, dtype=np.int64)
    cur = 0  # which of the two predictions is the current point's
    J = objective_scaled_into(x0, xp0, W, P, pred_step, params, method, center, radius, G,
                              Us[cur], Xs[cur], Dss[cur], work)
    tally[TALLY_OBJECTIVES] += 1
    J0 = J
    if not math.isfinite(J):
        return 0, False, J, J0
    B = mats[0]
    Cv = mats[1]
    wn = buf[:n]
    Wn = wn.reshape((N, NU))
    gn = buf[n:2 * n]
    Gn = gn.reshape((N, NU))
    d = buf[2 * n:3 * n]
    qlo = buf[3 * n:4 * n]
    qhi = buf[4 * n:5 * n]
    mg = buf[5 * n:6 * n]
    s = buf[6 * n:7 * n]
    y = buf[7 * n:8 * n]
    Bs = buf[8 * n:9 * n]
    flat = np.zeros(n, dtype=np.bool_)
    have_model = False
    newton = False  # the model is a modified exact Hessian (`agent.hessian=modified`)
    for it in range(max_iter):
        scale = 1.0 + abs(J)
        pgn = 0.0
        for i in range(n):
            pgn = max(pgn, abs(w[i] - min(1.0, max(-1.0, w[i] - g[i]))))
        if pgn == 0.0:
            return it, True, J, J0
        for i in range(n):
            qlo[i] = -1.0 - w[i]
            qhi[i] = 1.0 - w[i]
            if flat[i]:
                qlo[i] = 0.0
                qhi[i] = 0.0
            mg[i] = -g[i]
        ok = False
        if have_model:
            for i in range(n):
                d[i] = 0.0
            qit, ok = box_qp_into(B, mg, qlo, qhi, d, iqp, fqp)
            _tally_qp(tally, qit, ok)
        if not ok:
            # the exact Hessian (Euler) when the box QP can use it (positive-definite on the
            # free set), else the Gauss–Newton one with Levenberg–Marquardt damping
            newton = False
            B = mats[0]
            Cv = mats[1]
            exact = hessian_into(xp0, Us[cur], Xs[cur], Dss[cur], actor, aw, B, Cv, Sall, sb,
                                 work)
            tally[TALLY_HESSIANS] += 1
            # flat variables (no gradient, no Gauss–Newton curvature: e.g. MPC's trailing
            # actions under a position-only R) stay where they are, until the next rebuild
            for i in range(n):
                flat[i] = B[i, i] == 0.0 and g[i] == 0.0
                if flat[i]:
                    qlo[i] = 0.0
                    qhi[i] = 0.0
            if exact:
                # Cv = the exact Hessian, tried first (undamped but for the floor)
                bmax = 0.0
                for i in range(n):
                    for j in range(n):
                        Cv[i, j] += B[i, j]
                    bmax = max(bmax, abs(Cv[i, i]))
                floor = 1e-15 * max(1.0, bmax)
                for i in range(n):
                    Cv[i, i] += floor
                    Bs[i] = 0.0
                qit, ok = box_qp_into(Cv, mg, qlo, qhi, Bs, iqp, fqp)
                _tally_qp(tally, qit, ok)
                if not ok and actor.hessian == HESSIAN_MODIFIED:
                    # indefinite on the free set: its eigenvalues made positive instead
                    modify_spectrum(Cv, B)
                    for i in range(n):
                        Bs[i] = 0.0
                    qit, ok = box_qp_into(Cv, mg, qlo, qhi, Bs, iqp, fqp)
                    _tally_qp(tally, qit, ok)
                    newton = ok
                    if not ok:  # the Gauss–Newton part again, Cv's scratch was B's
                        hessian_into(xp0, Us[cur], Xs[cur], Dss[cur], actor, aw, B, Cv,
                                     Sall, sb, work)
                        tally[TALLY_HESSIANS] += 1
                if ok:
                    B = mats[1]
            if not ok:
                bmax = 0.0
                for i in range(n):
                    bmax = max(bmax, abs(B[i, i]))
                # relative (Levenberg–Marquardt) damping, with a floor for flat directions
                rel = 1e-9
                floor = 1e-15 * max(1.0, bmax)
                for i in range(n):
                    d[i] = B[i, i]  # keep the undamped diagonal
                for _ in range(8):
                    for i in range(n):
                        B[i, i] = d[i] * (1.0 + rel) + floor
                    for i in range(n):
                        Bs[i] = 0.0
                    qit, ok = box_qp_into(B, mg, qlo, qhi, Bs, iqp, fqp)
                    _tally_qp(tally, qit, ok)
                    if ok:
                        break
                    rel *= 1000.0
                    floor *= 1000.0
            for i in range(n):
                d[i] = Bs[i]
            have_model = ok
        slope = 0.0
        for i in range(n):
            slope += g[i] * d[i]
        if not (ok and slope < 0.0):
            # no usable model: projected-gradient step, model rebuilt next iteration
            have_model = False
            slope = 0.0
            for i in range(n):
                d[i] = min(1.0, max(-1.0, w[i] - g[i])) - w[i]
                slope += g[i] * d[i]
            if not slope < 0.0:
                return it, True, J, J0
        else:
            dmax = 0.0
            for i in range(n):
                dmax = max(dmax, abs(d[i]))
            if dmax <= tol:
                return it, True, J, J0
            if actor.hessian == HESSIAN_MODIFIED:
                # the model's predicted decrease -(gᵀd + ½ dᵀBd)
                dBd = 0.0
                for i in range(n):
                    acc = 0.0
                    for j in range(n):
                        acc += B[i, j] * d[j]
                    dBd += d[i] * acc
                if -(slope + 0.5 * dBd) <= MODIFIED_STOP * tol * tol * scale:
                    return it, True, J, J0
        t = 1.0
        accepted = False
        Jn = J
        for _ in range(40):
            for i in range(n):
                wn[i] = min(1.0, max(-1.0, w[i] + t * d[i]))
            Jn = objective_scaled_into(x0, xp0, Wn, P, pred_step, params, method, center,
                                       radius, Gn, Us[1 - cur], Xs[1 - cur], Dss[1 - cur],
                                       work)
            tally[TALLY_OBJECTIVES] += 1
            if math.isfinite(Jn) and Jn <= J + 1e-4 * t * slope:
                accepted = True
                break
            t *= 0.5
        if not accepted:
            return it + 1, pgn <= math.sqrt(tol) * scale, J, J0
        sy = 0.0
        for i in range(n):
            s[i] = wn[i] - w[i]
            y[i] = gn[i] - g[i]
            sy += s[i] * y[i]
            w[i] = wn[i]
            g[i] = gn[i]
        J = Jn
        cur = 1 - cur
        if newton:
            have_model = False  # after a modified Hessian: the exact one again (Newton)
        if have_model:
            sBs = 0.0
            for i in range(n):
                acc = 0.0
                for j in range(n):
                    acc += B[i, j] * s[j]
                Bs[i] = acc
                sBs += s[i] * acc
            if sBs > 0.0:
                # Powell's damping: r = φ y + (1 - φ) B s with sᵀr ≥ 0.2 sᵀBs
                phi = 1.0
                if sy < 0.2 * sBs:
                    phi = 0.8 * sBs / (sBs - sy)
                sr = 0.0
                for i in range(n):
                    y[i] = phi * y[i] + (1.0 - phi) * Bs[i]
                    sr += s[i] * y[i]
                if sr > 0.0:
                    for i in range(n):
                        for j in range(n):
                            B[i, j] += y[i] * y[j] / sr - Bs[i] * Bs[j] / sBs
    return max_iter, False, J, J0


@njit(cache=True)
def objective_fd(v, x0, xp0, P, pred_step, params, method, center, radius, physical,
                 eps, G):
    """∂J/∂v by the forward differences scipy's SLSQP computes when it is given no gradient
    (absolute step eps, one-sided within the bounds), over the flat variables v: the physical
    actions (physical) or the scaled ones; in one compiled call, the same numbers as scipy's."""
    n = v.shape[0]
    N = n // NU
    W = np.empty((N, NU))
    nog = np.empty((0, 0))

    def J(vv):
        for i in range(N):
            for a in range(NU):
                W[i, a] = (vv[i * NU + a] - center[a]) / radius[a] if physical else vv[i * NU + a]
        return objective_scaled(x0, xp0, W, P, pred_step, params, method, center,
                                radius, nog)

    f0 = J(v)
    v1 = v.copy()
    for i in range(n):
        a = i % NU
        lo = center[a] - radius[a] if physical else -1.0
        hi = center[a] + radius[a] if physical else 1.0
        v1[i] = v[i] + fd_step(v[i], eps, lo, hi)
        dx = v1[i] - v[i]
        G[i] = (J(v1) - f0) / dx
        v1[i] = v[i]


def solve_slsqp(x0, xp0, W, actor, aw):
    """scipy SLSQP on the same objective, in place on W (scaled actions), for the actor
    `actor` (`ActorSettings`: max_iter, slsqp_ftol, slsqp_numerical, slsqp_physical, the
    predictor) with the stage matrices, model parameters and scaling of aw (`ActorWork`).
    By default on the scaled objective with the analytic adjoint gradient; `numerical`:
    scipy's finite differences instead (rcognita); `physical`: over the actions in N and N m
    within their bounds instead of the scaled ones (rcognita). ftol is SLSQP's (tol² or
    rcognita's 1e-7, `ActorSettings.slsqp_ftol`). Returns (iterations, converged, J)."""
    from scipy.optimize import Bounds, minimize

    P, pred_step, params, method = aw.P, actor.pred_step, aw.params, actor.method
    center, radius = aw.center, aw.radius
    max_iter, ftol = actor.max_iter, actor.slsqp_ftol
    numerical, physical = actor.slsqp_numerical, actor.slsqp_physical
    N = W.shape[0]
    shape = (N, NU)
    G = np.empty(shape)
    nog = np.empty((0, 0))
    if physical:
        c_t = np.tile(center, N)
        r_t = np.tile(radius, N)
        lo = c_t - r_t
        hi = c_t + r_t
        rg = np.tile(radius, (N, 1))

        def to_w(uflat):
            return ((np.clip(uflat, lo, hi) - c_t) / r_t).reshape(shape)

        def fun(uflat):
            Wv = ((uflat - c_t) / r_t).reshape(shape)
            if numerical:
                return objective_scaled(x0, xp0, Wv, P, pred_step, params, method,
                                        center, radius, nog)
            J = objective_scaled(x0, xp0, Wv, P, pred_step, params, method, center,
                                 radius, G)
            return J, (G / rg).reshape(-1)

        v0 = c_t + r_t * np.clip(W.reshape(-1), -1.0, 1.0)
        bounds = Bounds(lo, hi, keep_feasible=True)
    else:
        def to_w(wflat):
            return np.clip(wflat, -1.0, 1.0).reshape(shape)

        def fun(wflat):
            if numerical:
                return objective_scaled(x0, xp0, wflat.reshape(shape), P, pred_step, params,
                                        method, center, radius, nog)
            J = objective_scaled(x0, xp0, wflat.reshape(shape), P, pred_step, params,
                                 method, center, radius, G)
            return J, G.reshape(-1).copy()

        v0 = np.clip(W.reshape(-1), -1.0, 1.0)
        bounds = [(-1.0, 1.0)] * v0.size
    if numerical:
        # scipy's own finite differences (SLSQP's default eps), computed compiled
        Gv = np.empty(N * NU)

        def jac(v):
            objective_fd(np.ascontiguousarray(v, dtype=np.float64), x0, xp0, P, pred_step,
                         params, method, center, radius, physical, SLSQP_EPS, Gv)
            return Gv.copy()
    else:
        jac = True
    res = minimize(fun, v0, jac=jac, method="SLSQP", bounds=bounds,
                   options={"maxiter": int(max_iter), "ftol": float(ftol)})
    W[:, :] = to_w(res.x)
    J = objective_scaled(x0, xp0, W, P, pred_step, params, method, center, radius, nog)
    return int(res.nit), bool(res.status == 0), float(J)


@njit(cache=True)
def fill_flat_tail(plan, G):
    """Tie-break for actions the objective does not depend on: trailing actions whose gradient
    G (at plan, N × NU) is exactly zero in every entry (e.g. u_{N-1}, u_N of MPC when R puts
    no weight on v, omega, F, M) are set equal to the last action that does matter. J is
    unchanged; the next warm start gets a sensible tail. A plan with no such action (all
    flat) is left as it is."""
    N = plan.shape[0]
    last = -1
    for i in range(N - 1, -1, -1):
        for a in range(G.shape[1]):
            if G[i, a] != 0.0:
                last = i
                break
        if last >= 0:
            break
    if last >= 0:
        for i in range(last + 1, N):
            plan[i, :] = plan[last]


@njit(cache=True)
def actor_step(x, xp, plan, actor, aw, tally):
    """One actor update at the state x (prediction from xp, see `objective`), in place on plan
    (N × NU, scaled), for the actor `actor` (`ActorSettings`) on its workspace aw
    (`ActorWork`, whose stage matrices P are the current ones): start from the previous plan
    shifted by one step (warm start) or from w_init in every row; solve with the fast or the
    SLSQP solver. A solve whose result is not finite, or (with `fallback`) worse than its
    starting point, has failed: the shifted previous plan is kept; without `fallback`
    (rcognita) a finite result is applied whatever it is, and counted as failed if worse. The
    fast solver's work, and every objective evaluation made here, is added to tally
    (TALLY_*; SLSQP's own evaluations are not counted). Returns (iterations, converged,
    failed, J)."""
    N = plan.shape[0]
    buf = np.empty(3 * N * NU)
    shifted = buf[:N * NU].reshape((N, NU))
    W = buf[N * NU:2 * N * NU].reshape((N, NU))
    G = buf[2 * N * NU:].reshape((N, NU))
    P, pred_step, params, method = aw.P, actor.pred_step, aw.params, actor.method
    center, radius = aw.center, aw.radius
    for i in range(N - 1):
        shifted[i, :] = plan[i + 1]
    shifted[N - 1, :] = plan[N - 1]
    if actor.warm_start:
        W[:, :] = shifted
    else:
        for i in range(N):
            W[i, :] = aw.w_init
    if actor.solver == FAST:
        it, conv, J, J_start = solve_fast(x, xp, W, G, actor, aw, tally)
    else:
        J_start = objective_scaled(x, xp, W, P, pred_step, params, method, center, radius,
                                   G[:0])
        tally[TALLY_OBJECTIVES] += 1
        if actor.solver == SLSQP_COMPILED:
            it, conv, J = _slsqp.slsqp_actor(x, xp, W, P, pred_step, params, method, center,
                                             radius, actor.max_iter, actor.slsqp_ftol,
                                             actor.slsqp_numerical, actor.slsqp_physical)
        else:
            with objmode(it="int64", conv="boolean", J="float64"):
                it, conv, J = solve_slsqp(x, xp, W, actor, aw)
    worse = not (math.isfinite(J) and J <= J_start + 1e-12 * (1.0 + abs(J_start)))
    failed = worse
    if worse and (actor.fallback or not math.isfinite(J)):
        plan[:, :] = shifted
        J = objective_scaled(x, xp, plan, P, pred_step, params, method, center, radius,
                             G[:0])
        tally[TALLY_OBJECTIVES] += 1
    else:
        plan[:, :] = W
        if actor.solver != FAST or worse:
            objective_scaled(x, xp, plan, P, pred_step, params, method, center, radius, G)
            tally[TALLY_OBJECTIVES] += 1
        fill_flat_tail(plan, G)
    return it, conv, failed, J
