"""A system module is checked before anything compiles (predrl.contracts.system), and
`python -m predrl.tools.check` checks one and runs short closed loops on it (docs/plugin-checks.md).

Each bad module is the example double integrator of docs/example_system/ with one defect,
written into tmp_path beside its YAML; each must be refused by the pre-flight check of
`python -m predrl` with one line naming the module's file and what is wrong, before any
engine is compiled."""

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from predrl.experiment.cli import precheck
from predrl.experiment.config import ConfigError

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "docs" / "example_system"
SOURCE = (EXAMPLE / "double_integrator.py").read_text()
YAML = (EXAMPLE / "conf" / "system" / "double_integrator.yaml").read_text()


def edit(old: str, new: str):
    def f(src):
        assert old in src, old
        return src.replace(old, new, 1)
    return f


def append(text: str):
    return lambda src: src + "\n" + text + "\n"


def line_of(src: str, snippet: str) -> int:
    return src[:src.index(snippet)].count("\n") + 1


def write_module(tmp_path: Path, change=None, name="double_integrator") -> tuple[Path, list]:
    """The example with `change` applied, as tmp_path/mine/<name>.py, and the overrides that
    select it."""
    d = tmp_path / "mine"
    (d / "conf" / "system").mkdir(parents=True, exist_ok=True)
    src = change(SOURCE) if change else SOURCE
    f = d / f"{name}.py"
    f.write_text(src)
    (d / "conf" / "system" / "double_integrator.yaml").write_text(YAML)
    return f, [f"hydra.searchpath=[file://{d / 'conf'}]", "system=double_integrator",
               f"system.module={f}", f"results_dir={tmp_path / 'res'}"]


# (id, change of the module, words the one line must hold; the file is always named)
BAD = [
    ("three state names, NX = 2", edit('STATE_NAMES = ("p", "v")', 'STATE_NAMES = ("p", "v", "w")'),
     ["STATE_NAMES has 3 names (p, v, w) but NX = 2"]),
    ("NU = 0", edit("NU = 1", "NU = 0"), ["NU = 0", "integer >= 1"]),
    ("PARAMS a string", edit("PARAMS = ()", 'PARAMS = ("mass")'), ["PARAMS", "tuple of names"]),
    ("action named like a column", edit('ACTION_NAMES = ("a",)', 'ACTION_NAMES = ("cost",)'),
     ["cost", "run file's own column"]),
    ("POSITIVE names no setting", edit('POSITIVE = ("start.distance", "goal.tol")',
                                       'POSITIVE = ("start.distance", "goal.tolerance")'),
     ["POSITIVE names goal.tolerance", "goal.tol"]),
    ("start_state of the wrong shape",
     edit("return np.array([float(start[\"distance\"]) * math.cos(draw), 0.0])",
          "return np.array([float(start[\"distance\"]) * math.cos(draw), 0.0, 0.0])"),
     ["start_state(0", "shape (3,)", "shape (2,)"]),
    ("start_state raising", edit('float(start["distance"])', 'float(start["radius"])'),
     ["start_state(0", "KeyError", "'radius'", ("at", 'start["radius"]')]),
    ("goal_params not finite", edit('return np.array([float(goal["tol"])])',
                                    'return np.array([float(goal["tol"]), math.nan])'),
     ["goal_params", "not every entry is finite"]),
    ("dynamics writes past out",
     edit("    out[1] = u[0]\n", "    out[1] = u[0]\n    out[2] = 0.0\n"),
     ["dynamics(x, u, p, out)", "IndexError", "index 2 is out of bounds", "out (2,)",
      ("at", "out[2] = 0.0")]),
    ("dynamics reads a parameter it has not", edit("out[1] = u[0]\n", "out[1] = u[0] / p[0]\n"),
     ["dynamics", "IndexError", "p (0,)"]),
    ("jacobian leaves an entry unwritten", edit("    J[1, 1] = 0.0\n", ""),
     ["jacobian", "left J[1, 1]", "every entry of J (2, 3)"]),
    ("dynamics not compiled", edit("@njit(cache=True)\ndef dynamics", "def dynamics"),
     ["dynamics must be compiled with numba"]),
    ("plant_step of the wrong arguments", edit("def plant_step(x, u, dt, p, out)",
                                               "def plant_step(x, u, p, out)"),
     ["plant_step(x, u, p, out) takes the wrong arguments", "plant_step(x, u, dt, p, out)"]),
    ("goal not a truth value", edit("return abs(x[0]) <= g[0] and abs(x[1]) <= g[0]",
                                    "return abs(x[0])"),
     ["goal(x, g)", "must return True or False"]),
    ("curvature promised, not defined", append("HAS_CURVATURE = True"),
     ["HAS_CURVATURE = True but euler_curvature is not defined"]),
    ("syntax error", edit("def goal_params(goal):", "def goal_params(goal)"),
     ["importing it failed", ("at", "def goal_params(goal)\n"), "SyntaxError",
      "expected ':'"]),
    ("raises at import", append('raise RuntimeError("import-time boom")'),
     ["importing it failed", ("at", "raise RuntimeError"),
      "RuntimeError: import-time boom"]),
]


