"""The paper's seven claims ("Results and discussion"), each decided on one study's numbers.

Every claim has a decision rule (the docstring of its `claim_<k>` function) that returns a
verdict: "holds", "does not hold", "mixed", "undecidable" (the data cannot decide: too few runs
for the test to reach p < 0.05, a part not applicable, runs missing) or "not applicable" (the
study does not sweep the key the claim is about, or lacks an agent it needs). Conventions:

* A curve of key k is read on the slice of the study where the other two keys are at their
  fixed levels (analysis.design.fixed_levels). Run j starts in the same state at every
  configuration, so runs are paired by run index both between agents and between the values of
  a key.
* One paired statistic decides a comparison: the Hodges–Lehmann (HL) estimate of the paired
  differences gives direction and size, the two-sided Wilcoxon signed-rank test the
  significance (level 0.05); parking comparisons: exact McNemar on the discordant pairs. Where
  a claim pools several tests (agents, cells), their p-values are Holm-adjusted within the
  claim (part). A test whose smallest attainable p (analysis.stats.min_p of the pairs) is not
  below 0.05 / (number of pooled tests) cannot decide: its result is undecidable.
* "Short"/"long" values of a key: strictly below / above the median of its distinct values.
* Over agents or cells: holds if true for all, does not hold if for none, mixed otherwise;
  undecidable if the undecided ones could change that (analysis.verdicts).
* Claims comparing agents (5, 6, 7) leave out degenerate cells (an agent whose objective was
  flat at every solve, analysis.stats.is_degenerate) and say so.
* Each claim also carries a rule-sensitivity table: the verdict under the project's rule and
  under defensible alternatives, with a line saying whether the verdict is robust to the rule.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np
import pandas as pd
from scipy import stats

from analysis.design import SYMBOLS, fixed_levels, fmt_value, on_slice, split_short_long, swept_keys
from analysis.load import agents_in
from analysis.stats import (
    ALPHA,
    geo_mean_ci,
    hodges_lehmann,
    holm,
    mcnemar_p,
    mean_ci,
    median_boot_ci,
    min_p,
    tost_log_ratio,
    wilcoxon_p,
)
from analysis.verdicts import (
    HOLDS,
    MIXED,
    NA,
    NOT_HOLD,
    UNDECIDABLE,
    VERDICTS,
    across_studies,
    cells_verdict,
    combine_parts,
    old_cells_verdict,
    robustness_line,
    verdict_from,
)

__all__ = ["HOLDS", "MIXED", "NA", "NOT_HOLD", "UNDECIDABLE", "VERDICTS", "combine_parts",
           "verdict_from"]

# Claim 7: RL and MPC are "indistinguishable" in cost when the paired cost ratio RL / MPC lies
# within 1 ± this fraction (an equivalence margin).
EQUIVALENCE_MARGIN = 0.05
MULTIPLICITY = "Holm"

CLAIM_TEXTS = {
    1: "too small δ gives higher cost; increasing δ helps up to a point, then cost grows again "
       "(a sweet spot)",
    2: "parking count follows a similar tendency over δ",
    3: "increasing s slightly improves both cost and parking count",
    4: "performance improves with N; at N = 5 all controllers parked in all trials",
    5: "RQL and SQL generally outperform MPC at shorter sampling times and horizons; far superior "
       "parking vs s",
    6: "SQL significantly outperforms RQL at N = 3 in cost and parking count",
    7: "at long horizons the RL agents become indistinguishable from MPC",
}

RL_AGENTS = ("rql", "sql")


@dataclass
class ClaimResult:
    number: int
    claim: str
    verdict: str
    summary: str  # one line: the numbers that decide it
    rule: str  # the decision rule in one or two sentences
    evidence: list[str] = field(default_factory=list)  # one line per agent / cell / part
    parts: dict = field(default_factory=dict)  # part name -> verdict ("" for a single part)
    sensitivity: list = field(default_factory=list)  # {rule, verdict, numbers}, project's first
    robustness: str = ""

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class Context:
    """What the claims are decided on: the runs of one config variant, their summary and paired
    comparisons (analysis.stats.summarize / paired_comparisons of those runs), and the missing
    runs (analysis.completeness.missing_runs)."""

    runs: pd.DataFrame
    summary: pd.DataFrame
    paired: pd.DataFrame
    missing: pd.DataFrame | None = None
    # Holm-adjusted p of the cells the claims pool: (comparison, δ, s, N, what) -> (p, family)
    adjusted: dict = field(default_factory=dict)

    @property
    def agents(self) -> list[str]:
        return agents_in(self.runs)

    @property
    def swept(self) -> list[str]:
        return swept_keys(self.runs)

    def values(self, key: str) -> list:
        return sorted(self.runs[key].unique())


# ------------------------------------------------------------------------------- helpers

def _c(x) -> str:
    if x is None or not np.isfinite(x):
        return "n/a"
    return f"{x:.4g}"


def _ci(m: float, half_width: float) -> str:
    return f"{_c(m)} ± {_c(half_width)}" if np.isfinite(half_width) else f"{_c(m)} (no CI)"


def _p(p) -> str:
    if p is None or not np.isfinite(p):
        return "n/a"
    return f"{p:.2g}" if p >= 1e-3 else f"{p:.1e}"


def _agent(a: str) -> str:
    return a.upper()


def _na(number: int, reason: str, rule: str) -> ClaimResult:
    return ClaimResult(number, CLAIM_TEXTS[number], NA, reason, rule, [], {"": NA},
                       [{"rule": "project's rule", "verdict": NA, "numbers": reason}],
                       "not applicable under every rule")


def _count_line(results: dict, what: str) -> str:
    dec = {a: r for a, r in results.items() if r is not None}
    yes = [_agent(a) for a, r in dec.items() if r]
    und = [_agent(a) for a, r in results.items() if r is None]
    s = f"{what} for {len(yes)} of {len(dec)} agents" + (f" ({', '.join(yes)})" if yes else "")
    if und:
        s += f"; undecidable: {', '.join(und)}"
    return s


def _curve(ctx: Context, key: str, agent: str) -> pd.DataFrame:
    sl = on_slice(ctx.summary, fixed_levels(ctx.runs, key))
    return sl[sl["agent"] == agent].sort_values(key).reset_index(drop=True)


def _points(curve: pd.DataFrame, key: str, col: str = "cost") -> str:
    out = []
    for r in curve.itertuples():
        v = fmt_value(key, getattr(r, key))
        if col == "cost":
            out.append(f"{v}: {_ci(r.mean_cost, r.ci_half)}")
        else:
            out.append(f"{v}: {getattr(r, col)}/{r.runs}")
    return "; ".join(out)


def _separated(m1, half1, m2, half2) -> bool | None:
    """m1 > m2 with non-overlapping 95 % CIs of half-widths half1, half2 (None if a CI is
    undefined)."""
    if not (np.isfinite(half1) and np.isfinite(half2)):
        return None
    return bool(m1 - m2 > half1 + half2)


def _table(ctx: Context, key: str, agent: str, col: str = "total_cost") -> pd.DataFrame:
    """Runs × values of `key` on the key's slice: ok costs (col total_cost, NaN when not ok)
    or a parking column (every run)."""
    sl = on_slice(ctx.runs, fixed_levels(ctx.runs, key))
    sl = sl[sl["agent"] == agent]
    if col == "total_cost":
        sl = sl.assign(total_cost=sl["total_cost"].where(
            (sl["status"] == "ok") & np.isfinite(sl["total_cost"])))
    else:
        sl = sl.assign(**{col: sl[col].astype(float)})
    return sl.pivot_table(index="run", columns=key, values=col, aggfunc="first", dropna=False)


@dataclass
class Paired:
    """One paired comparison x − y (costs) or x vs y (parking)."""

    n: int
    est: float  # HL estimate of x − y (costs), or x-only − y-only discordant count (parking)
    p: float
    min_p: float
    wins: int  # x better (cheaper / parks when y does not)
    losses: int
    ties: int
    p_adj: float = math.nan
    family: int = 1  # tests pooled with this one (Holm); 1: not pooled

    def decidable(self, m: int = 1) -> bool:
        return self.n > 0 and self.min_p < ALPHA / max(m, 1)

    def text(self, cost: bool = True) -> str:
        adj = (f", {MULTIPLICITY} p = {_p(self.p_adj)} (of {self.family})"
               if np.isfinite(self.p_adj) and self.family > 1 else "")
        if cost:
            return (f"HL {_c(self.est)}, wins {self.wins}:{self.losses} (ties {self.ties}, "
                    f"n = {self.n}), Wilcoxon p = {_p(self.p)}{adj}")
        return (f"discordant {self.wins}:{self.losses} (n = {self.n}), McNemar p = "
                f"{_p(self.p)}{adj}")


def paired_cost(x, y) -> Paired:
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    d = x[ok] - y[ok]
    n = int(d.size)
    return Paired(n, hodges_lehmann(d), wilcoxon_p(d), min_p(n), int(np.sum(d < 0)),
                  int(np.sum(d > 0)), int(np.sum(d == 0)))


def paired_park(x, y) -> Paired:
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    xa, ya = x[ok] > 0.5, y[ok] > 0.5
    xo, yo = int(np.sum(xa & ~ya)), int(np.sum(ya & ~xa))
    return Paired(int(ok.sum()), float(xo - yo), mcnemar_p(xo, yo), min_p(int(ok.sum())), xo,
                  yo, int(ok.sum()) - xo - yo)


def _adjust(tests: list[Paired], correct: bool = True) -> None:
    adj = holm([t.p for t in tests]) if correct else [t.p for t in tests]
    for t, a in zip(tests, adj, strict=True):
        t.p_adj = float(a)
        t.family = len(tests) if correct else 1


def _better(t: Paired, m: int, smaller_is_better: bool = True) -> str:
    """'a' x significantly better, 'b' y, '=' neither, '?' undecidable (Holm-adjusted p)."""
    if not t.decidable(m) or not np.isfinite(t.p_adj):
        return "?"
    if t.p_adj >= ALPHA or t.est == 0:
        return "="
    return "a" if (t.est < 0) == smaller_is_better else "b"


def _alt(rule: str, verdict: str, numbers: str) -> dict:
    return {"rule": rule, "verdict": verdict, "numbers": numbers}


def _finish(res: ClaimResult, alts: list[dict], main: str | None = None) -> ClaimResult:
    res.sensitivity = [_alt("project's rule", main or res.verdict, res.summary), *alts]
    res.robustness = robustness_line(res.sensitivity)
    return res


# ------------------------------------------------------------------------------- claim 1

_RULE_1 = ("For each agent, on the δ curve (≥ 3 values): the δ of the lowest median cost lies "
           "strictly inside the range, and the smallest and the largest δ each cost more than it "
           "in the pairs of runs (HL estimate > 0, Wilcoxon p < 0.05, Holm over agents × both "
           "ends). Holds if true for all agents, mixed if for some.")


def _c1_stat(ctx, a, stat):
    """Per δ: (centre, low, high) of the agent's costs under `stat` (mean, geo, median)."""
    c = _curve(ctx, "sampling_time", a)
    tab = _table(ctx, "sampling_time", a)
    out = []
    for v in c["sampling_time"]:
        x = tab[v].to_numpy(float) if v in tab else np.array([])
        if stat == "mean":
            _, m, lo, hi, _ = mean_ci(x)
        elif stat == "geo":
            m, lo, hi = geo_mean_ci(x)
        else:
            m, lo, hi = median_boot_ci(x)
        out.append((m, lo, hi))
    return c["sampling_time"].to_list(), out


