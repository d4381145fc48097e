"""Short closed loops of every built-in system (and the example of docs/example_system/) ×
agent (every built-in one, and the example of docs/example_agent/) × solver in plain Python
(NUMBA_DISABLE_JIT=1, through `python -m predrl.tools.check`): the
whole engine runs as Python and numpy checks every index, so an index out of range cannot pass
unseen; seconds per system. The same loops compiled with numba's bounds checking
(NUMBA_BOUNDSCHECK=1, a fresh numba cache) cost about 2 min of CPU per system and run in CI
(`make check-bounds`, .ci/run), not here.

The defect this guards against: the actor's `fill_flat_tail` tested G[i, 1] whatever the
number of actions, so on the pendulum (one action) MPC read past its gradient buffer;
unchecked, compiled code read whatever lay there."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from predrl.agents.spec import NAMES as AGENTS
from predrl.studies.baseline import SOLVERS
from predrl.systems import BUILTIN
from predrl.tools.check import _agents_on

ROOT = Path(__file__).resolve().parent.parent


def check(*args, timeout=900):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    return subprocess.run([sys.executable, "-m", "predrl.tools.check", *args], cwd=ROOT, env=env,
                          text=True, capture_output=True, timeout=timeout)


def loop_lines(out: str, title: str) -> dict[str, str]:
    """{'mpc/fast': 'ok  ' | 'FAIL', ...} of the closed-loop lines titled `title`."""
    got = {}
    for ln in out.splitlines():
        status, _, rest = ln.partition(" ")
        rest = rest.lstrip()
        if rest.startswith(title + " "):
            got[rest[len(title) + 1:].split(":")[0]] = status
    return got


EXAMPLE = ROOT / "docs" / "example_system"
SYSTEMS = {s: [f"system={s}"] for s in BUILTIN}
SYSTEMS["example"] = [f"hydra.searchpath=[file://{EXAMPLE / 'conf'}]", "system=double_integrator",
                      f"system.module={EXAMPLE / 'double_integrator.py'}"]


@pytest.mark.parametrize("system", SYSTEMS)
def test_every_agent_and_solver_in_plain_python(system):
    p = check(*SYSTEMS[system], "--no-compiled", "--steps", "5", timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr[-2000:]
    got = loop_lines(p.stdout, "closed loop in plain Python")
    agents = _agents_on(SYSTEMS[system])  # calf where the system has a nominal policy
    assert set(agents) == set(AGENTS) - ({"calf"} if system in ("endi", "example") else set())
    assert got == {f"{a}/{s}": "ok" for a in agents for s in SOLVERS}, p.stdout


AGENT_EXAMPLE = ROOT / "docs" / "example_agent"


@pytest.mark.parametrize("system", BUILTIN)
def test_the_example_agent_in_plain_python(system):
    p = check(f"system={system}", f"hydra.searchpath=[file://{AGENT_EXAMPLE / 'conf'}]",
              f"agent.module={AGENT_EXAMPLE / 'mpcq.py'}", "--agents", "mpcq", "--no-compiled",
              "--steps", "5", timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr[-2000:]
    got = loop_lines(p.stdout, "closed loop in plain Python")
    assert got == {f"mpcq/{s}": "ok" for s in SOLVERS}, p.stdout
