"""Robustness of `python -m predrl`: limits checked before anything runs, prompt stops inside a
long compiled run, one writer per experiment, pre-flight checks of every value that would make
all runs fail, reuse only of runs whose summary agrees with their trajectory."""

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import predrl
from predrl.experiment import limits, lock
from predrl.experiment.config import ConfigError, load_config
from predrl.experiment.runner import run_experiment, summary_line
from predrl.store import storage

ROOT = Path(__file__).resolve().parent.parent


def predrl_cli(*args, cwd, timeout=240):
    return subprocess.run([sys.executable, "-m", "predrl", *args], cwd=cwd, text=True,
                          capture_output=True, timeout=timeout, env=_env())


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def all_files(d: Path):
    return sorted(p.relative_to(d).as_posix() for p in d.rglob("*"))


def one_line_exit_2(p, *words):
    assert p.returncode == 2, p.stderr[-2000:]
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    assert "Traceback" not in p.stderr and p.stdout == ""
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


# ----------------------------------------------------------------------------- limits

@pytest.mark.parametrize("args,words", [
    (["horizon=201"], ["horizon=201", "runner.max_horizon=200"]),
    (["horizon=10000", "experiment.runs=3", "experiment.t_final=2", "runner.n_jobs=1"],
     ["horizon=10000", "runner.max_horizon"]),
    # 1e5 s at 1e-4 s: 1e9 steps per run, more than runner.max_steps = 1e7
    (["sampling_time=0.0001", "experiment.t_final=100000"],
     ["1000000000 control steps", "runner.max_steps=10000000"]),
    # allowed by the maxima, but 1e9 rows of 10 float64 do not fit in this machine's memory
    (["sampling_time=0.0001", "experiment.t_final=100000", "log.interval=0",
      "runner.max_steps=2000000000"], ["of memory", "is available"]),
    # the solver's N^2 arrays at N = 20000 (~128 GB) do not fit either
    (["horizon=10000", "runner.max_horizon=100000"], ["of memory", "horizon=10000"]),
], ids=["max-horizon", "issue-example", "max-steps", "memory-rows", "memory-horizon"])
def test_limits_refused_before_anything_runs(tmp_path, args, words):
    p = predrl_cli(*args, f"results_dir={tmp_path / 'res'}", cwd=tmp_path)
    one_line_exit_2(p, *words)
    assert all_files(tmp_path) == []


def test_memory_estimate_against_the_machine_and_a_real_run(tmp_path):
    # the rows a run logs: the estimate equals what the closed loop returns
    cfg = load_config([f"results_dir={tmp_path}", "experiment.t_final=1.234",
                       "log.interval=0.05", "agent=mpc"])
    df, info = predrl.run_episode(cfg, 0)
    assert info["status"] == "ok"
    assert len(df) <= limits.trajectory_rows(cfg)  # the estimate bounds the real rows
    assert len(df) == storage.expected_rows(info["steps"], limits.log_every(cfg))
    # the memory the machine has, from /proc/meminfo, independently of the module
    meminfo = dict(line.split(":", 1) for line in Path("/proc/meminfo").read_text().splitlines())
    avail = int(meminfo["MemAvailable"].split()[0]) * 1024
    assert abs(limits.available_memory() - avail) < 0.2 * avail
    need, workers = limits.experiment_bytes(cfg, cpus=2)
    assert workers == 2
    assert need == 2 * (limits.WORKER_BASE_BYTES + limits.run_bytes(cfg))
    with pytest.raises(ConfigError, match="of memory"):
        limits.check(cfg, available=need - 1, cpus=2)
    limits.check(cfg, available=need, cpus=2)


def test_n_jobs_rules_and_cap():
    assert [limits.effective_n_jobs(n, cpus=2) for n in (1, 2, 3, 64, -1, -2, -5)] == \
        [1, 2, 2, 2, 2, 1, 1]
    assert limits.cpu_count() == len(os.sched_getaffinity(0))


def test_n_jobs_above_the_cpus_is_capped_with_one_warning(tmp_path):
    p = predrl_cli("-m", "agent=mpc,rql", "runner.n_jobs=64", "experiment.runs=3",
                   "experiment.t_final=0.5", "runner.progress=false",
                   f"results_dir={tmp_path}", cwd=tmp_path)
    assert p.returncode == 0, p.stderr[-2000:]
    cpus = len(os.sched_getaffinity(0))
    warn = [ln for ln in p.stderr.splitlines() if "runner.n_jobs=64" in ln]
    assert warn == [f"predrl: runner.n_jobs=64 is more than the {cpus} CPUs of this machine; "
                    f"using {cpus}"]
    assert len(storage.list_runs(tmp_path / "default")) == 6


