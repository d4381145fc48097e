"""Compiled kernels: the math of predrl, written once.

ENDI dynamics and the exact sample-and-hold plant, the predictor Φ and its Jacobians, the stage
cost, the quadratic critic features, the actor objectives with their adjoint gradients, the
compiled actor solver, the critic's box-constrained least squares, and the closed-loop episode.
Everything here is numba-compiled (cache=True); orchestration lives in plain Python modules.

Conventions: state x = (x, y, alpha, v, omega), action u = (F, M), z = [x | u] (7 entries).
Every stage term of every actor objective is a quadratic form zᵀ P_i z with a symmetric 7×7
matrix P_i: γ^{i-1}·diag(R) for a stage cost, the critic matrix for a Q-term (see
`stage_weights`). The actor optimizes scaled actions w ∈ [-1, 1]^{N×2}, u = c + r·w.
"""

import math

import numpy as np
from numba import njit, objmode

NX = 5  # state dimension
NU = 2  # action dimension
NZ = NX + NU
NFEAT = NZ * (NZ + 1) // 2  # 28 quadratic critic features

MPC, RQL, SQL = 0, 1, 2
EULER, RK4 = 0, 1
FAST, SLSQP = 0, 1
STATUS_OK, STATUS_DIVERGED = 0, 1

# Gauss-Legendre rule on [0, 1] for the plant's position quadrature.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(8)
GL_NODES = 0.5 * (_GL_X + 1.0)
GL_WEIGHTS = 0.5 * _GL_W
# Largest heading change [rad] over one quadrature sub-interval; with 8 nodes the relative
# quadrature error is then below (0.5)^16 / 16! ~ 1e-18, i.e. at rounding level.
PLANT_MAX_PHASE = 0.5



# ----------------------------------------------------------------------------- system


@njit(cache=True, inline="always")
def dynamics(x, u, mass, inertia, out):
    """ENDI right-hand side f(x, u) into out."""
    out[0] = x[3] * math.cos(x[2])
    out[1] = x[3] * math.sin(x[2])
    out[2] = x[4]
    out[3] = u[0] / mass
    out[4] = u[1] / inertia


@njit(cache=True, inline="always")
def plant_step(x, u, dt, mass, inertia, out):
    """Exact sample-and-hold step: the state after `dt` under the constant action u.

    v, omega and alpha are polynomials in t (degree 1, 1, 2); x and y are integrals of
    v cos(alpha), v sin(alpha), computed by 8-node Gauss-Legendre quadrature on sub-intervals
    over which alpha changes by at most PLANT_MAX_PHASE rad.
    """
    a = u[0] / mass
    b = u[1] / inertia
    al0 = x[2]
    v0 = x[3]
    w0 = x[4]
    # bound on |alpha(t) - alpha(t0)| over the step
    span = abs(w0) * dt + 0.5 * abs(b) * dt * dt
    nsub = 1
    if span > PLANT_MAX_PHASE:
        nsub = int(math.ceil(span / PLANT_MAX_PHASE))
    hs = dt / nsub
    sx = 0.0
    sy = 0.0
    for j in range(nsub):
        t0 = j * hs
        for q in range(GL_NODES.shape[0]):
            t = t0 + GL_NODES[q] * hs
            vt = v0 + a * t
            at = al0 + (w0 + 0.5 * b * t) * t
            sx += GL_WEIGHTS[q] * vt * math.cos(at)
            sy += GL_WEIGHTS[q] * vt * math.sin(at)
    out[0] = x[0] + sx * hs
    out[1] = x[1] + sy * hs
    out[2] = al0 + (w0 + 0.5 * b * dt) * dt
    out[3] = v0 + a * dt
    out[4] = w0 + b * dt


@njit(cache=True, inline="always")
def _jac_x(x, mass, inertia, J):
    """∂f/∂x into the first NX columns of J (NX × NZ); the action columns are constant."""
    J[:, :] = 0.0
    ca = math.cos(x[2])
    sa = math.sin(x[2])
    J[0, 2] = -x[3] * sa
    J[0, 3] = ca
    J[1, 2] = x[3] * ca
    J[1, 3] = sa
    J[2, 4] = 1.0
    J[3, 5] = 1.0 / mass
    J[4, 6] = 1.0 / inertia


