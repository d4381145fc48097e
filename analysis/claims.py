"""The paper's seven claims ("Results and discussion"), each decided on one study's numbers.

Every claim has a decision rule (the docstring of its `claim_<k>` function) that returns a
verdict: "holds", "does not hold", "mixed", or "not applicable" (the study does not sweep the
key the claim is about, or lacks an agent it needs). Common conventions:

* A curve of key k is read on the slice of the study where the other two keys are at their
  fixed levels (analysis.design.fixed_levels); its points are the summary rows (mean cost over
  the `ok` runs with its Student-t 95 % CI; parking count over all runs).
* "Costs differ" on a curve of one agent: the 95 % CIs do not overlap, i.e.
  |m₁ − m₂| > h₁ + h₂ (h: CI half-widths).
* "Agent A beats B" at one configuration: paired cost difference A − B (pairs by run index) has
  mean < 0 and Wilcoxon p < 0.05; for parking, A parks more often in the discordant pairs and
  McNemar's exact p < 0.05.
* "Short"/"long" values of a key: those strictly below / above the median of its distinct values
  (for δ ∈ {0.001, 0.005, 0.01, 0.015, 0.02}: short = {0.001, 0.005}; N ∈ 1..10: short = 1..5,
  long = 6..10).
* A claim checked on several agents or cells: holds if true for all decidable ones, does not hold
  if true for none, mixed otherwise; undecidable ones (too few runs) are listed, not counted.
* A claim made of parts: holds if every applicable part holds, does not hold if every one does not
  hold, mixed otherwise.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np
import pandas as pd

from analysis.design import (
    SYMBOLS,
    fixed_levels,
    fmt_value,
    on_slice,
    split_short_long,
    swept_keys,
)
from analysis.load import agents_in
from analysis.stats import ALPHA

HOLDS = "holds"
NOT_HOLD = "does not hold"
MIXED = "mixed"
NA = "not applicable"
VERDICTS = (HOLDS, NOT_HOLD, MIXED, NA)

# Claim 7: RL and MPC are "indistinguishable" when the 95 % CI of the paired cost difference
# lies within ± this fraction of MPC's mean cost (an equivalence margin).
EQUIVALENCE_MARGIN = 0.05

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

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class Context:
    """What the claims are decided on: the runs of one config variant, their summary and paired
    comparisons (analysis.stats.summarize / paired_comparisons of those runs)."""

    runs: pd.DataFrame
    summary: pd.DataFrame
    paired: pd.DataFrame

    @property
    def agents(self) -> list[str]:
        return agents_in(self.runs)

    @property
    def swept(self) -> list[str]:
        return swept_keys(self.runs)

    def values(self, key: str) -> list:
        return sorted(self.runs[key].unique())


def verdict_from(results) -> str:
    """holds if every decidable result is True, does not hold if none is, mixed otherwise."""
    dec = [r for r in results if r is not None]
    if not dec:
        return NA
    if all(dec):
        return HOLDS
    if not any(dec):
        return NOT_HOLD
    return MIXED


def combine_parts(verdicts) -> str:
    """Verdict of a claim made of parts (not-applicable parts ignored)."""
    v = [x for x in verdicts if x != NA]
    if not v:
        return NA
    if all(x == HOLDS for x in v):
        return HOLDS
    if all(x == NOT_HOLD for x in v):
        return NOT_HOLD
    return MIXED


def _c(x: float) -> str:
    if x is None or not np.isfinite(x):
        return "n/a"
    return f"{x:.4g}"


def _ci(m: float, h: float) -> str:
    return f"{_c(m)} ± {_c(h)}" if np.isfinite(h) else f"{_c(m)} (no CI)"


def _p(p: float) -> str:
    if p is None or not np.isfinite(p):
        return "n/a"
    return f"{p:.2g}" if p >= 1e-3 else f"{p:.1e}"


def _agent(a: str) -> str:
    return a.upper()


def _na(number: int, reason: str, rule: str) -> ClaimResult:
    return ClaimResult(number, CLAIM_TEXTS[number], NA, reason, rule, [])


def _count_line(results: dict[str, bool | None], what: str) -> str:
    dec = {a: r for a, r in results.items() if r is not None}
    yes = [_agent(a) for a, r in dec.items() if r]
    und = [_agent(a) for a, r in results.items() if r is None]
    s = f"{what} for {len(yes)} of {len(dec)} agents" + (f" ({', '.join(yes)})" if yes else "")
    if und:
        s += f"; undecidable (too few runs): {', '.join(und)}"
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
            out.append(f"{v}: {r.parked}/{r.runs}")
    return "; ".join(out)


def _nonok_note(curve: pd.DataFrame) -> str:
    bad = int(curve["diverged"].sum() + curve["failed"].sum())
    if not bad:
        return ""
    return (f" [not in the cost means: {int(curve['diverged'].sum())} diverged, "
            f"{int(curve['failed'].sum())} failed runs]")


def _separated(m1, h1, m2, h2) -> bool | None:
    """m1 > m2 with non-overlapping 95 % CIs (None if a CI is undefined)."""
    if not (np.isfinite(h1) and np.isfinite(h2)):
        return None
    return bool(m1 - m2 > h1 + h2)


# ------------------------------------------------------------------------------- claims

_RULE_1 = ("For each agent, on the δ curve (≥ 3 values): the minimum mean cost lies strictly "
           "inside the range, and both the smallest and the largest δ cost more than that minimum "
           "with non-overlapping 95 % CIs. Holds if true for all agents, mixed if for some.")


def claim_1(ctx: Context) -> ClaimResult:
    """Sweet spot in δ. Needs δ swept with at least 3 values.

    Per agent, with m_i, h_i the mean cost and CI half-width at the sorted δ_i and i* = argmin m:
    true iff 0 < i* < last, m_0 − m_i* > h_0 + h_i* and m_last − m_i* > h_last + h_i*
    (undecidable if a needed CI is undefined). Verdict over agents by `verdict_from`.
    """
    key = "sampling_time"
    if len(ctx.values(key)) < 3:
        return _na(1, "δ is not swept over ≥ 3 values in this study", _RULE_1)
    res, ev = {}, []
    for a in ctx.agents:
        c = _curve(ctx, key, a)
        if len(c) < 3 or not np.isfinite(c["mean_cost"]).all():
            res[a] = None
            ev.append(f"{_agent(a)}: fewer than 3 δ values with a mean cost")
            continue
        m, h = c["mean_cost"].to_numpy(), c["ci_half"].to_numpy()
        i, last = int(np.argmin(m)), len(m) - 1
        if not 0 < i < last:
            res[a] = False
            why = "minimum at the smallest δ" if i == 0 else "minimum at the largest δ"
        else:
            left, right = _separated(m[0], h[0], m[i], h[i]), _separated(m[last], h[last], m[i],
                                                                            h[i])
            res[a] = None if (left is None or right is None) else (left and right)
            why = (f"interior minimum; smallest δ {'clearly' if left else 'not clearly'} higher, "
                   f"largest δ {'clearly' if right else 'not clearly'} higher")
        ev.append(f"{_agent(a)}: min at δ = {fmt_value(key, c[key].iloc[i])} ({why}); "
                  f"mean cost ± CI half-width: {_points(c, key)}{_nonok_note(c)}")
    return ClaimResult(1, CLAIM_TEXTS[1], verdict_from(res.values()),
                       _count_line(res, "sweet spot"), _RULE_1, ev)


_RULE_2 = ("For each agent, on the δ curve (≥ 3 values): some interior δ has a strictly higher "
           "parking count than both the smallest and the largest δ (counts out of all runs, "
           "compared without a test). Holds if true for all agents, mixed if for some.")


def claim_2(ctx: Context) -> ClaimResult:
    """Parking count over δ rises, then falls. Needs δ swept with at least 3 values.

    Per agent, with P_i the parking count (runs that parked at some time) at the sorted δ_i:
    true iff max(P_1 … P_{last−1}) > P_0 and > P_last. Verdict over agents by `verdict_from`.
    """
    key = "sampling_time"
    if len(ctx.values(key)) < 3:
        return _na(2, "δ is not swept over ≥ 3 values in this study", _RULE_2)
    res, ev = {}, []
    for a in ctx.agents:
        c = _curve(ctx, key, a)
        if len(c) < 3:
            res[a] = None
            ev.append(f"{_agent(a)}: fewer than 3 δ values")
            continue
        p = c["parked"].to_numpy()
        inner = int(p[1:-1].max())
        res[a] = bool(inner > p[0] and inner > p[-1])
        ev.append(f"{_agent(a)}: parked {_points(c, key, 'park')} → interior max {inner} vs "
                  f"ends {p[0]}, {p[-1]}")
    return ClaimResult(2, CLAIM_TEXTS[2], verdict_from(res.values()),
                       _count_line(res, "parking peak inside the δ range"), _RULE_2, ev)


_RULE_3 = ("For each agent, on the s curve: the mean cost at the largest s is lower than at the "
           "smallest s, and the parking count at the largest s is at least that at the smallest "
           "('slightly': no significance required). Holds if true for all agents.")


def claim_3(ctx: Context) -> ClaimResult:
    """Larger s slightly improves cost and parking. Needs s swept (≥ 2 values).

    Per agent: true iff m(s_max) < m(s_min) and P(s_max) ≥ P(s_min). Verdict by `verdict_from`.
    """
    key = "step_multiplier"
    if len(ctx.values(key)) < 2:
        return _na(3, "s is not swept in this study", _RULE_3)
    res, ev = {}, []
    for a in ctx.agents:
        c = _curve(ctx, key, a)
        if len(c) < 2 or not np.isfinite(c["mean_cost"].iloc[[0, -1]]).all():
            res[a] = None
            ev.append(f"{_agent(a)}: fewer than 2 s values with a mean cost")
            continue
        m0, m1 = c["mean_cost"].iloc[0], c["mean_cost"].iloc[-1]
        p0, p1 = int(c["parked"].iloc[0]), int(c["parked"].iloc[-1])
        res[a] = bool(m1 < m0 and p1 >= p0)
        ev.append(f"{_agent(a)}: mean cost {_c(m0)} → {_c(m1)} ({_c(100 * (m1 - m0) / m0)} %), "
                  f"parked {p0} → {p1} from s = {fmt_value(key, c[key].iloc[0])} to "
                  f"{fmt_value(key, c[key].iloc[-1])}; curve {_points(c, key)}{_nonok_note(c)}")
    return ClaimResult(3, CLAIM_TEXTS[3], verdict_from(res.values()),
                       _count_line(res, "cost and parking improve with s"), _RULE_3, ev)


_RULE_4 = ("Part (a), per agent on the N curve: the mean cost at the largest N is below that at "
           "the smallest N with non-overlapping 95 % CIs, and the parking count does not drop. "
           "Part (b): at N = 5 every agent parked in every run. Holds if both parts hold.")


def claim_4(ctx: Context) -> ClaimResult:
    """Performance improves with N, and at N = 5 every controller parks in every run.
    Needs N swept (≥ 2 values).

    (a) per agent: m(N_min) − m(N_max) > h(N_min) + h(N_max) and P(N_max) ≥ P(N_min);
        part verdict over agents by `verdict_from`.
    (b) if N = 5 is on the curve: holds iff parked = runs for every agent at N = 5
        (every run file counts, whatever its status).
    Claim verdict: `combine_parts` of (a) and (b).
    """
    key = "horizon"
    if len(ctx.values(key)) < 2:
        return _na(4, "N is not swept in this study", _RULE_4)
    res, ev = {}, []
    for a in ctx.agents:
        c = _curve(ctx, key, a)
        if len(c) < 2 or not np.isfinite(c["mean_cost"].iloc[[0, -1]]).all():
            res[a] = None
            ev.append(f"(a) {_agent(a)}: fewer than 2 N values with a mean cost")
            continue
        m0, h0, m1, h1 = (c["mean_cost"].iloc[0], c["ci_half"].iloc[0], c["mean_cost"].iloc[-1],
                          c["ci_half"].iloc[-1])
        p0, p1 = int(c["parked"].iloc[0]), int(c["parked"].iloc[-1])
        sep = _separated(m0, h0, m1, h1)
        res[a] = None if sep is None else bool(sep and p1 >= p0)
        ev.append(f"(a) {_agent(a)}: N = {fmt_value(key, c[key].iloc[0])} → "
                  f"{fmt_value(key, c[key].iloc[-1])}: mean cost {_ci(m0, h0)} → {_ci(m1, h1)}, "
                  f"parked {p0}/{c['runs'].iloc[0]} → {p1}/{c['runs'].iloc[-1]}{_nonok_note(c)}")
    va = verdict_from(res.values())
    sl = on_slice(ctx.summary, fixed_levels(ctx.runs, key))
    at5 = sl[sl[key] == 5]
    if at5.empty:
        vb = NA
        ev.append("(b) N = 5 is not in this study")
        sb = "N = 5 not in the study"
    else:
        full = {r.agent: r.parked == r.runs for r in at5.itertuples()}
        vb = HOLDS if all(full.values()) else NOT_HOLD
        counts = ", ".join(f"{_agent(r.agent)} {r.parked}/{r.runs}"
                           for r in at5.itertuples())
        ev.append(f"(b) parked at N = 5: {counts}")
        sb = f"at N = 5 parked {counts}"
    summary = f"(a) {va}: {_count_line(res, 'clear improvement')}; (b) {vb}: {sb}"
    return ClaimResult(4, CLAIM_TEXTS[4], combine_parts([va, vb]), summary, _RULE_4, ev)


def _paired_slice(ctx: Context, key: str, a: str, b: str) -> pd.DataFrame:
    p = ctx.paired
    p = p[(p["a"] == a) & (p["b"] == b)]
    return on_slice(p, fixed_levels(ctx.runs, key)).sort_values(key)


def _cost_outcome(r) -> str:
    """'a' if A is significantly cheaper, 'b' if B is, '=' otherwise, '?' if undecidable."""
    if r.n_pairs < 2 or not np.isfinite(r.wilcoxon_p):
        return "?"
    if r.wilcoxon_p < ALPHA:
        return "a" if r.mean_diff < 0 else "b" if r.mean_diff > 0 else "="
    return "="


def _park_outcome(r) -> str:
    if r.parking_p < ALPHA:
        return "a" if r.a_only_parked > r.b_only_parked else "b"
    return "="


def _cells_verdict(outcomes: list[str]) -> str:
    """holds: A significantly better in more than half the decidable cells and B in none;
    does not hold: A better in none, or not more often than B; mixed otherwise."""
    dec = [o for o in outcomes if o != "?"]
    if not dec:
        return NA
    w, lose = dec.count("a"), dec.count("b")
    if w > len(dec) / 2 and lose == 0:
        return HOLDS
    if w == 0 or w <= lose:
        return NOT_HOLD
    return MIXED


_RULE_5 = ("Cells = (RL agent ∈ {RQL, SQL}) × (each short δ, each short N, each s). Cost cells "
           "(δ, N): the RL agent beats MPC if its paired cost difference has mean < 0 and "
           "Wilcoxon p < 0.05. Parking cells (s): it beats MPC if it parks more in the discordant "
           "pairs with McNemar p < 0.05. A part holds if RL wins more than half of its cells and "
           "loses none, does not hold if RL wins none or not more often than it loses; "
           "the claim combines the applicable parts.")


def claim_5(ctx: Context) -> ClaimResult:
    """RQL and SQL beat MPC at short δ and short N (cost), and park far more often vs s.

    Parts (each applicable when its key is swept and MPC and an RL agent are present):
      δ: cost cells at the short δ values; N: cost cells at the short N values;
      s: parking cells at every s value. Cell outcomes: see `_cost_outcome`, `_park_outcome`;
      part verdict: `_cells_verdict`; claim verdict: `combine_parts`.
    """
    rl = [a for a in RL_AGENTS if a in ctx.agents]
    if "mpc" not in ctx.agents or not rl:
        return _na(5, "needs MPC and at least one of RQL, SQL", _RULE_5)
    parts, ev, sums = [], [], []
    for key, kind in (("sampling_time", "cost"), ("horizon", "cost"), ("step_multiplier", "park")):
        vals = ctx.values(key)
        if len(vals) < 2:
            continue
        cells = split_short_long(vals)[0] if kind == "cost" else vals
        outcomes = []
        for a in rl:
            ps = _paired_slice(ctx, key, a, "mpc")
            ps = ps[ps[key].isin(cells)]
            for r in ps.itertuples():
                v = fmt_value(key, getattr(r, key))
                if kind == "cost":
                    o = _cost_outcome(r)
                    ev.append(f"{SYMBOLS[key]} = {v}, {_agent(a)} − MPC: mean diff "
                              f"{_c(r.mean_diff)} [{_c(r.ci_low)}, {_c(r.ci_high)}], "
                              f"p = {_p(r.wilcoxon_p)}, wins {r.a_wins}:{r.b_wins} "
                              f"(n = {r.n_pairs}) → {_OUT[o].format(a=_agent(a))}")
                else:
                    o = _park_outcome(r)
                    ev.append(f"s = {v}, parked {_agent(a)} {r.a_parked} vs MPC {r.b_parked} "
                              f"(only {_agent(a)}: {r.a_only_parked}, only MPC: "
                              f"{r.b_only_parked}, McNemar p = {_p(r.parking_p)}) → "
                              f"{_OUT[o].format(a=_agent(a))}")
                outcomes.append(o)
        v = _cells_verdict(outcomes)
        parts.append(v)
        what = "parking" if kind == "park" else "cost at short " + SYMBOLS[key]
        sums.append(f"{what}: RL better in {outcomes.count('a')}, MPC better in "
                    f"{outcomes.count('b')} of {len(outcomes)} cells → {v}")
    if not parts:
        return _na(5, "no hyper-parameter is swept in this study", _RULE_5)
    return ClaimResult(5, CLAIM_TEXTS[5], combine_parts(parts), "; ".join(sums), _RULE_5, ev)


_OUT = {"a": "{a} better", "b": "MPC better", "=": "no significant difference",
        "?": "undecidable (too few pairs)"}


_RULE_6 = ("At N = 3: cost part true if SQL − RQL paired cost difference has mean < 0 and "
           "Wilcoxon p < 0.05; parking part true if SQL parks more in the discordant pairs with "
           "McNemar p < 0.05. Holds if both parts are true, mixed if one, does not hold if none.")


def claim_6(ctx: Context) -> ClaimResult:
    """SQL significantly beats RQL at N = 3 in cost and in parking count.
    Needs N = 3 in the study (on the N slice) and both SQL and RQL.

    cost part: mean(SQL − RQL) < 0 and Wilcoxon p < 0.05;
    parking part: SQL-only parkings > RQL-only parkings and McNemar p < 0.05.
    Verdict: holds if both, mixed if one, does not hold if neither (undecidable cost part with
    fewer than 2 pairs: decided on parking alone).
    """
    if "sql" not in ctx.agents or "rql" not in ctx.agents:
        return _na(6, "needs SQL and RQL", _RULE_6)
    ps = _paired_slice(ctx, "horizon", "sql", "rql")
    ps = ps[ps["horizon"] == 3]
    if ps.empty:
        return _na(6, "N = 3 is not in this study", _RULE_6)
    r = next(ps.itertuples())
    co, po = _cost_outcome(r), _park_outcome(r)
    cost = None if co == "?" else co == "a"
    park = po == "a"
    words = {"a": "SQL better", "b": "RQL better", "=": "no significant difference",
             "?": "undecidable (fewer than 2 pairs)"}
    ev = [f"cost: SQL − RQL mean diff {_c(r.mean_diff)} [{_c(r.ci_low)}, {_c(r.ci_high)}], "
          f"Wilcoxon p = {_p(r.wilcoxon_p)}, wins SQL {r.a_wins} : RQL {r.b_wins} "
          f"(n = {r.n_pairs}) → {words[co]}",
          f"parking: SQL {r.a_parked} vs RQL {r.b_parked} of the paired runs (only SQL "
          f"{r.a_only_parked}, only RQL {r.b_only_parked}, McNemar p = {_p(r.parking_p)}) → "
          f"{words[po]}"]
    summary = (f"cost diff {_c(r.mean_diff)} (p = {_p(r.wilcoxon_p)}), parked SQL {r.a_parked} "
               f"vs RQL {r.b_parked} (p = {_p(r.parking_p)})")
    return ClaimResult(6, CLAIM_TEXTS[6], verdict_from([cost, park]), summary, _RULE_6, ev)


_RULE_7 = (f"Cells = (RL agent) × (each long N). A cell is indistinguishable if the 95 % CI of "
           f"the paired cost difference RL − MPC lies within ±{EQUIVALENCE_MARGIN:.0%} of MPC's "
           f"mean cost and the parking counts do not differ (McNemar p ≥ 0.05). Holds if all "
           f"cells are indistinguishable, mixed if some, does not hold if none.")


def claim_7(ctx: Context) -> ClaimResult:
    """At long N, RQL and SQL are indistinguishable from MPC. Needs N swept with long values.

    Per cell (RL agent, N > median N): true iff ci_low ≥ −ε·m_MPC and ci_high ≤ ε·m_MPC
    (ε = EQUIVALENCE_MARGIN, m_MPC the mean MPC cost on the pairs) and McNemar p ≥ 0.05;
    undecidable with fewer than 2 pairs. Verdict over cells by `verdict_from`.
    """
    rl = [a for a in RL_AGENTS if a in ctx.agents]
    if "mpc" not in ctx.agents or not rl:
        return _na(7, "needs MPC and at least one of RQL, SQL", _RULE_7)
    vals = ctx.values("horizon")
    long = split_short_long(vals)[1]
    if not long:
        return _na(7, "N is not swept in this study", _RULE_7)
    res, ev = [], []
    for a in rl:
        ps = _paired_slice(ctx, "horizon", a, "mpc")
        for r in ps[ps["horizon"].isin(long)].itertuples():
            if r.n_pairs < 2 or not np.isfinite(r.ci_low):
                res.append(None)
                ev.append(f"N = {r.horizon}, {_agent(a)}: fewer than 2 pairs")
                continue
            tol = EQUIVALENCE_MARGIN * abs(r.mean_cost_b)
            eq = bool(r.ci_low >= -tol and r.ci_high <= tol and r.parking_p >= ALPHA)
            res.append(eq)
            rel = (100 * r.ci_low / r.mean_cost_b, 100 * r.ci_high / r.mean_cost_b) \
                if r.mean_cost_b else (math.nan, math.nan)
            ev.append(f"N = {r.horizon}, {_agent(a)} − MPC: CI [{_c(r.ci_low)}, {_c(r.ci_high)}]"
                      f" = [{_c(rel[0])} %, {_c(rel[1])} %] of MPC's {_c(r.mean_cost_b)}; parked "
                      f"{r.a_parked} vs {r.b_parked} (p = {_p(r.parking_p)}) → "
                      f"{'indistinguishable' if eq else 'distinguishable'}")
    dec = [x for x in res if x is not None]
    summary = (f"indistinguishable in {sum(dec)} of {len(dec)} cells (N ∈ "
               f"{{{', '.join(str(int(v)) for v in long)}}})")
    return ClaimResult(7, CLAIM_TEXTS[7], verdict_from(res), summary, _RULE_7, ev)


CLAIMS = (claim_1, claim_2, claim_3, claim_4, claim_5, claim_6, claim_7)


def evaluate_claims(ctx: Context) -> list[ClaimResult]:
    return [f(ctx) for f in CLAIMS]


def overall_verdict(verdicts) -> str:
    """Verdict of one claim over several studies: `combine_parts` of the studies' verdicts."""
    return combine_parts(verdicts)
