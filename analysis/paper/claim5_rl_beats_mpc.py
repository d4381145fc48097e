"""Claim 5: RQL and SQL generally beat MPC at shorter sampling times and horizons (cost), and
park far more often over s.

Rule (project's): parts δ, N, s (each applicable when its key is swept). Cells = (RL agent) ×
(each short δ, each short N, each s) on the key's slice, degenerate cells left out. A cell's
outcome comes from the HL sign and the Holm-adjusted p over the part's cells (`better`); part
verdict `cells_verdict`; claim verdict `combine_parts` (a part not in this study leaves the
claim undecidable here; the combined report joins the parts).
Sensitivity alternatives: the earlier rule (sign of the mean, unadjusted p, the asymmetric
`earlier_cells_verdict`, degenerate cells counted), short N = N ≤ SHORT_N_ALTERNATIVE, no
multiplicity correction, degenerate cells counted, parking read at the end.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from analysis.design import SYMBOLS, fmt_value, split_short_long
from analysis.paper import base
from analysis.paper.base import ClaimResult, Context
from analysis.paper.verdicts import (
    HOLDS,
    MIXED,
    NA,
    NOT_HOLD,
    UNDECIDABLE,
    cells_verdict,
    combine_parts,
)
from analysis.stats import ALPHA

NUMBER = 5
TEXT = ("RQL and SQL generally outperform MPC at shorter sampling times and horizons; far "
        "superior parking vs s")
SHORT_N_ALTERNATIVE = 3  # the alternative reading of "shorter horizons": N ≤ this
PARTS = (("sampling_time", "cost"), ("horizon", "cost"), ("step_multiplier", "park"))
RULE = ("Cells = (RL agent ∈ {RQL, SQL}) × (each short δ, each short N, each s), leaving out "
        "degenerate cells. Cost cells (δ, N): the RL agent beats MPC if the HL estimate of the "
        "paired cost difference is < 0 with Holm-adjusted Wilcoxon p < 0.05 (family: the "
        "part's cells); MPC beats it if > 0 likewise. Parking cells (s): the same with "
        "McNemar. A part holds if RL wins more than half of its cells and loses none, does "
        "not hold if RL wins none, mixed otherwise; the claim combines the parts.")
_OUT = {"a": "{a} better", "b": "MPC better", "=": "no significant difference",
        "?": "undecidable (too few pairs)"}


@dataclass(frozen=True)
class Reading:
    """One reading of the claim: the project's rule by default, an alternative otherwise."""

    short: str = "median"  # short values: below the median; "at most": N ≤ SHORT_N_ALTERNATIVE
    correct: bool = True  # Holm over the part's cells
    degenerate: bool = False  # count degenerate cells
    earlier: bool = False  # the earlier rule's cell outcome and part verdict
    col: str = "parked"  # parking column
    record: bool = False  # keep the adjusted p in ctx.adjusted


def earlier_cells_verdict(outcomes: list[str]) -> str:
    """The earlier rule's part verdict (a sensitivity alternative): holds if A wins more than
    half the decidable cells and loses none; does not hold if A wins none or no more than B."""
    dec = [o for o in outcomes if o != "?"]
    if not dec:
        return NA
    w, lose = dec.count("a"), dec.count("b")
    if w > len(dec) / 2 and lose == 0:
        return HOLDS
    if w == 0 or w <= lose:
        return NOT_HOLD
    return MIXED


def _earlier_outcome(r, t, kind: str) -> str:
    """The earlier rule's cell outcome: sign of the mean difference (costs) or of the
    discordant counts (parking), with the unadjusted p."""
    if kind == "cost":
        if r.n_pairs < 2 or not np.isfinite(r.wilcoxon_p):
            return "?"
        if r.wilcoxon_p >= ALPHA:
            return "="
        return "a" if r.mean_diff < 0 else "b" if r.mean_diff > 0 else "="
    return ("a" if t.wins > t.losses else "b") if t.p < ALPHA else "="


def _cells(ctx: Context, key: str, kind: str, rd: Reading) -> list:
    vals = ctx.values(key)
    if kind == "park":
        return vals
    if rd.short == "at most" and key == "horizon":
        return [v for v in vals if v <= SHORT_N_ALTERNATIVE]
    return split_short_long(vals)[0]