@njit(cache=True, inline="always")
def predict_step(x, u, h, mass, inertia, method, out, D, work):
    """Predictor Φ(h, x, u) into out; if D is not None-sized (D.shape[0] == NX), also the
    Jacobian D = ∂Φ/∂[x|u] (NX × NZ). `work` is scratch of shape (≥ 12, NZ)."""
    if method == EULER:
        _euler_step(x, u, h, mass, inertia, out, D, work)
    else:
        _rk4_step(x, u, h, mass, inertia, out, D, work)


@njit(cache=True, inline="always")
def _euler_step(x, u, h, mass, inertia, out, D, work):
    """Explicit Euler: x + h f(x, u), with its Jacobian I + h ∂f/∂[x|u] into D if wanted
    (cos α and sin α computed once for both)."""
    ca = math.cos(x[2])
    sa = math.sin(x[2])
    out[0] = x[0] + h * (x[3] * ca)
    out[1] = x[1] + h * (x[3] * sa)
    out[2] = x[2] + h * x[4]
    out[3] = x[3] + h * (u[0] / mass)
    out[4] = x[4] + h * (u[1] / inertia)
    if D.shape[0] == NX:
        D[:, :] = 0.0
        for i in range(NX):
            D[i, i] = 1.0
        D[0, 2] = h * (-x[3] * sa)
        D[0, 3] = h * ca
        D[1, 2] = h * (x[3] * ca)
        D[1, 3] = h * sa
        D[2, 4] = h
        D[3, 5] = h * (1.0 / mass)
        D[4, 6] = h * (1.0 / inertia)


@njit(cache=True)
def _rk4_step(x, u, h, mass, inertia, out, D, work):
    """Classical RK4 with forward-mode Jacobians through the stages."""
    want_jac = D.shape[0] == NX
    k = work[0:4, :NX]  # stage derivatives
    xs = work[4, :NX]
    acc = work[5, :NX]
    for i in range(NX):
        acc[i] = 0.0
    cs = (0.0, 0.5, 0.5, 1.0)
    ws = (1.0, 2.0, 2.0, 1.0)
    Kacc = np.zeros((NX, NZ))
    Dst = np.zeros((NX, NZ))  # ∂(stage state)/∂[x|u]
    Jf = np.zeros((NX, NZ))
    Kst = np.zeros((NX, NZ))
    for st in range(4):
        for i in range(NX):
            xs[i] = x[i] + cs[st] * h * k[st - 1, i] if st > 0 else x[i]
        dynamics(xs, u, mass, inertia, k[st])
        for i in range(NX):
            acc[i] += ws[st] * k[st, i]
        if want_jac:
            # Dst = E + c h K_{st-1};  K_st = fx(xs) Dst + fu
            for i in range(NX):
                for j in range(NZ):
                    Dst[i, j] = (cs[st] * h * Kst[i, j]) if st > 0 else 0.0
                Dst[i, i] += 1.0
            _jac_x(xs, mass, inertia, Jf)
            for i in range(NX):
                for j in range(NZ):
                    s = 0.0
                    for m in range(NX):
                        s += Jf[i, m] * Dst[m, j]
                    Kst[i, j] = s
            Kst[3, 5] += 1.0 / mass
            Kst[4, 6] += 1.0 / inertia
            for i in range(NX):
                for j in range(NZ):
                    Kacc[i, j] += ws[st] * Kst[i, j]
    for i in range(NX):
        out[i] = x[i] + h / 6.0 * acc[i]
    if want_jac:
        for i in range(NX):
            for j in range(NZ):
                D[i, j] = h / 6.0 * Kacc[i, j]
            D[i, i] += 1.0


# ----------------------------------------------------------------------------- costs, critic


@njit(cache=True, inline="always")
def stage_cost(x, u, R):
    """ρ(x, u) = χᵀ diag(R) χ with χ = [x | u]."""
    s = 0.0
    for i in range(NX):
        s += R[i] * x[i] * x[i]
    for i in range(NU):
        s += R[NX + i] * u[i] * u[i]
    return s


@njit(cache=True, inline="always")
def features(x, u, out):
    """φ(x, u): the upper triangle (diagonal included) of [x|u] ⊗ [x|u], row by row."""
    n = 0
    for a in range(NZ):
        za = x[a] if a < NX else u[a - NX]
        for b in range(a, NZ):
            zb = x[b] if b < NX else u[b - NX]
            out[n] = za * zb
            n += 1


