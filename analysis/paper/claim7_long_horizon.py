"""Claim 7: at long horizons the RL agents become indistinguishable from MPC.

Rule (project's), per cell (RL agent, N above the median N, not degenerate): indistinguishable
iff the TOST p of the paired log cost ratios against ±log(1 + EQUIVALENCE_MARGIN),
Holm-adjusted over the cells, is < 0.05 and McNemar p ≥ 0.05; undecidable when the one-sided
tests cannot reach p < 0.05 / m (2⁻ⁿ with n pairs). Verdict over cells by `verdict_from`.
Sensitivity alternatives: the paired mean difference's t-CI within ±EQUIVALENCE_MARGIN of
MPC's mean (the earlier rule), the gap shrinks with N (Kendall's τ of the median ratio over the
long N, τ < 0, p < 0.05, at least MIN_TREND_VALUES of them), parking alone.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats

from analysis.design import split_short_long
from analysis.paper import base
from analysis.paper.base import ClaimResult, Context
from analysis.paper.verdicts import NA, UNDECIDABLE, verdict_from
from analysis.stats import ALPHA, tost_log_ratio

NUMBER = 7
TEXT = "at long horizons the RL agents become indistinguishable from MPC"
# RL and MPC are "indistinguishable" in cost when the paired cost ratio RL / MPC lies within
# 1 ± this fraction (an equivalence margin).
EQUIVALENCE_MARGIN = 0.05
MIN_TREND_VALUES = 3  # long N values the trend alternative needs
RULE = (f"Cells = (RL agent) × (each long N), leaving out degenerate cells. A cell is "
        f"indistinguishable if the paired cost ratio RL / MPC is equivalent to 1 within "
        f"±{EQUIVALENCE_MARGIN:.0%} (TOST: two one-sided Wilcoxon tests on the log ratios, "
        f"Holm-adjusted over the cells, p < 0.05) and the parking counts do not differ "
        f"(McNemar p ≥ 0.05). Holds if all cells are indistinguishable, mixed if some, does "
        f"not hold if none.")
_WORD = {True: "indistinguishable", False: "distinguishable", None: "undecidable"}


def _cells(ctx: Context, long: list):
    """(RL agent, paired row vs MPC) at each long N, and the degenerate cells left out."""
    out, left = [], []
    for a in (a for a in base.RL_AGENTS if a in ctx.agents):
        ps = base.paired_slice(ctx, "horizon", a, "mpc")
        for r in ps[ps["horizon"].isin(long)].itertuples():
            if r.degenerate_a or r.degenerate_b:
                left.append(f"{base.agent(a)} N = {r.horizon}")
                continue
            out.append((a, r))
    return out, left


def _ratio(ctx: Context, a: str, n) -> float:
    """The median over runs of the paired cost ratio a / MPC at N = n."""
    return base.median(base.table(ctx, "horizon", a)[n] / base.table(ctx, "horizon", "mpc")[n])


def _tost(ctx: Context, cells: list, record_p: bool) -> list[base.Paired]:
    """One TOST per cell, Holm-adjusted over the cells."""
    teq = []
    for a, r in cells:
        x = base.table(ctx, "horizon", a)[r.horizon]
        y = base.table(ctx, "horizon", "mpc")[r.horizon]
        p = tost_log_ratio(x, y, EQUIVALENCE_MARGIN)
        teq.append(base.Paired(int(r.n_pairs), math.nan, p, 0.5 ** int(r.n_pairs), 0, 0, 0))
    if teq:
        base.adjust(teq)
        if record_p:
            for (a, r), t in zip(cells, teq, strict=True):
                base.record(ctx, a, r, "tost", t.p_adj, "claim 7 (TOST)")
    return teq


def _by_tost(ctx: Context, a: str, r, t: base.Paired, m: int, park_same: bool):
    """(indistinguishable, why, median ratio or None) of one cell by the project's rule."""
    if not t.min_p < ALPHA / max(m, 1):
        return None, f"TOST cannot reach p < 0.05 with {t.n} pairs", None
    ratio = _ratio(ctx, a, r.horizon)
    return bool(t.p_adj < ALPHA and park_same), (
        f"median ratio {base.num(ratio)}, TOST p = {base.p_text(t.p)}, {base.MULTIPLICITY} p = "
        f"{base.p_text(t.p_adj)}; parked {r.a_parked} vs {r.b_parked} (McNemar p = "
        f"{base.p_text(r.parking_p)})"), ratio


