"""SLSQP, compiled: sequential least squares programming for box-constrained problems, as in
D. Kraft, "A software package for sequential quadratic programming", DFVLR-FB 88-28 (1988),
the method scipy's `minimize(method="SLSQP")` runs, with its constants, so that the two take
the same iterates.

The method (Kraft 1988; Han-Powell SQP): the Hessian of the Lagrangian is approximated by
B = L D Lᵀ (L unit lower triangular), started as the identity and refined by a damped BFGS
update (Powell: the curvature pair is mixed with B s so that sᵀy ≥ 0.2 sᵀBs) applied to the
factors as two rank-one updates (Fletcher and Powell 1974). Each iteration finds the step s
from the quadratic subproblem min ½ sᵀBs + gᵀs subject to the bounds xl - x ≤ s ≤ xu - x, as
the least squares problem min ‖E s - f‖ (E = D^½ Lᵀ, f = -E⁻ᵀ g) with the bounds as
inequality rows: it is turned into a least distance problem (LSI) and solved through its dual,
a nonnegative least squares problem (LDP, NNLS; Lawson and Hanson 1974, ch. 23). The step is
cut back by an Armijo test on the L1 merit function (with bounds only, the objective itself):
accepted when J(x + αs) - J(x) ≤ 0.1 α gᵀs, else α ← max(0.1, quadratic interpolation), at
most 10 cuts. Stopping rules: |gᵀs| < acc at the subproblem (converged), or after a step
|ΔJ| < acc or ‖s‖ < acc (converged); an uphill subproblem step resets B (after 5 resets: a
relaxed test with 10 acc); `max_iter` iterations reached (mode 9; as scipy 1.15 counts them,
after max_iter - 1 steps).

Reverse communication, as scipy drives Kraft's code: `slsqp_start` and `slsqp_step` return a
mode; 1: evaluate J at x and call `slsqp_step` again; -1: evaluate the gradient at x; 0:
converged; 3-9: scipy's failure modes (3: NNLS iteration limit, 4: subproblem incompatible,
5: singular E, 8: positive directional derivative, 9: iteration limit). The objective stays
with the caller, so every caller is an ordinary compiled function that numba caches (an
objective passed as a first-class function would make every caller uncacheable).

Scope: box bounds only (no general constraints, hence no augmented subproblem for an
inconsistent linearisation: with bounds only and x inside them s = 0 is always feasible; a
numerical failure ends with mode 4), inexact line search only (scipy's, acc > 0).

`slsqp_actor` and `slsqp_critic` drive it on the actor's and the critic's objectives with the
settings of `actor.solve_slsqp` and `critic_variants.critic_slsqp` (scipy), without objmode.
"""

import math

import numpy as np
from numba import njit

from .critic_variants import SLSQP_EPS, fd_step, td_cost
from .model import NU, NX, NZ, predict_step
from .objective import _quad, objective_scaled_into

EPMACH = 2.22e-16  # Kraft's machine precision constant
NEED_F, NEED_G, CONVERGED = 1, -1, 0  # the modes that ask for a value, for a gradient; success
# float workspace slots: step fraction α, J at the start of the line search, directional
# derivative along the current step, merit at its start, acc, 10 acc
_ALPHA, _F0, _H3, _T0, _ACC, _TOL = range(6)
# integer workspace slots: iterations, their limit, Hessian resets, line search steps,
# iterations whose step came from the augmented subproblem
_ITER, _ITERMX, _IRESET, _LINE, _AUGMENTED = range(5)
_NF, _NI = 6, 5


@njit(cache=True)
def workspace(n):
    """The state of one SLSQP solve over n variables: (float array, int array), room for the
    n + 1 of an augmented subproblem."""
    n1 = n + 1
    m = 2 * n1
    size = _NF + n * n + n1 * n1 + 6 * n1 + m * n1 + m * (n1 + 1) + 4 * m + 2 * (n1 + 1)
    return np.zeros(size), np.zeros(_NI + m, dtype=np.int64)


@njit(cache=True)
def _views(fw, iw, n):
    n1 = n + 1
    m = 2 * n1
    o = _NF
    L = fw[o:o + n * n].reshape((n, n))  # unit lower L below the diagonal, D on it
    o += n * n
    E = fw[o:o + n1 * n1].reshape((n1, n1))
    o += n1 * n1
    vecs = fw[o:o + 6 * n1].reshape((6, n1))  # s, x0, u, v, f, scratch
    o += 6 * n1
    G = fw[o:o + m * n1].reshape((m, n1))
    o += m * n1
    At = fw[o:o + m * (n1 + 1)]  # room for the dual (NNLS) matrix
    o += m * (n1 + 1)
    h = fw[o:o + m]
    y = fw[o + m:o + 2 * m]
    dual = fw[o + 2 * m:o + 4 * m].reshape((2, m))  # NNLS's scratch
    o += 4 * m
    b = fw[o:o + n1 + 1]
    z = fw[o + n1 + 1:o + 2 * n1 + 2]
    return L, E, vecs, G, At, h, y, dual, b, z, iw[_NI:]


# --------------------------------------------------------------------------- linear algebra


