"""The system and its predictor: ENDI dynamics, the exact sample-and-hold plant, the predictor
Φ (Euler, RK4) with its Jacobian, the goal test and the run's status codes.

Conventions: state x = (x, y, alpha, v, omega), action u = (F, M), z = [x | u] (7 entries).
"""

import math
from collections import namedtuple

import numpy as np
from numba import njit

NX = 5  # state dimension
NU = 2  # action dimension
NZ = NX + NU
EULER, RK4 = 0, 1  # the predictor's methods
STATUS_OK, STATUS_DIVERGED = 0, 1  # a run's status

# Gauss-Legendre rule on [0, 1] for the plant's position quadrature.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(8)
GL_NODES = 0.5 * (_GL_X + 1.0)
GL_WEIGHTS = 0.5 * _GL_W
# Largest heading change [rad] over one quadrature sub-interval; with 8 nodes the relative
# quadrature error is then below (0.5)^16 / 16! ~ 1e-18, i.e. at rounding level.
PLANT_MAX_PHASE = 0.5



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
def predict_step(x, u, pred_step, mass, inertia, method, out, D, work):
    """Predictor Φ: the predicted state after one step of pred_step = s·δ under the held u,
    x̂⁺ = Φ(pred_step, x, u), into out; if D is not None-sized (D.shape[0] == NX), also the
    Jacobian D = ∂Φ/∂[x|u] (NX × NZ). `work` is scratch of shape (≥ 12, NZ)."""
    if method == EULER:
        _euler_step(x, u, pred_step, mass, inertia, out, D, work)
    else:
        _rk4_step(x, u, pred_step, mass, inertia, out, D, work)


@njit(cache=True, inline="always")
def _euler_step(x, u, pred_step, mass, inertia, out, D, work):
    """Explicit Euler: x + pred_step·f(x, u), with its Jacobian I + pred_step·∂f/∂[x|u] into
    D if wanted (cos α and sin α computed once for both)."""
    ca = math.cos(x[2])
    sa = math.sin(x[2])
    out[0] = x[0] + pred_step * (x[3] * ca)
    out[1] = x[1] + pred_step * (x[3] * sa)
    out[2] = x[2] + pred_step * x[4]
    out[3] = x[3] + pred_step * (u[0] / mass)
    out[4] = x[4] + pred_step * (u[1] / inertia)
    if D.shape[0] == NX:
        D[:, :] = 0.0
        for i in range(NX):
            D[i, i] = 1.0
        D[0, 2] = pred_step * (-x[3] * sa)
        D[0, 3] = pred_step * ca
        D[1, 2] = pred_step * (x[3] * ca)
        D[1, 3] = pred_step * sa
        D[2, 4] = pred_step
        D[3, 5] = pred_step * (1.0 / mass)
        D[4, 6] = pred_step * (1.0 / inertia)


@njit(cache=True)
def _rk4_step(x, u, pred_step, mass, inertia, out, D, work):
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
            xs[i] = x[i] + cs[st] * pred_step * k[st - 1, i] if st > 0 else x[i]
        dynamics(xs, u, mass, inertia, k[st])
        for i in range(NX):
            acc[i] += ws[st] * k[st, i]
        if want_jac:
            # Dst = E + c pred_step K_{st-1};  K_st = fx(xs) Dst + fu
            for i in range(NX):
                for j in range(NZ):
                    Dst[i, j] = (cs[st] * pred_step * Kst[i, j]) if st > 0 else 0.0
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
        out[i] = x[i] + pred_step / 6.0 * acc[i]
    if want_jac:
        for i in range(NX):
            for j in range(NZ):
                D[i, j] = pred_step / 6.0 * Kacc[i, j]
            D[i, i] += 1.0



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


# The plant's parameters as they enter the compiled loop: sampling time δ [s], mass m [kg],
# inertia I [kg m²] (floats); how it is integrated and sampled (README, "Reproduction
# choices"): integrator (PLANT_EXACT, PLANT_RK45), rtol, atol (RK45), max_step and first_step
# [s] (the integrator's grid: RK45, and the exact plant under clock=rcognita), clock
# (CLOCK_EXACT, CLOCK_RCOGNITA), cost (COST_CONTROL, COST_INTEGRATOR).
PlantSettings = namedtuple("PlantSettings", [
    "dt", "mass", "inertia", "integrator", "rtol", "atol", "max_step", "first_step", "clock",
    "cost"])
PLANT_EXACT, PLANT_RK45 = 0, 1
CLOCK_EXACT, CLOCK_RCOGNITA = 0, 1
COST_CONTROL, COST_INTEGRATOR = 0, 1
