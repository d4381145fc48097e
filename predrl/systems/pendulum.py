"""The inverted pendulum, θ = 0 upright:

    θ̇ = ω,  ω̇ = (g / l) sin θ + u / (m l²)

State (θ, ω), action the torque u, parameters p = (m, g, l). The bound on u (20 N m by
default) exceeds m g l (9.8 N m), so the pendulum can be raised without swinging. No closed
form under a held action: the plant is classical RK4 on sub-steps of at most 1 ms and of at
most 0.01 rad of rotation, whose error over one sampling interval is below 1e-8 of DOP853's at
rtol = atol = 1e-12 (tests/test_systems.py). Runs start at rest at θ₀ = wrap(draw), uniform on
(−π, π]; the goal is |wrap θ| ≤ 5° and |ω| ≤ 0.1 rad/s.
"""

import math

import numpy as np
from numba import njit

from predrl.systems.common import not_finite, wrap_angle

NAME = "pendulum"
STATE_NAMES = ("theta", "omega")
ACTION_NAMES = ("u",)
NX = 2
NU = 1
PARAMS = ("mass", "gravity", "length")  # m [kg], g [m/s²], l [m]
START = ()
GOAL = ("angle_deg", "rate")  # |wrap θ| <= angle_deg, |ω| <= rate [rad/s]
POSITIVE = ("params.mass", "params.gravity", "params.length", "goal.angle_deg", "goal.rate")
HAS_CURVATURE = True
STUDY_SIZE = {"runs": 30, "t_final": 30.0}
HAS_NOMINAL = True  # nominal_policy, for the CALF agent
NOMINAL_GAIN = 20.0  # K of the nominal PD law (regelum-control's nominal_pendulum preset)
PLANT_MAX_STEP = 1e-3  # [s]
PLANT_MAX_TURN = 0.01  # [rad] of rotation per sub-step


def start_state(draw: float, start: dict) -> np.ndarray:
    """At rest at θ₀ = wrap(draw): the draw is uniform on [0, 2π), θ₀ on (−π, π]."""
    return np.array([wrap_angle(float(draw)), 0.0])


def goal_params(goal: dict) -> np.ndarray:
    """angle [rad], rate [rad/s]"""
    return np.array([math.radians(float(goal["angle_deg"])), float(goal["rate"])])


@njit(cache=True, inline="always")
def dynamics(x, u, p, out):
    out[0] = x[1]
    out[1] = p[1] / p[2] * math.sin(x[0]) + u[0] / (p[0] * p[2] * p[2])


@njit(cache=True, inline="always")
def jacobian(x, u, p, J):
    """∂f/∂[θ, ω, u] (2 × 3)."""
    J[0, 0] = 0.0
    J[0, 1] = 1.0
    J[0, 2] = 0.0
    J[1, 0] = p[1] / p[2] * math.cos(x[0])
    J[1, 1] = 0.0
    J[1, 2] = 1.0 / (p[0] * p[2] * p[2])


@njit(cache=True, inline="always")
def euler_curvature(x, u, p, lam, pred_step, S, col, radius, m, Cout):
    """Add Σ_m λ_m ∂²Φ_m/∂W² of Φ = x + pred_step·f: only ω̇ is curved, through (g/l) sin θ."""
    t = -lam[1] * pred_step * p[1] / p[2] * math.sin(x[0])
    for r in range(m):
        sr = S[0, r]
        if sr != 0.0:
            for c in range(r, m):
                Cout[r, c] += t * sr * S[0, c]


@njit(cache=True, inline="always")
def plant_step(x, u, dt, p, out):
    """RK4 over dt in equal sub-steps of at most PLANT_MAX_STEP and PLANT_MAX_TURN / |ω|."""
    w = abs(x[1]) + abs(p[1] / p[2]) * dt + abs(u[0] / (p[0] * p[2] * p[2])) * dt
    hmax = PLANT_MAX_STEP
    if w * hmax > PLANT_MAX_TURN:
        hmax = PLANT_MAX_TURN / w
    n = max(1, int(math.ceil(dt / hmax)))
    hs = dt / n
    th = x[0]
    om = x[1]
    a = p[1] / p[2]
    b = u[0] / (p[0] * p[2] * p[2])
    for _ in range(n):
        k1t = om
        k1w = a * math.sin(th) + b
        k2t = om + 0.5 * hs * k1w
        k2w = a * math.sin(th + 0.5 * hs * k1t) + b
        k3t = om + 0.5 * hs * k2w
        k3w = a * math.sin(th + 0.5 * hs * k2t) + b
        k4t = om + hs * k3w
        k4w = a * math.sin(th + hs * k3t) + b
        th += hs / 6.0 * (k1t + 2.0 * k2t + 2.0 * k3t + k4t)
        om += hs / 6.0 * (k1w + 2.0 * k2w + 2.0 * k3w + k4w)
    out[0] = th
    out[1] = om


@njit(cache=True, inline="always")
def goal(x, g):
    return abs(wrap_angle(x[0])) <= g[0] and abs(x[1]) <= g[1]


@njit(cache=True, inline="always")
def runaway(x, max_norm):
    """A non-finite state, or |(θ, ω)| above max_norm."""
    return not_finite(x) or x[0] * x[0] + x[1] * x[1] > max_norm * max_norm


@njit(cache=True, inline="always")
def nominal_policy(x, p, out):
    """The nominal stabilising policy of the CALF agent, regelum-control's
    `PendulumStabilizingPolicy` (regelum/policy.py:1169-1184, commit fa66d8e; gain K = 20 of
    its preset nominal_pendulum.yaml) on the same model (θ = 0 upright):
    u = −K (wrap θ + 0.1 ω). regelum does not wrap θ; here θ is wrapped to (−π, π], so a
    pendulum that has turned over is raised to the nearest upright position. The engine clips
    u to the action bounds."""
    out[0] = -NOMINAL_GAIN * (wrap_angle(x[0]) + 0.1 * x[1])
