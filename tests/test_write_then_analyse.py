"""predrl writes a small study through its CLI, the analysis reads it back: one contract
(`predrl.store.runformat`) between them. What the analysis reads is checked against the run files
themselves, read here with pyarrow alone, and against values derived by hand."""

import json
import math
import subprocess
import sys

import pyarrow.parquet as pq
import pytest

from analysis.__main__ import main as analysis_main
from analysis.load import load_study, read_trajectory

try:
    from test_cli import checkout_env
except ImportError:  # run as a package (python -m pytest from the root)
    from tests.test_cli import checkout_env

OVERRIDES = ["experiment.runs=2", "experiment.t_final=0.5", "horizon=3", "sampling_time=0.01",
             "step_multiplier=2", "log.interval=0.1", "runner.progress=false"]
# 0.5 s at δ = 0.01 s: 50 steps, logged every 10 steps from step 0 and at the last step:
# steps 0, 10, 20, 30, 40 and 49
STEPS, ROWS = 50, 6


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    root = tmp_path_factory.mktemp("rt")
    p = subprocess.run([sys.executable, "-m", "predrl", "-m", "agent=mpc,rql", *OVERRIDES,
                        "study=roundtrip", f"results_dir={root / 'res'}"],
                       cwd=root, text=True, capture_output=True, timeout=300, env=checkout_env())
    assert p.returncode == 0, p.stderr[-3000:]
    return root / "res" / "roundtrip"


def _file(path):
    """(metadata, trajectory columns as lists) of one run file, with pyarrow only."""
    t = pq.read_table(path)
    meta = json.loads(t.schema.metadata[b"predrl"])
    return meta, t.to_pydict()


def test_the_analysis_reads_what_predrl_wrote(study):
    from predrl.experiment.config import config_hash, load_config

    loaded = load_study(study)
    assert loaded.bad_files == [] and loaded.source == "runs"
    runs = loaded.runs
    assert len(runs) == 4
    assert list(zip(runs.agent, runs.run, strict=True)) == [("mpc", 0), ("mpc", 1),
                                                           ("rql", 0), ("rql", 1)]
    files = sorted((study / "runs").rglob("run=*.parquet"))
    assert len(files) == 4
    for r in runs.itertuples():
        want_hash = config_hash(load_config([f"agent={r.agent}", *OVERRIDES,
                                             "study=roundtrip"]))
        assert r.config_hash == want_hash
        rel = (f"runs/agent-{r.agent}/sampling_time-0.01/step_multiplier-2/horizon-3/"
               f"config-{want_hash}/run={r.run:02d}.parquet")
        assert r.file == rel
        meta, cols = _file(study / rel)
        # the tidy row is the file's own summary
        assert (r.sampling_time, r.step_multiplier, r.horizon) == (0.01, 2.0, 3)
        assert r.status == meta["status"] == "ok"
        assert r.total_cost == meta["total_cost"] and r.steps == meta["steps"] == STEPS
        assert r.start_angle == meta["start_angle"] and "theta0" not in meta
        assert r.seed == meta["seed"] == 0 and r.parked == meta["parked"]
        assert r.solver_solves == meta["solver"]["solves"] == STEPS
        assert r.critic_updates == meta["critic"]["updates"]
        assert (r.critic_updates == 0) == (r.agent == "mpc")  # MPC has no critic
        # identity columns: one value per file, the row's
        assert set(cols["agent"]) == {r.agent} and set(cols["run"]) == {r.run}
        assert set(cols["config"]) == {want_hash} and set(cols["horizon"]) == {3}
        # the trajectory as the analysis reads it: the file's rows and trajectory columns
        traj = read_trajectory(study / rel)
        assert list(traj.columns) == ["t", "x", "y", "alpha", "v", "omega", "F", "M",
                                      "stage_cost", "cost"]
        assert len(traj) == len(cols["t"]) == ROWS
        assert traj["t"].tolist() == cols["t"]
        assert traj["t"].tolist() == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4, 0.49], abs=1e-12)
        assert traj["cost"].iloc[-1] == r.total_cost
        # the start state lies on the 5 m circle at the stored start angle
        x0, y0 = traj["x"].iloc[0], traj["y"].iloc[0]
        assert math.hypot(x0, y0) == pytest.approx(5.0, rel=1e-12)
        assert math.atan2(y0, x0) % (2 * math.pi) == pytest.approx(r.start_angle, abs=1e-12)
    # the same start states for both agents (run j starts where run j starts)
    mpc, rql = runs[runs.agent == "mpc"], runs[runs.agent == "rql"]
    assert mpc.start_angle.tolist() == rql.start_angle.tolist()
    assert mpc.start_angle.iloc[0] != mpc.start_angle.iloc[1]
    assert set(loaded.configs) == set(runs.config_hash)


def test_the_analysis_cli_reports_the_study(study, capsys):
    assert analysis_main([str(study), "--no-trajectories"]) == 0
    claims = json.loads((study / "claims.json").read_text())
    assert claims["runs"] == 4 and claims["unreadable_files"] == []
    assert claims["status_counts"] == {"ok": 4}