def _c1_interval(ctx, stat):
    res, nums = {}, []
    for a in ctx.agents:
        vals, st = _c1_stat(ctx, a, stat)
        m = np.array([s[0] for s in st])
        if len(m) < 3 or not np.isfinite(m).all():
            res[a] = None
            continue
        i, last = int(np.argmin(m)), len(m) - 1
        if not 0 < i < last:
            res[a] = False
        else:
            ok = [st[j][1] > st[i][2] if np.isfinite(st[j][1]) and np.isfinite(st[i][2])
                  else None for j in (0, last)]
            res[a] = None if None in ok else all(ok)
        nums.append(f"{_agent(a)} min at δ = {fmt_value('sampling_time', vals[i])} "
                    + ", ".join(f"{fmt_value('sampling_time', vals[j])}: {_c(st[j][0])} "
                                f"[{_c(st[j][1])}, {_c(st[j][2])}]" for j in sorted({0, i, last})))
    return verdict_from(res.values()), _count_line(res, "sweet spot") + "; " + ", ".join(nums)


def claim_1(ctx: Context) -> ClaimResult:
    """Sweet spot in δ. Needs δ swept with at least 3 values.

    Per agent, with i* the δ of the lowest median cost: false if i* is an end; else the paired
    comparisons cost(δ_0) − cost(δ_i*) and cost(δ_last) − cost(δ_i*) must both have HL > 0 and
    Holm-adjusted Wilcoxon p < 0.05 (family: every agent's two comparisons); undecidable if a
    comparison cannot reach that. Verdict over agents by `verdict_from`.
    Alternatives: means with non-overlapping Student-t CIs (the earlier rule), geometric means
    with t-CIs of the mean log, medians with seeded bootstrap CIs.
    """
    key = "sampling_time"
    if len(ctx.values(key)) < 3:
        return _na(1, "δ is not swept over ≥ 3 values in this study", _RULE_1)
    tests, plan = [], {}
    for a in ctx.agents:
        tab = _table(ctx, key, a)
        if tab.shape[1] < 3:
            plan[a] = None
            continue
        med = tab.median().to_numpy(float)
        if not np.isfinite(med).all():
            plan[a] = None
            continue
        i = int(np.argmin(med))
        vals = list(tab.columns)
        if not 0 < i < len(vals) - 1:
            plan[a] = (vals, i, None, None)
            continue
        t0 = paired_cost(tab[vals[0]], tab[vals[i]])
        t1 = paired_cost(tab[vals[-1]], tab[vals[i]])
        tests += [t0, t1]
        plan[a] = (vals, i, t0, t1)
    _adjust(tests)
    m = len(tests)
    res, ev = {}, []
    for a, pl in plan.items():
        c = _curve(ctx, key, a)
        if pl is None:
            res[a] = None
            ev.append(f"{_agent(a)}: fewer than 3 δ values with a median cost")
            continue
        vals, i, t0, t1 = pl
        at = fmt_value(key, vals[i])
        if t0 is None:
            res[a] = False
            ev.append(f"{_agent(a)}: lowest median at the {'smallest' if i == 0 else 'largest'} "
                      f"δ ({at}); mean cost ± CI half-width: {_points(c, key)}")
            continue
        # the end costs more: x − y > 0, i.e. the end is "worse"; `_better` says 'b' then
        o0, o1 = _better(t0, m), _better(t1, m)
        res[a] = None if "?" in (o0, o1) else (o0 == "b" and o1 == "b")
        ev.append(f"{_agent(a)}: lowest median at δ = {at}; smallest δ − δ*: {t0.text()}; "
                  f"largest δ − δ*: {t1.text()}; mean cost ± CI half-width: {_points(c, key)}")
    res_ = ClaimResult(1, CLAIM_TEXTS[1], verdict_from(res.values()),
                       _count_line(res, "sweet spot")
                       + (f" ({MULTIPLICITY} over {m} tests)" if m else ""),
                       _RULE_1, ev, {"": verdict_from(res.values())})
    alts = [_alt("means, non-overlapping t-CIs (earlier rule)", *_c1_interval(ctx, "mean")),
            _alt("geometric means, t-CIs of the mean log", *_c1_interval(ctx, "geo")),
            _alt("medians, bootstrap 95 % CIs (seed 0)", *_c1_interval(ctx, "median"))]
    return _finish(res_, alts)