# ----------------------------------------------------------------------------- prompt stops

LONG = ["horizon=40", "experiment.t_final=600", "experiment.runs=1", "runner.n_jobs=1",
        "runner.progress=false"]


def start_long(tmp_path, *extra):
    proc = subprocess.Popen([sys.executable, "-m", "predrl", *LONG, *extra,
                             f"results_dir={tmp_path}"], cwd=tmp_path, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True, env=_env())
    cfg = load_config([*LONG, *extra, f"results_dir={tmp_path}"])
    exp = storage.experiment_dir(tmp_path, cfg)
    deadline = time.monotonic() + 60
    while not (exp / lock.LOCK_NAME).exists():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.02)
    return proc, exp


@pytest.mark.parametrize("sig,group", [(signal.SIGINT, True), (signal.SIGTERM, False)],
                         ids=["SIGINT-to-group", "SIGTERM-to-main"])
def test_stop_inside_a_long_compiled_run_with_one_worker(tmp_path, sig, group):
    proc, exp = start_long(tmp_path)
    time.sleep(3)  # the worker is started and inside the compiled episode (~30 s at N = 40)
    assert proc.poll() is None
    t0 = time.monotonic()
    if group:
        os.killpg(proc.pid, sig)
    else:
        proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    elapsed = time.monotonic() - t0
    assert proc.returncode == 128 + sig, err[-2000:]
    assert elapsed < 3.0, elapsed
    assert "interrupted" in err and "Traceback" not in err
    assert list(exp.iterdir()) == []  # no run file, no temporary, no lock
    # no process of this run's session is left running (the worker was killed; the resource
    # trackers exit with the main process; zombies are not running: this container's init
    # does not reap them)
    time.sleep(0.5)
    assert session_alive(proc.pid) == []


def session_alive(sid: int) -> list[int]:
    alive = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[3]) == sid and fields[0] != "Z":
                alive.append(int(d.name))
    return alive


# ----------------------------------------------------------------------------- lock

def test_second_process_on_the_same_experiment_is_refused(tmp_path):
    proc, exp = start_long(tmp_path)
    try:
        holder = json.loads((exp / lock.LOCK_NAME).read_text())
        assert holder["pid"] == proc.pid and holder["host"] == socket.gethostname()
        time.sleep(3)  # the first process has cleaned up after earlier writers and runs
        # a temporary file of the first process's worker, being written
        tmp = exp / f".run=00.parquet.{proc.pid + 1}.abcd1234.tmp"
        tmp.write_bytes(b"PAR1 in progress")
        p = predrl_cli(*LONG, f"results_dir={tmp_path}", cwd=tmp_path)
        line = one_line_exit_2(p, f"pid {proc.pid}", f"host {socket.gethostname()}",
                               "runner.wait_for_lock=true")
        assert str(exp) in line
        assert tmp.exists() and proc.poll() is None  # the first one is untouched
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=60)
    assert proc.returncode == 143


def dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_stale_lock_of_a_dead_process_is_taken_over(tmp_path):
    cfg = load_config([f"results_dir={tmp_path}", "experiment.runs=2", "experiment.t_final=0.3",
                       "runner.progress=false"])
    exp = storage.experiment_dir(tmp_path, cfg)
    exp.mkdir(parents=True)
    pid = dead_pid()
    (exp / lock.LOCK_NAME).write_text(json.dumps(
        {"pid": pid, "host": socket.gethostname(), "started": 0.0}))
    leftover = exp / f".run=00.parquet.{pid}.deadbeef.tmp"
    leftover.write_bytes(b"PAR1 half")
    res = run_experiment(cfg)
    assert res.failed == 0 and len(res.runs) == 2
    assert sorted(p.name for p in exp.iterdir()) == ["run=00.parquet", "run=01.parquet"]


def test_lock_of_a_live_process_or_another_host_is_not_taken(tmp_path):
    d = tmp_path / "exp"
    d.mkdir()
    other = {"pid": dead_pid(), "host": socket.gethostname() + "-elsewhere", "started": 0.0}
    (d / lock.LOCK_NAME).write_text(json.dumps(other))
    with pytest.raises(lock.LockHeld, match="-elsewhere"):
        lock.ExperimentLock(d).acquire()
    assert json.loads((d / lock.LOCK_NAME).read_text()) == other
    (d / lock.LOCK_NAME).unlink()
    with lock.ExperimentLock(d):
        with pytest.raises(lock.LockHeld, match=f"pid {os.getpid()}"):
            lock.ExperimentLock(d).acquire()
    assert list(d.iterdir()) == []