@njit(cache=True, inline="always")
def critic_matrix(theta, out):
    """The symmetric P with zᵀ P z = θ·φ(z)."""
    n = 0
    for a in range(NZ):
        for b in range(a, NZ):
            if a == b:
                out[a, a] = theta[n]
            else:
                out[a, b] = 0.5 * theta[n]
                out[b, a] = 0.5 * theta[n]
            n += 1


@njit(cache=True)
def stage_weights(kind, R, PQ, gamma, out):
    """Quadratic-form matrices P_i (N × 7 × 7) of the actor objective of `kind`:
    MPC: γ^{i-1} diag(R) for i = 1..N; RQL: those for i < N and the critic matrix at i = N;
    SQL: the critic matrix at every i."""
    N = out.shape[0]
    g = 1.0
    for i in range(N):
        use_q = kind == SQL or (kind == RQL and i == N - 1)
        for a in range(NZ):
            for b in range(NZ):
                if use_q:
                    out[i, a, b] = PQ[a, b]
                elif a == b:
                    out[i, a, b] = g * R[a]
                else:
                    out[i, a, b] = 0.0
        g *= gamma


# ----------------------------------------------------------------------------- actor objective


@njit(cache=True, inline="always")
def _quad(P, x, u, z, grad):
    """zᵀ P z (z = [x|u], written into the buffer z) and, if grad has NZ entries, 2 P z."""
    for i in range(NX):
        z[i] = x[i]
    for i in range(NU):
        z[NX + i] = u[i]
    val = 0.0
    want = grad.shape[0] == NZ
    for a in range(NZ):
        s = 0.0
        for b in range(NZ):
            s += P[a, b] * z[b]
        val += z[a] * s
        if want:
            grad[a] = 2.0 * s
    return val


@njit(cache=True, inline="always")
def _adjoint_step(Pi, xi, ui, Di, has_next, lam, z, gz, newlam, gu):
    """One backward step of the adjoint of the prediction at stage i: returns
    ℓ_i = z_iᵀ P_i z_i (gz receives ∂ℓ_i/∂z_i); gu (NU entries, or none) receives
    ∂J/∂u_i = ∂ℓ_i/∂u_i + B_iᵀ λ_{i+1}; λ becomes λ_i = ∂ℓ_i/∂x̂_i + A_iᵀ λ_{i+1}, with
    [A_i | B_i] = Di, the predictor's Jacobian, used if has_next (i < N)."""
    val = _quad(Pi, xi, ui, z, gz)
    for a in range(gu.shape[0]):
        acc = gz[NX + a]
        if has_next:
            for m in range(NX):
                acc += Di[m, NX + a] * lam[m]
        gu[a] = acc
    for a in range(NX):
        acc = gz[a]
        if has_next:
            for m in range(NX):
                acc += Di[m, a] * lam[m]
        newlam[a] = acc
    for a in range(NX):
        lam[a] = newlam[a]
    return val


@njit(cache=True, inline="always")
def objective(x0, U, P, h, mass, inertia, method, G):
    """Actor objective J = Σ_i z_iᵀ P_i z_i over the prediction x̂_1 = x0,
    x̂_{i+1} = Φ(h, x̂_i, u_i); actions U (N × 2). If G has shape (N, 2) it receives ∂J/∂U
    (adjoint of the prediction)."""
    N = U.shape[0]
    want = G.shape[0] == N and G.ndim == 2 and N > 0
    # scratch: predictions X, the predictor's work rows and (rows 12..15) z, ∂ℓ/∂z, λ, λ';
    # the Jacobians of the prediction if the gradient is wanted
    X = np.empty((N, NX))
    work = np.empty((16, NZ))
    z = work[12]
    gz = work[13] if want else work[13, :0]
    lam = work[14, :NX]
    newlam = work[15, :NX]
    for a in range(NX):
        lam[a] = 0.0
    Ds = np.empty((N, NX, NZ)) if want else np.empty((N, 0, 0))
    nojac = work[:0]  # a Jacobian of no rows: none computed
    X[0, :] = x0
    for i in range(N - 1):
        if want:
            predict_step(X[i], U[i], h, mass, inertia, method, X[i + 1], Ds[i], work)
        else:
            predict_step(X[i], U[i], h, mass, inertia, method, X[i + 1], nojac, work)
    J = 0.0
    for i in range(N - 1, -1, -1):
        if want:
            J += _adjoint_step(P[i], X[i], U[i], Ds[i], i < N - 1, lam, z, gz, newlam, G[i])
        else:
            J += _quad(P[i], X[i], U[i], z, gz)
    return J


