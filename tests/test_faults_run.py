"""Faults of issue 26 found by a new user's trial: workers orphaned by a killed main process,
the silent first compile, and the smaller ones (integer bounds, non-boolean booleans, angles
beyond 180°, Hydra's exceptions from load_config, --cfg skipping the results_dir check,
read_runs on a committed study, an all-diverged experiment, a file given to the analysis,
regenerated outputs that differ from the committed ones)."""

import json
import math
import os
import platform
import re
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from omegaconf import OmegaConf

import predrl
from analysis.load import load_study
from predrl.experiment import compiling, lock
from predrl.experiment.config import ConfigError, config_hash, load_config
from predrl.experiment.runner import ExperimentResult, LockLost, run_experiment, summary_line
from predrl.store import runformat, storage
from predrl.store.runformat import trajectory_columns
from predrl.systems import module_of
from tests.test_robustness import session_alive

ROOT = Path(__file__).resolve().parent.parent


def _env(**extra):
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env.update(extra)
    return env


def predrl_cli(*args, cwd, timeout=120):
    return subprocess.run([sys.executable, "-m", "predrl", *args], cwd=cwd, text=True,
                          capture_output=True, timeout=timeout, env=_env())


def one_line_exit_2(p, *words):
    assert p.returncode == 2, p.stderr[-2000:]
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


def quick_episode(cfg, run):
    """A stand-in episode consistent with its summary (5 logged rows of 41 steps), with the
    columns of cfg's system; status `diverged` when the config's seed is 7. Module-level, so
    that loky workers can import it."""
    mod = module_of(cfg.system)
    n, steps = 5, 41
    t = np.arange(n) * 10 * cfg.sampling_time
    df = pd.DataFrame({c: t + i for i, c in enumerate(trajectory_columns(mod.STATE_NAMES,
                                                                         mod.ACTION_NAMES))})
    df["t"] = t
    df["cost"] = np.linspace(0.0, 1.0 + run, n)
    diverged = cfg.experiment.seed == 7
    return df, {"start_angle": 0.1 * run, "total_cost": 1.0 + run, "parked": not diverged,
                "t_park": None if diverged else 0.01, "parked_at_end": not diverged,
                "status": "diverged" if diverged else "ok", "steps": steps,
                "t_end": steps * cfg.sampling_time,
                "solver": {"iterations_mean": 1.0, "iterations_max": 1, "not_converged": 0,
                           "failed": 0, "solves": n},
                "critic": {"updates": 0, "failed": 0}}


def lock_stealing_episode(cfg, run):
    """quick_episode, but meanwhile another process takes the experiment's lock over (as it
    would after judging the main process dead)."""
    exp = storage.experiment_dir(cfg.results_dir, cfg)
    (exp / lock.LOCK_NAME).write_text(json.dumps(
        {"pid": os.getpid(), "host": lock._host(), "started": 0.0, "token": "0000beef"}) + "\n")
    return quick_episode(cfg, run)


# ----------------------------------------------------------------------------- 1. workers

def test_killed_main_process_leaves_no_worker_and_no_new_run_file(tmp_path):
    """A real sweep (ENDI, 2 workers, 8 runs of ~1 s each), the main process killed with
    SIGKILL after the first run file: its workers end within seconds and write nothing more."""
    args = ["experiment.runs=8", "experiment.t_final=4", "runner.n_jobs=2",
            "runner.progress=false", f"results_dir={tmp_path}"]
    proc = subprocess.Popen([sys.executable, "-m", "predrl", *args], cwd=tmp_path,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True, env=_env())
    exp = storage.experiment_dir(tmp_path, load_config(args))
    try:
        deadline = time.monotonic() + 400  # a cold engine compiles first (minutes)
        while not list(exp.glob("run=*.parquet")):
            assert proc.poll() is None, proc.communicate()[1][-2000:]
            assert time.monotonic() < deadline
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
        at_kill = sorted(p.name for p in exp.glob("run=*.parquet"))
        assert len(at_kill) < 8  # work remained
        deadline = time.monotonic() + 5
        while session_alive(proc.pid) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert session_alive(proc.pid) == []  # workers and resource trackers are gone
        time.sleep(3)  # longer than a run: an orphaned worker would have written one
        assert sorted(p.name for p in exp.glob("run=*.parquet")) == at_kill
    finally:
        for pid in session_alive(proc.pid):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        proc.stderr.close()


