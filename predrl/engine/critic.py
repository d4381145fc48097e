"""The critic Q̂ = ϑ·φ: quadratic features, the critic matrix, the TD error and the critic cost
as named functions, the TD least squares (sufficient statistics, box-constrained solve), the
spectrum projection, and the critic's per-step update over a ring buffer, with the one-step
or n-step TD target (`agent.critic.td_n`, `critic_update`)."""

import math
from collections import namedtuple

import numpy as np
from numba import njit

from .linalg import _cholesky_lower, box_qp
from .model import NX, NZ
from .objective import stage_cost
from .spectral import jacobi_eigh

NFEAT = NZ * (NZ + 1) // 2  # 28 quadratic critic features

# The critic's settings as they enter the compiled loop: ring-buffer size M (int), update
# period (int), ridge (float), weight box [weight_min, weight_max] (floats), initial weight of
# every feature (float), psd_projection (bool), eigenvalue_max (float); the reproduction
# switches (`critic_variants`): learning (bool: false keeps the initial weights), optimizer
# (OPT_LSQ, OPT_SLSQP), data (DATA_LATEST, DATA_OLDEST), buffer_rows B (int), pair
# (PAIR_APPLIED, PAIR_PREVIOUS_ACTION), and SLSQP's slsqp_restart_initial (bool), slsqp_tol
# (float), slsqp_max_iter (int), slsqp_numerical (bool); features: the agent's feature mask
# (NFEAT floats, 1.0 for a feature the critic has, `predrl.agents.parts.feature_mask`); eigen
# (EIGEN_LAPACK, EIGEN_JACOBI: the projection's eigen-solver, `psd_project`,
# `psd_project_jacobi`); td_n (int >= 1, default 1): the steps n of the TD target
# (`critic_update`, `nstep_target`; the default critic only).
CriticSettings = namedtuple("CriticSettings", [
    "buffer_size", "period", "ridge", "weight_min", "weight_max", "initial_weight",
    "psd_projection", "eigenvalue_max", "learning", "optimizer", "data", "buffer_rows", "pair",
    "slsqp_restart_initial", "slsqp_tol", "slsqp_max_iter", "slsqp_numerical", "features",
    "eigen", "td_n"], defaults=(1,))
EIGEN_LAPACK, EIGEN_JACOBI = 0, 1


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


@njit(cache=True, inline="always")
def features_masked(x, u, mask, out):
    """φ(x, u) of the agent's critic: the features of `features` whose mask entry is 0 (the
    monomials the critic does not have; `predrl.agents.parts.feature_mask`) set to 0. A
    state-value critic's mask drops every monomial with an action, so its φ is φ(x, 0)."""
    features(x, u, out)
    for n in range(out.shape[0]):
        if mask[n] == 0.0:
            out[n] = 0.0


@njit(cache=True)
def initial_weights(initial_weight, mask):
    """The critic's weights at the start of a run: initial_weight for every feature the
    critic has, 0 for the others (they stay 0: their feature is 0 on every TD row)."""
    out = np.empty(mask.shape[0])
    for n in range(mask.shape[0]):
        out[n] = initial_weight if mask[n] != 0.0 else 0.0
    return out


@njit(cache=True, inline="always")
def critic_accumulate(H, C, d, phi_prev, phi_next, rho_prev, sign):
    """Add (sign = 1) or remove (sign = -1) one TD transition to the sufficient statistics of
    the critic least squares: H = Σ φ_{j-1} φ_{j-1}ᵀ (upper triangle), C = Σ φ_{j-1} φ_jᵀ,
    d = Σ φ_{j-1} ρ_{j-1} (n-step: φ_{j-n}, φ_j and the target G_j, `_accumulate_term`)."""
    nf = phi_prev.shape[0]
    for i in range(nf):
        pi = sign * phi_prev[i]
        if pi == 0.0:
            continue
        d[i] += pi * rho_prev
        Hi = H[i, i:]  # row slices from 0: the loops compile to vector instructions
        pv = phi_prev[i:]
        for j in range(Hi.shape[0]):
            Hi[j] += pi * pv[j]
        Ci = C[i]
        for j in range(nf):
            Ci[j] += pi * phi_next[j]


