"""The actor: the model Hessian and the compiled fast solver (box SQP), the SLSQP reference
solver, and one actor update (warm start, solve, failure fallback)."""

import math
from collections import namedtuple

import numpy as np
from numba import njit, objmode

from predrl.engine.linalg import box_qp
from predrl.engine.model import EULER, NU, NX, NZ, RK4, predict_step  # noqa: F401
from predrl.engine.objective import MPC, RQL, SQL, _adjoint_step, objective_scaled  # noqa: F401

FAST, SLSQP = 0, 1  # the actor's solvers

# The actor's settings as they enter the compiled loop: kind (MPC, RQL, SQL), solver (FAST,
# SLSQP), method (EULER, RK4) (ints); warm_start (bool); init_action, lo, hi (the action's
# initial value and bounds, 2 floats each) and R (the 7 stage-cost weights) as float64 arrays;
# gamma (float), max_iter (int), tol (float), horizon N (int), pred_step s·δ (float).
ActorSettings = namedtuple("ActorSettings", [
    "kind", "solver", "method", "warm_start", "init_action", "lo", "hi", "R", "gamma",
    "max_iter", "tol", "horizon", "pred_step"])


@njit(cache=True)
def model_hessian(x0, W, P, pred_step, mass, inertia, method, center, radius, Hout, Cout):
    """Hessian of the scaled objective for the solver's quadratic model, in two parts.

    Hout (2N × 2N) receives the Gauss–Newton part Σ_i S_iᵀ (2 P_i) S_i, with the forward
    sensitivities S_i = ∂z_i/∂W (7 × 2N) of the prediction; it is positive semi-definite
    when every P_i is (stage costs; a critic after `psd_project`). If Cout is 2N × 2N and the
    predictor is Euler, Cout receives the curvature of Φ itself,
    Σ_i Σ_m λ_{i+1,m} ∂²Φ_m/∂z_i² contracted with S_i (λ the adjoint of the prediction, as in
    `objective`): Hout + Cout is the exact Hessian, which may be indefinite. Euler's
    Φ = x + pred_step f is curved only through v cos α and v sin α. Returns whether Cout was set."""
    N = W.shape[0]
    n = N * NU
    U = np.empty((N, NU))
    X = np.empty((N, NX))
    Ds = np.empty((N, NX, NZ))
    work = np.empty((16, NZ))
    lam = work[12, :NX]
    newlam = work[13, :NX]
    gz = work[14]
    z = work[15]
    Sall = np.zeros((N, NX, n))  # S_i = ∂x̂_i/∂W
    rowused = np.empty(NZ, dtype=np.bool_)
    sb = np.zeros((2, NZ, n))
    Sz = sb[0]
    PS = sb[1]
    for i in range(N):
        for a in range(NU):
            U[i, a] = center[a] + radius[a] * W[i, a]
    X[0, :] = x0
    for i in range(N):
        Hout[i * NU:(i + 1) * NU, :] = 0.0
    for i in range(N):
        m = NU * (i + 1)  # x̂_i and u_i depend on u_1 .. u_i only
        S = Sall[i]
        for r in range(NX):
            for c in range(m):
                Sz[r, c] = S[r, c]
        for r in range(NU):
            for c in range(m):
                Sz[NX + r, c] = 0.0
            Sz[NX + r, NU * i + r] = radius[r]
        # PS = (2 P_i) Sz, then H += Szᵀ PS (upper triangle); rows as contiguous updates,
        # zero entries (diagonal stage costs, the sparse action rows of Sz) skipped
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
            rowused[r] = nz
        for k in range(NZ):
            if not rowused[k]:  # a zero row of P_i adds nothing
                continue
            for r in range(m):
                sk = Sz[k, r]
                if sk != 0.0:
                    for c in range(r, m):
                        Hout[r, c] += sk * PS[k, c]
        if i < N - 1:
            predict_step(X[i], U[i], pred_step, mass, inertia, method, X[i + 1], Ds[i], work)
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
    curvature = Cout.shape[0] == n and method == EULER
    if curvature:
        Cout[:, :] = 0.0
        for a in range(NX):
            lam[a] = 0.0
        for i in range(N - 1, -1, -1):
            if i < N - 1:
                # λ_{i+1} weights the curvature of x̂_{i+1} = Φ(x̂_i, u_i) in (α_i, v_i)
                ca = math.cos(X[i, 2])
                sa = math.sin(X[i, 2])
                v = X[i, 3]
                taa = -pred_step * v * (lam[0] * ca + lam[1] * sa)
                tav = pred_step * (lam[1] * ca - lam[0] * sa)
                S = Sall[i]
                m = NU * (i + 1)
                for r in range(m):
                    sar = S[2, r]
                    svr = S[3, r]
                    pa = taa * sar + tav * svr
                    pv = tav * sar
                    if pa != 0.0 or pv != 0.0:
                        for c in range(r, m):
                            Cout[r, c] += pa * S[2, c] + pv * S[3, c]
            _adjoint_step(P[i], X[i], U[i], Ds[i], i < N - 1, lam, z, gz, newlam, gz[:0])
    for r in range(n):
        for c in range(r):
            Hout[r, c] = Hout[c, r]
            if curvature:
                Cout[r, c] = Cout[c, r]
    return curvature