# ------------------------------------------------------------------------------- claim 2

_RULE_2 = ("For each agent, on the δ curve (≥ 3 values): the interior δ with the most parked runs "
           "parks more often than both the smallest and the largest δ in the pairs of runs "
           "(McNemar p < 0.05, Holm over agents × both ends). Holds if true for all agents.")


def _c2(ctx: Context, col: str, test: bool):
    key = "sampling_time"
    tests, plan = [], {}
    for a in ctx.agents:
        tab = _table(ctx, key, a, col)
        if tab.shape[1] < 3:
            plan[a] = None
            continue
        cnt = tab.sum().to_numpy(float)
        i = 1 + int(np.argmax(cnt[1:-1]))
        vals = list(tab.columns)
        t0 = paired_park(tab[vals[i]], tab[vals[0]])
        t1 = paired_park(tab[vals[i]], tab[vals[-1]])
        if test:
            tests += [t0, t1]
        plan[a] = (vals, i, cnt, t0, t1)
    _adjust(tests)
    m = len(tests)
    res, ev = {}, []
    for a, pl in plan.items():
        if pl is None:
            res[a] = None
            ev.append(f"{_agent(a)}: fewer than 3 δ values")
            continue
        vals, i, cnt, t0, t1 = pl
        if test:
            o = (_better(t0, m, False), _better(t1, m, False))
            res[a] = None if "?" in o else o == ("a", "a")
            tail = f"; vs smallest δ: {t0.text(False)}; vs largest δ: {t1.text(False)}"
        else:
            res[a] = bool(cnt[i] > cnt[0] and cnt[i] > cnt[-1])
            tail = ""
        counts = ", ".join(f"{fmt_value(key, v)}: {int(c)}" for v, c in zip(vals, cnt,
                                                                             strict=True))
        ev.append(f"{_agent(a)}: {col} {counts} → interior max {int(cnt[i])} at "
                  f"δ = {fmt_value(key, vals[i])} vs ends "
                  f"{int(cnt[0])}, {int(cnt[-1])}{tail}")
    return verdict_from(res.values()), _count_line(res, "parking peak inside the δ range"), ev