@njit(cache=True)
def td_error(theta, theta_prev, phi_prev, phi_next, rho_prev, gamma):
    """The critic's temporal-difference errors over transitions given as rows,

        e_j = ϑ·φ_{j−1} − γ ϑ⁻·φ_j − ρ_{j−1},

    ϑ = theta, ϑ⁻ = theta_prev (the weights before the update), φ_{j−1} = φ(x_{j−1}, u_{j−1})
    (rows of phi_prev), φ_j = φ(x_j, u_j) (rows of phi_next), ρ_{j−1} = ρ(x_{j−1}, u_{j−1})
    (rho_prev). Returns e (one entry per row). The n-step error of `critic_update`,
    e_j = ϑ·φ_{j−n} − γ^n ϑ⁻·φ_j − G_j, is this one on the rows φ_{j−n}, φ_j, G_j
    (`nstep_target`) with gamma = γ^n."""
    M = phi_prev.shape[0]
    nf = phi_prev.shape[1]
    e = np.empty(M)
    for j in range(M):
        a = 0.0
        b = 0.0
        for i in range(nf):
            a += theta[i] * phi_prev[j, i]
            b += theta_prev[i] * phi_next[j, i]
        e[j] = a - gamma * b - rho_prev[j]
    return e


@njit(cache=True)
def critic_cost(theta, theta_prev, phi_prev, phi_next, rho_prev, gamma, ridge):
    """The cost the critic update minimizes over the weight box (`critic_solve`),

        ½ Σ_j e_j² + ½ ridge Σ_i (AᵀA)_ii (ϑ_i − ϑ⁻_i)²,

    e_j the TD errors (`td_error`), A the matrix of the rows φ_{j−1} (phi_prev); the n-step
    cost on the rows of the n-step error (`td_error`) with gamma = γ^n."""
    e = td_error(theta, theta_prev, phi_prev, phi_next, rho_prev, gamma)
    J = 0.0
    for j in range(e.shape[0]):
        J += 0.5 * e[j] * e[j]
    for i in range(phi_prev.shape[1]):
        aa = 0.0
        for j in range(phi_prev.shape[0]):
            aa += phi_prev[j, i] * phi_prev[j, i]
        J += 0.5 * ridge * aa * (theta[i] - theta_prev[i]) ** 2
    return J


