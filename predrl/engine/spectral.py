"""Symmetric eigenvalue work of the speed choices (docs/speed.md): the actor's modified
Hessian (`agent.hessian=modified`) and a cyclic Jacobi eigen-solver for the critic's small
projection (`agent.critic.eigen=jacobi`)."""

import math

import numpy as np
from numba import njit

# the smallest eigenvalue of a modified Hessian, relative to its largest |eigenvalue|: above
# the rounding of the rebuilt matrix (n ε max|λ| ≈ 4e-15 max|λ| at n = 20), so that its
# Cholesky factorization exists
MODIFIED_FLOOR = 1e-12


@njit(cache=True)
def modify_spectrum(A, Vt):
    """Make the symmetric A (n × n) positive-definite in place, by its eigen-decomposition
    A = V Λ Vᵀ (LAPACK): each eigenvalue λ becomes max(|λ|, MODIFIED_FLOOR · max|λ|), so
    directions of positive curvature keep it (the Newton step there), directions of negative
    curvature are followed downhill with the curvature's size, flat ones get the floor. Vt
    (n × n) is scratch. Returns the smallest eigenvalue of A before the change."""
    n = A.shape[0]
    ev, V = np.linalg.eigh(A)
    top = 0.0
    for k in range(n):
        top = max(top, abs(ev[k]))
    floor = MODIFIED_FLOOR * max(top, 1e-300)
    lowest = ev[0]
    for k in range(n):
        lam = max(abs(ev[k]), floor)
        for i in range(n):
            Vt[k, i] = lam * V[i, k]
    for i in range(n):
        for j in range(i, n):
            acc = 0.0
            for k in range(n):
                acc += V[i, k] * Vt[k, j]
            A[i, j] = acc
            A[j, i] = acc
    return lowest


@njit(cache=True)
def jacobi_eigh(A, ev, V):
    """Eigen-decomposition of the symmetric A (n × n, left as it is) by cyclic Jacobi
    rotations (Rutishauser's formulas): ev (n) receives the eigenvalues, V (n × n) the
    eigenvectors as columns, A = V diag(ev) Vᵀ to the rounding of the rotations. Sweeps until
    the off-diagonal part is below 1e-17 of the Frobenius norm (at most 50 sweeps). Returns
    the number of sweeps. Cheaper than LAPACK's call at n = 7 (docs/speed.md); the
    eigenvalues are not sorted."""
    n = A.shape[0]
    S = np.empty((n, n))
    fro = 0.0
    for i in range(n):
        for j in range(n):
            S[i, j] = A[i, j]
            V[i, j] = 1.0 if i == j else 0.0
            fro += A[i, j] * A[i, j]
    tiny = 1e-34 * fro
    sweeps = 0
    for sweep in range(50):
        off = 0.0
        for p in range(n):
            for q in range(p + 1, n):
                off += S[p, q] * S[p, q]
        if off <= tiny:
            break
        sweeps = sweep + 1
        for p in range(n - 1):
            for q in range(p + 1, n):
                apq = S[p, q]
                if apq == 0.0:
                    continue
                theta = (S[q, q] - S[p, p]) / (2.0 * apq)
                at = abs(theta)
                t = 1.0 / (at + math.sqrt(theta * theta + 1.0)) if at < 1e150 else 0.5 / at
                if theta < 0.0:
                    t = -t
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                tau = s / (1.0 + c)
                S[p, p] -= t * apq
                S[q, q] += t * apq
                S[p, q] = 0.0
                S[q, p] = 0.0
                for r in range(n):
                    if r != p and r != q:
                        g = S[r, p]
                        h = S[r, q]
                        S[r, p] = g - s * (h + g * tau)
                        S[p, r] = S[r, p]
                        S[r, q] = h + s * (g - h * tau)
                        S[q, r] = S[r, q]
                    g = V[r, p]
                    h = V[r, q]
                    V[r, p] = g - s * (h + g * tau)
                    V[r, q] = h + s * (g - h * tau)
    for i in range(n):
        ev[i] = S[i, i]
    return sweeps