@njit(cache=True, inline="always")
def objective_scaled(x0, W, P, h, mass, inertia, method, center, radius, G):
    """The objective in scaled actions W ∈ [-1, 1]^{N×2}, u = center + radius·w, with its
    gradient in W (if G has shape (N, 2))."""
    N = W.shape[0]
    U = np.empty((N, NU))
    for i in range(N):
        for a in range(NU):
            U[i, a] = center[a] + radius[a] * W[i, a]
    J = objective(x0, U, P, h, mass, inertia, method, G)
    if G.shape[0] == N and G.ndim == 2:
        for i in range(N):
            for a in range(NU):
                G[i, a] *= radius[a]
    return J


# ----------------------------------------------------------------------------- fast actor solver


@njit(cache=True)
def model_hessian(x0, W, P, h, mass, inertia, method, center, radius, Hout, Cout):
    """Hessian of the scaled objective for the solver's quadratic model, in two parts.

    Hout (2N × 2N) receives the Gauss–Newton part Σ_i S_iᵀ (2 P_i) S_i, with the forward
    sensitivities S_i = ∂z_i/∂W (7 × 2N) of the prediction; it is positive semi-definite
    when every P_i is (stage costs; a critic after `psd_project`). If Cout is 2N × 2N and the
    predictor is Euler, Cout receives the curvature of Φ itself,
    Σ_i Σ_m λ_{i+1,m} ∂²Φ_m/∂z_i² contracted with S_i (λ the adjoint of the prediction, as in
    `objective`): Hout + Cout is the exact Hessian, which may be indefinite. Euler's
    Φ = x + h f is curved only through v cos α and v sin α. Returns whether Cout was set."""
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
            predict_step(X[i], U[i], h, mass, inertia, method, X[i + 1], Ds[i], work)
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
                taa = -h * v * (lam[0] * ca + lam[1] * sa)
                tav = h * (lam[1] * ca - lam[0] * sa)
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
def solve_fast(x0, W, P, h, mass, inertia, method, center, radius, max_iter, tol, G):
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
    J = objective_scaled(x0, W, P, h, mass, inertia, method, center, radius, G)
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
            exact = model_hessian(x0, W, P, h, mass, inertia, method, center, radius, B, Cv)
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
            Jn = objective_scaled(x0, Wn, P, h, mass, inertia, method, center, radius, Gn)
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


# ----------------------------------------------------------------------------- reference solver


def solve_slsqp(x0, W, P, h, mass, inertia, method, center, radius, max_iter, tol):
    """scipy SLSQP on the same scaled objective and analytic gradient, in place on W.
    Returns (iterations, converged, J)."""
    from scipy.optimize import minimize

    N = W.shape[0]
    shape = (N, NU)
    G = np.empty(shape)

    def fun(wflat):
        J = objective_scaled(x0, wflat.reshape(shape), P, h, mass, inertia, method,
                             center, radius, G)
        return J, G.reshape(-1).copy()

    w0 = np.clip(W.reshape(-1), -1.0, 1.0)
    # SLSQP's ftol bounds the change of J between iterations: tol² keeps it as tight as the
    # fast solver's step criterion (a step of size tol changes J by O(tol²) at a minimum)
    res = minimize(fun, w0, jac=True, method="SLSQP", bounds=[(-1.0, 1.0)] * w0.size,
                   options={"maxiter": int(max_iter), "ftol": float(tol) ** 2})
    W[:, :] = np.clip(res.x, -1.0, 1.0).reshape(shape)
    J = objective_scaled(x0, W, P, h, mass, inertia, method, center, radius, np.empty((0, 0)))
    return int(res.nit), bool(res.status == 0), float(J)


# ----------------------------------------------------------------------------- critic


@njit(cache=True)
def _cholesky(A, n, U, rel):
    """Upper Cholesky factor (A = UᵀU) of the symmetric A[:n,:n] into U[:n,:n] (upper
    triangle written; U may be A itself), by LAPACK (numpy's cholesky). False if A is not
    positive-definite, or if a pivot U_jj² is not above rel·max(1, |A_jj|)."""
    try:
        L = np.linalg.cholesky(A[:n, :n])
    except Exception:  # not positive-definite (or not finite)
        return False
    if rel > 0.0:
        for k in range(n):
            if not L[k, k] * L[k, k] > rel * max(1.0, abs(A[k, k])):
                return False
    for i in range(n):
        for j in range(i, n):
            U[i, j] = L[j, i]
    return True


