"""`python -m predrl` end to end: bad input, a QUICK sampling study, interrupt and resume,
submitit_local, exit codes. Every experiment here is tiny (a few runs of 1-4 s)."""

import contextlib
import json
import logging
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pyarrow.dataset as pads
import pyarrow.parquet as pq
import pytest

from predrl.store import storage

ROOT = Path(__file__).resolve().parent.parent
SWEEPS = ROOT / "sweeps"


def checkout_env():
    """The environment of a subprocess that imports this checkout's predrl (not an installed
    copy: the subprocess runs in another directory)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    return env


def predrl(*args, cwd, timeout=240):
    return subprocess.run([sys.executable, "-m", "predrl", *args], cwd=cwd, text=True,
                          capture_output=True, timeout=timeout, env=checkout_env())


def all_files(d: Path):
    return sorted(p.relative_to(d).as_posix() for p in d.rglob("*"))


def run_files(study: Path):
    return sorted(p.relative_to(study).as_posix() for p in storage.list_runs(study))


def stats(study: Path):
    return {p.relative_to(study).as_posix(): (p.stat().st_ino, p.stat().st_mtime_ns)
            for p in storage.list_runs(study)}


def comparable(meta):
    m = dict(meta)
    m.pop("wall_time_s")
    m["config"] = {k: v for k, v in m["config"].items() if k != "results_dir"}
    return m


def assert_same_results(a: Path, b: Path):
    assert run_files(a) == run_files(b)
    for rel in run_files(a):
        da, ma = storage.read_run(a / rel)
        db, mb = storage.read_run(b / rel)
        pd.testing.assert_frame_equal(da, db, check_exact=True)
        assert comparable(ma) == comparable(mb), rel


# ----------------------------------------------------------------------------- bad input

BAD = [
    (["horizon=0"], "horizon"),
    (["sampling_time=0"], "sampling_time"),
    (["sampling_time=700"], "sampling_time"),
    (["step_multiplier=0.5"], "step_multiplier"),
    (["experiment.runs=0"], "experiment.runs"),
    (["runner.n_jobs=0"], "runner.n_jobs"),
    (["study=../elsewhere"], "study"),
    (["study=a/b"], "study"),
    (["cost.R=[1,2,3]"], "cost.R"),
    (["system.action_bounds=[[300,-300],[-100,100]]"], "system.action_bounds"),
    (["system.params.mass=0"], "system.params.mass"),
    (["system.params.weight=2"], "system.params"),
    (["system=pendulum", "agent.initial_action=[0,0]"], "agent.initial_action"),
    (["system.module=no_such_module_here"], "system.module"),
    (["agent.tol=0"], "agent.tol"),
    (["agent.name=pid"], "agent.name"),
    (["horizon=abc"], "horizon"),
    (["experiment.runs=2.5"], "experiment.runs"),
    (["no_such_key=1"], "no_such_key"),
    (["+no_such_key=1"], "no_such_key"),
    (["agent=nope"], "agent/nope"),
    (["-m", "horizon=1,2,0"], "horizon"),
    (["-m", "agent=mpc,rql", "sampling_time=0.01,-1"], "sampling_time"),
    (["--config-dir", str(SWEEPS), "--config-name", "step", "experiment.t_final=-5"],
     "experiment.t_final"),
    (["-m", "--cfg", "job", "agent=mpc,sql"], "--multirun"),
]


@pytest.mark.parametrize("args,key", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_input_one_line_exit_2_no_files(tmp_path, args, key):
    res = tmp_path / "res"
    opts = [a for a in args if a.startswith("-") or a.startswith(str(SWEEPS))
            or a in ("step", "job")]
    overrides = [a for a in args if a not in opts]
    p = predrl(*opts, *overrides, f"results_dir={res}", cwd=tmp_path)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    assert lines[0].startswith(("invalid config: ", "invalid command line: "))
    assert key in lines[0]
    assert "Traceback" not in p.stderr and p.stdout == ""
    assert all_files(tmp_path) == []


def test_help_and_cfg_are_left_to_hydra(tmp_path):
    p = predrl("--cfg", "job", "horizon=7", f"results_dir={tmp_path / 'res'}", cwd=tmp_path)
    assert p.returncode == 0 and "horizon: 7" in p.stdout
    p = predrl("--help", cwd=tmp_path)
    # Hydra lists a group's options in name order: every conf/agent/*.yaml
    options = ", ".join(sorted(f.stem for f in (ROOT / "conf" / "agent").glob("*.yaml")))
    assert {"mpc", "rql", "sql", "rpv", "rql_diag", "rql_td"} <= set(options.split(", "))
    assert p.returncode == 0 and f"agent: {options}" in p.stdout
    assert all_files(tmp_path) == []


def test_slurm_launcher_config_composes(tmp_path):
    p = predrl("--config-dir", str(SWEEPS), "--config-name", "horizon", "--cfg", "hydra",
               "hydra/launcher=slurm", "hydra.launcher.partition=cpu", "runner.n_jobs=-1",
               cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "submitit_launcher.SlurmLauncher" in p.stdout
    assert "cpus_per_task: 2" in p.stdout and "partition: cpu" in p.stdout
    assert all_files(tmp_path) == []


# ----------------------------------------------------------------------------- QUICK study

def test_quick_sampling_study_two_agents(tmp_path):
    res = tmp_path / "res"
    p = predrl("--config-dir", str(SWEEPS), "--config-name", "sampling", "agent=mpc,rql",
               "experiment.runs=2", "experiment.t_final=1", "study=sampling-quick",
               f"results_dir={res}", cwd=tmp_path)
    assert p.returncode == 0, p.stderr[-3000:]
    study = res / "sampling-quick"
    deltas = ["0.001", "0.005", "0.01", "0.015", "0.02"]
    files = run_files(study)
    assert len(files) == 2 * 5 * 2
    hashes = {f.split("/")[5] for f in files}
    assert len(hashes) == 1  # one config apart from the swept keys
    config_folder = hashes.pop()
    assert files == sorted(f"runs/agent-{a}/sampling_time-{d}/step_multiplier-2/horizon-5/"
                           f"{config_folder}/run={j:02d}.parquet"
                           for a in ("mpc", "rql") for d in deltas for j in range(2))
    summaries = [ln for ln in p.stdout.splitlines() if "parked" in ln and "mean cost" in ln]
    assert len(summaries) == 10
    assert "10 experiments, 20 runs, 0 failed or missing" in p.stderr
    assert (study / "hydra").is_dir()

    # the identity of each run as typed columns, for pandas and for pyarrow datasets
    df = pd.read_parquet(study / "runs")
    assert list(df.columns) == list(storage.FILE_COLUMNS)
    assert set(df["agent"]) == {"mpc", "rql"}
    assert sorted(set(df["sampling_time"])) == [float(d) for d in deltas]
    assert len(df[df.sampling_time == 0.01]) == len(df) // 5 > 0
    assert sorted(set(df["run"])) == [0, 1] and set(df["horizon"]) == {5}
    ds = pads.dataset(str(study / "runs"), format="parquet", partitioning="hive")
    assert ds.schema.names == list(storage.FILE_COLUMNS)
    assert ds.count_rows() == len(df)
    assert str(ds.schema.field("sampling_time").type) == "double"

    for rel in files:
        schema = pq.read_schema(study / rel)
        assert schema.names == list(storage.FILE_COLUMNS)
        assert all(str(f.type) == "double" for f in list(schema)[6:])
        meta = json.loads(schema.metadata[b"predrl"])
        part = storage.partition_values(study / rel)
        assert (meta["agent"], meta["sampling_time"], meta["run"]) == (
            part["agent"], part["sampling_time"], part["run"])
        assert meta["config_hash"] == part["config"]
        assert meta["status"] in ("ok", "diverged") and meta["error"] is None
        assert meta["steps"] == round(1 / meta["sampling_time"])
        assert meta["config"]["experiment"]["runs"] == 2
        assert meta["config"]["study"] == "sampling-quick"
        assert meta["config"]["horizon"] == 5 and meta["config"]["step_multiplier"] == 2
        assert set(meta["solver"]) >= set(storage.SOLVER_KEYS)
        df_run, _ = storage.read_run(study / rel)
        assert len(df_run) >= 10 and df_run["t"].is_monotonic_increasing


# ----------------------------------------------------------------------------- interrupt

SWEEP = ["-m", "agent=rql,sql", "sampling_time=0.005,0.01", "experiment.runs=4",
         "experiment.t_final=4", "study=intr", "runner.progress=false"]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    d = tmp_path_factory.mktemp("reference")
    p = predrl(*SWEEP, f"results_dir={d}", cwd=d)
    assert p.returncode == 0, p.stderr[-3000:]
    return d / "intr"


@pytest.mark.parametrize("sig,group", [(signal.SIGTERM, False), (signal.SIGINT, True)],
                         ids=["SIGTERM-to-main", "SIGINT-to-group"])
def test_interrupt_and_resume(tmp_path, reference, sig, group):
    study = tmp_path / "intr"
    proc = subprocess.Popen([sys.executable, "-m", "predrl", *SWEEP, f"results_dir={tmp_path}"],
                            cwd=tmp_path, text=True, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, start_new_session=True,
                            env=checkout_env())
    deadline = time.monotonic() + 120
    while len(storage.list_runs(study)) < 2 and proc.poll() is None:
        assert time.monotonic() < deadline
        time.sleep(0.01)
    if group:
        os.killpg(proc.pid, sig)  # what Ctrl-C does: main process and workers
    else:
        proc.send_signal(sig)  # e.g. a scheduler stopping the job
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + sig, err[-3000:]
    assert "interrupted" in err and "Traceback" not in err

    hidden = [p for p in (study / "runs").rglob(".*")]
    assert hidden == []
    done = stats(study)
    assert 2 <= len(done) < len(run_files(reference))
    for rel in done:
        storage.read_run(study / rel)  # complete and valid

    p = predrl(*SWEEP, f"results_dir={tmp_path}", cwd=tmp_path)
    assert p.returncode == 0, p.stderr[-3000:]
    assert_same_results(study, reference)
    after = stats(study)
    assert {k: after[k] for k in done} == done  # finished runs were not recomputed
    reused = sum(int(ln.split("reused ")[1].split(",")[0])
                 for ln in p.stdout.splitlines() if "reused " in ln)
    assert reused == len(done)


# ----------------------------------------------------------------------------- submitit

def test_submitit_local_launcher(tmp_path):
    args = ["-m", "hydra/launcher=submitit_local", "hydra.launcher.timeout_min=5",
            "hydra.launcher.cpus_per_task=1", "runner.n_jobs=1", "agent=mpc,sql",
            "experiment.runs=2", "experiment.t_final=1", "study=sub"]
    p = predrl(*args, f"results_dir={tmp_path / 'res'}", cwd=tmp_path)
    assert p.returncode == 0, p.stderr[-3000:]
    study = tmp_path / "res" / "sub"
    files = run_files(study)
    assert len(files) == 4 and {f.split("/")[1] for f in files} == {"agent-mpc", "agent-sql"}
    logs = list((study / "hydra").rglob(".submitit/*/*_log.out"))
    assert len(logs) == 2  # one submitit job per experiment
    assert all("parked" in log.read_text() for log in logs)
    assert "2 experiments, 4 runs, 0 failed or missing" in p.stderr
    # same numbers as the in-process launcher
    q = predrl(*[a for a in args if "launcher" not in a], f"results_dir={tmp_path / 'ref'}",
               cwd=tmp_path)
    assert q.returncode == 0, q.stderr[-3000:]
    assert_same_results(study, tmp_path / "ref" / "sub")


# ----------------------------------------------------------------------------- exit codes

def failing_episode(cfg, run):
    if run % 2 == 1:
        raise RuntimeError(f"run {run} broke")
    from predrl import run_episode

    return run_episode(cfg, run)


@contextlib.contextmanager
def kept_logging():
    """Hydra configures logging when it runs in-process (handlers on the streams of the
    moment); put every logger back afterwards."""
    loggers = [logging.getLogger()] + [lg for lg in logging.root.manager.loggerDict.values()
                                       if isinstance(lg, logging.Logger)]
    saved = [(lg, lg.handlers[:], lg.level, lg.propagate, lg.disabled) for lg in loggers]
    try:
        yield
    finally:
        for lg in logging.root.manager.loggerDict.values():
            if isinstance(lg, logging.Logger) and lg not in loggers:
                lg.handlers[:] = []
        for lg, handlers, level, propagate, disabled in saved:
            lg.handlers[:] = handlers
            lg.setLevel(level)
            lg.propagate, lg.disabled = propagate, disabled


@pytest.fixture
def keep_logging():
    with kept_logging():
        yield


def test_exit_code_counts_failed_runs(tmp_path, monkeypatch, capsys, keep_logging):
    """In-process (the failing episode is patched in; n_jobs=1 keeps the runs here)."""
    from predrl.experiment import cli as cli
    from predrl.experiment import runner
    monkeypatch.setattr(runner, "_episode", failing_episode)
    argv = ["-m", "agent=mpc,sql", "experiment.runs=3", "experiment.t_final=1",
            "runner.n_jobs=1", "runner.progress=false", f"results_dir={tmp_path}", "study=f"]
    assert cli.main(argv) == 10 + 2
    err = capsys.readouterr().err
    assert "2 experiments, 6 runs, 2 failed or missing" in err
    metas = [storage.read_meta(p) for p in storage.list_runs(tmp_path / "f")]
    assert [m["status"] for m in metas] == ["ok", "failed", "ok"] * 2
    assert all("RuntimeError: run 1 broke" in m["error"] for m in metas if m["error"])
    monkeypatch.setattr(runner, "_episode", runner.predrl.run_episode)
    assert cli.main(argv) == 0  # the rerun retries only the failed runs, which now pass


def test_paper_command_line_takes_overrides_after_the_studies(capsys):
    from predrl.studies import AGENT_STUDIES, PAPER_STUDIES, STUDIES, paper
    a = paper.parse_args(["--studies", "sensitivity", "runner.progress=false"])
    assert a.studies == ["sensitivity"] and a.overrides == ["runner.progress=false"]
    a = paper.parse_args(["runner.n_jobs=1", "--studies", "step", "horizon"])
    assert a.studies == ["step", "horizon"] and a.overrides == ["runner.n_jobs=1"]
    # by default the paper's three studies, and on ENDI the agent studies after them
    assert paper.parse_args([]).studies == [*PAPER_STUDIES, *AGENT_STUDIES]
    assert paper.parse_args(["--system", "kinematic"]).studies == list(PAPER_STUDIES)
    with pytest.raises(SystemExit) as e:
        paper.parse_args(["--studies", "step", "horizn"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "unknown study horizn" in err and ", ".join(STUDIES) in err
