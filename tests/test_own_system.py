"""A system added from outside the package (README, "Other systems"): the double integrator of
docs/example_system/, copied with its YAML into a folder of the user's, run as a small horizon
sweep through the CLI, then read back by the analysis. Checked against the exact solution of
p̈ = a under the held actions of the logged trajectory."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd

import predrl
from predrl.store.results import read_runs

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "docs" / "example_system"


def _env():
    import os
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    return env


def cli(cwd, args):
    """A command run in the user's folder with predrl's checkout importable."""
    return subprocess.run(args, cwd=cwd, text=True, capture_output=True, timeout=600,
                          env=_env())


def user_sweep(tmp_path, example, module, group, study, *overrides):
    """The example's module and its conf/<group>/ YAML copied into a folder of the user's, and
    a sweep of `overrides` (2 runs each) run there through the CLI with hydra.searchpath;
    returns (that folder, the finished process)."""
    user = tmp_path / "mine"
    (user / "conf" / group).mkdir(parents=True)
    shutil.copy(example / module, user / module)
    for f in (example / "conf" / group).glob("*.yaml"):
        shutil.copy(f, user / "conf" / group)
    args = [sys.executable, "-m", "predrl", "-m", f"hydra.searchpath=[file://{user / 'conf'}]",
            *overrides, "experiment.runs=2", "log.interval=0", f"study={study}",
            f"results_dir={tmp_path}", "runner.progress=false", "runner.n_jobs=1"]
    return user, cli(user, args)


def test_a_system_from_outside_runs_a_sweep_and_is_analysed(tmp_path):
    user, proc = user_sweep(tmp_path, EXAMPLE, "double_integrator.py", "system", "di",
                            "system=double_integrator", "agent=mpc,rql", "horizon=3,5",
                            "experiment.t_final=10")
    assert proc.returncode == 0, proc.stderr[-3000:]
    runs = read_runs(tmp_path / "di")
    assert len(runs) == 8 and set(runs["agent"]) == {"mpc", "rql"}
    assert (runs["status"] == "ok").all()
    # the trajectory names the system's state and action; the plant is the exact solution
    f = sorted((tmp_path / "di" / "runs").rglob("run=00.parquet"))[0]
    df = pd.read_parquet(f, columns=["t", "p", "v", "a", "stage_cost", "cost"])
    t, p, v, a = (df[c].to_numpy() for c in ("t", "p", "v", "a"))
    dt = 0.01
    np.testing.assert_allclose(p[1:], p[:-1] + v[:-1] * dt + 0.5 * a[:-1] * dt * dt,
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose(v[1:], v[:-1] + a[:-1] * dt, rtol=0, atol=1e-12)
    assert np.all(np.abs(a) <= 1.0)
    # predrl's reader gives the system's own columns by default
    tr = predrl.read_trajectories(tmp_path / "di", agent="mpc", horizon=3)
    assert list(tr.columns[6:]) == ["t", "p", "v", "a", "stage_cost", "cost"]
    assert len(tr) == 2 * len(df)
    np.testing.assert_allclose(df.stage_cost, p * p + 0.1 * v * v + 0.01 * a * a, rtol=1e-12)
    # MPC brings it to rest at the origin from p0 = 2 cos(draw)
    mpc = runs[(runs.agent == "mpc") & (runs.horizon == 5)]
    assert mpc["parked"].all()
    # the analysis reads the study and names the system
    out = cli(user, [sys.executable, "-m", "analysis", str(tmp_path / "di"),
                     "--no-trajectories"])
    assert out.returncode == 0, out.stderr[-3000:]
    summary = pd.read_csv(tmp_path / "di" / "summary.csv")
    assert len(summary) == 4
    claims = json.loads((tmp_path / "di" / "claims.json").read_text())
    assert claims  # the claims logic ran on the system's runs
    meta = pq_meta(f)
    assert meta["config"]["system"]["name"] == "double_integrator"


def pq_meta(path):
    import pyarrow.parquet as pq
    return json.loads(pq.read_metadata(path).metadata[b"predrl"])
