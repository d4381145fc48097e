"""Every agent against one baseline agent, in every cell of a study (`python -m analysis STUDY
--baseline NAME`, default mpc; docs/analysis.md).

For each agent A other than the baseline B and each cell (δ, s, N, per config variant), the runs
of A and B are paired by run index: run j starts from the same seed and start state for every
agent (`analysis.stats.paired_runs`); a pair whose recorded seeds or start angles differ is no
pair and is counted as `unmatched`.

* Cost, over the pairs where both runs are ok: d = cost(A) − cost(B). The Hodges–Lehmann estimate
  (median of the Walsh averages (d_i + d_j) / 2, i ≤ j) with its distribution-free 95 % interval:
  the shifts θ the two-sided Wilcoxon signed-rank test of d − θ does not reject at 0.05
  (scipy.stats.wilcoxon, inverted), i.e. [W_(k), W_(M+1−k)] of the M sorted Walsh averages; no
  interval when no shift can be rejected (fewer than 6 pairs). Wins / losses / ties: the pairs
  where A is cheaper / dearer / as dear; the Wilcoxon p of d.
* Parking, over every pair whatever its status: exact McNemar p on the pairs where exactly one
  of the two parked (scipy.stats.binomtest).
* Holm over the cells per agent (one family per agent and variant, cost and parking apart).
  Verdict per cell: A cheaper / dearer (parks more / less) when the Holm-adjusted p < 0.05, by
  the sign of the HL estimate (of the discordant counts); no significant difference otherwise;
  undecidable when even the most lopsided outcome could not reach 0.05 (`stats.min_p`).
  Degenerate cells (flat objective, `stats.is_degenerate`) are flagged.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from analysis.design import SYMBOLS, fmt_value, swept_keys
from analysis.load import HP_KEYS, AnalysisError, agents_in
from analysis.stats import (
    ALPHA,
    cell_runs,
    group_columns,
    hodges_lehmann,
    holm,
    is_degenerate,
    mcnemar_p,
    min_p,
    ok_pair_costs,
    paired_runs,
    wilcoxon_p,
)

DEFAULT_BASELINE = "mpc"
CHEAPER, DEARER, SAME, OPEN = "cheaper", "dearer", "no sig. difference", "undecidable"
PARKS_MORE, PARKS_LESS = "parks more", "parks less"

COLUMNS = ("agent", "baseline", "config_hash", *HP_KEYS, "n_pairs", "unmatched", "hl", "hl_low",
           "hl_high", "baseline_median", "hl_rel", "hl_rel_low", "hl_rel_high", "wins",
           "losses", "ties", "wilcoxon_p", "wilcoxon_p_holm", "cost_min_p", "cost_verdict",
           "n_runs_both", "parked", "baseline_parked", "only_parked", "only_baseline_parked",
           "mcnemar_p", "mcnemar_p_holm", "parking_verdict", "degenerate",
           "baseline_degenerate")


def check_baseline(runs: pd.DataFrame, baseline: str | None, where) -> str | None:
    """The baseline agent to compare with: `baseline` if given (AnalysisError, one line, when
    the study has no run of it), else DEFAULT_BASELINE when the study has it, else None (no
    comparison; the report says why)."""
    agents = agents_in(runs)
    if baseline is None:
        return DEFAULT_BASELINE if DEFAULT_BASELINE in agents else None
    if baseline not in agents:
        raise AnalysisError(f"{where}: --baseline {baseline}: the study has no run of agent "
                            f"{baseline!r} (agents: {', '.join(agents)})")
    return baseline


def hl_interval(d, alpha: float = ALPHA) -> tuple[float, float]:
    """The distribution-free 1 − alpha interval of the Hodges–Lehmann estimate of d: the Walsh
    averages W_(k), W_(M+1−k) bounding the shifts θ whose two-sided Wilcoxon signed-rank p of
    d − θ is ≥ alpha. Between consecutive Walsh averages the statistic is constant, and its p
    grows towards the middle, so k is found by bisection on the midpoints (NaN, NaN when the
    most extreme shift is not rejected)."""
    d = np.asarray(d, dtype=float)
    d = d[np.isfinite(d)]
    if d.size == 0:
        return math.nan, math.nan
    i, j = np.triu_indices(d.size)
    w = np.sort((d[i] + d[j]) / 2)
    m = w.size

    def p_gap(g: int) -> float:  # p of a shift between W_(g) and W_(g+1) (1-based)
        theta = w[0] - 1.0 if g == 0 else (w[g - 1] + w[g]) / 2
        return wilcoxon_p(d - theta)

    if w[0] == w[-1] or p_gap(0) >= alpha:
        return math.nan, math.nan
    lo, hi = 0, m // 2  # p_gap(lo) < alpha; find the first gap with p >= alpha
    if p_gap(hi) < alpha:
        return float(w[hi - 1]), float(w[m - hi])
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if p_gap(mid) < alpha else (lo, mid)
    return float(w[hi - 1]), float(w[m - hi])


def _cost_stats(g: pd.DataFrame) -> dict:
    ca, cb = ok_pair_costs(g)
    d = ca - cb
    hl = hodges_lehmann(d)
    lo, hi = hl_interval(d)
    med = float(np.median(cb)) if cb.size else math.nan
    rel = (lambda x: 100 * x / med) if med and math.isfinite(med) else (lambda x: math.nan)
    return {"n_pairs": int(d.size), "hl": hl, "hl_low": lo, "hl_high": hi,
            "baseline_median": med, "hl_rel": rel(hl), "hl_rel_low": rel(lo),
            "hl_rel_high": rel(hi), "wins": int(np.sum(d < 0)), "losses": int(np.sum(d > 0)),
            "ties": int(np.sum(d == 0)), "wilcoxon_p": wilcoxon_p(d),
            "cost_min_p": min_p(d.size)}


def _parking_stats(g: pd.DataFrame) -> dict:
    pa, pb = g["parked_a"].to_numpy(bool), g["parked_b"].to_numpy(bool)
    a_only, b_only = int(np.sum(pa & ~pb)), int(np.sum(pb & ~pa))
    return {"n_runs_both": len(g), "parked": int(pa.sum()), "baseline_parked": int(pb.sum()),
            "only_parked": a_only, "only_baseline_parked": b_only,
            "mcnemar_p": mcnemar_p(a_only, b_only)}


def _same_start(g: pd.DataFrame) -> np.ndarray:
    """Pairs whose recorded seeds and start angles agree (a missing value agrees with any)."""
    same = np.ones(len(g), bool)
    for c in ("seed", "start_angle"):
        a = pd.to_numeric(g[f"{c}_a"], errors="coerce").to_numpy(float)
        b = pd.to_numeric(g[f"{c}_b"], errors="coerce").to_numpy(float)
        same &= ~(np.isfinite(a) & np.isfinite(b)) | np.isclose(a, b, rtol=1e-12, atol=0.0)
    return same


def baseline_comparison(runs: pd.DataFrame, baseline: str) -> pd.DataFrame:
    """One row per agent ≠ baseline and cell (config hash, δ, s, N) with COLUMNS (see the
    module docstring), the Holm-adjusted p and verdicts included; rows in the study's agent
    order, then by cell."""
    cols = [c for c in group_columns(runs) if c != "agent"]
    if "config_hash" not in cols:
        cols.append("config_hash")
    rows = []
    for a in agents_in(runs):
        if a == baseline:
            continue
        both = paired_runs(runs, a, baseline, cols)
        for key, g in both.groupby(cols, sort=True):
            key = key if isinstance(key, tuple) else (key,)
            same = _same_start(g)
            rows.append({"agent": a, "baseline": baseline, **dict(zip(cols, key, strict=True)),
                         "unmatched": int((~same).sum()), **_cost_stats(g[same]),
                         **_parking_stats(g[same]),
                         "degenerate": is_degenerate(cell_runs(runs, a, cols, key)),
                         "baseline_degenerate": is_degenerate(
                             cell_runs(runs, baseline, cols, key))})
    out = pd.DataFrame(rows, columns=[c for c in COLUMNS if c not in
                                      ("wilcoxon_p_holm", "mcnemar_p_holm", "cost_verdict",
                                       "parking_verdict")])
    return _with_verdicts(out)


def _with_verdicts(t: pd.DataFrame) -> pd.DataFrame:
    """Holm over the cells of each agent and variant, and the verdict words."""
    t = t.copy()
    t["wilcoxon_p_holm"] = math.nan
    t["mcnemar_p_holm"] = math.nan
    for _, idx in t.groupby(["agent", "config_hash"], sort=False).groups.items():
        t.loc[idx, "wilcoxon_p_holm"] = holm(t.loc[idx, "wilcoxon_p"].to_numpy(float))
        t.loc[idx, "mcnemar_p_holm"] = holm(t.loc[idx, "mcnemar_p"].to_numpy(float))
    t["cost_verdict"] = [
        _verdict(r.cost_min_p, r.wilcoxon_p_holm, r.hl, CHEAPER, DEARER) for r in t.itertuples()]
    t["parking_verdict"] = [
        _verdict(min_p(r.n_runs_both), r.mcnemar_p_holm,
                 r.only_baseline_parked - r.only_parked, PARKS_MORE, PARKS_LESS)
        for r in t.itertuples()]
    return t[list(COLUMNS)]


def _verdict(smallest_p: float, p_holm: float, sign: float, below: str, above: str) -> str:
    """below / above: significant (Holm-adjusted p < 0.05) with sign < 0 / > 0."""
    if not smallest_p < ALPHA or not math.isfinite(p_holm):
        return OPEN
    if p_holm < ALPHA and sign < 0:
        return below
    if p_holm < ALPHA and sign > 0:
        return above
    return SAME


# ---------------------------------------------------------------------------- tables

def fmt_g(x, digits: int = 3) -> str:
    return "–" if x is None or not math.isfinite(float(x)) else f"{float(x):.{digits}g}"


def cell_label(r, keys: list[str]) -> str:
    """A cell by the keys the study sweeps (all three when it sweeps none)."""
    return ", ".join(f"{SYMBOLS[k]} = {fmt_value(k, getattr(r, k))}" for k in keys)


HEADER = ["agent", "cell", "pairs", "HL [95 % CI]", "HL [% of B]", "wins / losses / ties",
          "Wilcoxon p (Holm)", "cost", "parked A / B", "McNemar p (Holm)", "parking"]


def table_rows(t: pd.DataFrame) -> list[list[str]]:
    """The rows of the comparison table (Markdown and HTML): one per agent and cell."""
    keys = swept_keys(t) if len(t) else []
    keys = keys or list(HP_KEYS)
    rows = []
    for r in t.itertuples():
        ci = f" [{fmt_g(r.hl_low)}, {fmt_g(r.hl_high)}]" if math.isfinite(r.hl_low) else " [–]"
        flat = [x for x, f in ((r.agent, r.degenerate), (r.baseline, r.baseline_degenerate)) if f]
        rows.append([r.agent.upper(), cell_label(r, keys)
                     + (f" (flat: {', '.join(x.upper() for x in flat)})" if flat else ""),
                     str(r.n_pairs) + (f" ({r.unmatched} unmatched)" if r.unmatched else ""),
                     fmt_g(r.hl, 4) + ci, fmt_g(r.hl_rel), f"{r.wins} / {r.losses} / {r.ties}",
                     f"{fmt_g(r.wilcoxon_p, 2)} ({fmt_g(r.wilcoxon_p_holm, 2)})", r.cost_verdict,
                     f"{r.parked} / {r.baseline_parked} of {r.n_runs_both}",
                     f"{fmt_g(r.mcnemar_p, 2)} ({fmt_g(r.mcnemar_p_holm, 2)})", r.parking_verdict])
    return rows


def tally(t: pd.DataFrame) -> list[str]:
    """One line per agent: in how many cells it is cheaper / dearer / not significantly
    different / undecidable than the baseline, and the same for parking."""
    out = []
    for a, g in t.groupby("agent", sort=False):
        c, p = g["cost_verdict"].value_counts(), g["parking_verdict"].value_counts()
        out.append(f"{a.upper()} against {g['baseline'].iloc[0].upper()} over {len(g)} cells: "
                   f"cost {int(c.get(CHEAPER, 0))} cheaper, {int(c.get(DEARER, 0))} dearer, "
                   f"{int(c.get(SAME, 0))} no sig. difference, {int(c.get(OPEN, 0))} "
                   f"undecidable; parking {int(p.get(PARKS_MORE, 0))} more, "
                   f"{int(p.get(PARKS_LESS, 0))} less, {int(p.get(SAME, 0))} no sig. "
                   f"difference, {int(p.get(OPEN, 0))} undecidable.")
    return out


EXPLAINED = ("Each agent A against the baseline B in every cell, paired by run (same seed and "
             "start state). *HL*: Hodges–Lehmann estimate of cost(A) − cost(B) over the pairs "
             "where both runs are ok (negative: A cheaper), with its distribution-free 95 % "
             "interval (the inverted Wilcoxon signed-rank test; – with fewer than 6 pairs); "
             "*% of B*: in % of B's median cost on those pairs; *wins*: pairs where A is "
             "cheaper; *Wilcoxon p*: two-sided signed-rank test, *McNemar p*: exact test on the "
             "pairs where only one of the two parked, each with its Holm-adjusted p over A's "
             "cells (in brackets); *cost*, *parking*: the verdict at 0.05 after Holm "
             "(undecidable: too few pairs for any outcome to reach 0.05).")


# ---------------------------------------------------------------------------- figure

def figure(t: pd.DataFrame, out_dir, stem: str, title_suffix: str = "", opts=None,
           agents=None) -> list:
    """One figure: per cell (x, by the swept keys) and agent, the HL estimate of the paired cost
    difference against the baseline in % of the baseline's median cost, with its 95 % interval;
    filled markers: Holm-adjusted Wilcoxon p < 0.05. Data: <stem>.csv (the rows plotted)."""
    from analysis import figures as F

    opts = opts or F.DEFAULT
    F._theme(opts)
    keys = swept_keys(t) or list(HP_KEYS)
    cells = t[keys].drop_duplicates().sort_values(keys).reset_index(drop=True)
    shown = agents_in(t)
    agents = agents if agents is not None else [t["baseline"].iloc[0], *shown]
    width = 0.8 / max(len(shown), 1)
    fig, ax = F.plt.subplots(figsize=opts.size((max(7.2, 0.35 * len(cells) * len(shown) + 3),
                                                4.4)))
    pos = {tuple(c): i for i, c in enumerate(cells.itertuples(index=False))}
    rel_all = []
    for j, a in enumerate(shown):
        g = t[t["agent"] == a]
        col, marker = F.agent_style(a, agents)
        x = np.array([pos[tuple(r)] for r in g[keys].itertuples(index=False)], float)
        x += width * (j - (len(shown) - 1) / 2)
        y = g["hl_rel"].to_numpy(float)
        lo, hi = g["hl_rel_low"].to_numpy(float), g["hl_rel_high"].to_numpy(float)
        rel_all += [*y, *lo, *hi]
        ax.errorbar(x, y, yerr=[np.nan_to_num(y - lo), np.nan_to_num(hi - y)], fmt="none",
                    ecolor=col, elinewidth=1.2, capsize=2)
        sig = g["cost_verdict"].isin([CHEAPER, DEARER]).to_numpy()
        ax.plot(x[sig], y[sig], marker, color=col, markersize=6, linestyle="none",
                label=F.agent_label(a) if sig.any() else None)
        ax.plot(x[~sig], y[~sig], marker, color=col, markerfacecolor="white", markersize=6,
                linestyle="none", label=None if sig.any() else F.agent_label(a))
    ax.axhline(0, color="black", linewidth=0.8)
    F.symlog_if_wide(ax, rel_all)
    ax.set_xticks(range(len(cells)))
    ax.set_xticklabels([cell_label(c, keys) for c in cells.itertuples(index=False)],
                       rotation=45 if len(cells) > 6 else 0, ha="right" if len(cells) > 6
                       else "center")
    ax.set_xlim(-0.6, len(cells) - 0.4)
    base = t["baseline"].iloc[0].upper()
    ax.set_ylabel(f"HL of cost(agent) − cost({base})\n[% of {base}'s median cost]")
    sub = ("per cell, 95 % distribution-free CI; filled: Holm-adjusted Wilcoxon p < 0.05; "
           "< 0: agent cheaper" + (f"\n{title_suffix}" if title_suffix else ""))
    F._title(ax, f"Each agent against {base}, paired by run", sub, opts)
    handles, labels = ax.get_legend_handles_labels()
    handles.append(F.plt.Line2D([], [], marker="o", color="0.4", markerfacecolor="white",
                                linestyle="none"))
    labels.append("hollow: no significant\ndifference (Holm)")
    F._legend(ax, handles, labels, opts)
    data = t[["agent", "baseline", "config_hash", *HP_KEYS, "n_pairs", "hl", "hl_low",
              "hl_high", "hl_rel", "hl_rel_low", "hl_rel_high", "cost_verdict"]]
    return F.save(fig, out_dir, stem, opts.formats, data)