@njit(cache=True)
def critic_solve(H, C, d, theta_prev, gamma, ridge, wmin, wmax, out):
    """Critic weights from the TD least squares given its sufficient statistics
    (`critic_accumulate` over the transitions of the buffer):

        min_{wmin ≤ ϑ ≤ wmax}  ½ Σ_j (ϑ·φ_{j-1} − γ ϑ⁻·φ_j − ρ_{j-1})²
                               + ½ ridge Σ_i (AᵀA)_ii (ϑ_i − ϑ⁻_i)²,

    (`critic_cost`; e_j the TD error `td_error`), A the matrix of the rows φ_{j-1},
    ϑ⁻ = theta_prev. Weights whose feature is zero on every row (diagonal of AᵀA below 1e-14
    of its largest entry) do not enter the cost and keep their previous value (clipped to the
    box). Solved in the Jacobi-scaled variables D ϑ (D = sqrt diag AᵀA) by the active-set
    method `box_qp`.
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
        if nfix == 0:  # idx is the identity: row slices from 0 (vector instructions)
            Hr = H[i, a:k]
            Hsr = Hs[a, a:k]
            Dr = D[a:k]
            for c in range(Hr.shape[0]):
                Hsr[c] = Hr[c] * inv / Dr[c]
        else:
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
    if not _cholesky_lower(P, n, 0.0)[1]:
        return False
    M = np.empty((n, n))
    for i in range(n):
        for j in range(i, n):
            M[i, j] = -P[i, j]
        M[i, i] += emax
    for i in range(n):
        for j in range(i):
            M[i, j] = M[j, i]
    return _cholesky_lower(M, n, 0.0)[1]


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
    _clipped_weights(theta, ev, V, emax)


@njit(cache=True, inline="always")
def _clipped_weights(theta, ev, V, emax):
    """ϑ of the critic matrix V diag(clip(ev, 0, emax)) Vᵀ (`psd_project`)."""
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
def psd_project_jacobi(theta, emax):
    """`psd_project` with the eigen-decomposition by cyclic Jacobi rotations
    (`spectral.jacobi_eigh`, `agent.critic.eigen=jacobi`) instead of LAPACK's: the same clip,
    other rounding."""
    P = np.empty((NZ, NZ))
    critic_matrix(theta, P)
    if _inside_spectrum_box(P, emax):
        return
    ev = np.empty(NZ)
    V = np.empty((NZ, NZ))
    jacobi_eigh(P, ev, V)
    _clipped_weights(theta, ev, V, emax)


@njit(cache=True)
def psd_project_masked(theta, emax, mask, eigen):
    """`psd_project` for the agent's critic, in place: the full map as `psd_project` (with
    eigen EIGEN_JACOBI as `psd_project_jacobi`; the masked ones by LAPACK); a map
    without mixed terms (diagonal) clips each weight to [0, emax] (its eigenvalues); otherwise
    the spectrum of the block of the z's whose square is a feature (a state-value critic: the
    state's) is clipped, and every weight outside that block or masked is 0."""
    full = True
    mixed = False
    n = 0
    for a in range(NZ):
        for b in range(a, NZ):
            full = full and mask[n] != 0.0
            mixed = mixed or (a != b and mask[n] != 0.0)
            n += 1
    if full:
        if eigen == EIGEN_JACOBI:
            psd_project_jacobi(theta, emax)
        else:
            psd_project(theta, emax)
        return
    live = np.empty(NZ, dtype=np.int64)
    pos = np.full(NZ, -1, dtype=np.int64)
    nl = 0
    n = 0
    for a in range(NZ):
        for b in range(a, NZ):
            if a == b and mask[n] != 0.0:
                pos[a] = nl
                live[nl] = a
                nl += 1
            n += 1
    if not mixed:
        n = 0
        for a in range(NZ):
            for b in range(a, NZ):
                theta[n] = min(max(theta[n], 0.0), emax) if a == b and mask[n] != 0.0 else 0.0
                n += 1
        return
    P = np.zeros((nl, nl))
    n = 0
    for a in range(NZ):
        for b in range(a, NZ):
            if pos[a] >= 0 and pos[b] >= 0 and mask[n] != 0.0:
                v = theta[n] if a == b else 0.5 * theta[n]
                P[pos[a], pos[b]] = v
                P[pos[b], pos[a]] = v
            n += 1
    if not _inside_spectrum_box(P, emax):
        ev, V = np.linalg.eigh(P)
        for i in range(nl):
            ev[i] = min(max(ev[i], 0.0), emax)
        for i in range(nl):
            for j in range(i, nl):
                acc = 0.0
                for k in range(nl):
                    acc += V[i, k] * ev[k] * V[j, k]
                P[i, j] = acc
                P[j, i] = acc
    n = 0
    for a in range(NZ):
        for b in range(a, NZ):
            inside = pos[a] >= 0 and pos[b] >= 0 and mask[n] != 0.0
            theta[n] = (P[pos[a], pos[b]] * (1.0 if a == b else 2.0)) if inside else 0.0
            n += 1


# The critic's state over a run (`critic_work`): the ring buffer of the last
# buffer_size + td_n + 1 applied pairs (features bphi, stage costs brho: every row that a TD
# term entering or leaving the window reads), the sufficient statistics H, C, d of the TD
# least squares (see `critic_update`), the weights theta (all initial_weight at the start),
# a spare vector theta_new and the initial weights theta_init; for the other reproduction
# switches (`critic_variants.critic_refit`): the history of pushed pairs (hphi, hrho; a ring of
# max(buffer_size, buffer_rows) + 2 rows) and the TD rows of an update (rows_prev, rows_next,
# rows_rho; buffer_size rows).
CriticWork = namedtuple("CriticWork", [
    "bphi", "brho", "H", "C", "d", "theta", "theta_new", "theta_init", "hphi", "hrho",
    "rows_prev", "rows_next", "rows_rho"])


@njit(cache=True)
def critic_work(critic):
    """The `CriticWork` of a run of the critic `critic` (`CriticSettings`) at its start."""
    nb = critic.buffer_size + critic.td_n + 1
    nh = max(critic.buffer_size, critic.buffer_rows) + 2
    theta = initial_weights(critic.initial_weight, critic.features)
    return CriticWork(
        np.empty((nb, NFEAT)), np.empty(nb), np.zeros((NFEAT, NFEAT)), np.zeros((NFEAT, NFEAT)),
        np.zeros(NFEAT), theta, np.empty(NFEAT), theta.copy(), np.zeros((nh, NFEAT)),
        np.zeros(nh), np.empty((critic.buffer_size, NFEAT)),
        np.empty((critic.buffer_size, NFEAT)), np.empty(critic.buffer_size))


