"""Overall progress of a long job: one tqdm bar over the control steps of every experiment the
job will run, with the elapsed time and an estimate of the time left (tqdm's rate since the
bar started), above the per-experiment bar of the runner.

`python -m predrl` (a sweep) draws it when it runs more than one experiment; `predrl.studies.paper`
runs its studies as separate processes and hands each the job's totals through the environment
variable PREDRL_OVERALL ("done total"), so the bar of every study counts from what the studies
before it did towards the whole job; `predrl.studies.ablation` draws its own over its experiments.
Runs found stored are counted as done at once, which makes the first estimate optimistic.
"""

from __future__ import annotations

import os
import sys

ENV = "PREDRL_OVERALL"


def steps(cfg) -> int:
    """Control steps of one experiment: runs × t_final / δ."""
    return int(cfg.experiment.runs) * max(1, round(float(cfg.experiment.t_final)
                                                   / float(cfg.sampling_time)))


class Overall:
    """A bar over `total` control steps, `done` of them done before this process started."""

    def __init__(self, total: int, done: int = 0, desc: str = "overall", enabled: bool = True):
        from tqdm.auto import tqdm

        self.bar = tqdm(total=total, initial=done, desc=desc, unit="step", unit_scale=True,
                        disable=not enabled or total <= 0, file=sys.stderr, dynamic_ncols=True,
                        position=0, leave=True, smoothing=0,
                        bar_format="{desc}: {percentage:3.0f}% |{bar}| {n_fmt}/{total_fmt} "
                                   "steps [{elapsed} elapsed, {remaining} left]")

    def advance(self, n: int) -> None:
        self.bar.update(n)

    def close(self) -> None:
        self.bar.close()


_current: Overall | None = None


def start_sweep(jobs: list) -> None:
    """Before a sweep of `jobs` (composed configs) runs: the bar, when there is more than one
    job or a driver (PREDRL_OVERALL) asked for it."""
    global _current
    if not jobs:
        return
    own = sum(steps(j) for j in jobs)
    done, total = 0, own
    if os.environ.get(ENV):
        try:
            done, total = (int(x) for x in os.environ[ENV].split())
        except ValueError:
            done, total = 0, own
    elif len(jobs) < 2:
        return
    enabled = bool(jobs[0].runner.progress)
    _current = Overall(total, done, enabled=enabled)


def experiment_done(cfg) -> None:
    """After one experiment of the sweep (called by the runner's Hydra task)."""
    if _current is not None:
        _current.advance(steps(cfg))


def end_sweep() -> None:
    global _current
    if _current is not None:
        _current.close()
        _current = None
