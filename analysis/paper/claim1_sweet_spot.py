"""Claim 1: a sweet spot in the sampling time δ.

Rule (project's): per agent, with i* the δ of the lowest median cost on the δ curve (at least
MIN_VALUES values): false if i* is an end; else the paired comparisons cost(δ_0) − cost(δ_i*)
and cost(δ_last) − cost(δ_i*) must both have HL > 0 and Holm-adjusted Wilcoxon p < 0.05
(family: every agent's two comparisons); undecidable if a comparison cannot reach that.
Verdict over agents by `verdict_from`.
Sensitivity alternatives: means with non-overlapping Student-t CIs (the earlier rule),
geometric means with t-CIs of the mean log, medians with seeded bootstrap CIs.
"""

from __future__ import annotations

import numpy as np

from analysis.design import fmt_value
from analysis.paper import base
from analysis.paper.base import ClaimResult, Context
from analysis.paper.verdicts import verdict_from
from analysis.stats import geo_mean_ci, mean_ci, median_boot_ci

NUMBER = 1
TEXT = ("too small δ gives higher cost; increasing δ helps up to a point, then cost grows again "
        "(a sweet spot)")
KEY = "sampling_time"
MIN_VALUES = 3  # a sweet spot needs an interior δ
RULE = (f"For each agent, on the δ curve (≥ {MIN_VALUES} values): the δ of the lowest median "
        f"cost lies strictly inside the range, and the smallest and the largest δ each cost more "
        f"than it in the pairs of runs (HL estimate > 0, Wilcoxon p < 0.05, Holm over agents × "
        f"both ends). Holds if true for all agents, mixed if for some.")


def _plan(ctx: Context):
    """Per agent: None (too few δ with a median cost) or (δ values, i*, test δ_0, test δ_last);
    the tests are None when i* is an end. Returns the plan and every test made."""
    tests, plan = [], {}
    for a in ctx.agents:
        tab = base.table(ctx, KEY, a)
        med = tab.median().to_numpy(float) if tab.shape[1] >= MIN_VALUES else None
        if med is None or not np.isfinite(med).all():
            plan[a] = None
            continue
        i = int(np.argmin(med))
        vals = list(tab.columns)
        if not 0 < i < len(vals) - 1:
            plan[a] = (vals, i, None, None)
            continue
        t0 = base.paired_cost(tab[vals[0]], tab[vals[i]])
        t1 = base.paired_cost(tab[vals[-1]], tab[vals[i]])
        tests += [t0, t1]
        plan[a] = (vals, i, t0, t1)
    return plan, tests


def _judge(ctx: Context, a: str, pl, m: int):
    """(sweet spot: True / False / None, evidence line) of one agent's plan."""
    if pl is None:
        return None, f"{base.agent(a)}: fewer than {MIN_VALUES} δ values with a median cost"
    c = base.curve(ctx, KEY, a)
    vals, i, t0, t1 = pl
    at = fmt_value(KEY, vals[i])
    if t0 is None:
        return False, (f"{base.agent(a)}: lowest median at the "
                       f"{'smallest' if i == 0 else 'largest'} δ ({at}); mean cost ± CI "
                       f"half-width: {base.points(c, KEY)}")
    # the end costs more: x − y > 0, i.e. the end is "worse"; `better` says 'b' then
    o0, o1 = base.better(t0, m), base.better(t1, m)
    res = None if "?" in (o0, o1) else (o0 == "b" and o1 == "b")
    return res, (f"{base.agent(a)}: lowest median at δ = {at}; smallest δ − δ*: {t0.text()}; "
                 f"largest δ − δ*: {t1.text()}; mean cost ± CI half-width: {base.points(c, KEY)}")


def claim_1(ctx: Context) -> ClaimResult:
    """Sweet spot in δ (module docstring). Needs δ swept with at least MIN_VALUES values."""
    if len(ctx.values(KEY)) < MIN_VALUES:
        return base.not_applicable(ctx, NUMBER, TEXT, f"δ is not swept over ≥ {MIN_VALUES} values "
                              f"in this study", RULE)
    plan, tests = _plan(ctx)
    base.adjust(tests)
    m = len(tests)
    res, ev = {}, []
    for a, pl in plan.items():
        res[a], line = _judge(ctx, a, pl, m)
        ev.append(line)
    v = verdict_from(res.values())
    out = ClaimResult(NUMBER, ctx.text(TEXT), v, base.count_line(res, "sweet spot")
                      + (f" ({base.MULTIPLICITY} over {m} tests)" if m else ""), RULE, ev, {"": v})
    alts = [base.alt("means, non-overlapping t-CIs (earlier rule)", *_by_interval(ctx, "mean")),
            base.alt("geometric means, t-CIs of the mean log", *_by_interval(ctx, "geo")),
            base.alt("medians, bootstrap 95 % CIs (seed 0)", *_by_interval(ctx, "median"))]
    return base.finish(out, alts)


# ------------------------------------------------------------------ sensitivity alternatives

def _centres(ctx: Context, a: str, stat: str):
    """Per δ: (centre, low, high) of the agent's costs under `stat` (mean, geo, median)."""
    c = base.curve(ctx, KEY, a)
    tab = base.table(ctx, KEY, a)
    out = []
    for v in c[KEY]:
        x = tab[v].to_numpy(float) if v in tab else np.array([])
        if stat == "mean":
            _, m, lo, hi, _ = mean_ci(x)
        elif stat == "geo":
            m, lo, hi = geo_mean_ci(x)
        else:
            m, lo, hi = median_boot_ci(x)
        out.append((m, lo, hi))
    return c[KEY].to_list(), out


def _by_interval(ctx: Context, stat: str):
    """Sweet spot read from interval estimates: the lowest centre is interior and both ends'
    intervals lie above its interval. Returns (verdict, numbers)."""
    res, nums = {}, []
    for a in ctx.agents:
        vals, st = _centres(ctx, a, stat)
        m = np.array([s[0] for s in st])
        if len(m) < MIN_VALUES or not np.isfinite(m).all():
            res[a] = None
            continue
        i, last = int(np.argmin(m)), len(m) - 1
        if not 0 < i < last:
            res[a] = False
        else:
            ok = [st[j][1] > st[i][2] if np.isfinite(st[j][1]) and np.isfinite(st[i][2])
                  else None for j in (0, last)]
            res[a] = None if None in ok else all(ok)
        ends = ", ".join(f"{fmt_value(KEY, vals[j])}: {base.num(st[j][0])} "
                         f"[{base.num(st[j][1])}, {base.num(st[j][2])}]"
                         for j in sorted({0, i, last}))
        nums.append(f"{base.agent(a)} min at δ = {fmt_value(KEY, vals[i])} " + ends)
    return verdict_from(res.values()), base.count_line(res, "sweet spot") + "; " + ", ".join(nums)
