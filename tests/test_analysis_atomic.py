"""The analysis writes a study's outputs as a set: a runs.parquet column of the wrong type is
one line and exit 2, a failure midway (a full disk) one line and exit 3, and either way the
previous outputs are byte for byte as they were, with no temporary folder left."""

from __future__ import annotations

import errno
import os

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from analysis import figures as F
from analysis import outputs
from analysis.__main__ import main

try:
    from test_analysis_synth import make_study, noisy
except ImportError:  # tests/ collected as a package
    from tests.test_analysis_synth import make_study, noisy

GRID = {"sampling_time": [0.005, 0.01]}
FAST = ["--no-trajectories", "--format", "png"]


def _cost(a, dt, s, n):
    return {"mpc": 100.0, "rql": 90.0, "sql": 80.0}[a] * (1 + dt)


def snapshot(study):
    """Every file of the study folder except the raw runs: {relative path: bytes}."""
    out = {}
    for p in sorted(study.rglob("*")):
        rel = p.relative_to(study)
        if p.is_file() and rel.parts[0] != "runs":
            out[rel.as_posix()] = p.read_bytes()
    return out


def more_runs(study):
    """A 4th run per experiment: an analysis now has other numbers to write."""
    make_study(study.parent, study.name, GRID, 4, noisy(_cost), rows=10)


def leftovers(study):
    return [p for p in study.iterdir() if p.name.startswith(outputs.PREFIX)]


@pytest.fixture
def analysed(tmp_path, capsys):
    st = make_study(tmp_path, "sampling", GRID, 3, noisy(_cost), rows=10)
    assert main([str(st), *FAST]) == 0
    capsys.readouterr()
    before = snapshot(st)
    assert {"summary.csv", "summary.md", "paired.csv", "runs.parquet", "claims.json",
            "REPORT.md", "figures/cost_vs_sampling_time.png"} <= set(before)
    return st, before


def test_a_column_of_the_wrong_type_is_one_line_exit_2_and_nothing_changes(analysed, capsys):
    st, _ = analysed
    for p in sorted((st / "runs").rglob("*.parquet")):  # analysed from runs.parquet alone
        p.unlink()
    table = pq.read_table(st / "runs.parquet")
    i = table.schema.get_field_index("total_cost")
    as_text = pa.array([f"{v:.6f}" for v in table.column(i).to_pylist()])
    table = table.set_column(i, "total_cost", as_text).replace_schema_metadata(
        table.schema.metadata)
    pq.write_table(table, st / "runs.parquet")
    before = snapshot(st)
    assert main([str(st), *FAST]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert str(st / "runs.parquet") in err[0]
    assert "column total_cost has type string, expected a number" in err[0]
    assert snapshot(st) == before
    assert not leftovers(st)


def test_a_full_disk_midway_leaves_the_previous_outputs_byte_identical(analysed, capsys,
                                                                       monkeypatch):
    st, before = analysed
    more_runs(st)
    seen = []

    def full_disk(*a, **k):
        stage = leftovers(st)
        seen.append(sorted(p.name for p in stage[0].iterdir()) if stage else [])
        where = (stage[0] if stage else st) / "figures" / "x.png"
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(where))

    monkeypatch.setattr(F, "paired_figure", full_disk)
    assert main([str(st), "--no-trajectories", "--format", "png,svg"]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0] == (f"error: {st}: No space left on device: figures/x.png (the previous "
                      f"outputs are left as they were)")
    # the failure came after the tables and the first figures had been written (to the stage)
    assert seen and {"summary.csv", "summary.md", "runs.parquet", "figures"} <= set(seen[0])
    assert snapshot(st) == before
    assert not leftovers(st)
    # without the failure the same analysis does change them
    monkeypatch.undo()
    assert main([str(st), "--no-trajectories", "--format", "png,svg"]) == 0
    after = snapshot(st)
    assert after["summary.csv"] != before["summary.csv"]
    assert "figures/cost_vs_sampling_time.svg" in after
    assert not leftovers(st)


def test_a_failed_move_puts_every_file_back(analysed, capsys, monkeypatch):
    """A failure while moving the outputs into place (the 5th rename) undoes the moves made."""
    st, before = analysed
    more_runs(st)
    rename, calls = os.rename, []

    def failing(src, dst):
        calls.append(dst)
        if len(calls) == 5:
            raise OSError(errno.EIO, os.strerror(errno.EIO), str(dst))
        rename(src, dst)

    monkeypatch.setattr(outputs.os, "rename", failing)
    assert main([str(st), *FAST]) == 3
    assert "Input/output error" in capsys.readouterr().err
    assert len(calls) > 5  # the undo renamed too
    assert snapshot(st) == before
    assert not leftovers(st)


def test_the_outputs_the_analysis_did_not_write_again_stay(analysed, capsys):
    """Files of an earlier analysis that this one does not write (another format) are kept;
    those it writes are replaced."""
    st, before = analysed
    assert main([str(st), "--no-trajectories", "--format", "svg"]) == 0
    after = snapshot(st)
    assert after["figures/cost_vs_sampling_time.png"] == before["figures/cost_vs_sampling_time.png"]
    assert "figures/cost_vs_sampling_time.svg" in after
    assert b"cost_vs_sampling_time.svg" in after["REPORT.md"]
    assert not leftovers(st)


def test_the_ablation_table_is_written_as_a_set_too(analysed, capsys, monkeypatch):
    from analysis.paper import ablation as AB

    st, _ = analysed
    assert AB.main([str(st)]) == 0
    before = snapshot(st)
    assert {"ablation.json", "ABLATION.md"} <= set(before)
    more_runs(st)
    seen = []

    def full_disk(*a, **k):  # after ablation.json was written (to the stage)
        stage = leftovers(st)
        seen.append([p.name for p in stage[0].iterdir()] if stage else [])
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(AB, "markdown", full_disk)
    assert AB.main([str(st)]) == 3
    assert capsys.readouterr().err.strip().endswith(
        "No space left on device (the previous outputs are left as they were)")
    assert seen == [["ablation.json"]]
    assert snapshot(st) == before
    assert not leftovers(st)