def claim_2(ctx: Context) -> ClaimResult:
    """Parking count over δ rises, then falls. Needs δ swept with at least 3 values.

    Per agent, with i the interior δ of the most runs that parked at some time: true iff
    McNemar(δ_i vs δ_0) and McNemar(δ_i vs δ_last) both favour δ_i with Holm-adjusted
    p < 0.05 (family: every agent's two tests). Verdict over agents by `verdict_from`.
    Alternatives: counts compared without a test (the earlier rule); parked at the end.
    """
    if len(ctx.values("sampling_time")) < 3:
        return _na(2, "δ is not swept over ≥ 3 values in this study", _RULE_2)
    v, s, ev = _c2(ctx, "parked", True)
    s += " — " + "; ".join(ev)
    res = ClaimResult(2, CLAIM_TEXTS[2], v, s, _RULE_2, ev, {"": v})
    def alt(col, test):
        v_, s_, e_ = _c2(ctx, col, test)
        return v_, s_ + " — " + "; ".join(e_)

    alts = [_alt("counts without a test (earlier rule)", *alt("parked", False)),
            _alt("parked at the end, McNemar", *alt("parked_at_end", True)),
            _alt("parked at the end, counts", *alt("parked_at_end", False))]
    return _finish(res, alts)


# ------------------------------------------------------------------------------- claim 3

_RULE_3 = ("For each agent, on the s curve: the runs cost less at the largest s than at the "
           "smallest (HL estimate of the paired difference < 0; 'slightly': no significance "
           "required) and the parking count does not drop. Holds if true for all agents.")


def _trend(tab: pd.DataFrame, decreasing: bool = True) -> tuple[float, float]:
    """Page's trend test over the columns (blocks: runs with a value in every column; ranks of
    the cost within a run). Returns (L, p) for costs falling along the columns."""
    x = tab.dropna().to_numpy(float)
    if x.shape[0] < 2 or x.shape[1] < 3:
        return math.nan, math.nan
    r = stats.page_trend_test(-x if decreasing else x)
    return float(r.statistic), float(r.pvalue)


def _c3(ctx: Context, stat: str):
    key = "step_multiplier"
    res, ev = {}, []
    for a in ctx.agents:
        tab = _table(ctx, key, a)
        park = _table(ctx, key, a, "parked")
        if tab.shape[1] < 2:
            res[a] = None
            ev.append(f"{_agent(a)}: fewer than 2 s values")
            continue
        p0, p1 = int(park.iloc[:, 0].sum()), int(park.iloc[:, -1].sum())
        x0, x1 = tab.iloc[:, 0].to_numpy(float), tab.iloc[:, -1].to_numpy(float)
        if stat == "paired":
            t = paired_cost(x1, x0)
            res[a] = None if t.n == 0 else bool(t.est < 0 and p1 >= p0)
            what = f"largest − smallest s: {t.text()}"
        elif stat == "page":
            L, p = _trend(tab)
            res[a] = None if not np.isfinite(p) else bool(p < ALPHA and p1 >= p0)
            what = f"Page L = {_c(L)}, p = {_p(p)} (cost falling with s)"
        else:
            f = (lambda x: mean_ci(x)[1]) if stat == "mean" else (lambda x: geo_mean_ci(x)[0])
            m0, m1 = f(x0), f(x1)
            res[a] = None if not (np.isfinite(m0) and np.isfinite(m1)) else bool(
                m1 < m0 and p1 >= p0)
            what = f"{'mean' if stat == 'mean' else 'geometric mean'} {_c(m0)} → {_c(m1)}"
        ev.append(f"{_agent(a)}: {what}; parked {p0} → {p1}")
    return verdict_from(res.values()), _count_line(res, "cost and parking improve with s"), ev


def claim_3(ctx: Context) -> ClaimResult:
    """Larger s slightly improves cost and parking. Needs s swept (≥ 2 values).

    Per agent: true iff HL(cost(s_max) − cost(s_min)) < 0 over the paired runs and
    P(s_max) ≥ P(s_min). Verdict by `verdict_from`. Alternatives: means (the earlier rule),
    geometric means, Page's trend test over all s (p < 0.05) with parking not lower.
    """
    key = "step_multiplier"
    if len(ctx.values(key)) < 2:
        return _na(3, "s is not swept in this study", _RULE_3)
    v, s, ev = _c3(ctx, "paired")
    s += " — " + "; ".join(ev)
    for a in ctx.agents:
        ev.append(f"{_agent(a)} curve: {_points(_curve(ctx, key, a), key)}")
    res = ClaimResult(3, CLAIM_TEXTS[3], v, s, _RULE_3, ev, {"": v})
    def alt(stat):
        v_, s_, e_ = _c3(ctx, stat)
        return v_, s_ + " — " + "; ".join(e_)

    alts = [_alt("means at the ends (earlier rule)", *alt("mean")),
            _alt("geometric means at the ends", *alt("geo")),
            _alt("Page's trend test over all s, p < 0.05", *alt("page"))]
    return _finish(res, alts)


# ------------------------------------------------------------------------------- claim 4

_RULE_4 = ("Part (a), per agent on the N curve: the runs cost less at the largest N than at the "
           "smallest (HL < 0, Wilcoxon p < 0.05, Holm over agents) and the parking count does "
           "not drop. Part (b): at N = 5 every agent of the study parked in every run. Holds if "
           "both parts hold.")


def _c4a(ctx: Context, stat: str):
    key = "horizon"
    plan, tests = {}, []
    for a in ctx.agents:
        tab = _table(ctx, key, a)
        park = _table(ctx, key, a, "parked")
        if tab.shape[1] < 2:
            plan[a] = None
            continue
        p0, p1 = int(park.iloc[:, 0].sum()), int(park.iloc[:, -1].sum())
        if stat == "paired":
            t = paired_cost(tab.iloc[:, -1], tab.iloc[:, 0])
            tests.append(t)
            plan[a] = (tab, p0, p1, t)
        else:
            plan[a] = (tab, p0, p1, None)
    _adjust(tests)
    m = len(tests)
    res, ev = {}, []
    for a, pl in plan.items():
        if pl is None:
            res[a] = None
            ev.append(f"(a) {_agent(a)}: fewer than 2 N values")
            continue
        tab, p0, p1, t = pl
        n0, n1 = fmt_value(key, tab.columns[0]), fmt_value(key, tab.columns[-1])
        if stat == "paired":
            o = _better(t, m)
            res[a] = None if o == "?" else bool(o == "a" and p1 >= p0)
            what = t.text()
        elif stat == "page":
            L, p = _trend(tab)
            res[a] = None if not np.isfinite(p) else bool(p < ALPHA and p1 >= p0)
            what = f"Page L = {_c(L)}, p = {_p(p)}"
        else:
            c = _curve(ctx, key, a)
            m0, half0, m1, half1 = (c["mean_cost"].iloc[0], c["ci_half"].iloc[0],
                                    c["mean_cost"].iloc[-1], c["ci_half"].iloc[-1])
            sep = _separated(m0, half0, m1, half1)
            res[a] = None if sep is None else bool(sep and p1 >= p0)
            what = f"mean {_ci(m0, half0)} → {_ci(m1, half1)}"
        ev.append(f"(a) {_agent(a)}: N = {n0} → {n1}: {what}; parked {p0} → {p1}")
    return verdict_from(res.values()), _count_line(res, "clear improvement"), ev


