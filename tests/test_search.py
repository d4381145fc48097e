"""Search instead of grid (sweeps/search.yaml, docs/search.md): Hydra's Optuna sweeper over δ,
s and N minimises the median total cost the task returns (runner.objective=median_cost), and a
trial at a (δ, s, N) already computed reuses the stored runs. Tiny budget: ENDI, MPC, 3 runs of
1 s (3, so that the median is not the mean of two), 3 then 4 trials, through the CLI (in
this process; bad input through a subprocess)."""

import contextlib
import io
import math
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

import predrl
from predrl.experiment.runner import ExperimentResult
from tests.test_cli import all_files, kept_logging, stats
from tests.test_cli import predrl as run_cli

SEARCH = ["--config-name", "search", "agent=mpc", "experiment.runs=3", "experiment.t_final=1",
          "runner.progress=false"]
SUMMARY = re.compile(r"agent=mpc sampling_time=(\S+) step_multiplier=(\S+) horizon=(\d+) "
                     r"config=\w+: .* computed (\d+), reused (\d+), linked (\d+)")


def search(res: Path, name: str, n_trials: int, cwd: Path) -> str:
    """One search into <res>/search, its Hydra folder <res>/search/hydra/<name>, by predrl's
    command line run in this process (`predrl.experiment.cli.main`, what `python -m predrl`
    runs; its exit code and stderr through a subprocess are checked below, on bad input);
    returns what it logged on stdout."""
    from predrl.experiment import cli

    out = io.StringIO()
    with kept_logging(), contextlib.redirect_stdout(out), contextlib.chdir(cwd):
        code = cli.main([*SEARCH, f"hydra.sweeper.n_trials={n_trials}", f"results_dir={res}",
                         f"hydra.sweep.dir={res / 'search' / 'hydra' / name}"])
    assert code == 0, out.getvalue()[-3000:]
    return out.getvalue()


def trials(sweep_dir: Path) -> list[tuple[float, float, int]]:
    """(δ, s, N) of each trial, in order, from the overrides Hydra stored per job."""
    out = []
    for job in sorted((d for d in sweep_dir.iterdir() if d.name.isdigit()), key=lambda d:
                      int(d.name)):
        ov = dict(o.split("=", 1) for o in yaml.safe_load(
            (job / ".hydra" / "overrides.yaml").read_text()))
        out.append((float(ov["sampling_time"]), float(ov["step_multiplier"]),
                    int(ov["horizon"])))
    return out


def median_from_files(study: Path, delta: float, s: float, n: int) -> float:
    """The median total cost of one trial's runs, read back from its run files: a run that did
    not end ok counts as +inf (numpy's median, independent of the runner's)."""
    runs = predrl.read_runs(study, agent="mpc", sampling_time=delta, step_multiplier=s,
                            horizon=n)
    assert sorted(runs["run"]) == [0, 1, 2]
    costs = np.where(runs["status"] == "ok", runs["total_cost"], np.inf)
    return float(np.median(costs))


@pytest.fixture(scope="module")
def searches(tmp_path_factory):
    """A search of 3 trials, then the same search with 4 trials over the same study folder."""
    cwd = tmp_path_factory.mktemp("search")
    res = cwd / "res"
    first = search(res, "first", 3, cwd)
    before = stats(res / "search")
    second = search(res, "second", 4, cwd)
    return res, first, before, second


def test_best_value_is_the_median_cost_of_the_best_trial(searches):
    res, first, _, _ = searches
    study, sweep = res / "search", res / "search" / "hydra" / "first"
    best = yaml.safe_load((sweep / "optimization_results.yaml").read_text())
    tried = trials(sweep)
    assert len(tried) == 3
    medians = [median_from_files(study, *t) for t in tried]
    assert all(math.isfinite(m) and m > 0 for m in medians)
    means = [predrl.read_runs(study, sampling_time=d, step_multiplier=s, horizon=n)
             ["total_cost"].mean() for d, s, n in tried]
    assert all(not math.isclose(a, b) for a, b in zip(medians, means, strict=True))  # told apart
    p = best["best_params"]
    key = (float(p["sampling_time"]), float(p["step_multiplier"]), int(p["horizon"]))
    assert key in tried
    assert best["best_value"] == median_from_files(study, *key)
    assert best["best_value"] == min(medians)
    # the space of sweeps/search.yaml: δ one of the paper's values, s in 1..6, N in 1..10
    for delta, s, n in tried:
        assert delta in (0.001, 0.005, 0.01, 0.015, 0.02) and 1 <= s <= 6 and 1 <= n <= 10
    # every trial's runs were computed by this search, none reused
    lines = SUMMARY.findall(first)
    assert len(lines) == 3 and sum(int(c) for *_, c, _, _ in lines) == 9


def test_a_repeated_search_recomputes_nothing_it_has(searches):
    res, _, before, second = searches
    study = res / "search"
    first_trials = trials(study / "hydra" / "first")
    second_trials = trials(study / "hydra" / "second")
    assert len(second_trials) == 4
    assert second_trials[:3] == first_trials  # the fixed seed proposes the same trials
    # the runs of the first search are the same files, untouched (inode and mtime)
    after = stats(study)
    assert {k: after[k] for k in before} == before
    lines = SUMMARY.findall(second)
    assert len(lines) == 4
    for delta, s, n, computed, reused, linked in lines[:3]:
        assert (computed, reused, linked) == ("0", "3", "0"), (delta, s, n)
    new = second_trials[3] not in first_trials
    assert len(after) == len(before) + 3 * new
    best = yaml.safe_load((study / "hydra" / "second" / "optimization_results.yaml")
                          .read_text())
    assert best["best_value"] == min(median_from_files(study, *t) for t in second_trials)


BAD = [
    (["runner.objective=mean"], "runner.objective"),
    (["runner.objective=failed"], "runner.objective=median_cost"),
    (["horizon=int(interval(0,10))"], "horizon=0"),
    (["sampling_time=choice(0.01,2)"], "sampling_time=2"),
]


@pytest.mark.parametrize("args,key", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_search_one_line_exit_2_no_files(tmp_path, args, key):
    p = run_cli(*SEARCH, "experiment.t_final=1", *args, f"results_dir={tmp_path / 'res'}",
                cwd=tmp_path)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("invalid config: ") and key in lines[0], \
        p.stderr
    assert p.stdout == "" and all_files(tmp_path) == []


def result(*runs):
    return ExperimentResult(directory=Path("."), config_hash="0" * 10, runs=[
        {"run": j, "status": st, "total_cost": c} for j, (st, c) in enumerate(runs)])


def test_median_cost_counts_a_run_not_ended_ok_as_infinite():
    assert result(("ok", 3.0), ("ok", 1.0), ("ok", 2.0)).median_cost == 2.0
    assert result(("ok", 4.0), ("ok", 1.0), ("ok", 2.0), ("failed", None)).median_cost == 3.0
    assert result(("ok", 1.0), ("diverged", 0.5), ("ok", 3.0)).median_cost == 3.0
    assert result(("ok", 1.0), ("diverged", 0.5)).median_cost == math.inf
    assert result(("failed", None)).median_cost == math.inf
    assert result().median_cost == math.inf
