"""What several systems share: the angle wrap, the parking test of the mobile robots (ENDI and
the kinematic robot: within a radius of the origin, heading within an angle of 0) and the test
for a non-finite state; compiled, inlined into each system's engine."""

import math

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def wrap_angle(a):
    """Wrap to (−π, π]."""
    return a - 2.0 * math.pi * math.ceil((a - math.pi) / (2.0 * math.pi))


@njit(cache=True, inline="always")
def parked(x, g):
    """Parked: (x[0], x[1]) within g[0] of the origin, heading x[2] within g[1] rad of 0."""
    return x[0] * x[0] + x[1] * x[1] <= g[0] * g[0] and abs(wrap_angle(x[2])) <= g[1]


@njit(cache=True, inline="always")
def not_finite(x):
    """Whether some entry of x is NaN or infinite."""
    for i in range(x.shape[0]):
        if not math.isfinite(x[i]):
            return True
    return False


def parking_params(goal: dict) -> np.ndarray:
    """The parking test's parameters: radius [m], angle [rad] (from angle_deg)."""
    return np.array([float(goal["radius"]), math.radians(float(goal["angle_deg"]))])