def _rows(ctx: Context, key: str, kind: str, rd: Reading):
    """The part's cells: (RL agent, paired row, test), and the degenerate ones left out."""
    cells = _cells(ctx, key, kind, rd)
    rows, left_out = [], []
    for a in (a for a in base.RL_AGENTS if a in ctx.agents):
        ps = base.paired_slice(ctx, key, a, "mpc")
        for r in ps[ps[key].isin(cells)].itertuples():
            if not rd.degenerate and (r.degenerate_a or r.degenerate_b):
                who = base.agent(a) if r.degenerate_a else "MPC"
                left_out.append(f"{base.agent(a)} − MPC at {SYMBOLS[key]} = "
                                f"{fmt_value(key, getattr(r, key))} ({who} degenerate)")
                continue
            rows.append((a, r, base.row_test(r, kind, rd.col)))
    return rows, left_out


def _evidence(key: str, kind: str, a: str, r, t, o: str) -> str:
    v = fmt_value(key, getattr(r, key))
    if kind == "cost":
        return (f"{SYMBOLS[key]} = {v}, {base.agent(a)} − MPC: {t.text()}; mean diff "
                f"{base.num(r.mean_diff)}, median diff {base.num(r.median_diff)} → "
                f"{_OUT[o].format(a=base.agent(a))}")
    return (f"s = {v}, parked {base.agent(a)} {r.a_parked} vs MPC {r.b_parked}: "
            f"{t.text(False)} → {_OUT[o].format(a=base.agent(a))}")


def _part(ctx: Context, key: str, kind: str, rd: Reading):
    """(part verdict, summary piece, evidence lines) of one part under one reading."""
    rows, left_out = _rows(ctx, key, kind, rd)
    tests = [t for _, _, t in rows]
    if rd.earlier:
        for t in tests:
            t.p_adj = t.p
    else:
        base.adjust(tests, rd.correct)
    m = len(tests) if (rd.correct and not rd.earlier) else 1
    outs, ev = [], []
    for a, r, t in rows:
        o = _earlier_outcome(r, t, kind) if rd.earlier else base.better(t, m, kind == "cost")
        outs.append(o)
        if rd.record:
            base.record(ctx, a, r, kind, t.p_adj, f"claim 5 ({SYMBOLS[key]} part)")
        ev.append(_evidence(key, kind, a, r, t, o))
    pv = (earlier_cells_verdict if rd.earlier else cells_verdict)(outs)
    if pv == NA and left_out:
        pv = UNDECIDABLE
    what = "parking" if kind == "park" else "cost at short " + SYMBOLS[key]
    line = (f"{what}: RL better in {outs.count('a')}, MPC better in {outs.count('b')}"
            f", undecidable {outs.count('?')} of {len(outs)} cells → {pv}"
            + (f" (left out, degenerate: {', '.join(left_out)})" if left_out else ""))
    return pv, line, ev


def _read(ctx: Context, rd: Reading):
    """Part verdicts, summary pieces and evidence of claim 5 under one reading."""
    parts, sums, ev = {}, [], []
    for key, kind in PARTS:
        if len(ctx.values(key)) < 2:
            parts[SYMBOLS[key]] = NA
            continue
        parts[SYMBOLS[key]], line, e = _part(ctx, key, kind, rd)
        sums.append(line)
        ev += e
    return parts, sums, ev


def _present(parts: dict) -> str:
    """The verdict of the parts this study has (what the sensitivity table compares)."""
    return combine_parts([x for x in parts.values() if x != NA])


def claim_5(ctx: Context) -> ClaimResult:
    """RL beats MPC at short δ and N, parks more over s (module docstring)."""
    if "mpc" not in ctx.agents or not any(a in ctx.agents for a in base.RL_AGENTS):
        return base.not_applicable(ctx, NUMBER, TEXT, "needs MPC and at least one of RQL, SQL",
                                   RULE)
    parts, sums, ev = _read(ctx, Reading(record=True))
    if all(v == NA for v in parts.values()):
        return base.not_applicable(ctx, NUMBER, TEXT, "no hyper-parameter is swept in this study",
                              RULE)
    absent = [k for k, x in parts.items() if x == NA]
    if absent:
        sums.append(f"parts {', '.join(absent)}: not in this study")
    res = ClaimResult(NUMBER, ctx.text(TEXT), combine_parts(parts.values()), "; ".join(sums),
                      RULE, ev, parts)

    def reading(**kw):
        p, s, _ = _read(ctx, Reading(**kw))
        return _present(p), "; ".join(s) or "–"

    alts = [base.alt("earlier rule (mean sign, no correction, asymmetric, degenerate counted)",
                *reading(earlier=True, degenerate=True)),
            base.alt(f"short N = N ≤ {SHORT_N_ALTERNATIVE}", *reading(short="at most")),
            base.alt("no multiplicity correction", *reading(correct=False)),
            base.alt("degenerate cells counted", *reading(degenerate=True)),
            base.alt("parking read at the end", *reading(col="parked_at_end"))]
    return base.finish(res, alts, _present(parts))