@njit(cache=True)
def _house_make(u, p, l1, m):
    """Build the Householder reflection that zeroes u[l1:m] into u[p] (Lawson-Hanson H1): u[p]
    receives the new pivot, the reflection is u with `up` (returned) at p; 0.0: none."""
    if p < 0 or p >= l1 or l1 >= m:
        return 0.0
    cl = abs(u[p])
    for j in range(l1, m):
        cl = max(abs(u[j]), cl)
    if cl <= 0.0:
        return 0.0
    clinv = 1.0 / cl
    sm = (u[p] * clinv) ** 2
    for j in range(l1, m):
        sm += (u[j] * clinv) ** 2
    cl = cl * math.sqrt(sm)
    if u[p] > 0.0:
        cl = -cl
    up = u[p] - cl
    u[p] = cl
    return up


@njit(cache=True)
def _house_apply(u, up, p, l1, m, c):
    """Apply the reflection of `_house_make` (u, up) to the vector c (Lawson-Hanson H2)."""
    if p < 0 or p >= l1 or l1 >= m:
        return
    if abs(u[p]) <= 0.0:
        return
    bb = up * u[p]
    if bb >= 0.0:
        return
    bb = 1.0 / bb
    sm = c[p] * up
    for i in range(l1, m):
        sm += c[i] * u[i]
    if sm == 0.0:
        return
    sm *= bb
    c[p] += sm * up
    for i in range(l1, m):
        c[i] += sm * u[i]


@njit(cache=True, inline="always")
def _rotation(a, b):
    """Givens rotation (c, s, r) with c a + s b = r, -s a + c b = 0 (LINPACK's construction)."""
    roe = a if abs(a) > abs(b) else b
    scale = abs(a) + abs(b)
    if scale == 0.0:
        return 1.0, 0.0, 0.0
    r = scale * math.sqrt((a / scale) ** 2 + (b / scale) ** 2)
    r = math.copysign(1.0, roe) * r
    return a / r, b / r, r


@njit(cache=True)
def _house_apply_cols(A, c, up, p, l1, c0, t):
    """`_house_apply` of the reflection in column c of A (M × N) to each of the columns
    c0 … N-1 of A, row by row over those columns (each column's sums in the same order as
    `_house_apply`'s, so the same numbers); t: scratch of N entries. (The rows are taken as
    views from column c0 so that the inner loops index from 0, which lets them vectorize.)"""
    M, N = A.shape
    if p < 0 or p >= l1 or l1 >= M or c0 >= N:
        return
    if abs(A[p, c]) <= 0.0:
        return
    bb = up * A[p, c]
    if bb >= 0.0:
        return
    bb = 1.0 / bb
    nc = N - c0
    tc = t[c0:N]
    row = A[p, c0:N]
    for k in range(nc):
        tc[k] = row[k] * up
    for i in range(l1, M):
        ui = A[i, c]
        row = A[i, c0:N]
        for k in range(nc):
            tc[k] += row[k] * ui
    row = A[p, c0:N]
    for k in range(nc):  # a column whose sum is zero is left as it is
        row[k] = row[k] + (tc[k] * bb) * up if tc[k] != 0.0 else row[k]
    for i in range(l1, M):
        ui = A[i, c]
        row = A[i, c0:N]
        for k in range(nc):
            row[k] = row[k] + (tc[k] * bb) * ui if tc[k] != 0.0 else row[k]


@njit(cache=True)
def _nnls_remove(A, b, x, index, nsetp, jj, col):
    """Move the column at position jj of the passive set out of it (its x set to zero):
    re-triangularise the remaining columns with Givens rotations, shift them left and put it
    last (position nsetp - 1, the first of the zero set). Returns (the new set size, the
    column). A holds the columns in the order of index; col: scratch of M entries."""
    M, N = A.shape
    i = index[jj]
    x[i] = 0.0
    for j in range(jj + 1, nsetp):
        index[j - 1] = index[j]
        c, s, r = _rotation(A[j - 1, j], A[j, j])
        for k in range(N):
            t = c * A[j - 1, k] + s * A[j, k]
            A[j, k] = c * A[j, k] - s * A[j - 1, k]
            A[j - 1, k] = t
        A[j - 1, j] = r
        A[j, j] = 0.0
        t = c * b[j - 1] + s * b[j]
        b[j] = c * b[j] - s * b[j - 1]
        b[j - 1] = t
    for r in range(M):
        col[r] = A[r, jj]
    for j in range(jj + 1, nsetp):
        for r in range(M):
            A[r, j - 1] = A[r, j]
    for r in range(M):
        A[r, nsetp - 1] = col[r]
    index[nsetp - 1] = i
    return nsetp - 1, i


@njit(cache=True)
def _swap_columns(A, index, p, q):
    """Exchange the columns at positions p and q of A and of index."""
    for r in range(A.shape[0]):
        t = A[r, p]
        A[r, p] = A[r, q]
        A[r, q] = t
    j = index[p]
    index[p] = index[q]
    index[q] = j


