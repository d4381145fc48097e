"""Claim 6: SQL significantly outperforms RQL at N = HORIZON in cost and parking count.

Rule (project's), on the N slice at N = HORIZON with both SQL and RQL: cost part: HL(SQL −
RQL) < 0 and Wilcoxon p < 0.05; parking part: SQL-only parkings > RQL-only parkings and
McNemar p < 0.05 (both parts must hold: no correction needed); undecidable when a test cannot
reach p < 0.05. Verdict by `verdict_from` over the two parts.
Sensitivity alternatives: sign of the mean difference (the earlier rule), paired t-test on log
costs (geometric mean ratio), parked at the end.
"""

from __future__ import annotations

import numpy as np
from scipy import stats

from analysis.paper import base
from analysis.paper.base import ClaimResult, Context
from analysis.paper.verdicts import HOLDS, NOT_HOLD, UNDECIDABLE, verdict_from
from analysis.stats import ALPHA

NUMBER = 6
HORIZON = 3  # the paper: "at N = 3"
TEXT = f"SQL significantly outperforms RQL at N = {HORIZON} in cost and parking count"
RULE = (f"At N = {HORIZON}: cost part true if the HL estimate of SQL − RQL is < 0 with Wilcoxon "
        f"p < 0.05; parking part true if SQL parks more in the discordant pairs with McNemar "
        f"p < 0.05 (both parts must hold: no correction needed). Holds if both parts are "
        f"true, mixed if one, does not hold if none; undecidable with too few pairs.")
_WORDS = {True: "SQL better", False: "SQL not significantly better", None: "undecidable"}
_PART = {True: HOLDS, False: NOT_HOLD, None: UNDECIDABLE}


def _log_t(ctx: Context):
    """(cost part, text) by the paired t-test on log costs (a sensitivity alternative)."""
    tab_s = base.table(ctx, "horizon", "sql")[HORIZON]
    tab_r = base.table(ctx, "horizon", "rql")[HORIZON]
    ok = np.isfinite(tab_s) & np.isfinite(tab_r) & (tab_s > 0) & (tab_r > 0)
    d = np.log(tab_s[ok].to_numpy(float)) - np.log(tab_r[ok].to_numpy(float))
    if d.size < 2:
        return None, "log-ratio t-test: fewer than 2 pairs"
    t = stats.ttest_1samp(d, 0.0)
    return bool(t.pvalue < ALPHA and d.mean() < 0), (
        f"geometric mean ratio {base.num(float(np.exp(d.mean())))}, paired t-test on log costs "
        f"p = {base.p_text(float(t.pvalue))}")


def _cost(ctx: Context, r, stat: str):
    """(cost part: True / False / None, text) under `stat`: paired (the project's rule),
    old (the earlier rule: sign of the mean difference) or log-t."""
    if stat == "log-t":
        return _log_t(ctx)
    tc = base.row_test(r, "cost")
    tc.p_adj = tc.p
    if stat == "old":
        return (None if r.n_pairs < 2 else bool(r.mean_diff < 0 and r.wilcoxon_p < ALPHA),
                f"mean diff {base.num(r.mean_diff)}, Wilcoxon p = {base.p_text(r.wilcoxon_p)}")
    o = base.better(tc, 1)
    return None if o == "?" else o == "a", tc.text()


def _read(ctx: Context, r, stat: str, col: str):
    """(cost part, parking part, text) of the N = HORIZON row `r` under one reading."""
    if r.degenerate_a or r.degenerate_b:
        return None, None, "degenerate cell (flat objective): left out"
    cost, ctext = _cost(ctx, r, stat)
    tp = base.row_test(r, "park", col)
    tp.p_adj = tp.p
    o = base.better(tp, 1, False) if stat != "old" else ("a" if tp.p < ALPHA and tp.wins > tp.losses
                                                    else "=")
    park = None if o == "?" else o == "a"
    return cost, park, f"cost: {ctext}; parking ({col}): {tp.text(False)}"


def claim_6(ctx: Context) -> ClaimResult:
    """SQL beats RQL at N = HORIZON in cost and parking (module docstring)."""
    if "sql" not in ctx.agents or "rql" not in ctx.agents:
        return base.not_applicable(ctx, NUMBER, TEXT, "needs SQL and RQL", RULE)
    ps = base.paired_slice(ctx, "horizon", "sql", "rql")
    ps = ps[ps["horizon"] == HORIZON]
    if ps.empty:
        return base.not_applicable(ctx, NUMBER, TEXT, f"N = {HORIZON} is not in this study", RULE)
    r = next(ps.itertuples())
    cost, park, text = _read(ctx, r, "paired", "parked")
    v = verdict_from([cost, park]) if cost is not None or park is not None else UNDECIDABLE
    ev = [f"{text} → cost: {_WORDS[cost]}, parking: {_WORDS[park]}",
          f"parked SQL {r.a_parked} vs RQL {r.b_parked}; mean diff {base.num(r.mean_diff)}, "
          f"median diff {base.num(r.median_diff)}"]
    res = ClaimResult(NUMBER, ctx.text(TEXT), v, text, RULE, ev,
                      {"cost": _PART[cost], "parking": _PART[park]})

    def reading(stat, col):
        c, p, t = _read(ctx, r, stat, col)
        return verdict_from([c, p]), t

    alts = [base.alt("sign of the mean difference (earlier rule)", *reading("old", "parked")),
            base.alt("paired t-test on log costs", *reading("log-t", "parked")),
            base.alt("parked at the end", *reading("paired", "parked_at_end"))]
    return base.finish(res, alts)
