"""The run-file contract `predrl.store.runformat`: its one home, its checks, legacy names."""

import json
import math
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from analysis.load import load_study, read_summary_table
from predrl.store import runformat as F
from predrl.store import storage

try:
    from test_analysis_synth import summary_dict, write_run
except ImportError:
    from tests.test_analysis_synth import summary_dict, write_run

ROOT = Path(__file__).resolve().parent.parent


def test_trajectory_columns_follow_the_state_and_action_names():
    assert F.TRAJECTORY_COLUMNS == ("t", "x", "y", "alpha", "v", "omega", "F", "M",
                                    "stage_cost", "cost")
    assert F.trajectory_columns(("theta", "omega"), ("u",)) == (
        "t", "theta", "omega", "u", "stage_cost", "cost")
    assert F.file_columns(("q",), ("u",)) == (
        "agent", "sampling_time", "step_multiplier", "horizon", "config", "run",
        "t", "q", "u", "stage_cost", "cost")
    # another system's file passes the column check with its own names only
    fields = [(c, F.ID_FIELDS[c][0]) for c in F.ID_COLUMNS] + [
        (c, "double") for c in F.trajectory_columns(("q",), ("u",))]
    assert F.check_columns(fields, ("q",), ("u",)) is True
    with pytest.raises(F.FormatError, match="columns"):
        F.check_columns(fields)


def test_layout_round_trip():
    values = {"agent": "sql", "sampling_time": 0.005, "step_multiplier": 3.0, "horizon": 7,
              "config": "abc"}
    parts = F.experiment_parts(values)
    assert parts == ["agent-sql", "sampling_time-0.005", "step_multiplier-3", "horizon-7",
                     "config-abc"]
    path = Path("res", "st", F.RUNS_DIR, *parts, F.run_filename(12))
    assert F.path_values(path) == {**values, "run": 12}
    hive = Path("st", F.RUNS_DIR, *F.experiment_parts(values, "="), "run=03.parquet")
    assert F.path_values(hive)["run"] == 3 and F.path_values(hive)["agent"] == "sql"
    assert F.run_index("run=7.parquet") == 7 and F.run_index(".run=07.parquet.1.tmp") is None
    with pytest.raises(F.FormatError, match="not inside the results layout"):
        F.path_values(Path("st", "runs", "agent-sql", "run=00.parquet"))


@pytest.mark.parametrize("key, value, words", [
    ("horizon", 5.0, "horizon=5.0 is not an integer"),
    ("parked", "yes", "parked='yes' is not true/false or null"),
    ("sampling_time", True, "sampling_time=True is not"),
    ("config", [], "config=[] is not an object"),
    ("status", "done", "unknown status 'done'"),
    ("schema_version", 2, "unknown schema_version 2"),
])
def test_metadata_types_are_checked(key, value, words):
    meta = summary_dict("mpc", 0.01, 2, 5, 0, 1.0)
    F.check_meta(meta)
    meta[key] = value
    with pytest.raises(F.FormatError, match=words.replace("[", r"\[").replace("]", r"\]")):
        F.check_meta(meta)


def test_legacy_start_angle_name_in_a_run_file(tmp_path):
    """A run file written before the rename (`theta0`) reads with `start_angle`, in predrl's
    reader and in the analysis."""
    meta = summary_dict("mpc", 0.01, 2, 5, 0, 1.0)
    meta["theta0"] = meta.pop("start_angle")
    p = write_run(tmp_path / "st", meta, rows=4)
    assert "theta0" in json.loads(pq.read_schema(p).metadata[b"predrl"])
    read = storage.read_meta(p)
    assert read["start_angle"] == meta["theta0"] and "theta0" not in read
    runs = load_study(tmp_path / "st").runs
    assert runs.start_angle.tolist() == [meta["theta0"]]


def test_committed_runs_parquet_with_the_legacy_column_reads():
    path = ROOT / "results" / "paper" / "horizon" / "runs.parquet"
    raw = pq.read_table(path)
    assert "theta0" in raw.column_names and "start_angle" not in raw.column_names
    runs, configs = read_summary_table(path)
    assert "theta0" not in runs.columns
    want = dict(zip(zip(raw["agent"].to_pylist(), raw["horizon"].to_pylist(),
                        raw["run"].to_pylist(), strict=True),
                    raw["theta0"].to_pylist(), strict=True))
    got = dict(zip(zip(runs.agent, runs.horizon, runs.run, strict=True), runs.start_angle,
                   strict=True))
    assert got == want and all(0 <= v < 2 * math.pi for v in got.values())
    # the configs in the file's metadata survive the rename
    assert set(configs) == set(raw["config_hash"].to_pylist())


def test_the_analysis_loads_neither_the_engine_nor_hydra():
    code = ("import sys, analysis.load, analysis.design, predrl.store.runformat, "
            "predrl.studies.baseline; "
            "print(sorted(m for m in ('numba', 'hydra', 'predrl.engine', 'predrl.store.storage', "
            "'predrl.experiment.config') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, text=True,
                         capture_output=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_the_baseline_has_one_home():
    from predrl.experiment.config import Config, load_config
    from predrl.studies import baseline

    c = Config()
    assert {k: getattr(c, k) for k in baseline.HP_KEYS} == baseline.BASELINE
    cfg = load_config([])
    assert {k: cfg[k] for k in baseline.HP_KEYS} == {"sampling_time": 0.01,
                                                      "step_multiplier": 2.0, "horizon": 5}
    with pytest.raises(Exception, match="allowed: mpc, rql, sql"):
        load_config(["agent.name=xyz"])
