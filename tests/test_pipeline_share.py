"""Runs shared between studies (runner.share_runs): a study takes a run that another study under
the same results_dir holds, if that file passes the reuse checks, instead of computing it.
Real closed loops, tiny (2 runs x 0.2 s of MPC)."""

import os

import pytest

from predrl.experiment.config import load_config
from predrl.experiment.lock import ExperimentLock
from predrl.experiment.runner import run_experiment, summary_line
from predrl.store import storage


def cfg_of(root, study, *extra):
    return load_config([f"results_dir={root}", f"study={study}", "agent=mpc",
                        "experiment.runs=2", "experiment.t_final=0.2", "runner.n_jobs=1",
                        "runner.progress=false", *extra])


def files(res):
    return [res.directory / storage.run_filename(j) for j in range(2)]


def test_second_study_links_the_first_studys_runs(tmp_path):
    a = run_experiment(cfg_of(tmp_path, "a"))
    assert (a.computed, a.reused, a.linked) == (2, 0, 0)
    cfg_b = cfg_of(tmp_path, "b")
    # the other study's lock is not taken: b proceeds while a's experiment is locked
    with ExperimentLock(a.directory):
        b = run_experiment(cfg_b)
    assert (b.computed, b.reused, b.linked, b.stale) == (0, 0, 2, 0)
    assert [r["linked"] for r in b.runs] == [True, True]
    assert "computed 0, reused 0, linked 2, stale 0," in summary_line(cfg_b, b)
    assert b.directory.parts[-6:] == a.directory.parts[-6:] and b.directory != a.directory
    for fa, fb in zip(files(a), files(b), strict=True):
        assert fb.read_bytes() == fa.read_bytes()
        assert os.path.samefile(fa, fb)  # a hard link on one file system
    assert [r["total_cost"] for r in b.runs] == [r["total_cost"] for r in a.runs]
    assert not [p for p in b.directory.iterdir() if p.name.endswith(".tmp")]
    # b's own files now: a rerun reuses them
    again = run_experiment(cfg_b)
    assert (again.computed, again.reused, again.linked) == (0, 2, 0)


def test_copy_where_the_file_system_refuses_a_hard_link(tmp_path, monkeypatch):
    a = run_experiment(cfg_of(tmp_path, "a"))

    def no_link(src, dst, *args, **kwargs):
        raise OSError(18, "Invalid cross-device link")

    monkeypatch.setattr(os, "link", no_link)
    b = run_experiment(cfg_of(tmp_path, "b"))
    assert (b.computed, b.linked) == (0, 2)
    for fa, fb in zip(files(a), files(b), strict=True):
        assert fb.read_bytes() == fa.read_bytes() and not os.path.samefile(fa, fb)


def test_stale_runs_of_another_study_are_not_taken(tmp_path):
    a = run_experiment(cfg_of(tmp_path, "a"))
    p0, p1 = files(a)
    df0, m0 = storage.read_run(p0)
    storage.write_run(p0, df0, {**m0, "engine": "0" * 16})  # other engine code
    df1, m1 = storage.read_run(p1)
    storage.write_run(p1, df1, {**m1, "total_cost": 1.0})  # summary != trajectory
    before = [p0.read_bytes(), p1.read_bytes()]
    b = run_experiment(cfg_of(tmp_path, "b"))
    assert (b.computed, b.reused, b.linked, b.stale) == (2, 0, 0, 0)
    assert [p0.read_bytes(), p1.read_bytes()] == before  # the other study is left alone
    for fb, true_total in zip(files(b), (m0["total_cost"], df1["cost"].iloc[-1]), strict=True):
        meta = storage.read_run(fb)[1]
        assert meta["engine"] == storage.engine_fingerprint()
        assert meta["total_cost"] == true_total


def test_a_file_replaced_after_its_check_is_checked_again(tmp_path, monkeypatch):
    """What is renamed into place is checked as such: here the file linked is not the one
    checked (as if the other study had replaced it in between) and is stale."""
    a = run_experiment(cfg_of(tmp_path, "a"))
    df, meta = storage.read_run(files(a)[0])
    bad = tmp_path / "elsewhere" / "run=00.parquet"
    storage.write_run(bad, df, {**meta, "total_cost": 1.0})
    real = storage.link_or_copy
    monkeypatch.setattr(storage, "link_or_copy", lambda src, tmp: real(bad, tmp))
    b = run_experiment(cfg_of(tmp_path, "b"))
    assert (b.computed, b.linked) == (2, 0)
    assert not [p for p in b.directory.iterdir() if p.name.endswith(".tmp")]


@pytest.mark.parametrize("switch", ["runner.share_runs=false", "runner.overwrite=true"])
def test_sharing_off_computes(tmp_path, switch):
    a = run_experiment(cfg_of(tmp_path, "a"))
    b = run_experiment(cfg_of(tmp_path, "b", switch))
    assert (b.computed, b.reused, b.linked) == (2, 0, 0)
    for fa, fb in zip(files(a), files(b), strict=True):
        assert not os.path.samefile(fa, fb)
        assert storage.read_run(fb)[1]["total_cost"] == storage.read_run(fa)[1]["total_cost"]