@njit(cache=True, inline="always")
def _cholesky_solve(A, b, n):
    """Solve A[:n,:n] x = b[:n] in place on b by Cholesky, overwriting A's upper triangle with
    the factor; False if A is not numerically positive-definite."""
    if not _cholesky(A, n, A, 1e-14):
        return False
    for i in range(n):  # Uᵀ y = b
        yi = b[i] / A[i, i]
        b[i] = yi
        for j in range(i + 1, n):
            b[j] -= A[i, j] * yi
    for i in range(n - 1, -1, -1):  # U x = y
        t = b[i]
        for j in range(i + 1, n):
            t -= A[i, j] * b[j]
        b[i] = t / A[i, i]
    return True


@njit(cache=True)
def box_qp(H, q, lo, hi, x):
    """min ½ xᵀHx − qᵀx over lo ≤ x ≤ hi (H symmetric positive-definite on the free set), by a
    primal active-set method started from x (clipped to the box). In place on x.
    Returns (iterations, converged)."""
    n = x.shape[0]
    ibuf = np.empty(2 * n, dtype=np.int64)
    state = ibuf[:n]  # 0 free, -1 at lower bound, +1 at upper bound
    state[:] = 0
    idx = ibuf[n:]
    fbuf = np.empty(n * n + n)
    Hf = fbuf[:n * n].reshape((n, n))
    rhs = fbuf[n * n:]
    for i in range(n):
        if x[i] <= lo[i]:
            x[i] = lo[i]
            state[i] = -1
        elif x[i] >= hi[i]:
            x[i] = hi[i]
            state[i] = 1
    for it in range(3 * n + 10):
        nf = 0
        for i in range(n):
            if state[i] == 0:
                idx[nf] = i
                nf += 1
        for a in range(nf):
            i = idx[a]
            r = q[i]
            if nf < n:
                for j in range(n):
                    if state[j] != 0:
                        r -= H[i, j] * x[j]
            rhs[a] = r
            if nf == n:
                for c in range(n):
                    Hf[a, c] = H[i, c]
            else:
                for c in range(nf):
                    Hf[a, c] = H[i, idx[c]]
        if nf > 0 and not _cholesky_solve(Hf, rhs, nf):
            return it + 1, False
        # step from x towards the free-set minimizer, stopping at the first bound
        alpha = 1.0
        block = -1
        for a in range(nf):
            i = idx[a]
            p = rhs[a]
            if p < lo[i] and p < x[i]:
                t = (lo[i] - x[i]) / (p - x[i])
                if t < alpha:
                    alpha = t
                    block = a
            elif p > hi[i] and p > x[i]:
                t = (hi[i] - x[i]) / (p - x[i])
                if t < alpha:
                    alpha = t
                    block = a
        for a in range(nf):
            i = idx[a]
            x[i] += alpha * (rhs[a] - x[i])
        if block >= 0:
            i = idx[block]
            if rhs[block] < lo[i]:
                x[i] = lo[i]
                state[i] = -1
            else:
                x[i] = hi[i]
                state[i] = 1
            continue
        # free-set minimizer is feasible: release the bound with the worst multiplier
        worst = 0.0
        wi = -1
        for i in range(n):
            if state[i] != 0:
                gi = -q[i]
                for j in range(n):
                    gi += H[i, j] * x[j]
                viol = -gi if state[i] == -1 else gi  # > 0: moving inside decreases the cost
                if viol > worst * (1.0 + 1e-12) and viol > 1e-12 * (1.0 + abs(H[i, i])):
                    worst = viol
                    wi = i
        if wi < 0:
            return it + 1, True
        state[wi] = 0
    return 3 * n + 10, False


@njit(cache=True, inline="always")
def critic_accumulate(H, C, d, phi_prev, phi_next, rho_prev, sign):
    """Add (sign = 1) or remove (sign = -1) one TD transition to the sufficient statistics of
    the critic least squares: H = Σ φ_{j-1} φ_{j-1}ᵀ (upper triangle), C = Σ φ_{j-1} φ_jᵀ,
    d = Σ φ_{j-1} ρ_{j-1}."""
    nf = phi_prev.shape[0]
    for i in range(nf):
        pi = sign * phi_prev[i]
        if pi == 0.0:
            continue
        d[i] += pi * rho_prev
        for j in range(i, nf):
            H[i, j] += pi * phi_prev[j]
        for j in range(nf):
            C[i, j] += pi * phi_next[j]