@njit(cache=True)
def _nnls_pick(A, b, w, z, iz1, nsetp):
    """The column of the zero set (positions iz1 … N-1) to free next: the largest positive
    dual w whose reflected column is independent of the passive set and gives a positive
    coefficient. Returns (its position, its reflection's up), position -1: none (the solution
    is optimal)."""
    M, N = A.shape
    while True:
        wmax = 0.0
        izmax = -1
        for iz in range(iz1, N):
            if w[iz] > wmax:
                wmax = w[iz]
                izmax = iz
        if izmax < 0:
            return -1, 0.0
        col = A[:, izmax]
        asave = col[nsetp]
        up = _house_make(col, nsetp, nsetp + 1, M)
        unorm = 0.0
        for r in range(nsetp):
            unorm += col[r] * col[r]
        unorm = math.sqrt(unorm)
        t = 0.01 * abs(col[nsetp])
        if (unorm + t) - unorm > 0.0:
            z[:] = b
            _house_apply(col, up, nsetp, nsetp + 1, M, z)
            if z[nsetp] / col[nsetp] > 0.0:
                return izmax, up
        col[nsetp] = asave
        w[izmax] = 0.0


@njit(cache=True)
def _nnls_passive(A, z, x, index, nsetp):
    """The least squares solution z on the passive set (back substitution), and the step
    from x towards it that keeps x ≥ 0. Returns (α, position of the column that limits it,
    -1: none, x = z)."""
    for ip in range(nsetp - 1, -1, -1):
        if ip != nsetp - 1:
            zi = -z[ip + 1]
            if zi != 0.0:
                for r in range(ip + 1):
                    z[r] += zi * A[r, ip + 1]
        z[ip] = z[ip] / A[ip, ip]
    alpha = 1.0
    jj = -1
    for ip in range(nsetp):
        if z[ip] <= 0.0:
            k = index[ip]
            t = -x[k] / (z[ip] - x[k])
            if not alpha < t:
                alpha = t
                jj = ip
    for ip in range(nsetp):
        k = index[ip]
        x[k] = (1.0 - alpha) * x[k] + alpha * z[ip]
    return jj


@njit(cache=True)
def nnls(A, b, x, w, z, index, t):
    """min ‖A x - b‖ subject to x ≥ 0 (Lawson-Hanson NNLS, Kraft's revision, at most 3 N
    inner iterations) for the M × N matrix A, in place on A and b (left as Q A, Q b, A's
    columns permuted as index says: passive ones first). w, t: scratch of N entries, z of M.
    The columns are kept in the order of index so that the products over the zero set run
    over contiguous columns, row by row. Returns (mode, residual norm): 1 solved, 3 iteration
    limit."""
    M, N = A.shape
    mode = 1
    it = 0
    for i in range(N):
        index[i] = i
        x[i] = 0.0
    iz1 = 0
    nsetp = 0
    while mode == 1 and iz1 < N and nsetp < M:
        wz = w[iz1:N]  # from 0: the loops vectorize
        for k in range(N - iz1):
            wz[k] = 0.0
        for r in range(nsetp, M):
            br = b[r]
            row = A[r, iz1:N]
            for k in range(N - iz1):
                wz[k] += row[k] * br
        iz, up = _nnls_pick(A, b, w, z, iz1, nsetp)
        if iz < 0:
            break
        b[:] = z
        if iz != iz1:
            _swap_columns(A, index, iz, iz1)
            w[iz] = w[iz1]
        iz1 += 1
        nsetp += 1
        _house_apply_cols(A, nsetp - 1, up, nsetp - 1, nsetp, iz1, t)
        A[nsetp:, nsetp - 1] = 0.0
        w[nsetp - 1] = 0.0
        while True:
            it += 1
            jj = _nnls_passive(A, z, x, index, nsetp) if it <= 3 * N else -2
            if jj == -2:
                mode = 3
            if jj < 0:
                break
            while jj >= 0:  # remove every passive column whose x reached zero
                nsetp = _nnls_remove(A, b, x, index, nsetp, jj, z)[0]
                iz1 -= 1
                if nsetp <= 0:
                    mode = 3
                    break
                jj = -1
                for ip in range(nsetp):
                    if x[index[ip]] <= 0.0:
                        jj = ip
                        break
            if mode != 1:
                break
            z[:] = b
    rn = 0.0
    for r in range(nsetp, M):
        rn += b[r] * b[r]
    return mode, math.sqrt(rn)


@njit(cache=True)
def _ldp(G, h, mg, x, At, b, y, dual, z, index):
    """min ½‖x‖² subject to the first mg rows of G x ≥ h, through the dual NNLS. Returns the
    mode: 1 solved, 3 NNLS iteration limit, 4 incompatible."""
    n = x.shape[0]
    x[:] = 0.0
    if mg == 0:
        return 1
    Ad = At[:(n + 1) * mg].reshape((n + 1, mg))  # column j: G's row j and h[j]
    for i in range(n):
        for j in range(mg):
            Ad[i, j] = G[j, i]
    for j in range(mg):
        Ad[n, j] = h[j]
    bd = b[:n + 1]
    bd[:] = 0.0
    bd[n] = 1.0
    yd = y[:mg]
    mode, rnorm = nnls(Ad, bd, yd, dual[0, :mg], z[:n + 1], index[:mg], dual[1, :mg])
    if mode != 1:
        return mode
    if rnorm <= 0.0:
        return 4
    acc = 0.0
    for j in range(mg):
        acc += h[j] * yd[j]
    fac = 1.0 - acc
    if not (1.0 + fac) - 1.0 > 0.0:
        return 4
    fac = 1.0 / fac
    for j in range(n):
        acc = 0.0
        for i in range(mg):
            acc += G[i, j] * yd[i]
        x[j] = fac * acc
    return 1


