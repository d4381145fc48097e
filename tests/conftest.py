import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import predrl

_WARMUP = []


def pytest_sessionstart(session):
    """Compile the engines on the second core (`predrl.tools.warmup`): ENDI's while the suite runs
    the analysis tests first, which need no engine, then the other systems' (the own-system
    example, pendulum, kinematic) while it runs the ENDI tests. Each takes minutes to compile
    cold. A test that comes first compiles its engine itself."""
    if os.environ.get("PREDRL_NO_WARMUP"):
        return
    root = Path(__file__).resolve().parent.parent
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(root), *filter(None, [env.get("PYTHONPATH")])])
    _WARMUP.append(subprocess.Popen([sys.executable, "-m", "predrl.tools.warmup"], cwd=root,
                                    env=env, stdout=subprocess.DEVNULL,
                                    stderr=subprocess.DEVNULL))


def pytest_sessionfinish(session, exitstatus):
    for p in _WARMUP:
        if p.poll() is None:
            p.terminate()
            p.wait(timeout=30)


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
