"""rcognita's plant integrator: the adaptive Dormand–Prince 5(4) pair with scipy's step-size
rule (`scipy.integrate.RK45`), compiled, for the `plant=rk45` switch.

The tableau is read from scipy's RK45 class; the step logic follows its documented behaviour:
the error of the embedded 4th-order solution, as an RMS norm scaled by atol + rtol·max(|y|,
|y_new|), must be below 1; the next step is scaled by min(10, 0.9·err^(-1/5)) (after a
rejection by at most 1) and a rejected one by max(0.2, 0.9·err^(-1/5)); steps are capped at
max_step and end exactly at t_bound. The first stage of a step reuses the derivative the
previous step computed at its end (FSAL). In a sampled loop that derivative was computed
under the previous action: rcognita's plant does exactly this after every action change, and
so does `plant=rk45` (a documented defect of that integrator in a sample-and-hold loop).
"""

import math

import numpy as np
from numba import njit
from scipy.integrate import RK45 as _RK45

from .model import NX, dynamics

RK_A = np.ascontiguousarray(_RK45.A, dtype=np.float64)
RK_B = np.ascontiguousarray(_RK45.B, dtype=np.float64)
RK_C = np.ascontiguousarray(_RK45.C, dtype=np.float64)
RK_E = np.ascontiguousarray(_RK45.E, dtype=np.float64)
RK_STAGES = 6
_SAFETY = 0.9
_MIN_FACTOR = 0.2
_MAX_FACTOR = 10.0
_ERR_EXP = -1.0 / 5.0


@njit(cache=True)
def rk45_step(t, y, f, h_abs, u, params, max_step, rtol, atol, t_bound, K, y_new,
              f_new):
    """One accepted step of the adaptive RK45 from (t, y) with the stored derivative f (the
    FSAL stage), under the held action u, into y_new and f_new (= f(t_new, y_new), computed
    under u). K is (7, NX) scratch. Returns (t_new, h_abs for the next step, ok); ok is False
    if the step size fell below the floor (10 ulps of t)."""
    min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
    if h_abs > max_step:
        h_abs = max_step
    elif h_abs < min_step:
        h_abs = min_step
    rejected = False
    ys = np.empty(NX)
    while True:
        if h_abs < min_step:
            return t, h_abs, False
        t_new = t + h_abs
        if t_new - t_bound > 0.0:
            t_new = t_bound
        h = t_new - t
        h_abs = abs(h)
        for i in range(NX):
            K[0, i] = f[i]
        for s in range(1, RK_STAGES):
            for i in range(NX):
                acc = 0.0
                for j in range(s):
                    acc += K[j, i] * RK_A[s, j]
                ys[i] = y[i] + acc * h
            dynamics(ys, u, params, K[s])
        for i in range(NX):
            acc = 0.0
            for j in range(RK_STAGES):
                acc += K[j, i] * RK_B[j]
            y_new[i] = y[i] + h * acc
        dynamics(y_new, u, params, f_new)
        for i in range(NX):
            K[RK_STAGES, i] = f_new[i]
        ss = 0.0
        for i in range(NX):
            acc = 0.0
            for j in range(RK_STAGES + 1):
                acc += K[j, i] * RK_E[j]
            sc = atol + max(abs(y[i]), abs(y_new[i])) * rtol
            e = acc * h / sc
            ss += e * e
        err = math.sqrt(ss) / math.sqrt(NX)
        if err < 1.0:
            if err == 0.0:
                factor = _MAX_FACTOR
            else:
                factor = min(_MAX_FACTOR, _SAFETY * err ** _ERR_EXP)
            if rejected:
                factor = min(1.0, factor)
            return t_new, h_abs * factor, True
        h_abs *= max(_MIN_FACTOR, _SAFETY * err ** _ERR_EXP)
        rejected = True