@njit(cache=True)
def _least_squares_form(L, g, aug, E, f):
    """E = D^½ Lᵀ and f = -E⁻ᵀ g, so that ‖E s - f‖² = sᵀ(L D Lᵀ)s + 2 gᵀs + const; with
    aug > 0 (the augmented subproblem) one more variable, E's last diagonal entry aug, f's 0.
    Then E is triangularised by reflections (row by row: E is upper triangular already, so each
    reflection only changes its pivot row; the same arithmetic as the general one)."""
    n = g.shape[0]
    na = E.shape[0]
    for i in range(n):
        diag = math.sqrt(L[i, i])
        for j in range(i):
            E[i, j] = 0.0
        E[i, i] = diag
        for j in range(i + 1, n):
            E[i, j] = diag * L[j, i]
        acc = 0.0
        for k in range(i):
            acc += E[k, i] * f[k]
        f[i] = (g[i] - acc) / diag
    if aug > 0.0:
        for j in range(n):
            E[n, j] = 0.0
            E[j, n] = 0.0
        E[n, n] = aug
        f[n] = 0.0
    for i in range(na):
        f[i] = -f[i]
    for i in range(na - 1):
        piv = E[i, i]
        cl = abs(piv)
        if cl <= 0.0:
            continue
        cl = cl * math.sqrt((piv * (1.0 / cl)) ** 2)
        if piv > 0.0:
            cl = -cl
        up = piv - cl
        E[i, i] = cl
        bb = up * cl
        if bb >= 0.0:
            continue
        bb = 1.0 / bb
        for j in range(i + 1, na):
            sm = E[i, j] * up
            if sm != 0.0:
                E[i, j] += (sm * bb) * up
        sm = f[i] * up
        if sm != 0.0:
            f[i] += (sm * bb) * up


@njit(cache=True)
def _bound_rows(E, f, lo, hi, G, h, work):
    """The rows of the bounds lo ≤ s ≤ hi (those that are finite; lower ones first) in the
    variables of the least distance problem: G = ±eₖᵀ E⁻¹, h = bound ∓ G f; a lower bound's
    row is computed once and negated for the upper one. Returns the number of rows.
    The rows eₖᵀ E⁻¹ (forward substitution with Eᵀ) are computed for all k at once, column j
    of E⁻¹ from the ones before it, so that the inner loop runs over k (each row's sums in
    the order of its own substitution, hence the same numbers); work: scratch of
    na (na + 2) entries."""
    na = E.shape[0]
    RT = work[:na * na].reshape((na, na))  # RT[j, k]: entry j of row k of E⁻¹ (j ≥ k)
    acc = work[na * na:na * na + na]
    hacc = work[na * na + na:na * na + 2 * na]  # (eₖᵀ E⁻¹) · f
    for k in range(na):
        hacc[k] = 0.0
    for j in range(na):
        for k in range(j + 1):
            acc[k] = 0.0
        for q in range(j):
            e = E[q, j]
            for k in range(q + 1):
                acc[k] += RT[q, k] * e
        ejj = E[j, j]
        fj = f[j]
        for k in range(j + 1):
            RT[j, k] = ((1.0 if j == k else 0.0) - acc[k]) / ejj
            hacc[k] += RT[j, k] * fj
    nlow = 0
    for k in range(na):
        if math.isfinite(lo[k]):
            nlow += 1
    il = 0
    iu = nlow
    zero = 0.0
    for k in range(na):
        if math.isfinite(lo[k]):
            for j in range(k):
                G[il, j] = zero
            for j in range(k, na):
                G[il, j] = RT[j, k]
            h[il] = lo[k] - hacc[k]
            il += 1
        if math.isfinite(hi[k]):
            for j in range(k):
                G[iu, j] = -zero
            for j in range(k, na):
                G[iu, j] = -RT[j, k]
            h[iu] = -hi[k] - (-hacc[k])
            iu += 1
    return iu