@pytest.mark.parametrize("change,words", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_module_refused_before_compiling(tmp_path, monkeypatch, change, words):
    from predrl.engine import binding

    def no_compile(mod):
        raise AssertionError("the engine was compiled")

    monkeypatch.setattr(binding, "engine_for", no_compile)
    f, overrides = write_module(tmp_path, change)
    with pytest.raises(ConfigError) as e:
        precheck(overrides)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith("invalid config: system.module="), msg
    assert str(f) in msg, msg
    for w in words:
        if isinstance(w, tuple):  # the file and line of a snippet of the module
            w = f"{f}:{line_of(f.read_text(), w[1])}"
        assert w in msg, (w, msg)
    assert not (tmp_path / "res").exists()


def test_the_example_itself_passes(tmp_path):
    _, overrides = write_module(tmp_path)
    jobs, _ = precheck(overrides)
    assert jobs[0].system.name == "double_integrator"


def test_system_name_must_be_the_modules_name(tmp_path):
    with pytest.raises(ConfigError) as e:
        precheck(["system.name=foo", f"results_dir={tmp_path}"])
    msg = str(e.value)
    assert msg.startswith("invalid config: system.name='foo': system module ")
    assert "endi.py is named 'endi' (its NAME); system.name must equal it" in msg


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    return env


def test_cli_names_the_file_and_line_of_a_syntax_error(tmp_path):
    f, overrides = write_module(tmp_path, edit("def goal_params(goal):",
                                               "def goal_params(goal)"))
    p = subprocess.run([sys.executable, "-m", "predrl", *overrides], cwd=tmp_path, text=True,
                       capture_output=True, timeout=120, env=_env())
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and p.stdout == "", p.stderr
    n = line_of(f.read_text(), "def goal_params(goal)\n")
    assert f"{f}:{n}: SyntaxError: expected ':'" in lines[0]
    assert not (tmp_path / "res").exists()


def checker(*args, cwd, timeout=300):
    return subprocess.run([sys.executable, "-m", "predrl.tools.check", *args], cwd=cwd, text=True,
                          capture_output=True, timeout=timeout, env=_env())


def test_checker_stops_at_a_bad_module_before_any_loop(tmp_path):
    f, overrides = write_module(tmp_path, edit('STATE_NAMES = ("p", "v")',
                                               'STATE_NAMES = ("p", "v", "w")'))
    t0 = time.perf_counter()
    p = checker(*overrides, cwd=tmp_path)
    assert p.returncode == 2, p.stdout + p.stderr
    lines = p.stdout.strip().splitlines()
    assert lines[-1].startswith(f"FAIL names and sizes: system module {f}: STATE_NAMES has 3")
    assert [ln[:4] for ln in lines] == ["ok  "] * (len(lines) - 1) + ["FAIL"]
    assert "closed loop" not in p.stdout and "compiling" not in p.stdout
    assert time.perf_counter() - t0 < 60


def test_checker_catches_a_write_past_out_along_the_loop(tmp_path):
    # out of range only once the state moves: the start states are at rest, so the plain
    # Python calls of the pre-flight pass; the first prediction step leaves rest
    f, overrides = write_module(tmp_path, edit(
        "    out[1] = u[0]\n", "    out[1] = u[0]\n    if x[1] != 0.0:\n        out[2] = 0.0\n"))
    pre = precheck(overrides)
    assert pre is not None  # the pre-flight cannot see it
    p = checker(*overrides, "--agents", "mpc", "--solvers", "fast", cwd=tmp_path)
    assert p.returncode == 3, p.stdout + p.stderr
    last = p.stdout.strip().splitlines()[-1]
    assert last.startswith("FAIL closed loop in plain Python mpc/fast: IndexError: index 2 is "
                           "out of bounds for axis 0 with size 2"), last
    assert f"at {f}:{line_of(f.read_text(), 'out[2] = 0.0')} (out[2] = 0.0)" in last
    assert "compiling" not in p.stdout
