import numpy as np
import pytest

import predrl


@pytest.fixture(scope="session")
def base_cfg():
    return predrl.load_config()


def make_cfg(*overrides):
    return predrl.load_config(list(overrides))


def random_state(rng, spread=1.0):
    """A state in the region the robot visits: within the 5 m circle, moderate speeds."""
    pos = rng.uniform(-5.0, 5.0, 2) * spread
    return np.array([pos[0], pos[1], rng.uniform(-np.pi, np.pi),
                     rng.uniform(-3.0, 3.0) * spread, rng.uniform(-3.0, 3.0) * spread])


def random_actions(rng, n):
    return np.column_stack([rng.uniform(-300.0, 300.0, n), rng.uniform(-100.0, 100.0, n)])