@njit(cache=True, inline="always")
def nstep_target(brho, j, n, gamma):
    """The target of TD term j from the ring of stage costs brho (row i % len):
    G_j = Σ_{m=0..n-1} γ^m ρ_{j-n+m}, the discounted stage costs of the n applied pairs from
    j − n on (n = 1: ρ_{j-1}, read as it always was)."""
    nb = brho.shape[0]
    if n == 1:
        return brho[(j - 1) % nb]
    acc = 0.0
    g = 1.0
    for m in range(n):
        acc += g * brho[(j - n + m) % nb]
        g *= gamma
    return acc


@njit(cache=True, inline="always")
def _accumulate_term(H, C, d, bphi, brho, j, n, gamma, sign):
    """Add (sign = 1) or remove (sign = -1) TD term j (pairs j − n -> j, target
    `nstep_target`) of the ring buffer bphi, brho to the sums H, C, d (`critic_accumulate`)."""
    nb = bphi.shape[0]
    critic_accumulate(H, C, d, bphi[(j - n) % nb], bphi[j % nb],
                      nstep_target(brho, j, n, gamma), sign)


@njit(cache=True)
def discount_power(gamma, n):
    """γ^n as a running product (n = 1: γ itself)."""
    g = 1.0
    for _ in range(n):
        g *= gamma
    return g


@njit(cache=True)
def critic_update(k, critic, cw, gamma):
    """The critic's part of control step k, in place on cw.theta (`CriticWork`; settings
    `CriticSettings`, discount gamma): bring the sufficient statistics H, C, d up to the TD
    terms j = max(n, k - M) .. k - 1 (M = buffer_size, n = td_n; term j pairs the applied
    pairs j − n -> j with the target G_j = Σ_{m<n} γ^m ρ_{j-n+m}, `nstep_target`; updated as
    terms enter and leave, recomputed every M steps) of the ring buffer bphi, brho (features
    and stage costs of the applied pairs, row j % len, M + n + 1 rows), then, every `period`
    steps, solve the TD least squares with the discount γ^n of the bootstrapped term and, if
    psd_projection, clip the critic matrix's spectrum to [0, eigenvalue_max]. The first update
    is at k = n + 1. Returns (solved, solve succeeded)."""
    n = critic.td_n
    if k < n + 1:
        return False, True
    bphi, brho, H, C, d = cw.bphi, cw.brho, cw.H, cw.C, cw.d
    buf_size = critic.buffer_size
    if (k - 1) % buf_size == 0:
        H[:, :] = 0.0
        C[:, :] = 0.0
        d[:] = 0.0
        for jn in range(max(n, k - buf_size), k):
            _accumulate_term(H, C, d, bphi, brho, jn, n, gamma, 1.0)
    else:
        _accumulate_term(H, C, d, bphi, brho, k - 1, n, gamma, 1.0)
        jo = k - 1 - buf_size
        if jo >= n:
            _accumulate_term(H, C, d, bphi, brho, jo, n, gamma, -1.0)
    if k % critic.period != 0:
        return False, True
    gn = gamma if n == 1 else discount_power(gamma, n)
    ok = critic_solve(H, C, d, cw.theta, gn, critic.ridge, critic.weight_min,
                      critic.weight_max, cw.theta_new)
    if ok:
        cw.theta[:] = cw.theta_new
        if critic.psd_projection:
            psd_project_masked(cw.theta, critic.eigenvalue_max, critic.features,
                               critic.eigen)
    return True, ok


@njit(cache=True, inline="always")
def critic_push(k, x, u, rho, cw, mask):
    """Store the applied pair of step k (its features φ(x, u) of the critic's mask, its stage
    cost rho) in the ring buffer of cw (row k % len)."""
    nb = cw.bphi.shape[0]
    features_masked(x, u, mask, cw.bphi[k % nb])
    cw.brho[k % nb] = rho


@njit(cache=True)
def critic_replay(Xs, Us, R, gamma, critic):
    """The critic updates of a closed loop replayed on its applied pairs (x_k, u_k), rows of
    Xs and Us, without the actor: what the critic costs per step (the benchmark times it);
    stage-cost weights R, discount gamma, settings `CriticSettings`. Returns the final
    weights."""
    cw = critic_work(critic)
    for k in range(Xs.shape[0]):
        critic_update(k, critic, cw, gamma)
        critic_push(k, Xs[k], Us[k], stage_cost(Xs[k], Us[k], R), cw, critic.features)
    return cw.theta
