"""Claim 4: performance improves with the horizon N, and at N = ALL_PARK_HORIZON every
controller parked in every trial.

Rule (project's), on the N curve (at least MIN_VALUES values):
(a) per agent: HL(cost(N_max) − cost(N_min)) < 0 with Holm-adjusted Wilcoxon p < 0.05
    (family: the agents) and P(N_max) ≥ P(N_min); part verdict by `verdict_from` (undecidable
    when no agent has two N values).
(b) holds iff every agent of the study has runs at N = ALL_PARK_HORIZON on the N slice and
    parked in all of them (parked at some time, whatever the status); undecidable if an agent
    lacks them.
Claim verdict: `combine_parts` of (a) and (b).
Sensitivity alternatives: (a) by means with non-overlapping t-CIs (the earlier rule), (a) by
Page's trend test over all N, (b) read as parked at the end.
"""

from __future__ import annotations

import numpy as np

from analysis.design import fixed_levels, fmt_value, on_slice
from analysis.paper import base
from analysis.paper.base import ClaimResult, Context
from analysis.paper.verdicts import HOLDS, NA, NOT_HOLD, UNDECIDABLE, combine_parts, verdict_from
from analysis.stats import ALPHA

NUMBER = 4
ALL_PARK_HORIZON = 5  # the paper: "at N = 5 all controllers parked in all trials"
TEXT = (f"performance improves with N; at N = {ALL_PARK_HORIZON} all controllers parked in all "
        f"trials")
KEY = "horizon"
MIN_VALUES = 2
RULE = (f"Part (a), per agent on the N curve: the runs cost less at the largest N than at the "
        f"smallest (HL < 0, Wilcoxon p < 0.05, Holm over agents) and the parking count does "
        f"not drop. Part (b): at N = {ALL_PARK_HORIZON} every agent of the study parked in "
        f"every run. Holds if both parts hold.")


def _separated(m1, half1, m2, half2) -> bool | None:
    """m1 > m2 with non-overlapping 95 % CIs of half-widths half1, half2 (None if a CI is
    undefined)."""
    if not (np.isfinite(half1) and np.isfinite(half2)):
        return None
    return bool(m1 - m2 > half1 + half2)


def _plan(ctx: Context, stat: str):
    """Per agent: None (too few N) or (costs, parked at N_min, at N_max, paired test or None)."""
    plan, tests = {}, []
    for a in ctx.agents:
        tab = base.table(ctx, KEY, a)
        park = base.table(ctx, KEY, a, "parked")
        if tab.shape[1] < MIN_VALUES:
            plan[a] = None
            continue
        p0, p1 = int(park.iloc[:, 0].sum()), int(park.iloc[:, -1].sum())
        t = base.paired_cost(tab.iloc[:, -1], tab.iloc[:, 0]) if stat == "paired" else None
        if t is not None:
            tests.append(t)
        plan[a] = (tab, p0, p1, t)
    return plan, tests


def _one(ctx: Context, a: str, pl, stat: str, m: int):
    """(improves: True / False / None, what decides it) of one agent's plan."""
    tab, p0, p1, t = pl
    if stat == "paired":  # the project's rule
        o = base.better(t, m)
        return None if o == "?" else bool(o == "a" and p1 >= p0), t.text()
    if stat == "page":
        L, p = base.trend(tab)
        return (None if not np.isfinite(p) else bool(p < ALPHA and p1 >= p0),
                f"Page L = {base.num(L)}, p = {base.p_text(p)}")
    c = base.curve(ctx, KEY, a)  # "mean": the earlier rule
    m0, half0, m1, half1 = (c["mean_cost"].iloc[0], c["ci_half"].iloc[0],
                            c["mean_cost"].iloc[-1], c["ci_half"].iloc[-1])
    sep = _separated(m0, half0, m1, half1)
    return (None if sep is None else bool(sep and p1 >= p0),
            f"mean {base.ci_text(m0, half0)} → {base.ci_text(m1, half1)}")


def _part_a(ctx: Context, stat: str):
    plan, tests = _plan(ctx, stat)
    base.adjust(tests)
    res, ev = {}, []
    for a, pl in plan.items():
        if pl is None:
            res[a] = None
            ev.append(f"(a) {base.agent(a)}: fewer than {MIN_VALUES} N values")
            continue
        res[a], what = _one(ctx, a, pl, stat, len(tests))
        tab, p0, p1, _ = pl
        n0, n1 = fmt_value(KEY, tab.columns[0]), fmt_value(KEY, tab.columns[-1])
        ev.append(f"(a) {base.agent(a)}: N = {n0} → {n1}: {what}; parked {p0} → {p1}")
    return verdict_from(res.values()), base.count_line(res, "clear improvement"), ev


def _part_b(ctx: Context, col: str):
    sl = on_slice(ctx.runs, fixed_levels(ctx.runs, KEY))
    at = sl[sl[KEY] == ALL_PARK_HORIZON]
    n = ALL_PARK_HORIZON
    if at.empty:
        return NA, f"N = {n} not in the study"
    full = {a: (int(g[col].sum()), len(g)) for a, g in at.groupby("agent")}
    lacking = [a for a in ctx.agents if a not in full]
    counts = ", ".join(f"{base.agent(a)} {p}/{k}" for a, (p, k) in full.items())
    if any(p < k for p, k in full.values()):
        return NOT_HOLD, f"at N = {n} parked {counts}"
    if lacking:
        return UNDECIDABLE, (f"at N = {n} parked {counts}; no runs at N = {n} for "
                             f"{', '.join(map(base.agent, lacking))}")
    return HOLDS, f"at N = {n} parked {counts}"


def _summary(va: str, sa: str, ev: list[str], vb: str, sb: str) -> str:
    return f"(a) {va}: {sa} [{'; '.join(e[4:] for e in ev)}]; (b) {vb}: {sb}"


def claim_4(ctx: Context) -> ClaimResult:
    """Performance improves with N; all park at N = ALL_PARK_HORIZON (module docstring)."""
    if len(ctx.values(KEY)) < MIN_VALUES:
        return base.not_applicable(ctx, NUMBER, TEXT, "N is not swept in this study", RULE)
    va, sa, ev = _part_a(ctx, "paired")
    if va == NA:
        va = UNDECIDABLE
    vb, sb = _part_b(ctx, "parked")
    summary = _summary(va, sa, ev, vb, sb)
    ev.append(f"(b) {sb}")
    res = ClaimResult(NUMBER, ctx.text(TEXT), combine_parts([va, vb]), summary, RULE, ev,
                      {"a": va, "b": vb})

    def reading(stat, col):
        a_, sa_, ea_ = _part_a(ctx, stat)
        b_, sb_ = _part_b(ctx, col)
        return combine_parts([a_, b_]), _summary(a_, sa_, ea_, b_, sb_)

    alts = [base.alt("(a) means, non-overlapping t-CIs (earlier rule)", *reading("mean", "parked")),
            base.alt("(a) Page's trend test over all N", *reading("page", "parked")),
            base.alt("(b) parked at the end", *reading("paired", "parked_at_end"))]
    return base.finish(res, alts)