def test_worker_writes_nothing_once_the_lock_is_taken_over(tmp_path):
    cfg = load_config([f"results_dir={tmp_path}", "experiment.runs=1", "experiment.t_final=1",
                       "runner.progress=false", "runner.n_jobs=1"])
    with pytest.raises(LockLost, match="lock is no longer held"):
        run_experiment(cfg, episode=lock_stealing_episode)
    exp = storage.experiment_dir(tmp_path, cfg)
    assert sorted(p.name for p in exp.iterdir()) == [lock.LOCK_NAME]  # no run, no temporary
    # the other holder's lock is left as it was
    assert json.loads((exp / lock.LOCK_NAME).read_text())["token"] == "0000beef"
    # with the lock its own, the same worker code writes the run
    (exp / lock.LOCK_NAME).unlink()
    res = run_experiment(cfg, episode=quick_episode)
    assert res.computed == 1 and sorted(p.name for p in exp.iterdir()) == ["run=00.parquet"]


def test_lock_holds_only_for_its_own_pid_and_token(tmp_path):
    with lock.ExperimentLock(tmp_path) as held:
        assert re.fullmatch(r"[0-9a-f]{8}", held.token)
        assert lock.holds(tmp_path, os.getpid(), held.token)
        assert not lock.holds(tmp_path, os.getpid(), "00000000")
        assert not lock.holds(tmp_path, os.getpid() + 1, held.token)
    assert not lock.holds(tmp_path, os.getpid(), held.token)  # released


# ----------------------------------------------------------------------------- 4. compiling

COLD = """
import sys
from predrl.experiment import compiling
from predrl.experiment.config import load_config
from predrl.experiment.runner import run_experiment
from predrl.systems import module_of
from tests.test_faults_run import quick_episode
cfg = load_config([f"results_dir={sys.argv[1]}", "experiment.runs=2", "experiment.t_final=1",
                   "runner.progress=false"])
print("index", compiling.episode_index(module_of(cfg.system)))
print("compiled", compiling.is_compiled(module_of(cfg.system)))
run_experiment(cfg, episode=quick_episode)
run_experiment(load_config([f"results_dir={sys.argv[1]}", "experiment.runs=2",
                            "experiment.t_final=1", "runner.progress=false", "horizon=3"]),
               episode=quick_episode)
"""


def test_a_cold_engine_cache_is_detected_and_said_once(tmp_path):
    cache = tmp_path / "empty-cache"
    p = subprocess.run([sys.executable, "-c", COLD, str(tmp_path / "r")], cwd=ROOT, text=True,
                       capture_output=True, timeout=120,
                       env=_env(PREDRL_NUMBA_CACHE=str(cache)))
    assert p.returncode == 0, p.stderr[-2000:]
    out = dict(line.split(" ", 1) for line in p.stdout.splitlines())
    assert Path(out["index"]).is_relative_to(cache)  # numba's index in the chosen cache folder
    assert out["compiled"] == "False"
    said = [ln for ln in p.stderr.splitlines() if "compiling" in ln]
    # one line, before the first experiment only (the second one is not compiled either, but
    # the user was told)
    assert said == ["predrl: compiling the engine for endi (first use, ~2-3 min; cached after)"]
    assert len(storage.list_runs(tmp_path / "r" / "default")) == 4


