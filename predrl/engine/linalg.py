"""Linear algebra of the solvers: Cholesky factorization and solve, the box-constrained QP."""

import numpy as np
from numba import njit


@njit(cache=True)
def _cholesky_lower(A, n, rel):
    """Lower Cholesky factor L (A = LLᵀ, a new array) of the symmetric A[:n,:n] by LAPACK
    (numpy's cholesky), and whether it exists: False if A is not positive-definite (or not
    finite), or if a pivot L_kk² is not above rel·max(1, |A_kk|)."""
    try:
        L = np.linalg.cholesky(A[:n, :n])
    except Exception:  # not positive-definite (or not finite)
        return np.empty((0, 0)), False
    if rel > 0.0:
        for k in range(n):
            if not L[k, k] * L[k, k] > rel * max(1.0, abs(A[k, k])):
                return L, False
    return L, True


@njit(cache=True)
def _cholesky(A, n, U, rel):
    """Upper Cholesky factor (A = UᵀU) of the symmetric A[:n,:n] into U[:n,:n] (upper
    triangle written; U may be A itself), by LAPACK (`_cholesky_lower`). False if A is not
    positive-definite, or if a pivot U_jj² is not above rel·max(1, |A_jj|)."""
    L, ok = _cholesky_lower(A, n, rel)
    if not ok:
        return False
    for i in range(n):
        for j in range(i, n):
            U[i, j] = L[j, i]
    return True


@njit(cache=True, inline="always")
def _cholesky_solve(A, b, n):
    """Solve A[:n,:n] x = b[:n] in place on b by Cholesky (A = LLᵀ, `_cholesky_lower`; A is
    left as it is); False if A is not numerically positive-definite."""
    L, ok = _cholesky_lower(A, n, 1e-14)
    if not ok:
        return False
    for i in range(n):  # L y = b, column by column
        yi = b[i] / L[i, i]
        b[i] = yi
        for j in range(i + 1, n):
            b[j] -= L[j, i] * yi
    for i in range(n - 1, -1, -1):  # Lᵀ x = y
        t = b[i]
        for j in range(i + 1, n):
            t -= L[j, i] * b[j]
        b[i] = t / L[i, i]
    return True


@njit(cache=True)
def box_qp(H, q, lo, hi, x):
    """min ½ xᵀHx − qᵀx over lo ≤ x ≤ hi (H symmetric positive-definite on the free set), by a
    primal active-set method started from x (clipped to the box). In place on x.
    Returns (iterations, converged)."""
    n = x.shape[0]
    return box_qp_into(H, q, lo, hi, x, np.empty(2 * n, dtype=np.int64), np.empty(n * n + n))


@njit(cache=True)
def box_qp_into(H, q, lo, hi, x, ibuf, fbuf):
    """`box_qp` on the caller's scratch: ibuf (≥ 2n int64), fbuf (≥ n² + n float64)."""
    n = x.shape[0]
    state = ibuf[:n]  # 0 free, -1 at lower bound, +1 at upper bound
    state[:] = 0
    idx = ibuf[n:2 * n]
    Hf = fbuf[:n * n].reshape((n, n))
    rhs = fbuf[n * n:n * n + n]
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
        if nf == n:  # all free: H itself
            for i in range(n):
                rhs[i] = q[i]
            if not _cholesky_solve(H, rhs, n):
                return it + 1, False
        else:
            for a in range(nf):
                i = idx[a]
                r = q[i]
                for j in range(n):
                    if state[j] != 0:
                        r -= H[i, j] * x[j]
                rhs[a] = r
            for a in range(nf):
                i = idx[a]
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
        wi = _worst_bound(H, q, x, state)
        if wi < 0:
            return it + 1, True
        state[wi] = 0
    return 3 * n + 10, False


@njit(cache=True, inline="always")
def _worst_bound(H, q, x, state):
    """The active bound of `box_qp` whose multiplier is the most violated (moving inside
    decreases the cost the most), or -1 if none is (beyond 1e-12 of the diagonal)."""
    n = x.shape[0]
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
    return wi
