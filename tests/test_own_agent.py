"""An agent added from outside the package (docs/agents.md, "Your own agent"): the MPC with a
terminal critic of docs/example_agent/, copied with its YAML into a folder of the user's, run
against the built-in MPC as a 2 × 2 sweep through the CLI with hydra.searchpath, then read back
by the analysis. The stored runs are checked against the agent's definition: its critic learns
the diagonal features z_a² and only those, and its runs are not MPC's."""

import sys
from pathlib import Path

import numpy as np
import pandas as pd

from predrl.store.results import read_runs
from tests.test_own_system import cli, pq_meta, user_sweep

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "docs" / "example_agent"
DIAGONAL = [a * 7 - a * (a - 1) // 2 for a in range(7)]  # positions of z_a² among the 28


def test_an_agent_from_outside_runs_a_sweep_and_is_analysed(tmp_path):
    user, proc = user_sweep(tmp_path, EXAMPLE, "mpcq.py", "agent", "own", "agent=mpc,mpcq",
                            "horizon=3,5", "experiment.t_final=2")
    assert proc.returncode == 0, proc.stderr[-3000:]
    runs = read_runs(tmp_path / "own")
    assert len(runs) == 8 and set(runs["agent"]) == {"mpc", "mpcq"}
    assert (runs["status"] == "ok").all()
    f = sorted((tmp_path / "own" / "runs" / "agent-mpcq").rglob("run=00.parquet"))[0]
    meta = pq_meta(f)
    assert meta["config"]["agent"]["module"] == "mpcq.py"
    w = np.array(meta["critic"]["final_weights"])
    off = np.setdiff1d(np.arange(28), DIAGONAL)
    # the critic learned (its weights left their initial 1.0), on the squares z_a² only
    assert meta["critic"]["updates"] > 0 and np.any(w[DIAGONAL] != 1.0)
    assert np.all(w[off] == 0.0) and np.any(w[DIAGONAL] > 0.0)
    # the agent's runs differ from MPC's: its objective has the critic's term
    mpc = runs[runs.agent == "mpc"].sort_values(["horizon", "run"]).total_cost.to_numpy()
    own = runs[runs.agent == "mpcq"].sort_values(["horizon", "run"]).total_cost.to_numpy()
    assert np.all(np.isfinite(own)) and not np.array_equal(mpc, own)
    out = cli(user, [sys.executable, "-m", "analysis", str(tmp_path / "own"),
                     "--no-trajectories"])
    assert out.returncode == 0, out.stderr[-3000:]
    summary = pd.read_csv(tmp_path / "own" / "summary.csv")
    assert len(summary) == 4 and set(summary["agent"]) == {"mpc", "mpcq"}