def test_after_a_run_the_engine_counts_as_compiled(tmp_path):
    cfg = load_config(["experiment.t_final=0.05"])
    predrl.run_episode(cfg, 0)  # compiles ENDI's engine into the cache, or loads it from there
    mod = module_of(cfg.system)
    assert compiling.episode_index(mod).is_file()
    assert compiling.is_compiled(mod)
    said = []
    assert compiling.announce(cfg, write=said.append) is False and said == []


# ----------------------------------------------------------------------------- 5. config

def test_integer_action_bounds_are_taken_as_floats_with_the_same_hash():
    ints = load_config(["system.action_bounds=[[-300,300],[-100,100]]"])
    floats = load_config(["system.action_bounds=[[-300.0,300.0],[-100.0,100.0]]"])
    default = load_config()
    assert config_hash(ints) == config_hash(floats) == config_hash(default)
    from predrl.systems import from_config
    np.testing.assert_array_equal(from_config(ints).lo, [-300.0, -100.0])
    plain = predrl.experiment.config.to_plain(ints)["system"]["action_bounds"]
    assert plain == [[-300.0, 300.0], [-100.0, 100.0]]
    assert all(type(x) is float for p in plain for x in p)


@pytest.mark.parametrize("override,words", [
    ("system.action_bounds=[1,2]", ["system.action_bounds", "pairs of numbers"]),
    ("system.action_bounds=[[a,b],[1,2]]", ["system.action_bounds", "pairs of numbers"]),
    ("system.action_bounds=[[true,2],[1,2]]", ["system.action_bounds", "pairs of numbers"]),
    ("runner.progress=2", ["runner.progress=2", "must be true or false"]),
    ("runner.overwrite=yes", ["runner.overwrite='yes'", "must be true or false"]),
    ("agent.warm_start=0", ["agent.warm_start=0", "must be true or false"]),
    ("system.goal.angle_deg=400", ["system.goal.angle_deg=400", "<= 180"]),
    ("agent=foo", ["agent/foo", "available: calf, mpc, rpv, rql, rql_diag, rql_td, sql"]),
    ("nokey=1", ["nokey"]),
])
def test_bad_values_raise_config_error_from_load_config(override, words):
    with pytest.raises(ConfigError) as e:
        load_config([override])
    assert "\n" not in str(e.value) and all(w in str(e.value) for w in words)


@pytest.mark.parametrize("override,words", [
    ("system.action_bounds=[[a,b],[1,2]]", ["system.action_bounds", "pairs of numbers"]),
    ("runner.progress=2", ["runner.progress=2", "must be true or false"]),
    ("system.goal.angle_deg=400", ["system.goal.angle_deg=400", "<= 180"]),
])
def test_bad_values_one_line_exit_2_from_the_cli(tmp_path, override, words):
    p = predrl_cli(override, f"results_dir={tmp_path / 'r'}", "experiment.runs=1", cwd=tmp_path)
    one_line_exit_2(p, *words)
    assert list(tmp_path.iterdir()) == []


def test_a_sweep_value_that_is_not_a_boolean_is_refused(tmp_path):
    p = predrl_cli("-m", "runner.progress=true,2", f"results_dir={tmp_path / 'r'}", cwd=tmp_path)
    one_line_exit_2(p, "runner.progress=2", "must be true or false")


def test_angle_of_180_and_booleans_are_accepted():
    cfg = load_config(["system.goal.angle_deg=180", "runner.progress=false"])
    assert cfg.system.goal.angle_deg == 180 and cfg.runner.progress is False


def test_cfg_job_runs_the_results_dir_check(tmp_path):
    ro = Path("/proc/predrl-results") if os.geteuid() == 0 else tmp_path / "ro"
    if os.geteuid() != 0:
        ro.mkdir()
        ro.chmod(0o555)
    p = predrl_cli("--cfg", "job", f"results_dir={ro}", cwd=tmp_path)
    one_line_exit_2(p, "cannot write", "must be writable")
    p = predrl_cli("--cfg", "job", f"results_dir={tmp_path / 'ok'}", cwd=tmp_path)
    assert p.returncode == 0 and "horizon: 5" in p.stdout
    assert not (tmp_path / "ok").exists()  # printed, nothing created


