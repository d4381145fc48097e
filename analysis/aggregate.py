"""Aggregate metrics over a study's cells with rliable (docs/aggregate-metrics.md): the
interquartile mean (IQM) with stratified bootstrap confidence intervals, the probability of
improvement of each agent over MPC, and performance profiles.

rliable works with scores (higher is better) arranged per agent as a runs × tasks matrix. Here a
task is a cell of the study (δ, s, N) and a run is the run index j (the same start state for
every agent: `predrl.episode.start_angle`). Costs are lower-is-better and span many decades, so
a run's score is its log cost normalised within its cell over the runs of every agent:

    score = (log10 c_worst − log10 c) / (log10 c_worst − log10 c_best)

with c_best, c_worst the lowest and highest cost in that cell; 1 is the best run of the cell, 0
the worst (every run 1 when all costs in the cell are equal). The score is per cell, so every
cell weighs the same, whatever its cost scale. Only runs with status ok or diverged and a
finite positive cost enter; a run index enters a cell only if every agent has it.

    python -m analysis results/paper/sampling --aggregate

writes <study>/aggregate.csv and <study>/figures/aggregate.png (and the other formats).
"""

from __future__ import annotations

import math
import sys
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from predrl.studies.baseline import AGENTS, HP_KEYS

BASE = "mpc"  # the agent the others are compared with
SEED = 0  # the bootstrap's random state
REPS = 2000  # bootstrap replications
TAUS = np.linspace(0.0, 1.0, 101)  # the performance profiles' score thresholds


def scores(runs: pd.DataFrame) -> tuple[dict[str, np.ndarray], list[tuple]]:
    """{agent: runs × cells score matrix} and the cells (δ, s, N) of its columns, from a run
    table (columns agent, the three hyper-parameters, run, status, total_cost)."""
    d = runs[runs["status"].isin(("ok", "diverged"))]
    d = d[np.isfinite(d["total_cost"]) & (d["total_cost"] > 0)]
    agents = [a for a in AGENTS if a in set(d["agent"])] + sorted(set(d["agent"]) - set(AGENTS))
    cells = sorted({tuple(k) for k in d[list(HP_KEYS)].itertuples(index=False)})
    cols = {a: [] for a in agents}
    used = []
    for cell in cells:
        g = d[(d[list(HP_KEYS)] == pd.Series(cell, index=list(HP_KEYS))).all(axis=1)]
        per = {a: g[g["agent"] == a].set_index("run")["total_cost"] for a in agents}
        common = sorted(set.intersection(*(set(s.index) for s in per.values())))
        if not common:
            continue
        logc = {a: np.log10(per[a].loc[common].to_numpy(float)) for a in agents}
        allc = np.concatenate(list(logc.values()))
        lo, hi = allc.min(), allc.max()
        for a in agents:
            cols[a].append((hi - logc[a]) / (hi - lo) if hi > lo else np.ones(len(common)))
        used.append(cell)
    if not used:
        return {}, []
    n = min(len(c) for c in cols[agents[0]])
    return {a: np.column_stack([c[:n] for c in cols[a]]) for a in agents}, used


class _seeded:
    """numpy's global random state seeded inside the block, restored after it: rliable's
    stratified bootstrap draws its run indices from np.random (not from its random_state)."""

    def __init__(self, seed: int):
        self.seed = seed

    def __enter__(self):
        self.saved = np.random.get_state()
        np.random.seed(self.seed)

    def __exit__(self, *exc):
        np.random.set_state(self.saved)


def aggregates(score_dict: dict[str, np.ndarray], reps: int = REPS, seed: int = SEED,
               base: str = BASE) -> pd.DataFrame:
    """Per agent: IQM with its 95 % stratified bootstrap interval, and (other agents) the
    probability of improvement over `base` with its interval (rliable; seeded)."""
    with _seeded(seed):
        return _aggregates(score_dict, reps, seed, base)


def _rliable():
    """rliable's library and metrics modules. Importing rliable imports absl.logging, whose
    handler keeps the sys.stderr of that moment and closes it when logging's handlers are
    closed (Hydra's logging set-up does that): where sys.stderr is redirected (a notebook,
    pytest's capture) the redirected stream was closed under its owner. The handler is pointed
    at the process's own stderr, which it never closes."""
    import absl.logging
    from rliable import library, metrics

    absl.logging.get_absl_handler().python_handler.stream = sys.__stderr__
    return library, metrics


