"""Storage: file layout, schema, metadata, atomic writes, validation on read-back."""

import json
import math

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.dataset as pads
import pyarrow.parquet as pq
import pytest

import predrl
from predrl.experiment.config import config_hash, load_config
from predrl.experiment.runner import build_meta
from predrl.store import storage


@pytest.fixture
def cfg(tmp_path):
    return load_config([f"results_dir={tmp_path}", "study=unit", "agent=rql",
                        "sampling_time=0.005", "step_multiplier=3", "horizon=4"])


def trajectory(n=4, offset=0.0):
    return pd.DataFrame({c: np.arange(n, dtype=float) + i + offset
                         for i, c in enumerate(storage.COLUMNS)})


def info(run=0, **kw):
    d = {"start_angle": 0.5, "total_cost": 12.5, "parked": True, "t_park": 3.0,
         "parked_at_end": True, "status": "ok", "steps": 400, "t_end": 2.0,
         "solver": {"iterations_mean": 3.5, "iterations_max": 9, "not_converged": 1,
                    "failed": 0, "solves": 400},
         "critic": {"updates": 399, "failed": 0}}
    d.update(kw)
    return d


def meta_for(cfg, run=0, **kw):
    status = kw.pop("status", "ok")
    return build_meta(cfg, run, info(run, status=status, **kw), status=status, error=None,
                      wall_time_s=0.25, cfg_hash=config_hash(cfg))


def test_path_layout_and_run_names(cfg, tmp_path):
    p = storage.run_path(tmp_path, cfg, 7)
    rel = p.relative_to(tmp_path).as_posix()
    assert rel == (f"unit/runs/agent-rql/sampling_time-0.005/step_multiplier-3/horizon-4/"
                   f"config-{config_hash(cfg)}/run=07.parquet")
    assert storage.run_filename(0) == "run=00.parquet"
    assert storage.run_filename(123) == "run=123.parquet"
    assert storage.run_index(p) == 7
    assert storage.partition_values(p) == {
        "agent": "rql", "sampling_time": 0.005, "step_multiplier": 3.0, "horizon": 4,
        "config": config_hash(cfg), "run": 7}
    legacy = storage.legacy_experiment_dir(tmp_path, cfg) / "run=07.parquet"
    assert legacy.relative_to(tmp_path).as_posix() == (
        f"unit/runs/agent=rql/sampling_time=0.005/step_multiplier=3/horizon=4/"
        f"config={config_hash(cfg)}/run=07.parquet")
    assert storage.partition_values(legacy) == storage.partition_values(p)


def test_roundtrip_columns_and_metadata(cfg, tmp_path):
    p = storage.run_path(tmp_path, cfg, 3)
    storage.write_run(p, trajectory(), meta_for(cfg, 3))
    schema = pq.read_schema(p)
    assert schema.names == ["agent", "sampling_time", "step_multiplier", "horizon", "config",
                            "run", *storage.COLUMNS]
    assert [str(f.type) for f in list(schema)[:6]] == ["string", "double", "double", "int64",
                                                 "string", "int64"]
    assert all(str(f.type) == "double" for f in list(schema)[6:])
    ident = pq.read_table(p).select(list(storage.ID_COLUMNS)).to_pylist()
    assert ident == [{"agent": "rql", "sampling_time": 0.005, "step_multiplier": 3.0,
                      "horizon": 4, "config": config_hash(cfg), "run": 3}] * len(trajectory())
    raw = json.loads(schema.metadata[b"predrl"])
    assert set(raw) == set(storage.META_KEYS) | set(storage.OPTIONAL_META_KEYS)
    assert raw["schema_version"] == 1 and raw["predrl_version"] == predrl.__version__
    assert raw["engine"] == storage.engine_fingerprint()
    assert (raw["agent"], raw["sampling_time"], raw["step_multiplier"], raw["horizon"],
            raw["run"]) == ("rql", 0.005, 3.0, 4, 3)
    assert raw["config"]["agent"]["name"] == "rql" and raw["config"]["study"] == "unit"
    df, meta = storage.read_run(p)
    pd.testing.assert_frame_equal(df, trajectory())
    assert meta == raw
    assert [p] == storage.list_runs(tmp_path / "unit")


def test_non_finite_numbers_are_stored_as_null(cfg, tmp_path):
    p = storage.run_path(tmp_path, cfg, 0)
    storage.write_run(p, trajectory(), meta_for(cfg, 0, status="diverged",
                                                 total_cost=math.inf, start_angle=np.float64(1.0)))
    text = pq.read_schema(p).metadata[b"predrl"].decode()
    assert "Infinity" not in text and "NaN" not in text
    meta = storage.read_meta(p)
    assert meta["total_cost"] is None and meta["start_angle"] == 1.0
    assert meta["status"] == "diverged"