@njit(cache=True)
def critic_solve(H, C, d, theta_prev, gamma, ridge, wmin, wmax, out):
    """Critic weights from the TD least squares given its sufficient statistics
    (`critic_accumulate` over the transitions of the buffer):

        min_{wmin ≤ ϑ ≤ wmax}  ½ Σ_j (ϑ·φ_{j-1} − γ ϑ⁻·φ_j − ρ_{j-1})²
                               + ½ ridge Σ_i (AᵀA)_ii (ϑ_i − ϑ⁻_i)²,

    A the matrix of the rows φ_{j-1}, ϑ⁻ = theta_prev. Weights whose feature is zero on every
    row (diagonal of AᵀA below 1e-14 of its largest entry) do not enter the cost and keep
    their previous value (clipped to the box). Solved in the Jacobi-scaled variables D ϑ
    (D = sqrt diag AᵀA) by the active-set method `box_qp`.
    Returns True on success; on failure out holds theta_prev."""
    nf = d.shape[0]
    hmax = 0.0
    for i in range(nf):
        hmax = max(hmax, H[i, i])
    ibuf = np.empty(2 * nf, dtype=np.int64)
    idx = ibuf[:nf]  # the weights that enter the cost
    fixed = ibuf[nf:]  # those held at their previous value
    k = 0
    nfix = 0
    for i in range(nf):
        out[i] = min(wmax, max(wmin, theta_prev[i]))
        if H[i, i] > 1e-14 * hmax:
            idx[k] = i
            k += 1
        else:
            fixed[nfix] = i
            nfix += 1
    if k == 0:
        return True
    # q = d + γ C ϑ⁻ (C's rows are contiguous)
    vb = np.empty((6, nf))
    q = vb[0]
    for i in range(nf):
        acc = d[i]
        for j in range(nf):
            acc += gamma * C[i, j] * theta_prev[j]
        q[i] = acc
    D = vb[1, :k]
    qs = vb[2, :k]
    los = vb[3, :k]
    his = vb[4, :k]
    xs = vb[5, :k]
    Hs = np.empty((k, k))
    for a in range(k):
        D[a] = math.sqrt(H[idx[a], idx[a]])
    for a in range(k):
        i = idx[a]
        qi = q[i]
        for f in range(nfix):  # minus the contribution of the weights held fixed
            b = fixed[f]
            qi -= (H[i, b] if i <= b else H[b, i]) * out[b]
        inv = 1.0 / D[a]
        for c in range(a, k):
            Hs[a, c] = H[i, idx[c]] * inv / D[c]
        Hs[a, a] += ridge
        qs[a] = qi * inv + ridge * D[a] * theta_prev[i]
        los[a] = wmin * D[a]
        his[a] = wmax * D[a]
        xs[a] = out[i] * D[a]
    for a in range(k):
        for c in range(a):
            Hs[a, c] = Hs[c, a]
    _, ok = box_qp(Hs, qs, los, his, xs)
    if not ok:
        for i in range(nf):
            out[i] = theta_prev[i]
        return False
    for a in range(k):
        out[idx[a]] = min(wmax, max(wmin, xs[a] / D[a]))
    return True


@njit(cache=True)
def critic_fit(Phi_prev, Phi_next, rho_prev, theta_prev, gamma, ridge, wmin, wmax, out):
    """`critic_solve` over the transitions given as rows: Phi_prev (φ(x_{j-1}, u_{j-1})),
    Phi_next (φ(x_j, u_j)), rho_prev (ρ(x_{j-1}, u_{j-1}))."""
    nf = Phi_prev.shape[1]
    H = np.zeros((nf, nf))
    C = np.zeros((nf, nf))
    d = np.zeros(nf)
    for r in range(Phi_prev.shape[0]):
        critic_accumulate(H, C, d, Phi_prev[r], Phi_next[r], rho_prev[r], 1.0)
    return critic_solve(H, C, d, theta_prev, gamma, ridge, wmin, wmax, out)


