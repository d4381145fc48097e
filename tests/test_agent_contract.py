"""Bad agent modules (predrl.contracts.agent): each refused with one line naming the module's
file and what is wrong, before anything compiles or runs; on the command line exit 2 and no
file written. A valid module whose objective is not finite at run time: the run is stored as
failed, with an error naming the sample."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from predrl import ConfigError, load_config
from predrl.store.results import read_runs

ROOT = Path(__file__).resolve().parent.parent
GOOD = "import numpy as np\nNAME = 'mine'\n\ndef stages(N, gamma):\n    return np.ones((N, 2))\n"

# module text, agent.name, what the one line must say
BAD = {
    "no name": ("def stages(N, gamma):\n    return [[1, 0]] * N\n", "mine", "lacks NAME"),
    "builtin name": (GOOD.replace("'mine'", "'rql'"), "rql", "is a built-in agent's"),
    "name not agent.name": (GOOD, "yours", "must be the agent module's NAME ('mine')"),
    "wrong shape": (GOOD.replace("(N, 2)", "(N, 3)"), "mine",
                    "stages(1, 1.0) has shape (1, 3); must be (1, 2)"),
    "nan weight": (GOOD.replace("np.ones((N, 2))", "np.full((N, 2), np.nan)"), "mine",
                   "every weight must be a finite number >= 0"),
    "negative weight": (GOOD.replace("np.ones((N, 2))", "-np.ones((N, 2))"), "mine",
                        "every weight must be a finite number >= 0"),
    "stages raises": (GOOD.replace("return np.ones((N, 2))", "return 1 / 0"), "mine",
                      "stages(1, 1.0) raised ZeroDivisionError: division by zero"),
    "feature map too short": (GOOD + "\ndef FEATURES(nx, nu):\n    return np.ones(27)\n",
                              "mine", "has 28 quadratic features"),
    "feature map not 0 or 1": (GOOD + "\ndef FEATURES(nx, nu):\n    return np.full(28, 0.5)\n",
                            "mine", "every entry must be 0 or 1"),
    "unknown features": (GOOD + "FEATURES = 'cubic'\n", "mine",
                         "FEATURES = 'cubic': allowed: full, diagonal"),
    "import fails": ("import numpy as np\nNAME = 'mine'\nX = 1 / 0\n", "mine",
                     "importing it failed"),
    "value not bool": (GOOD + "VALUE = 1\n", "mine", "VALUE = 1: must be True or False"),
}


@pytest.mark.parametrize("case", BAD)
def test_a_bad_agent_module_is_refused_in_one_line(case, tmp_path):
    text, name, says = BAD[case]
    f = tmp_path / f"bad_{case.replace(' ', '_')}.py"
    f.write_text(text)
    with pytest.raises(ConfigError) as e:
        load_config([f"agent.module={f}", f"agent.name={name}"])
    msg = str(e.value)
    assert "\n" not in msg and says in msg, msg
    assert str(f) in msg or case == "name not agent.name", msg


def test_a_missing_agent_module_file_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="agent module file .*nowhere.py' does not exist"):
        load_config([f"agent.module={tmp_path / 'nowhere.py'}", "agent.name=mine"])


def test_an_unknown_builtin_agent_is_refused():
    with pytest.raises(ConfigError,
                       match="allowed: mpc, rql, sql, rpv, rql_diag, rql_td, calf, or an agent"):
        load_config(["agent.name=dqn"])


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    return env


def _cli(tmp_path, *args):
    return subprocess.run([sys.executable, "-m", "predrl", *args, f"results_dir={tmp_path}",
                           "study=s", "runner.progress=false", "runner.n_jobs=1"],
                          cwd=tmp_path, text=True, capture_output=True, timeout=600, env=_env())


def test_the_command_line_exits_2_and_writes_nothing(tmp_path):
    f = tmp_path / "bad.py"
    f.write_text(BAD["wrong shape"][0])
    p = _cli(tmp_path, f"agent.module={f}", "agent.name=mine")
    assert p.returncode == 2, p.stderr
    err = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(err) == 1 and "must be (1, 2)" in err[0], p.stderr
    assert not (tmp_path / "s").exists()


def test_an_objective_not_finite_at_run_time_fails_the_run_saying_so(tmp_path):
    """SQL with a frozen critic of weights 1e307: Q̂ of the start state (|x| = 5 m) overflows."""
    p = _cli(tmp_path, "agent=sql", "agent.critic.learning=false",
             "agent.critic.weight_max=1e308", "agent.critic.initial_weight=1e307",
             "experiment.runs=1", "experiment.t_final=0.05", "log.interval=0")
    assert p.returncode == 11, p.stderr[-2000:]
    runs = read_runs(tmp_path / "s")
    assert list(runs["status"]) == ["failed"]
    assert "the actor objective is not finite at sample 0" in runs["error"].iloc[0]
