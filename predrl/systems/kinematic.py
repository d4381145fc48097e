"""The three-wheel kinematic robot: ENDI without its inertia, the action sets the speeds.

    ẋ = v cos α,  ẏ = v sin α,  α̇ = ω

State (x, y, α), action (v, ω), no parameters. Under a held action the plant is exact in
closed form: α(t) = α₀ + ωt and the position moves along a circular arc (a line if ω = 0).
Starts and parking test as ENDI's (a 5 m circle heading away; within 0.5 m and 5° of the
origin's heading).
"""

import math

import numpy as np
from numba import njit

from predrl.systems.common import not_finite, parked, parking_params

NAME = "kinematic"
STATE_NAMES = ("x", "y", "alpha")
ACTION_NAMES = ("v", "omega")
NX = 3
NU = 2
PARAMS = ()
START = ("radius",)  # start circle [m]
GOAL = ("radius", "angle_deg")  # parked: |(x, y)| <= radius [m], |wrap(α)| <= angle_deg
POSITIVE = ("start.radius", "goal.radius", "goal.angle_deg")
HAS_CURVATURE = True
# the committed studies of this system (predrl.studies.paper --system kinematic)
STUDY_SIZE = {"runs": 30, "t_final": 60.0}


def start_state(draw: float, start: dict) -> np.ndarray:
    """On the start circle at polar angle θ = draw, heading away from the origin."""
    r = float(start["radius"])
    return np.array([r * math.cos(draw), r * math.sin(draw), draw])


goal_params = parking_params  # radius [m], angle [rad]


@njit(cache=True, inline="always")
def dynamics(x, u, p, out):
    out[0] = u[0] * math.cos(x[2])
    out[1] = u[0] * math.sin(x[2])
    out[2] = u[1]


@njit(cache=True, inline="always")
def jacobian(x, u, p, J):
    """∂f/∂[x|u] (3 × 5)."""
    J[:, :] = 0.0
    ca = math.cos(x[2])
    sa = math.sin(x[2])
    J[0, 2] = -u[0] * sa
    J[0, 3] = ca
    J[1, 2] = u[0] * ca
    J[1, 3] = sa
    J[2, 4] = 1.0


@njit(cache=True, inline="always")
def euler_curvature(x, u, p, lam, pred_step, S, col, radius, m, Cout):
    """Add Σ_m λ_m ∂²Φ_m/∂W² of Φ = x + pred_step·f to Cout's upper triangle: Φ is curved through
    v cos α and v sin α, with α from the state (sensitivity S[2]) and v the action (W-column
    col, scaled by radius[0])."""
    ca = math.cos(x[2])
    sa = math.sin(x[2])
    taa = -pred_step * u[0] * (lam[0] * ca + lam[1] * sa)  # ∂²/∂α²
    tav = pred_step * (lam[1] * ca - lam[0] * sa)  # ∂²/∂α∂v
    rv = radius[0]
    for r in range(m):
        sr = S[2, r]
        vr = rv if r == col else 0.0
        for c in range(r, m):
            vc = rv if c == col else 0.0
            Cout[r, c] += taa * sr * S[2, c] + tav * (sr * vc + vr * S[2, c])


@njit(cache=True, inline="always")
def _sinc(a):
    """sin(a) / a, by its series near 0."""
    if abs(a) < 1e-4:
        return 1.0 - a * a / 6.0
    return math.sin(a) / a


@njit(cache=True, inline="always")
def plant_step(x, u, dt, p, out):
    """Exact step under the held (v, ω): ∫ v cos(α₀ + ωs) ds over [0, dt] is
    v dt sinc(ωdt/2) cos(α₀ + ωdt/2), and likewise for y."""
    half = 0.5 * u[1] * dt
    chord = u[0] * dt * _sinc(half)
    mid = x[2] + half
    out[0] = x[0] + chord * math.cos(mid)
    out[1] = x[1] + chord * math.sin(mid)
    out[2] = x[2] + u[1] * dt


goal = parked  # ENDI's parking test


@njit(cache=True, inline="always")
def runaway(x, max_norm):
    """A non-finite state or |(x, y)| above max_norm."""
    return not_finite(x) or x[0] * x[0] + x[1] * x[1] > max_norm * max_norm