def test_interrupted_write_leaves_no_file(cfg, tmp_path, monkeypatch):
    p = storage.run_path(tmp_path, cfg, 1)

    def write_half_then_interrupt(table, where, **kw):
        with open(where, "wb") as f:
            f.write(b"PAR1 partial")
        raise KeyboardInterrupt

    monkeypatch.setattr(storage.pq, "write_table", write_half_then_interrupt)
    with pytest.raises(KeyboardInterrupt):
        storage.write_run(p, trajectory(), meta_for(cfg, 1))
    assert list(p.parent.iterdir()) == []


def test_existing_file_is_replaced_atomically(cfg, tmp_path):
    p = storage.run_path(tmp_path, cfg, 2)
    storage.write_run(p, trajectory(), meta_for(cfg, 2))
    storage.write_run(p, trajectory(offset=10.0), meta_for(cfg, 2))
    df, _ = storage.read_run(p)
    assert df["t"].iloc[0] == 10.0
    assert [q.name for q in p.parent.iterdir()] == ["run=02.parquet"]


def test_read_run_rejects_bad_files(cfg, tmp_path):
    d = storage.experiment_dir(tmp_path, cfg)
    good = d / "run=00.parquet"
    storage.write_run(good, trajectory(), meta_for(cfg, 0))
    data = good.read_bytes()

    truncated = d / "run=01.parquet"
    truncated.write_bytes(data[: len(data) // 2])
    no_meta = d / "run=02.parquet"
    pq.write_table(pq.read_table(good).replace_schema_metadata(None), no_meta)
    wrong_cols = d / "run=03.parquet"
    t = pq.read_table(good).drop_columns(["cost"])
    pq.write_table(t, wrong_cols)
    old_schema = d / "run=04.parquet"
    m = meta_for(cfg, 4)
    m["schema_version"] = 0
    t = pq.read_table(good)
    pq.write_table(t.replace_schema_metadata({b"predrl": json.dumps(m).encode()}), old_schema)
    wrong_id = d / "run=05.parquet"
    t = pq.read_table(good)
    t = t.set_column(5, "run", pa.array([5] * t.num_rows, pa.int64()))  # metadata says run 0
    pq.write_table(t, wrong_id)
    for bad, words in [(truncated, "unreadable"), (no_meta, "no 'predrl' metadata"),
                       (wrong_cols, "columns"), (old_schema, "schema_version"),
                       (wrong_id, "column run disagrees")]:
        with pytest.raises(storage.StorageError, match=words):
            storage.read_run(bad)
    assert storage.read_run(good)[1]["run"] == 0


def consistent_trajectory(cfg, steps=400, total=12.5):
    """What the closed loop logs for `steps` steps of δ = 0.005 s every log.interval = 0.1 s
    (every 20 steps, and the last step): rows at steps 0, 20, ..., 380 and 399."""
    ks = list(range(0, steps, 20)) + [steps - 1]
    df = trajectory(len(ks))
    df["t"] = [k * cfg.sampling_time for k in ks]
    df["cost"] = np.linspace(0.0, total, len(ks))
    return df


def test_reusable_decisions(cfg, tmp_path):
    d = storage.experiment_dir(tmp_path, cfg)
    h = config_hash(cfg)
    v = predrl.__version__
    storage.write_run(d / "run=00.parquet", consistent_trajectory(cfg), meta_for(cfg, 0))
    failed = build_meta(cfg, 1, None, status="failed", error="RuntimeError: x",
                        wall_time_s=0.1, cfg_hash=h)
    storage.write_run(d / "run=01.parquet", storage.empty_trajectory(), failed)
    meta, why = storage.reusable(d / "run=00.parquet", config_hash=h, run=0, version=v)
    assert meta is not None and why == ""
    assert storage.reusable(d / "run=00.parquet", config_hash="0" * 10, run=0,
                            version=v)[1].startswith("stale: config_hash")
    assert storage.reusable(d / "run=00.parquet", config_hash=h, run=5,
                            version=v)[1].startswith("stale: run")
    assert storage.reusable(d / "run=00.parquet", config_hash=h, run=0,
                            version="0.0.0")[1].startswith("stale: predrl_version")
    assert storage.reusable(d / "run=01.parquet", config_hash=h, run=1,
                            version=v)[0] is None
    # a run stored by other engine code is stale; the current engine's is reusable
    e = storage.engine_fingerprint()
    assert storage.reusable(d / "run=00.parquet", config_hash=h, run=0, version=v,
                            engine=e)[1] == ""
    assert storage.reusable(d / "run=00.parquet", config_hash=h, run=0, version=v,
                            engine="0" * 12)[1].startswith("stale: engine")
    # a summary that disagrees with its own trajectory is stale
    storage.write_run(d / "run=02.parquet", consistent_trajectory(cfg, total=3.0),
                      meta_for(cfg, 2))
    assert storage.reusable(d / "run=02.parquet", config_hash=h, run=2, version=v)[1] == (
        "stale: the trajectory disagrees with the summary (total_cost 12.5 != last cost row "
        "3.0)")
    storage.write_run(d / "run=03.parquet", consistent_trajectory(cfg, steps=401),
                      meta_for(cfg, 3))
    assert "22 rows, 21 expected for 400 steps logged every 20" in storage.reusable(
        d / "run=03.parquet", config_hash=h, run=3, version=v)[1]
    assert storage.reusable(d / "run=09.parquet", config_hash=h, run=9,
                            version=v) == (None, "missing")


# another value of each path key than the fixture's (agent=rql, δ=0.005, s=3, N=4)
OTHER_PATH_VALUE = {"agent": "sql", "sampling_time": 0.01, "step_multiplier": 2.0,
                    "horizon": 5, "config": "0123456789"}


@pytest.mark.parametrize("key", storage.F.PATH_KEYS)
def test_a_file_moved_under_another_path_value_is_not_reused(cfg, tmp_path, key):
    """The path check is the only guard for the keys left out of the config hash: a file moved
    (or copied) into the folder of another agent, δ, s, N or config is stale, whichever key it
    is; the same bytes under their own path are reusable."""
    assert set(OTHER_PATH_VALUE) == set(storage.F.PATH_KEYS)
    h, v = config_hash(cfg), predrl.__version__
    own = storage.run_path(tmp_path, cfg, 0)
    storage.write_run(own, consistent_trajectory(cfg), meta_for(cfg, 0))
    values = {**storage.partition_values(own), key: OTHER_PATH_VALUE[key]}
    moved = (storage.study_dir(tmp_path, cfg.study) / storage.RUNS_DIR).joinpath(
        *storage.F.experiment_parts(values), "run=00.parquet")
    assert moved != own and storage.partition_values(moved)[key] == OTHER_PATH_VALUE[key]
    moved.parent.mkdir(parents=True)
    moved.write_bytes(own.read_bytes())
    want = values["config"]  # what a sweep of the moved-to folder's config would ask for
    assert storage.reusable(own, config_hash=h, run=0, version=v)[1] == ""
    meta, why = storage.reusable(moved, config_hash=want, run=0, version=v)
    assert meta is None
    assert why.startswith(f"stale: {'config_hash' if key == 'config' else key} "), why


def test_failed_run_file_has_empty_trajectory_and_null_numbers(cfg, tmp_path):
    p = storage.run_path(tmp_path, cfg, 5)
    m = build_meta(cfg, 5, None, status="failed", error="ValueError: bad", wall_time_s=0.1,
                   cfg_hash=config_hash(cfg))
    storage.write_run(p, storage.empty_trajectory(), m)
    df, meta = storage.read_run(p)
    assert len(df) == 0 and list(df.columns) == list(storage.COLUMNS)
    assert (df.dtypes == np.float64).all()
    assert meta["status"] == "failed" and meta["error"] == "ValueError: bad"
    for k in ("start_angle", "total_cost", "parked", "t_park", "parked_at_end", "steps", "t_end"):
        assert meta[k] is None, k
    assert set(meta["solver"]) == set(storage.SOLVER_KEYS)
    assert all(v is None for v in meta["solver"].values())


def test_temp_files_are_ignored_by_readers_and_cleaned(cfg, tmp_path):
    d = storage.experiment_dir(tmp_path, cfg)
    storage.write_run(d / "run=00.parquet", trajectory(), meta_for(cfg, 0))
    leftover = d / ".run=01.parquet.4242.deadbeef.tmp"
    leftover.write_bytes(b"PAR1 half a file")
    study = tmp_path / "unit"
    assert [p.name for p in storage.list_runs(study)] == ["run=00.parquet"]
    assert pads.dataset(str(study / "runs"), format="parquet",
                        partitioning="hive").to_table().num_rows == 4
    assert len(pd.read_parquet(study / "runs")) == 4
    other = d / "notes.txt"
    other.write_text("kept")
    assert storage.clean_temp_files(d) == [leftover]
    assert not leftover.exists() and other.exists()


def write_two_experiments(cfg, tmp_path):
    cfg2 = load_config([f"results_dir={tmp_path}", "study=unit", "agent=mpc", "horizon=2"])
    for c in (cfg, cfg2):
        for j in range(2):
            storage.write_run(storage.run_path(tmp_path, c, j), trajectory(3, offset=j),
                              meta_for(c, j))
    return tmp_path / "unit", cfg2


def test_plain_pandas_and_pyarrow_read_typed_columns(cfg, tmp_path):
    study, _ = write_two_experiments(cfg, tmp_path)
    df = pd.read_parquet(study / "runs")
    assert len(df) == 12
    assert str(df.sampling_time.dtype) == "float64" and str(df.horizon.dtype) == "int64"
    assert str(df.step_multiplier.dtype) == "float64" and str(df.run.dtype) == "int64"
    assert len(df[df.sampling_time == 0.01]) == 6 and len(df[df.sampling_time == 0.005]) == 6
    assert len(df[(df.agent == "mpc") & (df.run == 1)]) == 3
    t = pads.dataset(str(study / "runs"), format="parquet").to_table()
    assert t.num_rows == 12
    assert [str(t.schema.field(k).type) for k in ("sampling_time", "horizon", "run")] == [
        "double", "int64", "int64"]
    # the default hive discovery finds no partition in the folder names (no '=')
    hive = pads.dataset(str(study / "runs"), format="parquet", partitioning="hive")
    assert hive.schema.names == list(storage.FILE_COLUMNS)


def test_read_runs_and_trajectories_typed_and_filtered(cfg, tmp_path, capsys):
    study, cfg2 = write_two_experiments(cfg, tmp_path)
    bad = storage.run_path(tmp_path, cfg2, 5)
    bad.write_bytes(b"PAR1 not a parquet file")
    runs = predrl.read_runs(study)
    assert len(runs) == 4
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(bad) in err[0] and "unreadable" in err[0]
    assert str(runs.sampling_time.dtype) == "float64" and str(runs.horizon.dtype) == "int64"
    assert sorted(runs.agent) == ["mpc", "mpc", "rql", "rql"]
    assert runs.solver_solves.tolist() == [400.0] * 4 and runs.total_cost.tolist() == [12.5] * 4
    assert len(runs[runs.sampling_time == 0.005]) == 2
    assert predrl.read_runs(study, agent="mpc", run=[1]).run.tolist() == [1]
    traj = predrl.read_trajectories(study)
    assert len(traj) == 12
    assert list(traj.columns) == [*storage.ID_COLUMNS, *storage.COLUMNS]
    assert set(traj.groupby(["agent", "horizon", "run"]).size()) == {3}
    one = predrl.read_trajectories(study, ["t", "cost"], agent="mpc", horizon=2, run=1)
    assert one["t"].tolist() == [1.0, 2.0, 3.0] and list(one.columns)[-2:] == ["t", "cost"]
    assert str(one.sampling_time.dtype) == "float64"
    # the bad file again (unfiltered read); the filtered one does not open it
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    with pytest.raises(TypeError, match="unknown filter delta"):
        predrl.read_runs(study, delta=0.01)
    empty = predrl.read_trajectories(study, agent="sql")
    assert len(empty) == 0 and str(empty.horizon.dtype) == "int64"


def test_legacy_layout_is_read_and_converted(cfg, tmp_path):
    """A file of the earlier layout: hive folders, trajectory columns only."""
    old = storage.legacy_experiment_dir(tmp_path, cfg) / "run=00.parquet"
    old.parent.mkdir(parents=True)
    meta = meta_for(cfg, 0)
    table = pa.Table.from_pandas(trajectory(), preserve_index=False)
    pq.write_table(table.replace_schema_metadata({b"predrl": storage.dumps_meta(meta).encode()}),
                   old)
    df, m = storage.read_run(old)
    pd.testing.assert_frame_equal(df, trajectory())
    assert storage.list_runs(tmp_path / "unit") == [old]
    assert storage.migrate_legacy(tmp_path, cfg) == 1
    new = storage.run_path(tmp_path, cfg, 0)
    assert storage.list_runs(tmp_path / "unit") == [new]
    assert not (tmp_path / "unit" / "runs" / "agent=rql").exists()
    df2, m2 = storage.read_run(new)
    pd.testing.assert_frame_equal(df2, df)
    assert m2 == m
    assert pq.read_schema(new).names == list(storage.FILE_COLUMNS)