def _aggregates(score_dict, reps, seed, base) -> pd.DataFrame:
    rly, metrics = _rliable()

    def iqm(x):
        return np.array([metrics.aggregate_iqm(x)])

    # arch (under rliable) warns that random_state will become a Generator: rliable's API
    warnings.filterwarnings("ignore", message="random_state is deprecated",
                            category=FutureWarning)
    point, ci = rly.get_interval_estimates(score_dict, iqm, reps=reps,
                                           random_state=np.random.RandomState(seed))
    rows = []
    for a, x in score_dict.items():
        row = {"agent": a, "runs": x.shape[0], "cells": x.shape[1], "iqm": float(point[a][0]),
               "iqm_lo": float(ci[a][0, 0]), "iqm_hi": float(ci[a][1, 0]),
               "p_improve_over": base if a != base and base in score_dict else "",
               "p_improve": math.nan, "p_improve_lo": math.nan, "p_improve_hi": math.nan}
        if row["p_improve_over"]:
            pairs = {a: [x, score_dict[base]]}
            pp, pci = rly.get_interval_estimates(
                pairs, metrics.probability_of_improvement, reps=reps,
                random_state=np.random.RandomState(seed))
            lo, hi = np.ravel(pci[a])
            row.update(p_improve=float(np.ravel(pp[a])[0]), p_improve_lo=float(lo),
                       p_improve_hi=float(hi))
        rows.append(row)
    return pd.DataFrame(rows)


def profiles(score_dict: dict[str, np.ndarray], reps: int = REPS, seed: int = SEED):
    """Performance profiles (share of runs over all cells with score > τ, τ in TAUS) with
    their 95 % stratified bootstrap bands (rliable; `write` uses reps / 4 for them: a profile
    bootstraps every τ)."""
    rly, _ = _rliable()

    with _seeded(seed):
        return rly.create_performance_profile(score_dict, TAUS, reps=reps)


def write(study, out_dir: Path | None = None, formats=("png", "pdf"), reps: int = REPS,
          seed: int = SEED) -> tuple[pd.DataFrame, list[Path]]:
    """The aggregate table (<study>/aggregate.csv) and figure (<study>/figures/aggregate.*)
    of an `analysis.load.Study`; returns the table and the written files."""
    import os

    os.environ.setdefault("MPLBACKEND", "Agg")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from rliable import plot_utils

    from analysis.figures import agent_color, save
    from analysis.load import AnalysisError

    out_dir = Path(out_dir or study.path)
    runs = study.runs
    if "variant" in runs and runs["config_hash"].nunique() > 1:
        # several configurations (variants): the most common one, as the study's main one
        runs = runs[runs["config_hash"] == runs["config_hash"].value_counts().index[0]]
    sd, cells = scores(runs)
    if not sd:
        raise AnalysisError(f"{study.path}: no cell with runs of every agent to aggregate")
    table = aggregates(sd, reps=reps, seed=seed)
    table.insert(0, "study", study.name)
    table.to_csv(out_dir / "aggregate.csv", index=False)
    prof, prof_ci = profiles(sd, reps=max(1, reps // 4), seed=seed)
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    colors = {a: agent_color(a, list(sd)) for a in sd}
    ax = axes[0]
    for i, r in enumerate(table.itertuples()):
        ax.errorbar(r.iqm, i, xerr=[[r.iqm - r.iqm_lo], [r.iqm_hi - r.iqm]], fmt="o",
                    color=colors[r.agent], capsize=4)
    ax.set_yticks(range(len(table)), [a.upper() for a in table["agent"]])
    ax.set_xlabel("IQM of the normalised score (95 % CI)")
    ax = axes[1]
    other = table[table["p_improve_over"] != ""]
    for i, r in enumerate(other.itertuples()):
        ax.errorbar(r.p_improve, i, xerr=[[r.p_improve - r.p_improve_lo],
                                          [r.p_improve_hi - r.p_improve]],
                    fmt="o", color=colors[r.agent], capsize=4)
    ax.axvline(0.5, color="grey", lw=0.8, ls="--")
    ax.set_yticks(range(len(other)), [f"P({a.upper()} > {BASE.upper()})"
                                      for a in other["agent"]])
    ax.set_xlim(0, 1)
    ax.set_xlabel("probability of improvement (95 % CI)")
    plot_utils.plot_performance_profiles(prof, TAUS, performance_profile_cis=prof_ci,
                                         colors=colors, xlabel=r"normalised score $\tau$",
                                         ylabel=r"share of runs with score $> \tau$",
                                         ax=axes[2], labelsize="medium",
                                         ticklabelsize="medium")
    from matplotlib.lines import Line2D

    axes[2].legend([Line2D([], [], color=colors[a], lw=2) for a in prof],
                   [a.upper() for a in prof], loc="lower left", fontsize=8)
    fig.suptitle(f"{study.name}: {len(cells)} cells, {next(iter(sd.values())).shape[0]} runs "
                 "per cell and agent (rliable, stratified bootstrap)")
    fig.tight_layout()
    written = [out_dir / "aggregate.csv", *save(fig, out_dir / "figures", "aggregate", formats)]
    return table, written
