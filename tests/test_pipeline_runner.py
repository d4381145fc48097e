"""Runner: failed runs, resume (missing / corrupt / stale / leftover temp files), overwrite,
determinism across n_jobs and reruns. In-process; the runs themselves are tiny."""

import os

import numpy as np
import pandas as pd
import pytest

from predrl.experiment.config import load_config
from predrl.experiment.runner import run_experiment
from predrl.store import storage


def fake_episode(cfg, run):
    """A stand-in episode: run 1 raises, the others return a small deterministic trajectory.
    Module-level, so that loky workers can import it."""
    if run == 1:
        raise RuntimeError("boom in run 1")
    # consistent with its summary, as the closed loop logs: 41 steps of 0.01 s logged every
    # 10 steps (log.interval=0.1) are the 5 rows of steps 0, 10, ..., 40; cost ends at total
    n, steps = 5, 41
    t = np.arange(n) * 10 * cfg.sampling_time
    df = pd.DataFrame({c: t + i + run for i, c in enumerate(storage.COLUMNS)})
    df["t"] = t
    df["cost"] = np.linspace(0.0, float(run), n)
    return df, {"start_angle": 0.1 * run, "total_cost": float(run), "parked": run % 2 == 0,
                "t_park": 0.01 if run % 2 == 0 else None, "parked_at_end": run % 2 == 0,
                "status": "diverged" if run == 3 else "ok", "steps": steps,
                "t_end": steps * cfg.sampling_time,
                "solver": {"iterations_mean": 1.0, "iterations_max": 1, "not_converged": 0,
                           "failed": 0, "solves": n},
                "critic": {"updates": 0, "failed": 0}}


def tiny(tmp_path, *extra):
    return load_config([f"results_dir={tmp_path}", "study=t", "experiment.runs=4",
                        "experiment.t_final=1", "runner.progress=false", *extra])


def stat(paths):
    return {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in paths}


@pytest.mark.parametrize("n_jobs", [1, 2])
def test_failed_run_is_recorded_and_others_go_on(tmp_path, n_jobs):
    cfg = tiny(tmp_path, f"runner.n_jobs={n_jobs}")
    res = run_experiment(cfg, episode=fake_episode)
    assert [r["run"] for r in res.runs] == [0, 1, 2, 3]
    assert [r["status"] for r in res.runs] == ["ok", "failed", "ok", "diverged"]
    # the mean cost of the ok runs (0 and 2; run 3 diverged), as in the analysis
    assert res.failed == 1 and res.parked == 2 and res.mean_cost == pytest.approx(1.0)
    files = storage.list_runs(tmp_path / "t")
    assert [p.name for p in files] == [f"run=0{j}.parquet" for j in range(4)]
    df, meta = storage.read_run(files[1])
    assert len(df) == 0 and meta["status"] == "failed"
    assert "RuntimeError: boom in run 1" in meta["error"]
    assert meta["total_cost"] is None and meta["parked"] is None
    df, meta = storage.read_run(files[2])
    assert len(df) == 5 and meta["status"] == "ok" and meta["error"] is None
    assert meta["total_cost"] == 2.0 and meta["wall_time_s"] >= 0