@njit(cache=True)
def _subproblem(L, g, lo, hi, s, Eb, fb, Gb, h, At, y, dual, b, z, index, r, aug):
    """The search direction s: min ½ sᵀ(L D Lᵀ)s + gᵀs subject to lo ≤ s ≤ hi (bounds that are
    not finite are left out), as min ‖E s - f‖ with the bounds as the rows of G s ≥ h (LSI),
    a least distance problem in E s - f solved by `_ldp`; with aug > 0 the augmented problem
    over one more variable in [lo[n], hi[n]] weighted by aug. s is clipped into [lo, hi].
    Returns the mode (1: solved, 3, 4, 5: failed)."""
    n = g.shape[0]
    na = n + 1 if aug > 0.0 else n
    E = Eb[:na, :na]
    f = fb[:na]
    _least_squares_form(L, g, aug, E, f)
    mg = _bound_rows(E, f, lo, hi, Gb, h, At)
    if mg > 0:
        for j in range(na):
            if not abs(E[j, j]) >= EPMACH:
                return 5
    sa = s[:na]
    mode = _ldp(Gb[:, :na], h, mg, sa, At, b, y, dual, z, index)
    if mode != 1:
        return mode
    for i in range(na):
        sa[i] = sa[i] + f[i]
    for i in range(na - 1, -1, -1):
        acc = 0.0
        for j in range(i + 1, na):
            acc += E[i, j] * sa[j]
        sa[i] = (sa[i] - acc) / E[i, i]
    for i in range(na):
        if math.isfinite(lo[i]) and sa[i] < lo[i]:
            sa[i] = lo[i]
        elif math.isfinite(hi[i]) and sa[i] > hi[i]:
            sa[i] = hi[i]
    return 1


@njit(cache=True)
def ldl_update(L, z, sigma, w):
    """L D Lᵀ + σ z zᵀ in place on the factors (L below the diagonal of L, D on it), by the
    method of Fletcher and Powell (1974) as Kraft codes it; z is overwritten, w is scratch
    (used when σ < 0)."""
    n = z.shape[0]
    if sigma == 0.0:
        return
    t = 1.0 / sigma
    if sigma < 0.0:
        for i in range(n):
            w[i] = z[i]
        for i in range(n):
            v = w[i]
            t = t + v * v / L[i, i]
            for j in range(i + 1, n):
                w[j] = w[j] - v * L[j, i]
        if t >= 0.0:
            t = EPMACH / sigma
        for j in range(n - 1, -1, -1):
            u = w[j]
            w[j] = t
            t = t - u * u / L[j, j]
    for i in range(n):
        v = z[i]
        delta = v / L[i, i]
        tp = w[i] if sigma < 0.0 else t + delta * v
        alpha = tp / t
        L[i, i] = alpha * L[i, i]
        if i == n - 1:
            return
        beta = delta / tp
        if alpha > 4.0:
            gamma = t / tp
            for j in range(i + 1, n):
                u = L[j, i]
                L[j, i] = gamma * u + beta * z[j]
                z[j] = z[j] - v * u
        else:
            for j in range(i + 1, n):
                z[j] = z[j] - v * L[j, i]
                L[j, i] = L[j, i] + beta * z[j]
        t = tp


@njit(cache=True, inline="always")
def _norm(v):
    acc = 0.0
    for i in range(v.shape[0]):
        acc += v[i] * v[i]
    return math.sqrt(acc)


@njit(cache=True)
def _line_step(fw, iw, x, s, x0):
    """The next trial point x = x0 + α s of the line search (s scaled by α in place)."""
    iw[_LINE] += 1
    alpha = fw[_ALPHA]
    fw[_H3] = alpha * fw[_H3]
    for i in range(x.shape[0]):
        s[i] = alpha * s[i]
        x[i] = x0[i] + s[i]
    return NEED_F


@njit(cache=True)
def _iterate(fw, iw, x, xl, xu, f, g, reset):
    """From the current point (J f, gradient g): reset B first if asked; the next iteration's
    subproblem (augmented if the plain one is incompatible), its convergence and uphill
    tests, the first trial point. Returns the mode."""
    n = x.shape[0]
    L, E, vecs, G, At, h, y, dual, b, z, index = _views(fw, iw, n)
    s, x0, u, v, fv, r = vecs[0], vecs[1], vecs[2], vecs[3], vecs[4], vecs[5]
    badlin = False  # this iteration's subproblem needed the augmented form
    while True:
        if reset:
            iw[_IRESET] += 1
            if iw[_IRESET] > 5:  # relaxed test after repeated uphill directions
                if (abs(f - fw[_F0]) < fw[_TOL] or _norm(s[:n]) < fw[_TOL]) and not badlin:
                    return CONVERGED
                return 8
            L[:, :] = 0.0
            for i in range(n):
                L[i, i] = 1.0
        reset = False
        iw[_ITER] += 1
        if iw[_ITER] >= iw[_ITERMX]:  # scipy 1.15: max_iter - 1 steps, then mode 9
            return 9
        for i in range(n):
            u[i] = xl[i] - x[i]
            v[i] = xu[i] - x[i]
        mode = _subproblem(L, g, u, v, s, E, fv, G, h, At, y, dual, b, z, index, r, 0.0)
        badlin = mode == 4
        if badlin:  # s_{n+1} in [0, 1] relaxes the linearisation, weighted 100, 1e3, ...
            u[n] = 0.0
            v[n] = 1.0
            aug = 100.0
            for _ in range(6):
                mode = _subproblem(L, g, u, v, s, E, fv, G, h, At, y, dual, b, z, index, r,
                                   aug)
                if mode != 4:
                    break
                aug *= 10.0
            if mode == 1:
                iw[_AUGMENTED] += 1
        if mode != 1:
            return mode
        gs = 0.0
        for i in range(n):
            v[i] = g[i]  # the gradient of the Lagrangian (no general constraints)
            x0[i] = x[i]
            gs += g[i] * s[i]
        fw[_F0] = f
        if abs(gs) < fw[_ACC] and not badlin:
            return CONVERGED
        fw[_T0] = f
        fw[_H3] = gs
        if gs >= 0.0:
            reset = True
            continue
        iw[_LINE] = 0
        fw[_ALPHA] = 1.0
        return _line_step(fw, iw, x, s, x0)


