"""Loading run summaries from Parquet metadata, and the bad-input cases of the CLI."""

from __future__ import annotations

import json
import math

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from analysis.__main__ import main
from analysis.load import AnalysisError, load_study

try:
    from test_analysis_synth import make_study, run_path, summary_dict, write_run
except ImportError:  # tests/ collected as a package
    from tests.test_analysis_synth import make_study, run_path, summary_dict, write_run


def _small(tmp_path, name="st", runs=3):
    return make_study(tmp_path, name, {"horizon": [3, 5]}, runs,
                      lambda a, dt, s, n, j: 100.0 * n + j, agents=("mpc", "sql"), rows=4)


def test_one_tidy_row_per_run_from_metadata(tmp_path):
    st = tmp_path / "st"
    metas = [summary_dict("mpc", 0.005, 3, 4, 0, 12.5, parked=True, t_park=7.5),
             summary_dict("mpc", 0.005, 3, 4, 1, 99.0, parked=False, status="diverged"),
             summary_dict("rql", 0.005, 3, 4, 0, None, parked=False, status="failed")]
    for m in metas:
        write_run(st, m, rows=5)
    study = load_study(st)
    assert study.bad_files == []
    runs = study.runs
    assert len(runs) == 3
    r = runs.iloc[0]
    assert (r.agent, r.sampling_time, r.step_multiplier, r.horizon, r.run) == (
        "mpc", 0.005, 3.0, 4, 0)
    assert r.total_cost == 12.5 and r.parked and r.t_park == 7.5 and r.status == "ok"
    assert r.config_hash == "a380007a58"
    assert runs.iloc[1].status == "diverged" and math.isnan(runs.iloc[1].t_park)
    failed = runs.iloc[2]
    assert failed.status == "failed" and math.isnan(failed.total_cost)
    assert failed.error.startswith("RuntimeError")
    assert study.configs["a380007a58"]["system"]["name"] == "endi"


def test_failed_run_with_empty_trajectory_is_read(tmp_path):
    st = tmp_path / "st"
    p = write_run(st, summary_dict("sql", 0.01, 2, 5, 0, None, status="failed", parked=False))
    assert pq.ParquetFile(p).metadata.num_rows == 0
    assert load_study(st).runs.iloc[0].status == "failed"


def test_missing_study_folder(tmp_path, capsys):
    with pytest.raises(AnalysisError, match="does not exist"):
        load_study(tmp_path / "nope")
    assert main([str(tmp_path / "nope")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(tmp_path / "nope") in err[0]


def test_empty_study_folder_and_empty_runs_folder(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    assert main([str(tmp_path / "empty")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no runs/ folder" in err[0] and str(tmp_path / "empty") in err[0]
    (tmp_path / "empty" / "runs" / "agent=mpc").mkdir(parents=True)
    assert main([str(tmp_path / "empty")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no run files" in err[0]
    assert not (tmp_path / "empty" / "REPORT.md").exists()


def test_corrupt_file_is_named_counted_and_listed(tmp_path, capsys):
    st = _small(tmp_path)
    bad = run_path(st, "mpc", 0.01, 2, 5, 7)
    bad.write_bytes(b"PAR1 this is not parquet")
    study = load_study(st)
    assert len(study.runs) == 12
    assert [b.path for b in study.bad_files] == [bad]
    assert "not a readable Parquet file" in study.bad_files[0].reason

    assert main([str(st), "--no-trajectories"]) == 0  # readable runs remain: report, exit 0
    cap = capsys.readouterr()
    lines = [x for x in cap.err.splitlines() if x.strip()]
    assert len(lines) == 1 and str(bad) in lines[0]
    report = (st / "REPORT.md").read_text()
    assert "unreadable files: 1" in report
    assert bad.relative_to(st).as_posix() in report
    assert json.loads((st / "claims.json").read_text())["unreadable_files"] == [str(bad)]
    assert main([str(st), "--no-trajectories", "--strict"]) == 1


def test_unknown_schema_version(tmp_path, capsys):
    st = tmp_path / "st"
    p = write_run(st, summary_dict("mpc", 0.01, 2, 5, 0, 1.0, schema_version=99), rows=3)
    study = load_study(st)
    assert study.runs.empty
    assert "unknown schema_version 99" in study.bad_files[0].reason
    assert main([str(st)]) == 2  # no readable run remains
    err = capsys.readouterr().err
    assert str(p) in err and "schema_version 99" in err and "no readable run" in err


def _write_raw(path, metadata):
    path.parent.mkdir(parents=True, exist_ok=True)
    t = pa.table({"t": pa.array([0.0])})
    pq.write_table(t.replace_schema_metadata(metadata), path)


def test_missing_or_malformed_metadata(tmp_path):
    st = tmp_path / "st"
    p1 = run_path(st, "mpc", 0.01, 2, 5, 0)
    _write_raw(p1, {b"other": b"x"})
    p2 = run_path(st, "mpc", 0.01, 2, 5, 1)
    _write_raw(p2, {b"predrl": b"{not json"})
    p3 = run_path(st, "mpc", 0.01, 2, 5, 2)
    _write_raw(p3, {b"predrl": json.dumps({"schema_version": 1, "agent": "mpc"}).encode()})
    reasons = {b.path: b.reason for b in load_study(st).bad_files}
    assert "no 'predrl' metadata" in reasons[p1]
    assert "not JSON" in reasons[p2]
    assert "lacks" in reasons[p3] and "horizon" in reasons[p3]


def test_path_and_metadata_must_agree(tmp_path):
    st = tmp_path / "st"
    meta = summary_dict("mpc", 0.01, 2, 5, 0, 1.0)
    wrong = run_path(st, "mpc", 0.01, 2, 6, 0)  # horizon=6 in the path, 5 inside
    write_run(st, meta, rows=3, path=wrong)
    wrong_run = run_path(st, "mpc", 0.01, 2, 5, 4)
    write_run(st, meta, rows=3, path=wrong_run)
    reasons = sorted(b.reason for b in load_study(st).bad_files)
    assert any("horizon=6" in r for r in reasons)
    assert any("run 4" in r for r in reasons)


def test_hidden_temporary_files_are_not_run_files(tmp_path):
    st = _small(tmp_path)
    tmp = run_path(st, "mpc", 0.01, 2, 5, 0).parent / ".run=00.parquet.tmp.parquet"
    tmp.write_bytes(b"partial")
    study = load_study(st)
    assert study.bad_files == [] and len(study.runs) == 12
