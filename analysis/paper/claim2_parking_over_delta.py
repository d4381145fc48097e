"""Claim 2: the parking count over δ rises, then falls (the tendency of claim 1).

Rule (project's): per agent on the δ curve (at least MIN_VALUES values), with i the interior δ
of the most runs that parked at some time: true iff McNemar(δ_i vs δ_0) and McNemar(δ_i vs
δ_last) both favour δ_i with Holm-adjusted p < 0.05 (family: every agent's two tests). Verdict
over agents by `verdict_from`.
Sensitivity alternatives: counts compared without a test (the earlier rule); parked at the end.
"""

from __future__ import annotations

import numpy as np

from analysis.design import fmt_value
from analysis.paper import base
from analysis.paper.base import ClaimResult, Context
from analysis.paper.verdicts import verdict_from

NUMBER = 2
TEXT = "parking count follows a similar tendency over δ"
KEY = "sampling_time"
MIN_VALUES = 3  # an interior δ
RULE = (f"For each agent, on the δ curve (≥ {MIN_VALUES} values): the interior δ with the most "
        f"parked runs parks more often than both the smallest and the largest δ in the pairs of "
        f"runs (McNemar p < 0.05, Holm over agents × both ends). Holds if true for all agents.")


def _plan(ctx: Context, col: str):
    """Per agent: None (too few δ) or (δ values, interior peak i, counts, the two tests)."""
    plan = {}
    for a in ctx.agents:
        tab = base.table(ctx, KEY, a, col)
        if tab.shape[1] < MIN_VALUES:
            plan[a] = None
            continue
        cnt = tab.sum().to_numpy(float)
        i = 1 + int(np.argmax(cnt[1:-1]))
        vals = list(tab.columns)
        plan[a] = (vals, i, cnt, base.paired_park(tab[vals[i]], tab[vals[0]]),
                   base.paired_park(tab[vals[i]], tab[vals[-1]]))
    return plan


def _read(ctx: Context, col: str, test: bool):
    """(verdict, summary, evidence) with the McNemar tests (`test`) or the bare counts."""
    plan = _plan(ctx, col)
    tests = [t for pl in plan.values() if pl is not None for t in pl[3:]] if test else []
    base.adjust(tests)
    m = len(tests)
    res, ev = {}, []
    for a, pl in plan.items():
        if pl is None:
            res[a] = None
            ev.append(f"{base.agent(a)}: fewer than {MIN_VALUES} δ values")
            continue
        vals, i, cnt, t0, t1 = pl
        if test:
            o = (base.better(t0, m, False), base.better(t1, m, False))
            res[a] = None if "?" in o else o == ("a", "a")
            tail = f"; vs smallest δ: {t0.text(False)}; vs largest δ: {t1.text(False)}"
        else:  # the earlier rule: the counts alone
            res[a] = bool(cnt[i] > cnt[0] and cnt[i] > cnt[-1])
            tail = ""
        counts = ", ".join(f"{fmt_value(KEY, v)}: {int(c)}" for v, c in zip(vals, cnt,
                                                                             strict=True))
        ev.append(f"{base.agent(a)}: {col} {counts} → interior max {int(cnt[i])} at "
                  f"δ = {fmt_value(KEY, vals[i])} vs ends "
                  f"{int(cnt[0])}, {int(cnt[-1])}{tail}")
    return verdict_from(res.values()), base.count_line(res, "parking peak inside the δ range"), ev


def claim_2(ctx: Context) -> ClaimResult:
    """Parking peak inside the δ range (module docstring)."""
    if len(ctx.values(KEY)) < MIN_VALUES:
        return base.not_applicable(ctx, NUMBER, TEXT, f"δ is not swept over ≥ {MIN_VALUES} values "
                              f"in this study", RULE)
    v, s, ev = _read(ctx, "parked", True)
    res = ClaimResult(NUMBER, ctx.text(TEXT), v, s + " — " + "; ".join(ev), RULE, ev, {"": v})

    def reading(col, test):
        v_, s_, e_ = _read(ctx, col, test)
        return v_, s_ + " — " + "; ".join(e_)

    alts = [base.alt("counts without a test (earlier rule)", *reading("parked", False)),
            base.alt("parked at the end, McNemar", *reading("parked_at_end", True)),
            base.alt("parked at the end, counts", *reading("parked_at_end", False))]
    return base.finish(res, alts)