def _c4b(ctx: Context, col: str):
    sl = on_slice(ctx.runs, fixed_levels(ctx.runs, "horizon"))
    at5 = sl[sl["horizon"] == 5]
    if at5.empty:
        return NA, "N = 5 not in the study"
    full = {a: (int(g[col].sum()), len(g)) for a, g in at5.groupby("agent")}
    lacking = [a for a in ctx.agents if a not in full]
    counts = ", ".join(f"{_agent(a)} {p}/{n}" for a, (p, n) in full.items())
    if any(p < n for p, n in full.values()):
        return NOT_HOLD, f"at N = 5 parked {counts}"
    if lacking:
        return UNDECIDABLE, (f"at N = 5 parked {counts}; no runs at N = 5 for "
                             f"{', '.join(map(_agent, lacking))}")
    return HOLDS, f"at N = 5 parked {counts}"


def claim_4(ctx: Context) -> ClaimResult:
    """Performance improves with N, and at N = 5 every controller parks in every run.
    Needs N swept (≥ 2 values).

    (a) per agent: HL(cost(N_max) − cost(N_min)) < 0 with Holm-adjusted Wilcoxon p < 0.05
        (family: the agents) and P(N_max) ≥ P(N_min); part verdict by `verdict_from`
        (undecidable when no agent has two N values).
    (b) holds iff every agent of the study has runs at N = 5 on the N slice and parked in all
        of them (parked at some time, whatever the status); undecidable if an agent lacks them.
    Claim verdict: `combine_parts` of (a) and (b).
    Alternatives: (a) by means with non-overlapping t-CIs (the earlier rule), (a) by Page's trend
    test over all N, (b) read as parked at the end.
    """
    key = "horizon"
    if len(ctx.values(key)) < 2:
        return _na(4, "N is not swept in this study", _RULE_4)
    va, sa, ev = _c4a(ctx, "paired")
    if va == NA:
        va = UNDECIDABLE
    vb, sb = _c4b(ctx, "parked")
    summary = f"(a) {va}: {sa} [{'; '.join(e[4:] for e in ev)}]; (b) {vb}: {sb}"
    ev.append(f"(b) {sb}")
    v = combine_parts([va, vb])
    res = ClaimResult(4, CLAIM_TEXTS[4], v, summary, _RULE_4, ev, {"a": va, "b": vb})

    def alt(stat, col):
        a_, sa_, ea_ = _c4a(ctx, stat)
        b_, sb_ = _c4b(ctx, col)
        return (combine_parts([a_, b_]),
                f"(a) {a_}: {sa_} [{'; '.join(e[4:] for e in ea_)}]; (b) {b_}: {sb_}")

    alts = [_alt("(a) means, non-overlapping t-CIs (earlier rule)", *alt("mean", "parked")),
            _alt("(a) Page's trend test over all N", *alt("page", "parked")),
            _alt("(b) parked at the end", *alt("paired", "parked_at_end"))]
    return _finish(res, alts)


# ------------------------------------------------------------------------------- claim 5

def _paired_slice(ctx: Context, key: str, a: str, b: str) -> pd.DataFrame:
    p = ctx.paired
    p = p[(p["a"] == a) & (p["b"] == b)]
    return on_slice(p, fixed_levels(ctx.runs, key)).sort_values(key)


def _row_test(r, kind: str, col: str = "parked") -> Paired:
    if kind == "cost":
        return Paired(int(r.n_pairs), float(r.hl_diff), float(r.wilcoxon_p), float(r.min_p),
                      int(r.a_wins), int(r.b_wins), int(r.ties))
    sfx = "" if col == "parked" else "_end"
    ao, bo = int(getattr(r, f"a_only_parked{sfx}")), int(getattr(r, f"b_only_parked{sfx}"))
    n = int(r.n_runs_both)
    return Paired(n, float(ao - bo), float(getattr(r, f"parking{sfx}_p")), min_p(n), ao, bo,
                  n - ao - bo)


_RULE_5 = ("Cells = (RL agent ∈ {RQL, SQL}) × (each short δ, each short N, each s), leaving out "
           "degenerate cells. Cost cells (δ, N): the RL agent beats MPC if the HL estimate of the "
           "paired cost difference is < 0 with Holm-adjusted Wilcoxon p < 0.05 (family: the "
           "part's cells); MPC beats it if > 0 likewise. Parking cells (s): the same with "
           "McNemar. A part holds if RL wins more than half of its cells and loses none, does "
           "not hold if RL wins none, mixed otherwise; the claim combines the parts.")


def _record(ctx: Context, a: str, r, what: str, p: float, family: str) -> None:
    ctx.adjusted[(f"{a}-mpc", r.sampling_time, r.step_multiplier, r.horizon, what)] = (p, family)


