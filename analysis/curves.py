"""The data each per-key figure draws, as tables (also written next to the figure as
<stem>.csv, so that a figure can be checked or redrawn without reading pixels).

cost curve: agent, <key>, n, center (mean or median of the ok runs' costs), ci_low, ci_high (its
95 % interval), band_low, band_high (the band as drawn: cut at 0 on a linear axis when the costs
are non-negative, at 1/10 of the smallest center on a log axis), diverged, failed, degenerate
(the cell's objective was flat: marked X in the figure).
paired curve: comparison, a, b, <key>, rel, rel_low, rel_high, degenerate (either agent's cell).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pandas as pd
from scipy import stats

from analysis.load import agents_in
from analysis.options import BOOTSTRAP_RESAMPLES, FigureOptions
from analysis.stats import LEVEL


def median_ci(values, seed: int, level: float = LEVEL) -> tuple[int, float, float, float]:
    """(n, median, low, high) of the finite values: a BCa bootstrap interval of the median
    (scipy.stats.bootstrap, `BOOTSTRAP_RESAMPLES` resamples, generator seeded by `seed`); no
    interval for n < 2, the single value when all values are equal."""
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    n = int(x.size)
    if n == 0:
        return 0, math.nan, math.nan, math.nan
    m = float(np.median(x))
    if n < 2:
        return n, m, math.nan, math.nan
    if np.all(x == x[0]):
        return n, m, m, m
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = stats.bootstrap((x,), np.median, n_resamples=BOOTSTRAP_RESAMPLES,
                              confidence_level=level, method="BCa",
                              rng=np.random.default_rng(seed))
    lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
    return n, m, lo, hi


def cost_curve(summary: pd.DataFrame, runs: pd.DataFrame, key: str,
               opts: FigureOptions) -> tuple[pd.DataFrame, bool]:
    """The cost curve of one slice (rows of `summary` and the runs of the same slice), and
    whether the axis is logarithmic."""
    rows = []
    for a in agents_in(summary):
        for r in summary[summary["agent"] == a].sort_values(key).itertuples():
            v = getattr(r, key)
            if opts.stat == "mean":
                n, c, lo, hi = r.n, r.mean_cost, r.ci_low, r.ci_high
            else:
                g = runs[(runs["agent"] == a) & (runs[key] == v) & (runs["status"] == "ok")]
                n, c, lo, hi = median_ci(g["total_cost"], opts.seed)
            rows.append({"agent": a, key: v, "n": int(n), "center": c, "ci_low": lo,
                         "ci_high": hi, "diverged": int(r.diverged), "failed": int(r.failed),
                         "degenerate": bool(getattr(r, "degenerate", False))})
    df = pd.DataFrame(rows, columns=["agent", key, "n", "center", "ci_low", "ci_high",
                                     "diverged", "failed", "degenerate"])
    if opts.cost_axis == "auto":
        log = spans_decades(df["center"])
    else:
        log = opts.cost_axis == "log"
    lo, hi = df["ci_low"].to_numpy(float), df["ci_high"].to_numpy(float)
    if log:
        pos = df["center"].where(df["center"] > 0)
        floor = float(np.nanmin(pos)) / 10 if pos.notna().any() else 1e-12
        lo = np.maximum(lo, floor)
    else:
        ok = runs[runs["status"] == "ok"]["total_cost"].to_numpy(float)
        if ok.size and np.nanmin(ok) >= 0:
            lo = np.maximum(lo, 0.0)
    df["band_low"], df["band_high"] = lo, hi
    return df, log


def spans_decades(values, decades: float = 2.0) -> bool:
    """True when the positive finite values span more than `decades` orders of magnitude."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v) & (v > 0)]
    return bool(v.size >= 2 and v.max() / v.min() > 10 ** decades)


def parking_bars(summary: pd.DataFrame, key: str) -> pd.DataFrame:
    """agent, <key>, runs, parked, parked_at_end, diverged, failed: what the bars show."""
    cols = ["agent", key, "runs", "parked", "parked_at_end", "diverged", "failed"]
    parts = [summary[summary["agent"] == a].sort_values(key)[cols] for a in agents_in(summary)]
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=cols)


def paired_curve(paired: pd.DataFrame, key: str) -> pd.DataFrame:
    """comparison, a, b, <key>, rel, rel_low, rel_high, degenerate: the paired mean difference
    and its 95 % interval in % of the second agent's mean cost; degenerate: either agent's cell
    is degenerate (False when the table has no such columns)."""
    rows = []
    for comp, c in paired.groupby("comparison", sort=False):
        c = c.sort_values(key)
        base = c["mean_cost_b"].to_numpy(float)
        with np.errstate(divide="ignore", invalid="ignore"):
            rel = 100 * c["mean_diff"].to_numpy(float) / base
            lo = 100 * c["ci_low"].to_numpy(float) / base
            hi = 100 * c["ci_high"].to_numpy(float) / base
        if "degenerate_a" in c.columns:
            flat = (c["degenerate_a"].astype(bool) | c["degenerate_b"].astype(bool)).to_numpy()
        else:
            flat = np.zeros(len(c), bool)
        for i, v in enumerate(c[key]):
            rows.append({"comparison": comp, "a": c["a"].iloc[0], "b": c["b"].iloc[0], key: v,
                         "rel": rel[i], "rel_low": lo[i], "rel_high": hi[i],
                         "degenerate": bool(flat[i])})
    return pd.DataFrame(rows, columns=["comparison", "a", "b", key, "rel", "rel_low",
                                       "rel_high", "degenerate"])
