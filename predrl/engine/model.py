"""The system's model as the engine uses it: the predictor Φ (Euler, RK4) with its Jacobian
over the system's dynamics, the plant and goal test of the system (`engine.system`), the run's
status codes and `PlantSettings`.

Conventions: state x (NX entries), action u (NU), z = [x | u] (NZ = NX + NU entries), the
system's parameters p (a float array, `system.params` in the system's order).
"""

from collections import namedtuple

import numpy as np
from numba import njit

from .system import NU, NX, dynamics, goal, jacobian, plant_step, runaway  # noqa: F401

NZ = NX + NU
EULER, RK4 = 0, 1  # the predictor's methods
# a run's status: ok, diverged (runaway state or a failed integrator step), stopped at a
# sample whose actor objective is not finite
STATUS_OK, STATUS_DIVERGED, STATUS_NOT_FINITE = 0, 1, 2


@njit(cache=True, inline="always")
def predict_step(x, u, pred_step, p, method, out, D, work):
    """Predictor Φ: the predicted state after one step of pred_step = s·δ under the held u,
    x̂⁺ = Φ(pred_step, x, u), into out; if D is not None-sized (D.shape[0] == NX), also the
    Jacobian D = ∂Φ/∂[x|u] (NX × NZ). `work` is scratch of shape (≥ 12, NZ)."""
    if method == EULER:
        _euler_step(x, u, pred_step, p, out, D, work)
    else:
        _rk4_step(x, u, pred_step, p, out, D, work)


@njit(cache=True, inline="always")
def _euler_step(x, u, pred_step, p, out, D, work):
    """Explicit Euler: x + pred_step·f(x, u), with its Jacobian I + pred_step·∂f/∂[x|u] into
    D if wanted."""
    f = work[0, :NX]
    dynamics(x, u, p, f)
    for i in range(NX):
        out[i] = x[i] + pred_step * f[i]
    if D.shape[0] == NX:
        jacobian(x, u, p, D)
        for i in range(NX):
            for j in range(NZ):
                D[i, j] = pred_step * D[i, j]
            D[i, i] += 1.0


@njit(cache=True)
def _rk4_step(x, u, pred_step, p, out, D, work):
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
        dynamics(xs, u, p, k[st])
        for i in range(NX):
            acc[i] += ws[st] * k[st, i]
        if want_jac:
            # Dst = E + c pred_step K_{st-1};  K_st = fx(xs) Dst + fu
            for i in range(NX):
                for j in range(NZ):
                    Dst[i, j] = (cs[st] * pred_step * Kst[i, j]) if st > 0 else 0.0
                Dst[i, i] += 1.0
            jacobian(xs, u, p, Jf)
            for i in range(NX):
                for j in range(NZ):
                    s = 0.0
                    for m in range(NX):
                        s += Jf[i, m] * Dst[m, j]
                    if j >= NX:
                        s += Jf[i, j]
                    Kst[i, j] = s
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




# The plant's parameters as they enter the compiled loop: sampling time δ [s], the system's
# parameters (float array, `system.params`); how it is integrated and sampled (README,
# "Reproduction choices"): integrator (PLANT_EXACT, PLANT_RK45), rtol, atol (RK45), max_step and
# first_step [s] (the integrator's grid: RK45, and the exact plant under clock=rcognita), clock
# (CLOCK_EXACT, CLOCK_RCOGNITA), cost (COST_CONTROL, COST_INTEGRATOR).
PlantSettings = namedtuple("PlantSettings", [
    "dt", "params", "integrator", "rtol", "atol", "max_step", "first_step", "clock", "cost"])
PLANT_EXACT, PLANT_RK45 = 0, 1
CLOCK_EXACT, CLOCK_RCOGNITA = 0, 1
COST_CONTROL, COST_INTEGRATOR = 0, 1
