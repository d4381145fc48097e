"""One time axis for δ, s and N: the prediction time T = N·s·δ (docs/beyond-the-paper.md).

The three paper studies each vary one of δ, s, N around the baseline; together they give cells
at many values of T. If the predictor's reach in time were all that mattered, the cell median
cost would be one function of T, whichever hyper-parameter made it. Per agent this module
reports:

- the Spearman rank correlation of the cell median cost with T (scipy.stats.spearmanr): how
  monotone cost is in T;
- a quadratic fit of log10(median cost) in log10 T (a sweet spot in T is allowed): the share of
  the variance of log cost it explains (R²) and the residual spread (std of the residuals, in
  decades; 10^spread is the typical factor by which a cell's cost differs from the curve);
- among cells that share a value of T but came from different (δ, s, N), the largest ratio of
  their median costs (1 if T alone decided the cost).

`time_axis_cells` builds the cell table, `time_axis_measures` the measures (tested on synthetic
data), `time_axis_figures` one figure per agent (cost and parking against T, a marker per
study), `report_section(paper_dir)` the Markdown section of the combined report.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

STUDIES = ("sampling", "step", "horizon")
CELL = ("agent", "sampling_time", "step_multiplier", "horizon")


def prediction_time(df: pd.DataFrame) -> pd.Series:
    """T = N·s·δ [s] per row."""
    return df["horizon"] * df["step_multiplier"] * df["sampling_time"]


def time_axis_cells(runs: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """One row per (agent, δ, s, N) over the studies' run tables (a cell in several studies,
    the baseline, once, from the first study that has it): T, the median total cost, the share
    of runs parked, the runs used (status ok or diverged) and the study."""
    rows = []
    seen = set()
    for study, df in runs.items():
        d = df[df["status"] != "failed"]
        for key, g in d.groupby(list(CELL), sort=True):
            if key in seen:
                continue
            seen.add(key)
            a, dt, s, n = key
            rows.append({"agent": a, "sampling_time": float(dt), "step_multiplier": float(s),
                         "horizon": int(n), "T": float(n * s * dt), "study": study,
                         "runs": len(g), "median_cost": float(g["total_cost"].median()),
                         "parked_share": float(g["parked"].astype(float).mean())})
    return pd.DataFrame(rows)


def time_axis_measures(cells: pd.DataFrame) -> pd.DataFrame:
    """Per agent: cells, T range, Spearman ρ of median cost vs T (and its p-value), R² and
    residual std [decades] of the quadratic fit of log10 cost in log10 T, and the largest
    ratio of median costs among cells sharing a T (NaN if no T is shared)."""
    out = []
    for agent, g in cells.groupby("agent", sort=False):
        g = g[np.isfinite(g["median_cost"]) & (g["median_cost"] > 0)]
        n = len(g)
        row = {"agent": agent, "cells": n, "T_min": g["T"].min() if n else math.nan,
               "T_max": g["T"].max() if n else math.nan}
        if n >= 3 and g["T"].nunique() >= 2:
            rho, p = stats.spearmanr(g["T"], g["median_cost"])
            row.update(spearman=float(rho), spearman_p=float(p))
        else:
            row.update(spearman=math.nan, spearman_p=math.nan)
        lt, lc = np.log10(g["T"].to_numpy()), np.log10(g["median_cost"].to_numpy())
        deg = 2 if np.unique(lt).size >= 3 else 1
        if n > deg + 1:
            coef = np.polyfit(lt, lc, deg)
            resid = lc - np.polyval(coef, lt)
            ss_tot = float(np.sum((lc - lc.mean()) ** 2))
            row.update(r2=1.0 - float(np.sum(resid ** 2)) / ss_tot if ss_tot > 0 else math.nan,
                       residual_std=float(np.std(resid, ddof=deg + 1)), fit_degree=deg)
        else:
            row.update(r2=math.nan, residual_std=math.nan, fit_degree=deg)
        ratios = [gg["median_cost"].max() / gg["median_cost"].min()
                  for _, gg in g.groupby(g["T"].round(12)) if len(gg) > 1]
        row.update(shared_T=len(ratios), shared_T_max_ratio=max(ratios) if ratios else math.nan)
        out.append(row)
    return pd.DataFrame(out)


def time_axis_figures(cells: pd.DataFrame, out_dir: Path, formats=("png", "pdf")) -> list[Path]:
    """One figure per agent: median cost (log) and share parked against T (log), a marker per
    study; the cells beside each figure as <stem>.csv. Returns the written files."""
    import os

    os.environ.setdefault("MPLBACKEND", "Agg")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from analysis.figures import agent_color, save
    from analysis.load import agents_in

    out_dir.mkdir(parents=True, exist_ok=True)
    markers = {"sampling": "o", "step": "s", "horizon": "^"}
    labels = {"sampling": "δ varied", "step": "s varied", "horizon": "N varied"}
    written = []
    agents = agents_in(cells)
    for agent, g in cells.groupby("agent", sort=False):
        fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(5.5, 5.0), sharex=True,
                                       gridspec_kw={"height_ratios": [2, 1]})
        for study, gs in g.groupby("study", sort=False):
            gs = gs.sort_values("T")
            m = markers.get(study, "x")
            ax1.plot(gs["T"], gs["median_cost"], m + "-", color=agent_color(agent, agents),
                     label=labels.get(study, study), alpha=0.85)
            ax2.plot(gs["T"], gs["parked_share"], m + "-", color=agent_color(agent, agents),
                     alpha=0.85)
        ax1.set_xscale("log")
        ax1.set_yscale("log")
        ax1.set_ylabel("median total cost")
        ax1.set_title(f"{agent.upper()}: cost and parking against T = N·s·δ")
        ax1.legend(fontsize=8)
        ax2.set_ylim(-0.05, 1.05)
        ax2.set_ylabel("share parked")
        ax2.set_xlabel("prediction time T = N·s·δ [s]")
        fig.tight_layout()
        written += save(fig, out_dir, f"timeaxis_{agent}", formats, data=g)
    return written


def load_paper_runs(paper_dir: Path) -> dict[str, pd.DataFrame]:
    """The run tables of the three paper studies under paper_dir (those present)."""
    from analysis.load import load_study

    out = {}
    for s in STUDIES:
        if (paper_dir / s).is_dir():
            out[s] = load_study(paper_dir / s).runs
    return out


def _fmt(v, digits=3) -> str:
    return "–" if v is None or (isinstance(v, float) and not math.isfinite(v)) \
        else f"{v:.{digits}g}"


def report_section(paper_dir: str | Path, formats=("png", "pdf")) -> list[str]:
    """The combined report's section "One time axis" (Markdown lines), with its figures and
    timeaxis.csv written under paper_dir/figures/; [] unless at least two of the three paper
    studies are under paper_dir."""
    paper_dir = Path(paper_dir)
    runs = load_paper_runs(paper_dir)
    if len(runs) < 2:
        return []
    cells = time_axis_cells(runs)
    measures = time_axis_measures(cells)
    fig_dir = paper_dir / "figures"
    time_axis_figures(cells, fig_dir, formats)
    measures.to_csv(fig_dir / "timeaxis.csv", index=False)
    head = ("| agent | cells | T [s] | Spearman ρ (p) | R² (quadratic in log T) | "
            "residual spread [decades] | shared T: max cost ratio |")
    lines = ["## One time axis: T = N·s·δ", "",
             f"The {', '.join(runs)} studies together, one point per cell (agent, δ, s, N), "
             "against the prediction time T = N·s·δ.",
             "- Spearman ρ: rank correlation of the cell median cost with T.",
             "- R² and residual spread: a quadratic fit of log10 median cost in log10 T; the "
             "spread is the std of the residuals in decades.",
             "- Shared T: cells of different (δ, s, N) with equal T; the ratio of their median "
             "costs is 1 where T alone decides the cost (analysis/timeaxis.py).", "",
             head, "|" + "---|" * 7]
    for r in measures.itertuples():
        lines.append(f"| {r.agent} | {r.cells} | {_fmt(r.T_min)}–{_fmt(r.T_max)} | "
                     f"{_fmt(r.spearman, 2)} ({_fmt(r.spearman_p, 2)}) | {_fmt(r.r2, 2)} | "
                     f"{_fmt(r.residual_std, 2)} | {_fmt(r.shared_T_max_ratio, 3)} "
                     f"({r.shared_T} T) |")
    lines += [""] + [f"![{a}](figures/timeaxis_{a}.png)" for a in measures["agent"]] + [""]
    return lines