def _by_mean_ci(r, park_same: bool):
    """(indistinguishable, why) of one cell by the earlier rule."""
    if r.n_pairs < 2 or not np.isfinite(r.ci_low):
        return None, "fewer than 2 pairs"
    tol = EQUIVALENCE_MARGIN * abs(r.mean_cost_b)
    return (bool(r.ci_low >= -tol and r.ci_high <= tol and park_same),
            f"mean diff CI [{base.num(r.ci_low)}, {base.num(r.ci_high)}] vs ±{base.num(tol)}")


def _summary(res: list, long: list, left: list, ratios: list, teq: list) -> str:
    dec = [x for x in res if x is not None]
    return (f"indistinguishable in {sum(dec)} of {len(dec)} cells (N ∈ "
            f"{{{', '.join(str(int(v)) for v in long)}}})"
            + (f"; undecidable {len(res) - len(dec)}" if len(res) > len(dec) else "")
            + (f"; left out, degenerate: {', '.join(left)}" if left else "")
            + (f"; median cost ratio RL / MPC {base.num(min(ratios))} … "
               f"{base.num(max(ratios))}, TOST {base.MULTIPLICITY} p ≥ "
               f"{base.p_text(min(t.p_adj for t in teq))}" if ratios else ""))


def _read(ctx: Context, long: list, mode: str, record_p: bool = False):
    """(verdict, summary, evidence) per cell: mode tost (the project's rule), old (the earlier
    rule) or parking (parking alone)."""
    cells, left = _cells(ctx, long)
    teq = _tost(ctx, cells, record_p) if mode == "tost" else []
    res, ev, ratios = [], [], []
    for k, (a, r) in enumerate(cells):
        park_same = bool(r.parking_p >= ALPHA)
        if mode == "parking":
            eq = park_same
            why = f"parked {r.a_parked} vs {r.b_parked} (p = {base.p_text(r.parking_p)})"
        elif mode == "old":
            eq, why = _by_mean_ci(r, park_same)
        else:
            eq, why, ratio = _by_tost(ctx, a, r, teq[k], len(teq), park_same)
            if ratio is not None:
                ratios.append(ratio)
        res.append(eq)
        ev.append(f"N = {r.horizon}, {base.agent(a)} vs MPC: {why} → {_WORD[eq]}")
    v = verdict_from(res) if res else (UNDECIDABLE if left else NA)
    return v, _summary(res, long, left, ratios, teq), ev


def _by_trend(ctx: Context, long: list):
    """(verdict, summary) of the alternative: the gap shrinks with N (Kendall's τ)."""
    cells, _ = _cells(ctx, long)
    res, ev = [], []
    for a in sorted({a for a, _ in cells}, key=base.RL_AGENTS.index):
        tab_a, tab_m = base.table(ctx, "horizon", a), base.table(ctx, "horizon", "mpc")
        ns = [n for n in long if n in tab_a and n in tab_m]
        ratio = [base.median(tab_a[n] / tab_m[n]) for n in ns]
        if len(ns) < MIN_TREND_VALUES:
            res.append(None)
            continue
        tau, p = stats.kendalltau(ns, ratio)
        res.append(bool(tau < 0 and p < ALPHA))
        ev.append(f"{base.agent(a)}: median ratio RL/MPC "
                  + ", ".join(f"N = {n}: {base.num(x)}" for n, x in zip(ns, ratio, strict=True))
                  + f"; Kendall τ = {base.num(tau)}, p = {base.p_text(p)}")
    dec = [x for x in res if x is not None]
    return (verdict_from(res), f"gap shrinks with N for {sum(dec)} of {len(dec)} RL agents"
            + (" — " + "; ".join(ev) if ev else ""))


def claim_7(ctx: Context) -> ClaimResult:
    """At long N, RQL and SQL are indistinguishable from MPC (module docstring)."""
    if "mpc" not in ctx.agents or not any(a in ctx.agents for a in base.RL_AGENTS):
        return base.not_applicable(ctx, NUMBER, TEXT, "needs MPC and at least one of RQL, SQL",
                                   RULE)
    long = split_short_long(ctx.values("horizon"))[1]
    if not long:
        return base.not_applicable(ctx, NUMBER, TEXT, "N is not swept in this study", RULE)
    v, s, ev = _read(ctx, long, "tost", record_p=True)
    res = ClaimResult(NUMBER, ctx.text(TEXT), v, s, RULE, ev, {"": v})
    alts = [base.alt(f"mean difference t-CI within ±{EQUIVALENCE_MARGIN:.0%} (earlier rule)",
                *_read(ctx, long, "old")[:2]),
            base.alt("the gap shrinks with N (Kendall's τ)", *_by_trend(ctx, long)),
            base.alt("parking alone (McNemar p ≥ 0.05)", *_read(ctx, long, "parking")[:2])]
    return base.finish(res, alts)