@njit(cache=True)
def slsqp_start(fw, iw, x, xl, xu, f, g, acc, max_iter):
    """Start a solve from x (inside [xl, xu]; J f and gradient g there) with the accuracy acc
    (> 0; scipy's ftol) and at most max_iter iterations, on the `workspace` (fw, iw). Returns
    the mode (NEED_F: x holds the first trial point)."""
    fw[_ACC] = abs(acc)
    fw[_TOL] = 10.0 * abs(acc)
    iw[_ITER] = 0
    iw[_ITERMX] = max_iter
    iw[_IRESET] = 0
    iw[_AUGMENTED] = 0
    n = x.shape[0]
    L, E, vecs, G, At, h, y, dual, b, z, index = _views(fw, iw, n)
    vecs[0, :] = 0.0  # s
    return _iterate(fw, iw, x, xl, xu, f, g, True)


@njit(cache=True)
def slsqp_step(fw, iw, x, xl, xu, f, g, mode):
    """Continue a solve after the caller has done what `mode` asked: NEED_F (f: J at x) or
    NEED_G (g: the gradient at x). Returns the next mode."""
    n = x.shape[0]
    L, E, vecs, G, A, h, y, dual, b, z, index = _views(fw, iw, n)
    s, x0, u, v = vecs[0, :n], vecs[1, :n], vecs[2, :n], vecs[3, :n]
    if mode == NEED_F:  # the line search's Armijo test on the trial point
        h1 = f - fw[_T0]
        h3 = fw[_H3]
        if h1 <= h3 / 10.0 or iw[_LINE] > 10:
            if abs(f - fw[_F0]) < fw[_ACC] or _norm(s) < fw[_ACC]:
                return CONVERGED
            return NEED_G
        fw[_ALPHA] = max(h3 / (2.0 * (h3 - h1)), 0.1)
        return _line_step(fw, iw, x, s, x0)
    if mode != NEED_G:
        return mode
    # the damped BFGS update of L D Lᵀ with s and the gradient change u
    for i in range(n):
        u[i] = g[i] - v[i]
    for i in range(n):
        acc = 0.0
        for j in range(i + 1, n):
            acc += L[j, i] * s[j]
        v[i] = s[i] + acc
    for i in range(n):
        v[i] = L[i, i] * v[i]
    for i in range(n - 1, -1, -1):
        acc = 0.0
        for j in range(i):
            acc += L[i, j] * v[j]
        v[i] = v[i] + acc
    h1 = 0.0
    h2 = 0.0
    for i in range(n):
        h1 += s[i] * u[i]
        h2 += s[i] * v[i]
    h3 = 0.2 * h2
    if h1 < h3:
        h4 = (h2 - h3) / (h2 - h1)
        h1 = h3
        for i in range(n):
            u[i] = h4 * u[i]
        if 1.0 - h4 != 0.0:
            for i in range(n):
                u[i] = u[i] + (1.0 - h4) * v[i]
    if h1 == 0.0 or h2 == 0.0:
        return _iterate(fw, iw, x, xl, xu, f, g, True)
    ldl_update(L, u, 1.0 / h1, v)
    ldl_update(L, v, -1.0 / h2, u)
    return _iterate(fw, iw, x, xl, xu, f, g, False)


@njit(cache=True)
def iterations(iw):
    """The iterations of the solve on the workspace (scipy's nit)."""
    return iw[_ITER]


@njit(cache=True)
def augmented(iw):
    """How many of them took their step from the augmented subproblem."""
    return iw[_AUGMENTED]


# --------------------------------------------------------------------------- the engine's


@njit(cache=True)
def _actor_value(vc, x0, xp0, Wv, P, pred_step, params, method, center, radius, physical, G,
                 scratch):
    """J at the variables vc (scaled actions, or physical ones with physical), as
    `actor.solve_slsqp` computes it; with G (N × NU) also its gradient in the scaled actions.
    `objective_scaled` on scratch allocated once per solve (U, X, Ds, Ds of no rows, work)."""
    U, X, Ds, Dn, work = scratch
    N = Wv.shape[0]
    for i in range(N):
        for a in range(NU):
            vk = vc[i * NU + a]
            Wv[i, a] = (vk - center[a]) / radius[a] if physical else vk
    if G.shape[0] == N:
        return objective_scaled_into(x0, xp0, Wv, P, pred_step, params, method, center, radius,
                                     G, U, X, Ds, work)
    return objective_scaled_into(x0, xp0, Wv, P, pred_step, params, method, center, radius, G,
                                 U, X, Dn, work)