@njit(cache=True)
def _inside_spectrum_box(P, emax):
    """True if every eigenvalue of the symmetric P lies in (0, emax): P and emax·I − P are
    both positive-definite (their Cholesky factorizations exist). Clipping then changes
    nothing."""
    n = P.shape[0]
    A = np.empty((2, n, n))
    M = A[0]
    for i in range(n):
        for j in range(i, n):
            M[i, j] = -P[i, j]
        M[i, i] += emax
    for i in range(n):
        for j in range(i):
            M[i, j] = M[j, i]
    return _cholesky(P, n, A[1], 0.0) and _cholesky(M, n, M, 0.0)


@njit(cache=True)
def psd_project(theta, emax):
    """Make the critic positive semi-definite, in place: the eigenvalues of the critic matrix P
    (zᵀPz = ϑ·φ(z)) are clipped to [0, emax] and ϑ is read back from the rebuilt P
    (ϑ_aa = P_aa, ϑ_ab = 2 P_ab). A cost-to-go of ρ ≥ 0 is ≥ 0; non-negative weights alone do
    not make Q̂ ≥ 0 (21 of the 28 features are cross terms). A critic whose spectrum is
    already inside (0, emax) is left exactly as it is."""
    P = np.empty((NZ, NZ))
    critic_matrix(theta, P)
    if _inside_spectrum_box(P, emax):
        return
    ev, V = np.linalg.eigh(P)
    for i in range(NZ):
        ev[i] = min(max(ev[i], 0.0), emax)
    n = 0
    for a in range(NZ):
        for b in range(a, NZ):
            acc = 0.0
            for k in range(NZ):
                acc += V[a, k] * ev[k] * V[b, k]
            theta[n] = acc if a == b else 2.0 * acc
            n += 1


@njit(cache=True)
def critic_state(buf_size, theta0):
    """The critic's state at the start of a run: the ring buffer of the last buf_size + 2
    applied pairs (features bphi, stage costs brho), the sufficient statistics H, C, d of the
    TD least squares (see `critic_update`), the weights (all theta0) and a spare vector."""
    nb = buf_size + 2
    return (np.empty((nb, NFEAT)), np.empty(nb), np.zeros((NFEAT, NFEAT)),
            np.zeros((NFEAT, NFEAT)), np.zeros(NFEAT), np.full(NFEAT, theta0),
            np.empty(NFEAT))


@njit(cache=True)
def critic_update(k, bphi, brho, H, C, d, buf_size, period, theta, theta_new, gamma, ridge,
                  wmin, wmax, psd, emax):
    """The critic's part of control step k, in place on theta: bring the sufficient
    statistics H, C, d up to the transitions j = max(1, k - buf_size) .. k - 1 (pairs
    j-1 -> j, both applied; updated as transitions enter and leave, recomputed every
    buf_size steps) of the ring buffer bphi, brho (features and stage costs of the applied
    pairs, row j % len), then, every `period` steps, solve the TD least squares and, if psd,
    clip the critic matrix's spectrum to [0, emax]. Returns (solved, solve succeeded)."""
    if k < 2:
        return False, True
    nb = bphi.shape[0]
    if (k - 1) % buf_size == 0:
        H[:, :] = 0.0
        C[:, :] = 0.0
        d[:] = 0.0
        for jn in range(max(1, k - buf_size), k):
            critic_accumulate(H, C, d, bphi[(jn - 1) % nb], bphi[jn % nb],
                              brho[(jn - 1) % nb], 1.0)
    else:
        jn = k - 1
        critic_accumulate(H, C, d, bphi[(jn - 1) % nb], bphi[jn % nb],
                          brho[(jn - 1) % nb], 1.0)
        jo = k - 1 - buf_size
        if jo >= 1:
            critic_accumulate(H, C, d, bphi[(jo - 1) % nb], bphi[jo % nb],
                              brho[(jo - 1) % nb], -1.0)
    if k % period != 0:
        return False, True
    ok = critic_solve(H, C, d, theta, gamma, ridge, wmin, wmax, theta_new)
    if ok:
        theta[:] = theta_new
        if psd:
            psd_project(theta, emax)
    return True, ok


@njit(cache=True)
def critic_replay(Xs, Us, R, theta0, gamma, buf_size, period, ridge, wmin, wmax, psd, emax):
    """The critic updates of a closed loop replayed on its applied pairs (x_k, u_k), rows of
    Xs and Us, without the actor: what the critic costs per step (the benchmark times it).
    Returns the final weights."""
    bphi, brho, H, C, d, theta, theta_new = critic_state(buf_size, theta0)
    nb = bphi.shape[0]
    for k in range(Xs.shape[0]):
        critic_update(k, bphi, brho, H, C, d, buf_size, period, theta, theta_new, gamma,
                      ridge, wmin, wmax, psd, emax)
        features(Xs[k], Us[k], bphi[k % nb])
        brho[k % nb] = stage_cost(Xs[k], Us[k], R)
    return theta