HOLD = """
import sys, time
from pathlib import Path
from predrl.experiment.lock import ExperimentLock
d = Path(sys.argv[1])
with ExperimentLock(d):
    (d / "held").write_text("1")
    time.sleep(1.5)
    (d / "released").write_text("1")
"""


def test_wait_for_lock_waits_until_the_holder_releases(tmp_path, capsys):
    d = tmp_path / "exp"
    d.mkdir()
    p = subprocess.Popen([sys.executable, "-c", HOLD, str(d)], env=_env())
    while not (d / "held").exists():
        assert p.poll() is None
        time.sleep(0.01)
    with lock.ExperimentLock(d, wait=True):
        assert (d / "released").exists()  # acquired only after the holder let go
    p.wait(timeout=30)
    assert "waiting" in capsys.readouterr().err


# ----------------------------------------------------------------------------- pre-flight

def test_negative_seed_and_cfg_job_are_checked_up_front(tmp_path):
    p = predrl_cli("experiment.seed=-1", f"results_dir={tmp_path / 'r'}", cwd=tmp_path)
    one_line_exit_2(p, "experiment.seed=-1", ">= 0")
    with pytest.raises(ValueError):  # what every run would have hit
        np.random.default_rng([-1, 0])
    p = predrl_cli("--cfg", "job", "horizon=0", cwd=tmp_path)
    one_line_exit_2(p, "horizon=0")
    p = predrl_cli("--cfg", "job", "horizon=500", cwd=tmp_path)
    one_line_exit_2(p, "runner.max_horizon")
    assert all_files(tmp_path) == []


def test_results_dir_that_is_a_file_or_read_only(tmp_path):
    f = tmp_path / "afile"
    f.write_text("not a folder")
    for rd in (f, f / "sub"):
        p = predrl_cli(f"results_dir={rd}", "experiment.runs=1", cwd=tmp_path)
        one_line_exit_2(p, f"results_dir='{rd}'", "is not a folder")
    if os.geteuid() == 0:  # root writes through permission bits: use a read-only file system
        ro = Path("/proc/predrl-results")
    else:
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o555)
    p = predrl_cli(f"results_dir={ro}", "experiment.runs=1", cwd=tmp_path)
    one_line_exit_2(p, "cannot write", "must be writable")
    assert all_files(tmp_path) == ["afile"] + (["ro"] if os.geteuid() else [])


# ----------------------------------------------------------------------------- reuse

def test_reuse_checks_the_summary_against_the_trajectory(tmp_path):
    cfg = load_config([f"results_dir={tmp_path}", "experiment.runs=2", "experiment.t_final=0.5",
                       "runner.progress=false", "agent=rql", "horizon=3"])
    first = run_experiment(cfg)
    path = first.directory / storage.run_filename(1)
    df, meta = storage.read_run(path)
    true_total = meta["total_cost"]
    assert true_total == df["cost"].iloc[-1] != 1.0
    meta["total_cost"] = 1.0  # valid JSON, wrong number
    storage.write_run(path, df, meta)
    second = run_experiment(cfg)
    assert second.reused == 1 and second.stale == 1
    assert [r["reused"] for r in second.runs] == [True, False]
    assert storage.read_run(path)[1]["total_cost"] == true_total
    # a trajectory cut short (rows missing) is stale too
    storage.write_run(path, df.iloc[:-1], {**meta, "total_cost": df["cost"].iloc[-2]})
    third = run_experiment(cfg)
    assert third.stale == 1 and len(storage.read_run(path)[0]) == len(df)
    assert "reused 2, linked 0, stale 0," in summary_line(cfg, run_experiment(cfg))


def test_expected_rows_by_hand():
    # steps 0..9 logged every 4: rows at 0, 4, 8 and the last step 9
    assert storage.expected_rows(10, 4) == 4
    assert storage.expected_rows(9, 4) == 3  # 0, 4, 8 (8 is the last)
    assert storage.expected_rows(1, 10) == 1
    assert storage.expected_rows(5, 1) == 5


# ----------------------------------------------------------------------------- API input

def test_plan_rejects_a_state_that_is_not_five_finite_numbers():
    agent = predrl.make_agent(load_config(["agent=rql", "horizon=3"]))
    for bad in ([np.nan, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, np.inf, 0.0], [1.0, 2.0, 3.0]):
        with pytest.raises(ValueError, match=r"state must be 5 finite numbers .*got"):
            agent.plan(bad)
        with pytest.raises(ValueError, match="state must be 5 finite numbers"):
            agent.objective(bad, np.zeros((3, 2)))
    U = agent.plan([3.0, -4.0, 0.5, 0.0, 0.0])
    assert U.shape == (3, 2) and np.all(np.isfinite(U))
