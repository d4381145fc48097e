"""Where a study's numbers come from (raw runs/ or runs.parquet), the trajectory figures without
raw runs (skipped, or recomputed by --trajectories-compute through predrl's runner), the F/M
step panels and the per-step wall time of REPORT.md."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from analysis import trajectories as T
from analysis.__main__ import main
from analysis.load import AnalysisError, load_study
from analysis.report import step_us_median

try:
    from test_analysis_synth import make_study, noisy
except ImportError:  # tests/ collected as a package
    from tests.test_analysis_synth import make_study, noisy


def _v(a, dt, s, n):
    return {"mpc": 100.0, "rql": 90.0, "sql": 80.0}[a] * (1 + 10 * dt)


@pytest.fixture()
def synth(tmp_path):
    st = make_study(tmp_path, "synth", {"sampling_time": [0.005, 0.01, 0.02]}, 4,
                    noisy(_v, 0.05), rows=5)
    assert main([str(st), "--no-trajectories"]) == 0
    return st


def test_runs_parquet_alone_gives_the_same_tables(synth, capsys):
    want = {n: (synth / n).read_text() for n in ("summary.csv", "paired.csv")}
    claims = json.loads((synth / "claims.json").read_text())
    shutil.rmtree(synth / "runs")
    capsys.readouterr()
    assert main([str(synth), "--no-trajectories"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"{synth}: no runs/ folder, analysing runs.parquet (36 runs, one row each)"]
    for n, text in want.items():
        assert (synth / n).read_text() == text, n
    assert json.loads((synth / "claims.json").read_text()) == claims
    assert "the raw runs/ folder is absent" in (synth / "REPORT.md").read_text()
    # the configs travel with runs.parquet: the report still lists the resolved config
    assert "Resolved config a380007a58" in (synth / "REPORT.md").read_text()


def test_raw_runs_win_over_runs_parquet(synth):
    """A runs.parquet that disagrees with the raw runs is replaced by them."""
    t = pq.read_table(synth / "runs.parquet")
    df = t.to_pandas()
    df["total_cost"] = 1.0
    pq.write_table(t.from_pandas(df, preserve_index=False).replace_schema_metadata(
        t.schema.metadata), synth / "runs.parquet")
    st = load_study(synth)
    assert st.source == "runs" and st.note == ""
    assert (st.runs["total_cost"] != 1.0).all()
    assert main([str(synth), "--no-trajectories"]) == 0
    assert (pd.read_parquet(synth / "runs.parquet")["total_cost"] != 1.0).all()


def test_a_subset_of_agreeing_raw_runs_keeps_the_table(synth):
    """Only some raw runs (e.g. those recomputed for the trajectories), with the results the
    table has: the tables stay those of all runs in runs.parquet."""
    for p in (synth / "runs").rglob("run=0[123].parquet"):
        p.unlink()
    st = load_study(synth)
    assert st.source == "runs.parquet" and len(st.runs) == 36
    assert "runs/ holds 9 of the 36 runs" in st.note


def test_neither_runs_nor_table(tmp_path, capsys):
    (tmp_path / "x").mkdir()
    with pytest.raises(AnalysisError, match="no runs/ folder and no runs.parquet"):
        load_study(tmp_path / "x")
    (tmp_path / "x" / "runs.parquet").write_text("not parquet")
    assert main([str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "runs.parquet is not a readable Parquet file" in err[0]


# ------------------------------------------------------- trajectories from a real tiny study

@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """A real study (predrl's runner): MPC and RQL at δ = 0.01 and 0.02, 2 runs × 0.3 s each,
    every step logged at δ = 0.01 (log.interval=0), then analysed and its runs/ removed."""
    import predrl
    from predrl.experiment.runner import run_experiment

    root = tmp_path_factory.mktemp("tiny")
    for agent in ("mpc", "rql"):
        for dt in (0.01, 0.02):
            cfg = predrl.load_config([f"agent={agent}", f"sampling_time={dt}", "horizon=3",
                                      "experiment.runs=2", "experiment.t_final=0.3",
                                      "log.interval=0", "runner.n_jobs=1",
                                      "runner.progress=false", "study=tiny",
                                      f"results_dir={root}"])
            run_experiment(cfg)
    st = root / "tiny"
    assert main([str(st)]) == 0
    raw = {p.relative_to(st).as_posix(): pq.read_table(p) for p in (st / "runs").rglob("*.parquet")}
    shutil.rmtree(st / "runs")
    shutil.rmtree(st / "figures")
    return st, raw


def test_trajectories_skipped_then_recomputed(tiny, capsys):
    st, raw = tiny
    summary = (st / "summary.csv").read_text()
    assert main([str(st)]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    skip = [e for e in err if "trajectory figures skipped" in e]
    assert len(skip) == 1
    assert "4 runs (MPC, RQL at δ = 0.01 s, s = 2, N = 3)" in skip[0]
    assert f"python -m analysis {st} --trajectories-compute" in skip[0]
    assert not list((st / "figures").glob("trajectories_*"))
    assert "--trajectories-compute" in (st / "REPORT.md").read_text()

    assert main([str(st), "--trajectories-compute"]) == 0
    err = capsys.readouterr().err
    # the run files the recomputation wrote are not a sweep still writing (no newer-file warning)
    assert "newer than the analysis start" not in err and "warning:" not in err
    assert "## Warnings" not in (st / "REPORT.md").read_text()
    # only the runs of the trajectory figures: δ = 0.01 (the baseline), both agents, 2 runs
    made = sorted(p.relative_to(st).as_posix() for p in (st / "runs").rglob("*.parquet"))
    assert made == sorted(k for k in raw if "sampling_time-0.01/" in k) and len(made) == 4
    for k in made:  # the same runs: trajectories equal to the originals
        assert pq.read_table(st / k).equals(raw[k]), k
    for a in ("mpc", "rql"):
        assert (st / "figures" / f"trajectories_{a}_d0.01_s2_N3.png").is_file()
    # the tables are still those of all 8 runs (runs.parquet), not of the 4 raw ones
    assert (st / "summary.csv").read_text() == summary
    assert load_study(st).source == "runs.parquet"
    assert "![trajectories_mpc_d0.01_s2_N3]" in (st / "REPORT.md").read_text()


# ------------------------------------------------------------------ F/M panels, µs per step

def test_action_steps_hold_each_action_for_one_interval():
    ts, us = T.action_steps([0.0, 0.01, 0.02], [1.0, -2.0, 3.0], 0.01)
    np.testing.assert_allclose(ts, [0.0, 0.01, 0.02, 0.03])
    np.testing.assert_allclose(us, [1.0, -2.0, 3.0, 3.0])
    assert T.decimation(np.arange(0, 1, 0.1), 0.01) == 10
    assert T.decimation(np.arange(0, 1, 0.01), 0.01) == 1


def test_step_time_is_the_median_over_runs():
    """The first run of a worker carries the kernels' loading: the median leaves it out."""
    g = pd.DataFrame({"wall_time_s": [5.0, 0.10, 0.12, 0.11], "steps": [1000.0] * 4})
    assert step_us_median(g) == pytest.approx(1e6 * 0.115 / 1000)
    assert 1e6 * g.wall_time_s.sum() / g.steps.sum() > 10 * step_us_median(g)
