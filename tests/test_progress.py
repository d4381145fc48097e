"""The overall progress bar counts control steps: runs × t_final / δ per experiment, summed over
a sweep, or over every study of `predrl.studies.paper` (handed to each study's process)."""

from __future__ import annotations

import io

from predrl.experiment import progress
from predrl.experiment.config import SWEEPS_DIR, load_config
from predrl.studies import paper


def test_a_sweep_counts_its_control_steps(monkeypatch):
    jobs = [load_config(["experiment.runs=3", "experiment.t_final=2", f"sampling_time={dt}"])
            for dt in ("0.01", "0.02")]
    assert [progress.steps(j) for j in jobs] == [3 * 200, 3 * 100]
    monkeypatch.delenv(progress.ENV, raising=False)
    monkeypatch.setattr("sys.stderr", io.StringIO())
    progress.start_sweep(jobs)
    bar = progress._current.bar
    assert (bar.total, bar.n) == (900, 0)
    progress.experiment_done(jobs[0])
    assert bar.n == 600
    progress.end_sweep()
    assert progress._current is None
    progress.start_sweep(jobs[:1])  # one experiment: its own bar is enough
    assert progress._current is None


def test_a_driver_hands_the_whole_job(monkeypatch):
    jobs = [load_config(["experiment.runs=2", "experiment.t_final=1"])]
    monkeypatch.setenv(progress.ENV, "5000 20000")
    monkeypatch.setattr("sys.stderr", io.StringIO())
    progress.start_sweep(jobs)
    bar = progress._current.bar
    assert (bar.n, bar.total) == (5000, 20000)
    progress.end_sweep()


def test_paper_counts_each_study(tmp_path):
    # sweeps/step.yaml: 3 agents × s ∈ {2, ..., 6} × 30 runs × 600 s / 0.01 s
    argv = ["--config-dir", str(SWEEPS_DIR), "--config-name", "step",
            f"results_dir={tmp_path}"]
    assert paper._study_steps({"step": argv}) == {"step": 3 * 5 * 30 * 60_000}