@njit(cache=True)
def _actor_tail(x0, xp0, U, P, pred_step, params, method, i0, Xb, qb, X, q, work):
    """J of `objective_into` (the same arithmetic) when the actions before i0 are those of
    the base evaluation, whose predictions Xb and stage terms qb are kept: the predictions
    from x̂_{i0+1} on into X (X[i0] is Xb's), the terms from i0 on into q, the sum from the
    last term down as `objective_into` adds them. i0 = 0 with X, q = Xb, qb: the base."""
    N = U.shape[0]
    z = work[12]
    nograd = work[13, :0]
    nojac = work[:0]
    if i0 == 0:
        X[0, :] = x0
    for i in range(i0, N - 1):
        xi = xp0 if i == 0 else (Xb[i] if i == i0 else X[i])
        predict_step(xi, U[i], pred_step, params, method, X[i + 1], nojac, work)
    J = 0.0
    for i in range(N - 1, -1, -1):
        if i >= i0:
            q[i] = _quad(P[i], Xb[i] if i == i0 else X[i], U[i], z, nograd)
            J += q[i]
        else:
            J += qb[i]
    return J


@njit(cache=True)
def _actor_eval(mode, f, v, lo, hi, vc, x0, xp0, Wv, P, pred_step, params, method, center,
                radius, physical, numerical, G, g, scratch, fd):
    """What `mode` asks for at the variables v clipped into [lo, hi]: NEED_F: returns J;
    NEED_G: the gradient over v into g (the adjoint one, or the forward differences of
    `actor.objective_fd`, scipy's: absolute step sqrt(eps), one-sided inside the bounds,
    from f, J at v), returns f. With forward differences J is evaluated on fd (physical
    actions, predictions and stage terms of the base point, and of the perturbed one), so
    that a perturbed action's J recomputes only the prediction after it (the same numbers)."""
    N = Wv.shape[0]
    n = v.shape[0]
    for k in range(n):
        vc[k] = min(max(v[k], lo[k]), hi[k])
    if not numerical:
        if mode == NEED_F:
            return _actor_value(vc, x0, xp0, Wv, P, pred_step, params, method, center, radius,
                                physical, G[:0], scratch)
        _actor_value(vc, x0, xp0, Wv, P, pred_step, params, method, center, radius, physical,
                     G, scratch)
        for i in range(N):
            for a in range(NU):
                g[i * NU + a] = G[i, a] / radius[a] if physical else G[i, a]
        return f
    U, Xb, qb, X, q = fd
    work = scratch[4]
    for i in range(N):
        for a in range(NU):
            vk = vc[i * NU + a]
            Wv[i, a] = (vk - center[a]) / radius[a] if physical else vk
            U[i, a] = center[a] + radius[a] * Wv[i, a]
    if mode == NEED_F:
        return _actor_tail(x0, xp0, U, P, pred_step, params, method, 0, Xb, qb, Xb, qb, work)
    f0 = f  # J at this point, and Xb, qb its predictions and terms: evaluated here last
    for k in range(n):
        i, a = k // NU, k % NU
        vk = vc[k]
        vp = vk + fd_step(vk, SLSQP_EPS, lo[k], hi[k])
        wp = (vp - center[a]) / radius[a] if physical else vp
        ub = U[i, a]
        U[i, a] = center[a] + radius[a] * wp
        J = _actor_tail(x0, xp0, U, P, pred_step, params, method, i, Xb, qb, X, q, work)
        g[k] = (J - f0) / (vp - vk)
        U[i, a] = ub
    return f


@njit(cache=True)
def slsqp_actor(x0, xp0, W, P, pred_step, params, method, center, radius, max_iter, ftol,
                numerical, physical):
    """`actor.solve_slsqp` (scipy's SLSQP on the actor objective) compiled, with the same
    arguments, bounds, start, gradients (analytic, or scipy's forward differences) and result;
    in place on W. Returns (iterations, converged, J)."""
    N = W.shape[0]
    n = N * NU
    buf = np.empty((5, n))
    lo, hi, v, g, vc = buf[0], buf[1], buf[2], buf[3], buf[4]
    Wv = np.empty((N, NU))
    G = np.empty((N, NU))
    scratch = (np.empty((N, NU)), np.empty((N, NX)), np.empty((N, NX, NZ)),
               np.empty((N, 0, 0)), np.empty((16, NZ)))
    fd = (np.empty((N, NU)), np.empty((N, NX)), np.empty(N), np.empty((N, NX)), np.empty(N))
    for i in range(N):
        for a in range(NU):
            k = i * NU + a
            w = min(1.0, max(-1.0, W[i, a]))
            lo[k] = center[a] - radius[a] if physical else -1.0
            hi[k] = center[a] + radius[a] if physical else 1.0
            v[k] = min(max(center[a] + radius[a] * w if physical else w, lo[k]), hi[k])
    f = 0.0
    for mode in (NEED_F, NEED_G):
        f = _actor_eval(mode, f, v, lo, hi, vc, x0, xp0, Wv, P, pred_step, params, method,
                        center, radius, physical, numerical, G, g, scratch, fd)
    fw, iw = workspace(n)
    mode = slsqp_start(fw, iw, v, lo, hi, f, g, ftol, max_iter)
    while mode == NEED_F or mode == NEED_G:
        f = _actor_eval(mode, f, v, lo, hi, vc, x0, xp0, Wv, P, pred_step, params, method,
                        center, radius, physical, numerical, G, g, scratch, fd)
        mode = slsqp_step(fw, iw, v, lo, hi, f, g, mode)
    for k in range(n):
        vc[k] = min(max(v[k], lo[k]), hi[k])
    J = _actor_value(vc, x0, xp0, W, P, pred_step, params, method, center, radius, physical,
                     G[:0], scratch)
    return iterations(iw), mode == CONVERGED, J


