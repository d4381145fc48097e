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

from predrl.systems.common import not_finite, parked, parking_params, wrap_angle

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
HAS_NOMINAL = True  # nominal_policy, for the CALF agent
NOMINAL_GAIN = 3.0  # K of the nominal policy (regelum-control's nominal_3wrobot_kin preset)
NOMINAL_ATOL = 1e-3  # "close" in the nominal policy (numpy's isclose / allclose: atol 1e-3,
NOMINAL_RTOL = 1e-5  # rtol 1e-5, as regelum calls them)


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


@njit(cache=True, inline="always")
def _close(a, b):
    """numpy.isclose(a, b, atol=NOMINAL_ATOL) (rtol 1e-5 of |b|)."""
    return abs(a - b) <= NOMINAL_ATOL + NOMINAL_RTOL * abs(b)


@njit(cache=True, inline="always")
def _sign(a):
    return 1.0 if a > 0.0 else (-1.0 if a < 0.0 else 0.0)


@njit(cache=True, inline="always")
def nominal_policy(x, p, out):
    """The nominal stabilising policy of the CALF agent, regelum-control's piecewise
    `ThreeWheeledWRobotKinematicStabilizingPolicy` (regelum/policy.py:1124-1166, commit
    fa66d8e; K = 3, its preset nominal_3wrobot_kin.yaml), with α_c = atan2(y, x):

    - away from the origin, heading not along α_c: turn on the spot,
      ω = −K sign(e) √|e|, e = α − α_c, v = 0;
    - heading along α_c (|e| ≤ 1e-3): drive backwards to the origin, v = −K √|(x, y)|, ω = 0;
    - at the origin (|x|, |y| ≤ 1e-3): turn to α = 0, ω = −K sign(α) √|α|, v = 0.

    regelum does not wrap angles; here e and α are wrapped to (−π, π], so a robot heading
    away at α ≥ π (predrl's starts: α = polar angle ∈ [0, 2π)) turns by less than π. The
    engine clips (v, ω) to the action bounds."""
    at_origin = _close(x[0], 0.0) and _close(x[1], 0.0)
    v = 0.0
    w = 0.0
    if not at_origin:
        e = wrap_angle(x[2] - math.atan2(x[1], x[0]))
        if not _close(e, 0.0):
            w = -NOMINAL_GAIN * _sign(e) * math.sqrt(abs(e))
        else:
            v = -NOMINAL_GAIN * math.sqrt(math.sqrt(x[0] * x[0] + x[1] * x[1]))
    else:
        a = wrap_angle(x[2])
        if not _close(a, 0.0):
            w = -NOMINAL_GAIN * _sign(a) * math.sqrt(abs(a))
    out[0] = v
    out[1] = w
