"""ENDI, the paper's system: a mobile robot with actuated force and torque (the paper's eq. of
the extended non-holonomic double integrator).

    ẋ = v cos α,  ẏ = v sin α,  α̇ = ω,  v̇ = F / m,  ω̇ = M / I

State (x, y, α, v, ω), action (F, M), parameters p = (m, I). The plant is exact under a held
action: v, ω and α are polynomials in t, and x, y are integrals computed by Gauss–Legendre
quadrature at rounding level.
"""

import math

import numpy as np
from numba import njit

from predrl.systems.common import not_finite, parked, parking_params, wrap_angle  # noqa: F401

NAME = "endi"
STATE_NAMES = ("x", "y", "alpha", "v", "omega")
ACTION_NAMES = ("F", "M")
NX = 5
NU = 2
PARAMS = ("mass", "inertia")  # p, in this order: m [kg], I [kg m²]
START = ("radius",)  # start circle [m]
GOAL = ("radius", "angle_deg")  # parked: |(x, y)| <= radius [m], |wrap(α)| <= angle_deg
POSITIVE = ("params.mass", "params.inertia", "start.radius", "goal.radius", "goal.angle_deg")
HAS_CURVATURE = True
# the committed studies of this system (predrl.studies.paper): the paper's full size
STUDY_SIZE = {"runs": 30, "t_final": 600.0}

# Gauss–Legendre rule on [0, 1] for the plant's position quadrature.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(8)
GL_NODES = 0.5 * (_GL_X + 1.0)
GL_WEIGHTS = 0.5 * _GL_W
# Largest heading change [rad] over one quadrature sub-interval; with 8 nodes the relative
# quadrature error is then below (0.5)^16 / 16! ~ 1e-18, i.e. at rounding level.
PLANT_MAX_PHASE = 0.5


def start_state(draw: float, start: dict) -> np.ndarray:
    """On the start circle at polar angle θ = draw (uniform on [0, 2π)), heading away from the
    origin, at rest."""
    r = float(start["radius"])
    return np.array([r * math.cos(draw), r * math.sin(draw), draw, 0.0, 0.0])


goal_params = parking_params  # radius [m], angle [rad]


@njit(cache=True, inline="always")
def dynamics(x, u, p, out):
    """ENDI right-hand side f(x, u) into out."""
    out[0] = x[3] * math.cos(x[2])
    out[1] = x[3] * math.sin(x[2])
    out[2] = x[4]
    out[3] = u[0] / p[0]
    out[4] = u[1] / p[1]


@njit(cache=True, inline="always")
def jacobian(x, u, p, J):
    """∂f/∂[x|u] into J (NX × NX+NU)."""
    J[:, :] = 0.0
    ca = math.cos(x[2])
    sa = math.sin(x[2])
    J[0, 2] = -x[3] * sa
    J[0, 3] = ca
    J[1, 2] = x[3] * ca
    J[1, 3] = sa
    J[2, 4] = 1.0
    J[3, 5] = 1.0 / p[0]
    J[4, 6] = 1.0 / p[1]


@njit(cache=True, inline="always")
def euler_curvature(x, u, p, lam, pred_step, S, col, radius, m, Cout):
    """Add Σ_m λ_m ∂²Φ_m/∂W² of the Euler step Φ = x + pred_step·f(x, u) to Cout (upper
    triangle of its first m columns), given the state's sensitivity S = ∂x/∂W (NX × n); the
    action u is W-column col.. scaled by radius (unused here: f is linear in the action). Φ is
    curved only through v cos α and v sin α."""
    ca = math.cos(x[2])
    sa = math.sin(x[2])
    v = x[3]
    taa = -pred_step * v * (lam[0] * ca + lam[1] * sa)
    tav = pred_step * (lam[1] * ca - lam[0] * sa)
    for r in range(m):
        sar = S[2, r]
        svr = S[3, r]
        pa = taa * sar + tav * svr
        pv = tav * sar
        if pa != 0.0 or pv != 0.0:
            for c in range(r, m):
                Cout[r, c] += pa * S[2, c] + pv * S[3, c]


@njit(cache=True, inline="always")
def plant_step(x, u, dt, p, out):
    """Exact sample-and-hold step: the state after `dt` under the constant action u.

    v, omega and alpha are polynomials in t (degree 1, 1, 2); x and y are integrals of
    v cos(alpha), v sin(alpha), computed by 8-node Gauss-Legendre quadrature on sub-intervals
    over which alpha changes by at most PLANT_MAX_PHASE rad.
    """
    a = u[0] / p[0]
    b = u[1] / p[1]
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


goal = parked  # within g[0] of the origin, heading within g[1] rad of 0


@njit(cache=True, inline="always")
def runaway(x, max_norm):
    """A non-finite state, or |(x, y, v, ω)| above max_norm (the heading may wind)."""
    if not_finite(x):
        return True
    return x[0] * x[0] + x[1] * x[1] + x[3] * x[3] + x[4] * x[4] > max_norm * max_norm
