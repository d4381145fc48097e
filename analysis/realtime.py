"""Real-time feasibility per cell (docs/beyond-the-paper.md): the agent's compute per control
step against the sampling time δ, from what the run files record.

A run file records the run's wall time (`wall_time_s`: the whole episode call, with the agent's
construction and the trajectory table, so an upper bound on the loop's own time) and its
control steps, not the time of each step. So per cell this gives:

- us_per_step: the median over runs of wall_time_s / steps, in µs (an upper bound on the mean
  compute per step of a run);
- load: us_per_step / δ, the share of the sampling interval the mean step uses;
- runs_over: the share of runs whose mean step time exceeds δ (such a run certainly has steps
  over δ);
- steps_over_bound: the median over runs of min(1, mean step / δ): by Markov's inequality an
  upper bound on the share of a run's steps whose compute exceeds δ. The actual share needs
  per-step timings, which the run files do not hold.

    python -m analysis results/paper/sampling --realtime

writes <study>/realtime.csv and <study>/figures/realtime.png (and the other formats).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from analysis.load import agent_sort_key, agents_in
from predrl.studies.baseline import HP_KEYS


def realtime_table(runs: pd.DataFrame) -> pd.DataFrame:
    """One row per (variant if the runs have several, agent, δ, s, N): runs used (status ok
    or diverged, steps > 0, a wall time), us_per_step, load, runs_over, steps_over_bound (see
    the module's docstring)."""
    d = runs[runs["status"].isin(("ok", "diverged")) & (runs["steps"] > 0)
             & np.isfinite(runs["wall_time_s"])].copy()
    d["mean_step_s"] = d["wall_time_s"] / d["steps"]
    variants = "variant" in d and d["variant"].nunique() > 1
    if not variants:
        d["variant"] = ""
    rows = []
    for key, g in d.groupby(["variant", "agent", *HP_KEYS], sort=True):
        v, a, dt, s, n = key
        ratio = g["mean_step_s"] / dt
        rows.append({**({"variant": v} if variants else {}), "agent": a, "sampling_time": dt,
                     "step_multiplier": s, "horizon": n,
                     "runs": len(g), "us_per_step": float(g["mean_step_s"].median() * 1e6),
                     "load": float(ratio.median()), "runs_over": float((ratio > 1).mean()),
                     "steps_over_bound": float(np.minimum(ratio, 1.0).median())})
    t = pd.DataFrame(rows)
    if len(t):
        keys = (["variant"] if variants else []) + ["agent", *HP_KEYS]
        t = t.sort_values(keys, key=lambda c: c.map(agent_sort_key)
                          if c.name == "agent" else c).reset_index(drop=True)
    return t


def write(study, formats=("png", "pdf")) -> tuple[pd.DataFrame, list[Path]]:
    """realtime.csv and figures/realtime.* of an `analysis.load.Study`: µs per step against
    the swept key, with δ (µs) as the real-time limit."""
    import os

    os.environ.setdefault("MPLBACKEND", "Agg")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from analysis.figures import agent_color, save

    t = realtime_table(study.runs)
    out = Path(study.path)
    t.to_csv(out / "realtime.csv", index=False)
    written = [out / "realtime.csv"]
    swept = [k for k in HP_KEYS if t[k].nunique() > 1] or ["sampling_time"]
    key = swept[0]
    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    for a, g in t.groupby("agent", sort=False):
        # several variants: the median over them per value of the swept key
        g = g.groupby(key, as_index=False)["us_per_step"].median().sort_values(key)
        ax.plot(g[key], g["us_per_step"], "o-", color=agent_color(a, agents_in(t)),
                label=a.upper())
    lim = t.groupby(key)["sampling_time"].first().sort_index() * 1e6
    ax.plot(lim.index, lim.to_numpy(), "k--", lw=1, label="δ (real-time limit)")
    ax.set_yscale("log")
    ax.set_xlabel({"sampling_time": "δ [s]", "step_multiplier": "s",
                   "horizon": "N"}[key])
    ax.set_ylabel("µs per control step (median run)")
    ax.set_title(f"{study.name}: compute per step (wall time / steps, an upper bound)",
                 fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    written += save(fig, out / "figures", "realtime", formats)
    return t, written