def _c5(ctx: Context, short: str = "median", correct: bool = True, degenerate: bool = False,
        old: bool = False, col: str = "parked", record: bool = False):
    """Part verdicts, summary pieces and evidence of claim 5 under one reading."""
    rl = [a for a in RL_AGENTS if a in ctx.agents]
    parts, sums, ev = {}, [], []
    for key, kind in (("sampling_time", "cost"), ("horizon", "cost"), ("step_multiplier", "park")):
        vals = ctx.values(key)
        if len(vals) < 2:
            parts[SYMBOLS[key]] = NA
            continue
        if kind == "park":
            cells = vals
        elif short == "le3" and key == "horizon":
            cells = [v for v in vals if v <= 3]
        else:
            cells = split_short_long(vals)[0]
        rows, left_out = [], []
        for a in rl:
            ps = _paired_slice(ctx, key, a, "mpc")
            for r in ps[ps[key].isin(cells)].itertuples():
                if not degenerate and (r.degenerate_a or r.degenerate_b):
                    who = _agent(a) if r.degenerate_a else "MPC"
                    left_out.append(f"{_agent(a)} − MPC at {SYMBOLS[key]} = "
                                    f"{fmt_value(key, getattr(r, key))} ({who} degenerate)")
                    continue
                rows.append((a, r, _row_test(r, kind, col)))
        tests = [t for _, _, t in rows]
        if old:
            for t in tests:
                t.p_adj = t.p
        else:
            _adjust(tests, correct)
        m = len(tests) if (correct and not old) else 1
        outs = []
        for a, r, t in rows:
            if old and kind == "cost":
                o = ("?" if r.n_pairs < 2 or not np.isfinite(r.wilcoxon_p) else
                     ("a" if r.mean_diff < 0 else "b" if r.mean_diff > 0 else "=")
                     if r.wilcoxon_p < ALPHA else "=")
            elif old:
                o = ("a" if t.wins > t.losses else "b") if t.p < ALPHA else "="
            else:
                o = _better(t, m, kind == "cost")
            outs.append(o)
            if record:
                _record(ctx, a, r, kind, t.p_adj, f"claim 5 ({SYMBOLS[key]} part)")
            v = fmt_value(key, getattr(r, key))
            if kind == "cost":
                ev.append(f"{SYMBOLS[key]} = {v}, {_agent(a)} − MPC: {t.text()}; mean diff "
                          f"{_c(r.mean_diff)}, median diff {_c(r.median_diff)} → "
                          f"{_OUT[o].format(a=_agent(a))}")
            else:
                ev.append(f"s = {v}, parked {_agent(a)} {r.a_parked} vs MPC {r.b_parked}: "
                          f"{t.text(False)} → {_OUT[o].format(a=_agent(a))}")
        pv = (old_cells_verdict if old else cells_verdict)(outs)
        if pv == NA and left_out:
            pv = UNDECIDABLE
        parts[SYMBOLS[key]] = pv
        what = "parking" if kind == "park" else "cost at short " + SYMBOLS[key]
        sums.append(f"{what}: RL better in {outs.count('a')}, MPC better in {outs.count('b')}"
                    f", undecidable {outs.count('?')} of {len(outs)} cells → {pv}"
                    + (f" (left out, degenerate: {', '.join(left_out)})" if left_out else ""))
    return parts, sums, ev


def claim_5(ctx: Context) -> ClaimResult:
    """RQL and SQL beat MPC at short δ and short N (cost), and park far more often vs s.

    Parts δ, N, s (each applicable when its key is swept); cells as in the rule, degenerate
    cells left out; cell outcome from the HL sign and the Holm-adjusted p (`_better`); part
    verdict `analysis.verdicts.cells_verdict`; claim verdict `combine_parts` (a part not in this
    study leaves the claim undecidable here; the combined report joins the parts).
    Alternatives: the earlier rule (sign of the mean, unadjusted p, asymmetric cell rule,
    degenerate cells counted), short N = N ≤ 3, no multiplicity correction, degenerate cells
    counted, parking read at the end.
    """
    rl = [a for a in RL_AGENTS if a in ctx.agents]
    if "mpc" not in ctx.agents or not rl:
        return _na(5, "needs MPC and at least one of RQL, SQL", _RULE_5)
    parts, sums, ev = _c5(ctx, record=True)
    if all(v == NA for v in parts.values()):
        return _na(5, "no hyper-parameter is swept in this study", _RULE_5)
    v = combine_parts(parts.values())
    absent = [k for k, x in parts.items() if x == NA]
    if absent:
        sums.append(f"parts {', '.join(absent)}: not in this study")
    res = ClaimResult(5, CLAIM_TEXTS[5], v, "; ".join(sums), _RULE_5, ev, parts)

    def present(p):  # the sensitivity table compares the parts this study has
        return combine_parts([x for x in p.values() if x != NA])

    def alt(**kw):
        p, s, _ = _c5(ctx, **kw)
        return present(p), "; ".join(s) or "–"

    alts = [_alt("earlier rule (mean sign, no correction, asymmetric, degenerate counted)",
                 *alt(old=True, degenerate=True)),
            _alt("short N = N ≤ 3", *alt(short="le3")),
            _alt("no multiplicity correction", *alt(correct=False)),
            _alt("degenerate cells counted", *alt(degenerate=True)),
            _alt("parking read at the end", *alt(col="parked_at_end"))]
    return _finish(res, alts, present(parts))


_OUT = {"a": "{a} better", "b": "MPC better", "=": "no significant difference",
        "?": "undecidable (too few pairs)"}


# ------------------------------------------------------------------------------- claim 6

_RULE_6 = ("At N = 3: cost part true if the HL estimate of SQL − RQL is < 0 with Wilcoxon "
           "p < 0.05; parking part true if SQL parks more in the discordant pairs with McNemar "
           "p < 0.05 (both parts must hold: no correction needed). Holds if both parts are "
           "true, mixed if one, does not hold if none; undecidable with too few pairs.")


def _c6(ctx: Context, r, stat: str, col: str):
    if r.degenerate_a or r.degenerate_b:
        return None, None, "degenerate cell (flat objective): left out"
    if stat == "log-t":
        tab_s = _table(ctx, "horizon", "sql")[3]
        tab_r = _table(ctx, "horizon", "rql")[3]
        ok = np.isfinite(tab_s) & np.isfinite(tab_r) & (tab_s > 0) & (tab_r > 0)
        d = np.log(tab_s[ok].to_numpy(float)) - np.log(tab_r[ok].to_numpy(float))
        if d.size < 2:
            cost = None
            ctext = "log-ratio t-test: fewer than 2 pairs"
        else:
            t = stats.ttest_1samp(d, 0.0)
            cost = bool(t.pvalue < ALPHA and d.mean() < 0)
            ctext = (f"geometric mean ratio {_c(float(np.exp(d.mean())))}, paired t-test on log "
                     f"costs p = {_p(float(t.pvalue))}")
    else:
        tc = _row_test(r, "cost")
        tc.p_adj = tc.p
        if stat == "old":
            cost = None if r.n_pairs < 2 else bool(r.mean_diff < 0 and r.wilcoxon_p < ALPHA)
            ctext = f"mean diff {_c(r.mean_diff)}, Wilcoxon p = {_p(r.wilcoxon_p)}"
        else:
            o = _better(tc, 1)
            cost = None if o == "?" else o == "a"
            ctext = tc.text()
    tp = _row_test(r, "park", col)
    tp.p_adj = tp.p
    o = _better(tp, 1, False) if stat != "old" else ("a" if tp.p < ALPHA and tp.wins > tp.losses
                                                     else "=")
    park = None if o == "?" else o == "a"
    return cost, park, f"cost: {ctext}; parking ({col}): {tp.text(False)}"


