"""The actor objectives: the stage cost ρ, the quadratic-form matrices P_i of MPC, RQL and SQL,
the objective over the prediction with its adjoint gradient (every agent's objective is a stage
table, `predrl.agents.parts`, which names MPC's, RQL's, SQL's and RPV's).

Every stage term of every actor objective is a quadratic form zᵀ P_i z with a symmetric 7×7
matrix P_i = a_i diag(R) + b_i P_Q, from the agent's stage table (see `stage_weights`). The
actor optimizes scaled actions w ∈ [-1, 1]^{N×2}, u = c + r·w.
"""

import numpy as np
from numba import njit

from .model import NU, NX, NZ, predict_step


@njit(cache=True, inline="always")
def stage_cost(x, u, R):
    """ρ(x, u) = χᵀ diag(R) χ with χ = [x | u]."""
    s = 0.0
    for i in range(NX):
        s += R[i] * x[i] * x[i]
    for i in range(NU):
        s += R[NX + i] * u[i] * u[i]
    return s


@njit(cache=True)
def stage_weights(T, R, PQ, out):
    """Quadratic-form matrices P_i (N × NZ × NZ) of the actor objective whose stage table is T
    (N × 2, `predrl.agents.parts`): P_i = a_i diag(R) + b_i PQ with (a_i, b_i) = T[i], PQ the
    critic matrix (MPC: a_i = γ^{i-1}, b_i = 0; RQL: those for i < N and b_N = 1; SQL:
    b_i = 1; RPV: a_i = γ^{i-1} for i < N, b_N = γ^{N-1} with a state-value critic). A zero
    weight adds nothing, so a term of one kind is formed exactly as it always was."""
    N = out.shape[0]
    for i in range(N):
        wa = T[i, 0]
        wb = T[i, 1]
        for a in range(NZ):
            for b in range(NZ):
                v = wb * PQ[a, b] if wb != 0.0 else 0.0
                if a == b and wa != 0.0:
                    v = wa * R[a] + v if wb != 0.0 else wa * R[a]
                out[i, a, b] = v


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


@njit(cache=True)
def objective(x0, xp0, U, P, pred_step, params, method, G):
    """Actor objective J = Σ_i z_iᵀ P_i z_i over the prediction x̂_1 = x0,
    x̂_2 = Φ(pred_step, xp0, u_1), x̂_{i+1} = Φ(pred_step, x̂_i, u_i); actions U (N × 2). The
    prediction starts from xp0: the current state x0 itself (`agent.predictor_start=current`)
    or the plant state one integrator step older (`stale`, rcognita). If G has shape (N, 2) it
    receives ∂J/∂U (adjoint of the prediction)."""
    N = U.shape[0]
    want = G.shape[0] == N and G.ndim == 2 and N > 0
    X = np.empty((N, NX))
    work = np.empty((16, NZ))
    Ds = np.empty((N, NX, NZ)) if want else np.empty((N, 0, 0))
    return objective_into(x0, xp0, U, P, pred_step, params, method, G, X, Ds, work)


@njit(cache=True)
def objective_into(x0, xp0, U, P, pred_step, params, method, G, X, Ds, work):
    """`objective` on the caller's scratch, which keeps what it computed: the predictions X
    (N × NX), and if the gradient is wanted the predictor's Jacobians Ds[i] = ∂Φ/∂z_i
    (N × NX × NZ; rows i < N - 1 set); work: scratch of shape (16, NZ)."""
    N = U.shape[0]
    want = G.shape[0] == N and G.ndim == 2 and N > 0
    # work rows 0..11: the predictor's; rows 12..15: z, ∂ℓ/∂z, λ, λ'
    z = work[12]
    gz = work[13] if want else work[13, :0]
    lam = work[14, :NX]
    newlam = work[15, :NX]
    for a in range(NX):
        lam[a] = 0.0
    nojac = work[:0]  # a Jacobian of no rows: none computed
    X[0, :] = x0
    for i in range(N - 1):
        xi = xp0 if i == 0 else X[i]
        if want:
            predict_step(xi, U[i], pred_step, params, method, X[i + 1], Ds[i], work)
        else:
            predict_step(xi, U[i], pred_step, params, method, X[i + 1], nojac, work)
    J = 0.0
    for i in range(N - 1, -1, -1):
        if want:
            J += _adjoint_step(P[i], X[i], U[i], Ds[i], i < N - 1, lam, z, gz, newlam, G[i])
        else:
            J += _quad(P[i], X[i], U[i], z, gz)
    return J


@njit(cache=True)
def objective_scaled(x0, xp0, W, P, pred_step, params, method, center, radius, G):
    """The objective in scaled actions W ∈ [-1, 1]^{N×2}, u = center + radius·w, with its
    gradient in W (if G has shape (N, 2))."""
    N = W.shape[0]
    U = np.empty((N, NU))
    want = G.shape[0] == N and G.ndim == 2 and N > 0
    X = np.empty((N, NX))
    work = np.empty((16, NZ))
    Ds = np.empty((N, NX, NZ)) if want else np.empty((N, 0, 0))
    return objective_scaled_into(x0, xp0, W, P, pred_step, params, method, center, radius, G,
                                 U, X, Ds, work)


@njit(cache=True)
def objective_scaled_into(x0, xp0, W, P, pred_step, params, method, center, radius, G, U, X,
                          Ds, work):
    """`objective_scaled` on the caller's scratch (see `objective_into`); U (N × NU) receives
    the physical actions."""
    N = W.shape[0]
    for i in range(N):
        for a in range(NU):
            U[i, a] = center[a] + radius[a] * W[i, a]
    J = objective_into(x0, xp0, U, P, pred_step, params, method, G, X, Ds, work)
    if G.shape[0] == N and G.ndim == 2:
        for i in range(N):
            for a in range(NU):
                G[i, a] *= radius[a]
    return J