@njit(cache=True)
def _td_value(theta, PT, rho_prev, c, preT, a):
    """rcognita's critic cost `td_cost` with c = γ ϑ⁻·φ_j precomputed per row (the same
    arithmetic) from PT, the rows φ_{j-1} as columns; preT[i, r] receives the partial sum of
    ϑ·φ_{j-1} before term i (row r); a: scratch of one entry per row. All rows at once, each
    in the order of `td_cost`."""
    n, m = PT.shape
    for r in range(m):
        a[r] = 0.0
    for i in range(n):
        ti = theta[i]
        for r in range(m):
            preT[i, r] = a[r]
            a[r] += ti * PT[i, r]
    J = 0.0
    for r in range(m):
        e = a[r] - c[r] - rho_prev[r]
        J += 0.5 * e * e
    return J


@njit(cache=True)
def _critic_eval(mode, f, x, xc, PT, Phi_prev, Phi_next, rho_prev, theta_prev, gamma, wmin,
                 wmax, numerical, g, c, preT, a):
    """What `mode` asks for at x clipped into [wmin, wmax], as `critic_variants.critic_slsqp`
    computes it: NEED_F: returns J_c; NEED_G: ∇J_c into g (analytic, or the forward
    differences of `td_cost_fd`, each from the partial sums before the perturbed term, all
    rows at once), returns f."""
    n = x.shape[0]
    for i in range(n):
        xc[i] = min(max(x[i], wmin), wmax)
    if mode == NEED_F:
        return _td_value(xc, PT, rho_prev, c, preT, a)
    if not numerical:
        td_cost(xc, Phi_prev, Phi_next, rho_prev, theta_prev, gamma, g)
        return f
    f0 = f  # J_c here, and preT its partial sums: J_c was evaluated here last
    m = PT.shape[1]
    for i in range(n):
        t1 = xc[i] + fd_step(xc[i], SLSQP_EPS, wmin, wmax)
        for r in range(m):
            a[r] = preT[i, r] + t1 * PT[i, r]
        for q in range(i + 1, n):
            xq = xc[q]
            for r in range(m):
                a[r] += xq * PT[q, r]
        J = 0.0
        for r in range(m):
            e = a[r] - c[r] - rho_prev[r]
            J += 0.5 * e * e
        g[i] = (J - f0) / (t1 - xc[i])
    return f


@njit(cache=True)
def slsqp_critic(Phi_prev, Phi_next, rho_prev, theta_prev, theta_start, gamma, wmin, wmax,
                 tol, max_iter, numerical, out):
    """`critic_variants.critic_slsqp` (scipy's SLSQP on the TD cost within [wmin, wmax])
    compiled, with the same start, gradients and result (out, whatever the status). Returns
    the mode (0: converged)."""
    n = theta_start.shape[0]
    buf = np.empty((5, n))
    lo, hi, x, g, xc = buf[0], buf[1], buf[2], buf[3], buf[4]
    m = Phi_prev.shape[0]
    c = np.empty(m)
    a = np.empty(m)
    PT = np.empty((n, m))
    preT = np.empty((n, m))
    for r in range(m):
        for i in range(n):
            PT[i, r] = Phi_prev[r, i]
    for r in range(m):
        b = 0.0
        for i in range(n):
            b += theta_prev[i] * Phi_next[r, i]
        c[r] = gamma * b
    for i in range(n):
        lo[i] = wmin
        hi[i] = wmax
        x[i] = min(max(theta_start[i], wmin), wmax)
    f = 0.0
    for mode in (NEED_F, NEED_G):
        f = _critic_eval(mode, f, x, xc, PT, Phi_prev, Phi_next, rho_prev, theta_prev,
                         gamma, wmin, wmax, numerical, g, c, preT, a)
    fw, iw = workspace(n)
    mode = slsqp_start(fw, iw, x, lo, hi, f, g, tol, max_iter)
    while mode == NEED_F or mode == NEED_G:
        f = _critic_eval(mode, f, x, xc, PT, Phi_prev, Phi_next, rho_prev, theta_prev,
                         gamma, wmin, wmax, numerical, g, c, preT, a)
        mode = slsqp_step(fw, iw, x, lo, hi, f, g, mode)
    for i in range(n):
        out[i] = min(max(x[i], wmin), wmax)
    return mode