def claim_6(ctx: Context) -> ClaimResult:
    """SQL significantly beats RQL at N = 3 in cost and in parking count.
    Needs N = 3 in the study (on the N slice) and both SQL and RQL.

    cost part: HL(SQL − RQL) < 0 and Wilcoxon p < 0.05; parking part: SQL-only parkings >
    RQL-only parkings and McNemar p < 0.05; undecidable when the test cannot reach p < 0.05.
    Verdict by `verdict_from` over the two parts. Alternatives: sign of the mean difference
    (the earlier rule), paired t-test on log costs (geometric mean ratio), parked at the end.
    """
    if "sql" not in ctx.agents or "rql" not in ctx.agents:
        return _na(6, "needs SQL and RQL", _RULE_6)
    ps = _paired_slice(ctx, "horizon", "sql", "rql")
    ps = ps[ps["horizon"] == 3]
    if ps.empty:
        return _na(6, "N = 3 is not in this study", _RULE_6)
    r = next(ps.itertuples())
    cost, park, text = _c6(ctx, r, "paired", "parked")
    v = verdict_from([cost, park]) if cost is not None or park is not None else UNDECIDABLE
    words = {True: "SQL better", False: "SQL not significantly better", None: "undecidable"}
    ev = [f"{text} → cost: {words[cost]}, parking: {words[park]}",
          f"parked SQL {r.a_parked} vs RQL {r.b_parked}; mean diff {_c(r.mean_diff)}, "
          f"median diff {_c(r.median_diff)}"]
    res = ClaimResult(6, CLAIM_TEXTS[6], v, text, _RULE_6, ev,
                      {"cost": {True: HOLDS, False: NOT_HOLD, None: UNDECIDABLE}[cost],
                       "parking": {True: HOLDS, False: NOT_HOLD, None: UNDECIDABLE}[park]})

    def alt(stat, col):
        c, p, t = _c6(ctx, r, stat, col)
        return verdict_from([c, p]), t

    alts = [_alt("sign of the mean difference (earlier rule)", *alt("old", "parked")),
            _alt("paired t-test on log costs", *alt("log-t", "parked")),
            _alt("parked at the end", *alt("paired", "parked_at_end"))]
    return _finish(res, alts)


# ------------------------------------------------------------------------------- claim 7

_RULE_7 = (f"Cells = (RL agent) × (each long N), leaving out degenerate cells. A cell is "
           f"indistinguishable if the paired cost ratio RL / MPC is equivalent to 1 within "
           f"±{EQUIVALENCE_MARGIN:.0%} (TOST: two one-sided Wilcoxon tests on the log ratios, "
           f"Holm-adjusted over the cells, p < 0.05) and the parking counts do not differ "
           f"(McNemar p ≥ 0.05). Holds if all cells are indistinguishable, mixed if some, does "
           f"not hold if none.")


def _c7_cells(ctx: Context, long: list, degenerate: bool = False):
    rl = [a for a in RL_AGENTS if a in ctx.agents]
    out, left = [], []
    for a in rl:
        ps = _paired_slice(ctx, "horizon", a, "mpc")
        for r in ps[ps["horizon"].isin(long)].itertuples():
            if not degenerate and (r.degenerate_a or r.degenerate_b):
                left.append(f"{_agent(a)} N = {r.horizon}")
                continue
            out.append((a, r))
    return out, left


def _median(values) -> float:
    """The median of the values that are not NaN; NaN when there is none (e.g. no run of a
    cell ended ok), without numpy's All-NaN warning."""
    v = np.asarray(values, dtype=float)
    v = v[~np.isnan(v)]
    return float(np.median(v)) if v.size else math.nan