# ----------------------------------------------------------------------------- 5. results

def test_read_runs_of_a_committed_study_agrees_with_its_runs_parquet():
    study = ROOT / "results" / "paper" / "kinematic" / "sampling"
    assert not (study / "runs").exists() and (study / "runs.parquet").is_file()
    runs = predrl.read_runs(study)
    raw = pq.read_table(study / "runs.parquet").to_pandas()
    assert len(runs) == len(raw)
    assert set(runs["system"]) == {"kinematic"}
    # one record of a run: read_runs's columns are runs.parquet's, under the same names
    assert tuple(runs.columns) == tuple(raw.columns) == runformat.RECORD_COLUMNS
    key = ["agent", "sampling_time", "run"]
    m = runs.merge(raw, on=[*key, "config_hash", "file"], suffixes=("", "_raw"))
    assert len(m) == len(raw)
    np.testing.assert_array_equal(m["total_cost"].to_numpy(float),
                                  m["total_cost_raw"].to_numpy(float))
    sel = predrl.read_runs(study, agent="mpc", run=[0, 1])
    assert len(sel) == (raw.agent.eq("mpc") & raw.run.isin([0, 1])).sum() > 0
    assert set(sel["agent"]) == {"mpc"} and set(sel["run"]) == {0, 1}
    with pytest.raises(FileNotFoundError, match="is a file, not a study folder"):
        predrl.read_runs(study / "runs.parquet")


def test_read_runs_names_the_system_of_each_run(tmp_path):
    for system in ("endi", "kinematic"):
        run_experiment(load_config([f"system={system}", f"results_dir={tmp_path}",
                                    "study=mixed", "experiment.runs=2", "runner.n_jobs=1",
                                    "experiment.t_final=1", "runner.progress=false"]),
                       episode=quick_episode)
    runs = predrl.read_runs(tmp_path / "mixed")
    assert sorted(runs["system"]) == ["endi", "endi", "kinematic", "kinematic"]
    for r in runs.itertuples():
        assert storage.read_meta(tmp_path / "mixed" / r.file)["system"]["name"] == r.system
    # the analysis reads the same records: same columns, same values
    table = load_study(tmp_path / "mixed").runs
    assert list(table.columns) == list(runs.columns)
    mine = runs.sort_values("file").reset_index(drop=True)
    theirs = table.sort_values("file").reset_index(drop=True)
    for c in runformat.RECORD_COLUMNS:
        assert mine[c].astype(object).where(mine[c].notna(), None).tolist() == \
            theirs[c].astype(object).where(theirs[c].notna(), None).tolist(), c
    assert len(predrl.read_runs(tmp_path / "mixed", config_hash=mine.config_hash[0])) == 2


def test_an_all_diverged_experiment_prints_no_mean_cost(tmp_path):
    cfg = load_config([f"results_dir={tmp_path}", "experiment.runs=2", "experiment.seed=7",
                       "experiment.t_final=1", "runner.progress=false"])
    res = run_experiment(cfg, episode=quick_episode)
    assert res.count("diverged") == 2 and math.isnan(res.mean_cost)
    line = summary_line(cfg, res)
    assert "mean cost n/a (no run ended ok)" in line and "mean cost 1" not in line
    ok = ExperimentResult(directory=tmp_path, config_hash="0" * 10, runs=[
        {"run": 0, "status": "ok", "parked": True, "total_cost": 2.0, "reused": False},
        {"run": 1, "status": "diverged", "parked": False, "total_cost": 1e9, "reused": False}])
    assert ok.mean_cost == 2.0 and "mean cost 2," in summary_line(cfg, ok)