@njit(cache=True)
def solve_fast(x0, W, P, pred_step, mass, inertia, method, center, radius, max_iter, tol, G):
    """Box-constrained quasi-Newton (sequential quadratic programming over the box
    [-1, 1]^{2N}), in place on W (the starting point on entry). The Hessian model B starts at
    the starting point as the exact Hessian (`model_hessian`, Euler) if the box QP can use it,
    else as the Gauss–Newton Hessian with Levenberg–Marquardt damping (raised until the QP
    succeeds). It is rebuilt so whenever the QP on the current model fails, and otherwise
    refined by damped BFGS updates (Powell), which keep it positive-definite. Each iteration
    minimizes gᵀd + ½ dᵀBd over the box with the active-set method `box_qp`, then searches
    along d (Armijo backtracking).

    Converged when the projected gradient max|w - clip(w - ∇J)| is zero, or when the model's
    step moves no scaled action by more than tol (the actions are then known to tol of their
    half-range, whatever the size of J). A flat
    objective (zero gradient, e.g. MPC at N = 1, 2 under a position-only R) is converged at
    iteration 0 and returns the starting point unchanged.
    G (N × 2) receives the gradient at the returned W. Returns (iterations, converged, J, J at
    the starting point)."""
    N = W.shape[0]
    n = N * NU
    w = W.reshape(n)
    for i in range(n):
        w[i] = min(1.0, max(-1.0, w[i]))
    g = G.reshape(n)
    J = objective_scaled(x0, W, P, pred_step, mass, inertia, method, center, radius, G)
    J0 = J
    if not math.isfinite(J):
        return 0, False, J, J0
    # scratch: the model B, the curvature part of the exact Hessian, nine vectors of n
    mats = np.empty((2, n, n))
    B = mats[0]
    Cv = mats[1]
    buf = np.empty(9 * n)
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
            _, ok = box_qp(B, mg, qlo, qhi, d)
        if not ok:
            # the exact Hessian (Euler) when the box QP can use it (positive-definite on the
            # free set), else the Gauss–Newton one with Levenberg–Marquardt damping
            B = mats[0]
            Cv = mats[1]
            exact = model_hessian(x0, W, P, pred_step, mass, inertia, method, center, radius, B, Cv)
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
                _, ok = box_qp(Cv, mg, qlo, qhi, Bs)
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
                    _, ok = box_qp(B, mg, qlo, qhi, Bs)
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
        t = 1.0
        accepted = False
        Jn = J
        for _ in range(40):
            for i in range(n):
                wn[i] = min(1.0, max(-1.0, w[i] + t * d[i]))
            Jn = objective_scaled(x0, Wn, P, pred_step, mass, inertia, method, center, radius, Gn)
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


