"""A system of your own, outside predrl: the double integrator p̈ = a.

State (p, v), action a, no parameters. Runs start at rest at p₀ = distance·cos(draw), the
draw uniform on [0, 2π) from predrl's seeded generator; the goal is |p| ≤ tol and |v| ≤ tol.
Use it with conf/system/double_integrator.yaml beside it (your own config folder):

    python -m predrl hydra.searchpath=[file:///abs/path/to/conf] system=double_integrator \
        system.module=/abs/path/to/double_integrator.py
"""

import math

import numpy as np
from numba import njit

NAME = "double_integrator"
STATE_NAMES = ("p", "v")
ACTION_NAMES = ("a",)
NX = 2
NU = 1
PARAMS = ()
START = ("distance",)
GOAL = ("tol",)
POSITIVE = ("start.distance", "goal.tol")
STUDY_SIZE = {"runs": 5, "t_final": 10.0}


def start_state(draw, start):
    return np.array([float(start["distance"]) * math.cos(draw), 0.0])


def goal_params(goal):
    return np.array([float(goal["tol"])])


@njit(cache=True)
def dynamics(x, u, p, out):
    out[0] = x[1]
    out[1] = u[0]


@njit(cache=True)
def jacobian(x, u, p, J):
    J[0, 0] = 0.0
    J[0, 1] = 1.0
    J[0, 2] = 0.0
    J[1, 0] = 0.0
    J[1, 1] = 0.0
    J[1, 2] = 1.0


@njit(cache=True)
def plant_step(x, u, dt, p, out):
    """Exact under the held acceleration."""
    out[0] = x[0] + x[1] * dt + 0.5 * u[0] * dt * dt
    out[1] = x[1] + u[0] * dt


@njit(cache=True)
def goal(x, g):
    return abs(x[0]) <= g[0] and abs(x[1]) <= g[0]


@njit(cache=True)
def runaway(x, max_norm):
    return not (math.isfinite(x[0]) and math.isfinite(x[1])) or abs(x[0]) > max_norm