def _all_diverged_study(root: Path) -> Path:
    sys.path.insert(0, str(Path(__file__).parent))
    from test_analysis_synth import make_study

    return make_study(root, "alldiv", {"horizon": [3, 5]}, 3, lambda *a: 1e6,
                      parked=lambda *a: False, status=lambda *a: "diverged",
                      agents=("mpc", "rql"))


def test_analysis_of_an_all_diverged_study_warns_nothing(tmp_path, capsys):
    from analysis.__main__ import main

    study = _all_diverged_study(tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert main([str(study), "--no-trajectories", "--format", "png"]) == 0
    claims = json.loads((study / "claims.json").read_text())
    assert claims  # written, with its verdicts
    assert "Warning" not in capsys.readouterr().err


def test_analysis_of_a_file_says_it_is_a_file(tmp_path, capsys):
    from analysis.__main__ import main

    f = tmp_path / "runs.parquet"
    f.write_bytes(b"PAR1")
    assert main([str(f)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"error: {f} is a file, not a study folder (give the folder that holds "
                   "runs/ or runs.parquet)"]


def test_regenerated_outputs_are_byte_identical_and_name_no_kernel_release(tmp_path):
    from analysis.__main__ import main

    sys.path.insert(0, str(Path(__file__).parent))
    from test_analysis_synth import make_study

    study = make_study(tmp_path, "s", {"sampling_time": [0.01, 0.02]}, 3,
                       lambda a, dt, s, n, j: (1 + j / 3) / 3 * (1 + dt), agents=("mpc", "rql"))

    def outputs():
        return {p.relative_to(study).as_posix(): p.read_bytes() for p in sorted(study.rglob("*"))
                if p.is_file() and "runs" not in p.relative_to(study).parts[:1]}

    assert main([str(study), "--no-trajectories", "--format", "png"]) == 0
    first = outputs()
    assert main([str(study), "--no-trajectories", "--format", "png"]) == 0
    assert outputs() == first
    report = first["REPORT.md"].decode()
    assert platform.release() not in report and platform.platform() not in report
    assert f"{platform.system()} {platform.machine()}" in report
    csvs = [k for k in first if k.startswith("figures/") and k.endswith(".csv")]
    assert csvs
    for k in csvs:
        for cell in re.findall(r"-?\d+\.\d+(?:e[-+]?\d+)?", first[k].decode()):
            digits = re.sub(r"e.*|[-.]", "", cell).lstrip("0")
            assert len(digits) <= 12, (k, cell)


def test_a_job_is_validated_once(tmp_path, monkeypatch):
    """The pre-flight check, then the run of the same job: the config is validated once (it
    was three times: the pre-flight check, the Hydra task, run_experiment); another config, or
    a bad one, is validated again."""
    import predrl.systems
    from predrl.experiment import cli, preflight

    calls = []  # every validate() checks the system (predrl.systems.check), once
    real = predrl.systems.check
    monkeypatch.setattr(predrl.systems, "check", lambda *a: calls.append(1) or real(*a))
    overrides = [f"results_dir={tmp_path}", "experiment.runs=1", "experiment.t_final=1",
                 "runner.progress=false", "runner.n_jobs=1", "experiment.seed=11"]
    jobs, multirun = cli.precheck(overrides)
    assert len(jobs) == 1 and not multirun and len(calls) == 1
    res = run_experiment(jobs[0], episode=quick_episode)
    assert len(res.runs) == 1 and len(calls) == 1
    other = load_config([*overrides, "experiment.seed=12"])  # validate: 2
    run_experiment(other, episode=quick_episode)  # a config not checked before: 3
    assert len(calls) == 3
    bad = OmegaConf.create(OmegaConf.to_container(jobs[0]))
    bad.experiment.runs = 0
    with pytest.raises(ConfigError, match="experiment.runs=0"):
        preflight.check_values(bad)