def _c7(ctx: Context, long: list, mode: str, record: bool = False):
    cells, left = _c7_cells(ctx, long)
    res, ev = [], []
    if mode == "trend":
        for a in sorted({a for a, _ in cells}, key=RL_AGENTS.index):
            tab_a, tab_m = _table(ctx, "horizon", a), _table(ctx, "horizon", "mpc")
            ns = [n for n in long if n in tab_a and n in tab_m]
            ratio = [_median(tab_a[n] / tab_m[n]) for n in ns]
            if len(ns) < 3:
                res.append(None)
                continue
            tau, p = stats.kendalltau(ns, ratio)
            res.append(bool(tau < 0 and p < ALPHA))
            ev.append(f"{_agent(a)}: median ratio RL/MPC "
                      + ", ".join(f"N = {n}: {_c(x)}" for n, x in zip(ns, ratio, strict=True))
                      + f"; Kendall τ = {_c(tau)}, p = {_p(p)}")
        dec = [x for x in res if x is not None]
        return (verdict_from(res), f"gap shrinks with N for {sum(dec)} of {len(dec)} RL agents"
                + (" — " + "; ".join(ev) if ev else ""), ev)
    teq = []
    for a, r in cells:
        if mode == "tost":
            tab_a, tab_m = _table(ctx, "horizon", a), _table(ctx, "horizon", "mpc")
            x, y = tab_a[r.horizon], tab_m[r.horizon]
            p = tost_log_ratio(x, y, EQUIVALENCE_MARGIN)
            t = Paired(int(r.n_pairs), math.nan, p, 0.5 ** int(r.n_pairs), 0, 0, 0)
            teq.append(t)
    if teq:
        _adjust(teq)
        if record:
            for (a, r), t in zip(cells, teq, strict=True):
                _record(ctx, a, r, "tost", t.p_adj, "claim 7 (TOST)")
    m = len(teq)
    k = 0
    ratios = []
    for a, r in cells:
        park_same = bool(r.parking_p >= ALPHA)
        if mode == "parking":
            eq, why = park_same, f"parked {r.a_parked} vs {r.b_parked} (p = {_p(r.parking_p)})"
        elif mode == "old":
            if r.n_pairs < 2 or not np.isfinite(r.ci_low):
                eq, why = None, "fewer than 2 pairs"
            else:
                tol = EQUIVALENCE_MARGIN * abs(r.mean_cost_b)
                eq = bool(r.ci_low >= -tol and r.ci_high <= tol and park_same)
                why = f"mean diff CI [{_c(r.ci_low)}, {_c(r.ci_high)}] vs ±{_c(tol)}"
        else:
            t = teq[k]
            k += 1
            if not t.min_p < ALPHA / max(m, 1):
                eq, why = None, f"TOST cannot reach p < 0.05 with {t.n} pairs"
            else:
                eq = bool(t.p_adj < ALPHA and park_same)
                ratio = _median(_table(ctx, "horizon", a)[r.horizon]
                                / _table(ctx, "horizon", "mpc")[r.horizon])
                ratios.append(ratio)
                why = (f"median ratio {_c(ratio)}, TOST p = {_p(t.p)}, {MULTIPLICITY} p = "
                       f"{_p(t.p_adj)}; parked {r.a_parked} vs {r.b_parked} (McNemar p = "
                       f"{_p(r.parking_p)})")
        res.append(eq)
        ev.append(f"N = {r.horizon}, {_agent(a)} vs MPC: {why} → "
                  + {True: "indistinguishable", False: "distinguishable", None: "undecidable"}[eq])
    dec = [x for x in res if x is not None]
    s = (f"indistinguishable in {sum(dec)} of {len(dec)} cells (N ∈ "
         f"{{{', '.join(str(int(v)) for v in long)}}})" + (f"; undecidable {len(res) - len(dec)}"
                                                            if len(res) > len(dec) else "")
         + (f"; left out, degenerate: {', '.join(left)}" if left else "")
         + (f"; median cost ratio RL / MPC {_c(min(ratios))} … {_c(max(ratios))}, TOST "
            f"{MULTIPLICITY} p ≥ {_p(min(t.p_adj for t in teq))}" if ratios else ""))
    v = verdict_from(res) if res else (UNDECIDABLE if left else NA)
    return v, s, ev


def claim_7(ctx: Context) -> ClaimResult:
    """At long N, RQL and SQL are indistinguishable from MPC. Needs N swept with long values.

    Per cell (RL agent, N > median N, not degenerate): true iff the TOST p of the paired log
    cost ratios against ±log(1 + ε) (ε = EQUIVALENCE_MARGIN), Holm-adjusted over the cells, is
    < 0.05 and McNemar p ≥ 0.05; undecidable when the one-sided tests cannot reach p < 0.05 / m
    (2⁻ⁿ with n pairs). Verdict over cells by `verdict_from`. Alternatives: the paired mean
    difference's t-CI within ±ε of MPC's mean (the earlier rule), the gap shrinks with N
    (Kendall's τ of the median ratio over the long N, τ < 0, p < 0.05), parking alone.
    """
    rl = [a for a in RL_AGENTS if a in ctx.agents]
    if "mpc" not in ctx.agents or not rl:
        return _na(7, "needs MPC and at least one of RQL, SQL", _RULE_7)
    long = split_short_long(ctx.values("horizon"))[1]
    if not long:
        return _na(7, "N is not swept in this study", _RULE_7)
    v, s, ev = _c7(ctx, long, "tost", record=True)
    res = ClaimResult(7, CLAIM_TEXTS[7], v, s, _RULE_7, ev, {"": v})
    alts = [_alt(f"mean difference t-CI within ±{EQUIVALENCE_MARGIN:.0%} (earlier rule)",
                 *_c7(ctx, long, "old")[:2]),
            _alt("the gap shrinks with N (Kendall's τ)", *_c7(ctx, long, "trend")[:2]),
            _alt("parking alone (McNemar p ≥ 0.05)", *_c7(ctx, long, "parking")[:2])]
    return _finish(res, alts)


CLAIMS = (claim_1, claim_2, claim_3, claim_4, claim_5, claim_6, claim_7)


def _missing_note(ctx: Context) -> str:
    m = ctx.missing
    if m is None or m.empty:
        return ""
    return (f"{int(m['missing'].sum())} runs missing in {len(m)} experiments (of "
            f"{int(m['expected'].sum())} expected there)")


def evaluate_claims(ctx: Context) -> list[ClaimResult]:
    """Every claim; with runs missing (compared with the configs) a decided verdict becomes
    undecidable, its would-be verdict kept in the summary."""
    out = [f(ctx) for f in CLAIMS]
    note = _missing_note(ctx)
    if note:
        for r in out:
            if r.verdict != NA:
                r.summary = f"undecidable: {note} (with the runs present: {r.verdict}); {r.summary}"
                r.verdict = UNDECIDABLE
                r.parts = {k: (UNDECIDABLE if x != NA else NA) for k, x in r.parts.items()}
                r.sensitivity.insert(0, _alt("runs missing", UNDECIDABLE, note))
                r.robustness = f"undecidable: {note}; " + r.robustness
    return out


def overall_verdict(claims) -> str:
    """Verdict of one claim over several studies. `claims`: the claim's dicts (or verdict
    strings) of the studies. Each part is joined over the studies where it applies
    (`across_studies`), then the parts are combined (`combine_parts`)."""
    claims = list(claims)
    if claims and isinstance(claims[0], str):
        return across_studies(claims)
    claims = [c for c in claims if c["verdict"] != NA]
    if not claims:
        return NA
    names = []
    for c in claims:
        for k in (c.get("parts") or {"": c["verdict"]}):
            if k not in names:
                names.append(k)
    per = [across_studies([(c.get("parts") or {"": c["verdict"]}).get(k, NA) for c in claims])
           for k in names]
    return combine_parts(per)