# ----------------------------------------------------------------------------- episode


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
def actor_step(x, plan, P, h, mass, inertia, method, center, radius, w_init, warm_start,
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
        it, conv, J, J_start = solve_fast(x, W, P, h, mass, inertia, method, center, radius,
                                          max_iter, tol, G)
    else:
        J_start = objective_scaled(x, W, P, h, mass, inertia, method, center, radius,
                                   G[:0])
        with objmode(it="int64", conv="boolean", J="float64"):
            it, conv, J = solve_slsqp(x, W, P, h, mass, inertia, method, center, radius,
                                      max_iter, tol)
    failed = not (math.isfinite(J) and J <= J_start + 1e-12 * (1.0 + abs(J_start)))
    if failed:
        plan[:, :] = shifted
        J = objective_scaled(x, plan, P, h, mass, inertia, method, center, radius, G[:0])
    else:
        plan[:, :] = W
        if solver != FAST:
            objective_scaled(x, plan, P, h, mass, inertia, method, center, radius, G)
        fill_flat_tail(plan, G)
    return it, conv, failed, J


@njit(cache=True, inline="always")
def wrap_angle(a):
    """Wrap to (−π, π]."""
    return a - 2.0 * math.pi * math.ceil((a - math.pi) / (2.0 * math.pi))


@njit(cache=True, inline="always")
def is_parked(x, park_radius, park_angle):
    return (x[0] * x[0] + x[1] * x[1] <= park_radius * park_radius
            and abs(wrap_angle(x[2])) <= park_angle)


@njit(cache=True, inline="always")
def runaway(x, max_norm):
    for i in range(NX):
        if not math.isfinite(x[i]):
            return True
    return x[0] * x[0] + x[1] * x[1] + x[3] * x[3] + x[4] * x[4] > max_norm * max_norm


@njit(cache=True)
def episode(x0, n_steps, dt, h, kind, solver, method, warm_start, init_action, lo, hi,
            mass, inertia, R, gamma, max_iter, tol, buf_size, critic_period, ridge, wmin,
            wmax, theta0, psd, emax, N, log_every, park_radius, park_angle, max_norm):
    """One closed-loop run of n_steps control steps from x0.

    Step k: observe x_k; update the critic (RQL, SQL) from the TD terms of the transitions
    seen so far (then, if psd, clip the critic matrix's spectrum to [0, emax]); solve the
    actor (warm-started from the previous plan shifted by one step, or from init_action);
    apply u_k = u_{1|k} on [kδ, (k+1)δ) through the exact plant.
    Returns (log, n_rows, status, steps, total_cost, k_park, parked_end, stats, theta)."""
    center = np.empty(NU)
    radius = np.empty(NU)
    for a in range(NU):
        center[a] = 0.5 * (hi[a] + lo[a])
        radius[a] = 0.5 * (hi[a] - lo[a])
    w_init = np.empty(NU)
    for a in range(NU):
        w_init[a] = (init_action[a] - center[a]) / radius[a]
    max_rows = n_steps // log_every + 2
    log = np.empty((max_rows, 10))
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
    bphi, brho, H, C, d, theta, theta_new = critic_state(buf_size, theta0)
    nb = bphi.shape[0]
    critic_matrix(theta, PQ)
    stage_weights(kind, R, PQ, gamma, P)
    # statistics: solves, iterations sum, iterations max, not converged, failed,
    # critic updates, critic failures
    stats = np.zeros(7, dtype=np.int64)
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
                stats[5] += 1
                if not ok:
                    stats[6] += 1
                critic_matrix(theta, PQ)
                stage_weights(kind, R, PQ, gamma, P)
        # --- actor
        it, conv, failed, _ = actor_step(x, plan, P, h, mass, inertia, method, center, radius,
                                         w_init, warm_start, solver, max_iter, tol)
        stats[0] += 1
        stats[1] += it
        stats[2] = max(stats[2], it)
        if not conv:
            stats[3] += 1
        if failed:
            stats[4] += 1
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
    return log[:n_rows], n_rows, status, steps, total, k_park, parked_now, stats, theta