def solve_slsqp(x0, W, P, pred_step, mass, inertia, method, center, radius, max_iter, tol):
    """scipy SLSQP on the same scaled objective and analytic gradient, in place on W.
    Returns (iterations, converged, J)."""
    from scipy.optimize import minimize

    N = W.shape[0]
    shape = (N, NU)
    G = np.empty(shape)

    def fun(wflat):
        J = objective_scaled(x0, wflat.reshape(shape), P, pred_step, mass, inertia, method,
                             center, radius, G)
        return J, G.reshape(-1).copy()

    w0 = np.clip(W.reshape(-1), -1.0, 1.0)
    # SLSQP's ftol bounds the change of J between iterations: tol² keeps it as tight as the
    # fast solver's step criterion (a step of size tol changes J by O(tol²) at a minimum)
    res = minimize(fun, w0, jac=True, method="SLSQP", bounds=[(-1.0, 1.0)] * w0.size,
                   options={"maxiter": int(max_iter), "ftol": float(tol) ** 2})
    W[:, :] = np.clip(res.x, -1.0, 1.0).reshape(shape)
    J = objective_scaled(x0, W, P, pred_step, mass, inertia, method, center, radius,
                         np.empty((0, 0)))
    return int(res.nit), bool(res.status == 0), float(J)


@njit(cache=True)
def fill_flat_tail(plan, G):
    """Tie-break for actions the objective does not depend on: trailing actions whose gradient
    G (at plan) is exactly zero (e.g. u_{N-1}, u_N of MPC when R puts no weight on v, omega,
    F, M) are set equal to the last action that does matter. J is unchanged; the next warm
    start gets a sensible tail. A plan with no such action (all flat) is left as it is."""
    N = plan.shape[0]
    last = -1
    for i in range(N - 1, -1, -1):
        if G[i, 0] != 0.0 or G[i, 1] != 0.0:
            last = i
            break
    if last >= 0:
        for i in range(last + 1, N):
            plan[i, :] = plan[last]


@njit(cache=True)
def actor_step(x, plan, P, pred_step, mass, inertia, method, center, radius, w_init, warm_start,
               solver, max_iter, tol):
    """One actor update, in place on plan (N × 2, scaled): start from the previous plan shifted
    by one step (warm start) or from w_init in every row; solve with the fast or the SLSQP
    solver. A solve whose result is not finite or worse than its starting point has failed:
    the shifted previous plan is kept. Returns (iterations, converged, failed, J)."""
    N = plan.shape[0]
    buf = np.empty(3 * N * NU)
    shifted = buf[:N * NU].reshape((N, NU))
    W = buf[N * NU:2 * N * NU].reshape((N, NU))
    G = buf[2 * N * NU:].reshape((N, NU))
    for i in range(N - 1):
        shifted[i, :] = plan[i + 1]
    shifted[N - 1, :] = plan[N - 1]
    if warm_start:
        W[:, :] = shifted
    else:
        for i in range(N):
            W[i, :] = w_init
    if solver == FAST:
        it, conv, J, J_start = solve_fast(x, W, P, pred_step, mass, inertia, method, center, radius,
                                          max_iter, tol, G)
    else:
        J_start = objective_scaled(x, W, P, pred_step, mass, inertia, method, center, radius,
                                   G[:0])
        with objmode(it="int64", conv="boolean", J="float64"):
            it, conv, J = solve_slsqp(x, W, P, pred_step, mass, inertia, method, center, radius,
                                      max_iter, tol)
    failed = not (math.isfinite(J) and J <= J_start + 1e-12 * (1.0 + abs(J_start)))
    if failed:
        plan[:, :] = shifted
        J = objective_scaled(x, plan, P, pred_step, mass, inertia, method, center, radius, G[:0])
    else:
        plan[:, :] = W
        if solver != FAST:
            objective_scaled(x, plan, P, pred_step, mass, inertia, method, center, radius, G)
        fill_flat_tail(plan, G)
    return it, conv, failed, J
