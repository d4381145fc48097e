"""Claim 3: a larger step multiplier s slightly improves both cost and parking count.

Rule (project's): per agent on the s curve (at least MIN_VALUES values): true iff
HL(cost(s_max) − cost(s_min)) < 0 over the paired runs ('slightly': no significance required)
and P(s_max) ≥ P(s_min). Verdict over agents by `verdict_from`.
Sensitivity alternatives: means at the ends (the earlier rule), geometric means at the ends,
Page's trend test over all s (p < 0.05) with parking not lower.
"""

from __future__ import annotations

import numpy as np

from analysis.paper import base
from analysis.paper.base import ClaimResult, Context
from analysis.paper.verdicts import verdict_from
from analysis.stats import ALPHA, geo_mean_ci, mean_ci

NUMBER = 3
TEXT = "increasing s slightly improves both cost and parking count"
KEY = "step_multiplier"
MIN_VALUES = 2
RULE = ("For each agent, on the s curve: the runs cost less at the largest s than at the "
        "smallest (HL estimate of the paired difference < 0; 'slightly': no significance "
        "required) and the parking count does not drop. Holds if true for all agents.")


def _one(ctx: Context, a: str, stat: str):
    """(improves: True / False / None, evidence line) of one agent under one reading."""
    tab = base.table(ctx, KEY, a)
    park = base.table(ctx, KEY, a, "parked")
    if tab.shape[1] < MIN_VALUES:
        return None, f"{base.agent(a)}: fewer than {MIN_VALUES} s values"
    p0, p1 = int(park.iloc[:, 0].sum()), int(park.iloc[:, -1].sum())
    x0, x1 = tab.iloc[:, 0].to_numpy(float), tab.iloc[:, -1].to_numpy(float)
    if stat == "paired":  # the project's rule
        t = base.paired_cost(x1, x0)
        res = None if t.n == 0 else bool(t.est < 0 and p1 >= p0)
        what = f"largest − smallest s: {t.text()}"
    elif stat == "page":
        L, p = base.trend(tab)
        res = None if not np.isfinite(p) else bool(p < ALPHA and p1 >= p0)
        what = f"Page L = {base.num(L)}, p = {base.p_text(p)} (cost falling with s)"
    else:  # "mean" (the earlier rule) or "geo"
        f = (lambda x: mean_ci(x)[1]) if stat == "mean" else (lambda x: geo_mean_ci(x)[0])
        m0, m1 = f(x0), f(x1)
        res = None if not (np.isfinite(m0) and np.isfinite(m1)) else bool(m1 < m0 and p1 >= p0)
        what = f"{'mean' if stat == 'mean' else 'geometric mean'} {base.num(m0)} → {base.num(m1)}"
    return res, f"{base.agent(a)}: {what}; parked {p0} → {p1}"


def _read(ctx: Context, stat: str):
    res, ev = {}, []
    for a in ctx.agents:
        res[a], line = _one(ctx, a, stat)
        ev.append(line)
    return verdict_from(res.values()), base.count_line(res, "cost and parking improve with s"), ev


def claim_3(ctx: Context) -> ClaimResult:
    """Larger s slightly improves cost and parking (module docstring)."""
    if len(ctx.values(KEY)) < MIN_VALUES:
        return base.not_applicable(ctx, NUMBER, TEXT, "s is not swept in this study", RULE)
    v, s, ev = _read(ctx, "paired")
    s += " — " + "; ".join(ev)
    for a in ctx.agents:
        ev.append(f"{base.agent(a)} curve: {base.points(base.curve(ctx, KEY, a), KEY)}")
    res = ClaimResult(NUMBER, ctx.text(TEXT), v, s, RULE, ev, {"": v})

    def reading(stat):
        v_, s_, e_ = _read(ctx, stat)
        return v_, s_ + " — " + "; ".join(e_)

    alts = [base.alt("means at the ends (earlier rule)", *reading("mean")),
            base.alt("geometric means at the ends", *reading("geo")),
            base.alt("Page's trend test over all s, p < 0.05", *reading("page"))]
    return base.finish(res, alts)