def test_resume_recomputes_only_missing_corrupt_stale_and_failed(tmp_path):
    cfg = tiny(tmp_path, "experiment.runs=6", "runner.n_jobs=1")
    first = run_experiment(cfg, episode=fake_episode)
    assert first.failed == 1 and first.reused == 0
    d = first.directory
    files = {p.name: p for p in storage.list_runs(tmp_path / "t")}
    # run 0: deleted; run 2: truncated; run 4: another config's hash; run 1 failed before;
    # runs 3 and 5: untouched; plus a temporary file left by a killed writer
    files["run=00.parquet"].unlink()
    data = files["run=02.parquet"].read_bytes()
    files["run=02.parquet"].write_bytes(data[:100])
    df, meta = storage.read_run(files["run=04.parquet"])
    meta["config_hash"] = "0123456789"
    storage.write_run(files["run=04.parquet"], df, meta)
    leftover = d / ".run=03.parquet.999999.cafe0000.tmp"
    leftover.write_bytes(b"PAR1 partial")
    keep = stat([files["run=03.parquet"], files["run=05.parquet"]])
    before = stat([files["run=02.parquet"], files["run=04.parquet"], files["run=01.parquet"]])

    second = run_experiment(cfg, episode=fake_episode)
    assert second.reused == 2 and {r["run"] for r in second.runs if r["reused"]} == {3, 5}
    assert not leftover.exists()
    now = {p.name: p for p in storage.list_runs(tmp_path / "t")}
    assert sorted(now) == [f"run=0{j}.parquet" for j in range(6)]
    assert stat([now["run=03.parquet"], now["run=05.parquet"]]) == keep
    after = stat([now["run=02.parquet"], now["run=04.parquet"], now["run=01.parquet"]])
    assert all(after[k] != before[k] for k in before)
    assert storage.read_meta(now["run=04.parquet"])["config_hash"] == first.config_hash
    assert len(storage.read_run(now["run=02.parquet"])[0]) == 5

    third = run_experiment(cfg, episode=fake_episode)  # only the failed run is retried
    assert third.reused == 5
    unchanged = stat([p for n, p in now.items() if n != "run=01.parquet"])
    assert stat([p for p in storage.list_runs(tmp_path / "t")
                 if p.name != "run=01.parquet"]) == unchanged

    # a run written by other engine code is recomputed, not mixed in
    df, meta = storage.read_run(now["run=05.parquet"])
    meta["engine"] = "0" * 12
    storage.write_run(now["run=05.parquet"], df, meta)
    fourth = run_experiment(cfg, episode=fake_episode)
    assert {r["run"] for r in fourth.runs if r["reused"]} == {0, 2, 3, 4}
    assert storage.read_meta(now["run=05.parquet"])["engine"] == storage.engine_fingerprint()

    forced = run_experiment(tiny(tmp_path, "experiment.runs=6", "runner.n_jobs=1",
                                 "runner.overwrite=true"), episode=fake_episode)
    assert forced.reused == 0
    assert all(stat([p])[p.name] != unchanged[p.name]
               for p in storage.list_runs(tmp_path / "t") if p.name in unchanged)


def test_fewer_runs_reuse_and_more_runs_extend(tmp_path):
    run_experiment(tiny(tmp_path, "experiment.runs=2", "runner.n_jobs=1"), episode=fake_episode)
    res = run_experiment(tiny(tmp_path, "experiment.runs=3", "runner.n_jobs=1"),
                         episode=fake_episode)
    assert [r["reused"] for r in res.runs] == [True, False, False]  # run 1 failed: retried


def _comparable(meta):
    m = dict(meta)
    m.pop("wall_time_s")
    cfg = dict(m.pop("config"))
    cfg.pop("runner"), cfg.pop("results_dir")  # where / how the runs were produced
    return m, cfg


def test_determinism_real_engine_n_jobs_1_vs_2_and_rerun(tmp_path):
    overrides = ["agent=rql", "experiment.runs=3", "experiment.t_final=1",
                 "sampling_time=0.01", "horizon=3", "runner.progress=false"]
    a = run_experiment(load_config([f"results_dir={tmp_path / 'a'}", "runner.n_jobs=1",
                                    *overrides]))
    b = run_experiment(load_config([f"results_dir={tmp_path / 'b'}", "runner.n_jobs=2",
                                    *overrides]))
    c = run_experiment(load_config([f"results_dir={tmp_path / 'b'}", "runner.n_jobs=2",
                                    "runner.overwrite=true", *overrides]))
    assert a.failed == b.failed == c.failed == 0 and c.reused == 0
    fa = storage.list_runs(tmp_path / "a" / "default")
    fb = storage.list_runs(tmp_path / "b" / "default")
    assert len(fa) == len(fb) == 3
    assert [p.relative_to(tmp_path / "a") for p in fa] == [p.relative_to(tmp_path / "b")
                                                           for p in fb]
    for pa_, pb_ in zip(fa, fb, strict=True):
        da, ma = storage.read_run(pa_)
        db, mb = storage.read_run(pb_)
        assert len(da) > 5
        pd.testing.assert_frame_equal(da, db, check_exact=True)
        assert _comparable(ma) == _comparable(mb)
    assert [r["total_cost"] for r in a.runs] == [r["total_cost"] for r in c.runs]


def test_worker_pids_show_the_parallel_layer(tmp_path):
    """n_jobs=2 really runs in two worker processes; n_jobs=1 in one worker process too (not
    in this one: so that an interrupt can stop a run at once)."""
    seen = {}
    for n in (1, 2):
        cfg = tiny(tmp_path / str(n), f"runner.n_jobs={n}", "experiment.runs=4")
        run_experiment(cfg, episode=pid_episode)
        seen[n] = {int(storage.read_run(p)[1]["start_angle"])
                   for p in storage.list_runs(tmp_path / str(n) / "t")}
    assert len(seen[1]) == 1 and os.getpid() not in seen[1]
    assert os.getpid() not in seen[2] and 1 <= len(seen[2]) <= 2


def pid_episode(cfg, run):
    df, info = fake_episode(cfg, 0)
    return df, {**info, "start_angle": float(os.getpid())}
