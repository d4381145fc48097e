"""The paper's seven claims ("Results and discussion"), each decided on one study's numbers:
one module per claim (claim1_sweet_spot … claim7_long_horizon), its rule text beside its code
and its thresholds named there; the verdict words and how they combine (verdicts); the
ablation's verdict table (ablation).

Every claim has a decision rule (its module's docstring and RULE) that returns a verdict:
"holds", "does not hold", "mixed", "undecidable" (the data cannot decide: too few runs for the
test to reach p < 0.05, a part not applicable, runs missing) or "not applicable" (the study
does not sweep the key the claim is about, or lacks an agent it needs). Conventions:

* The claims are judged on the paper's agents, MPC, RQL and SQL (base.PAPER_AGENTS): the runs
  of other agents in a study are left out, and the claim's text says so.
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
  undecidable if the undecided ones could change that (analysis.paper.verdicts).
* Claims comparing agents (5, 6, 7) leave out degenerate cells (an agent whose objective was
  flat at every solve, analysis.stats.is_degenerate) and say so.
* Each claim also carries a rule-sensitivity table: the verdict under the project's rule and
  under defensible alternatives (among them the rule used before), with a line saying whether
  the verdict is robust to the rule.
"""

from __future__ import annotations

from analysis.paper import (
    claim1_sweet_spot,
    claim2_parking_over_delta,
    claim3_step_multiplier,
    claim4_horizon,
    claim5_rl_beats_mpc,
    claim6_sql_beats_rql,
    claim7_long_horizon,
)
from analysis.paper.base import MULTIPLICITY, PAPER_AGENTS, ClaimResult, Context, alt
from analysis.paper.claim1_sweet_spot import claim_1
from analysis.paper.claim2_parking_over_delta import claim_2
from analysis.paper.claim3_step_multiplier import claim_3
from analysis.paper.claim4_horizon import claim_4
from analysis.paper.claim5_rl_beats_mpc import claim_5
from analysis.paper.claim6_sql_beats_rql import claim_6
from analysis.paper.claim7_long_horizon import EQUIVALENCE_MARGIN, claim_7
from analysis.paper.verdicts import (
    HOLDS,
    MIXED,
    NA,
    NOT_HOLD,
    UNDECIDABLE,
    VERDICTS,
    across_studies,
    combine_parts,
    verdict_from,
)

__all__ = ["CLAIMS", "CLAIM_TEXTS", "EQUIVALENCE_MARGIN", "HOLDS", "MIXED", "MULTIPLICITY", "NA",
           "NOT_HOLD", "PAPER_AGENTS", "UNDECIDABLE", "VERDICTS", "ClaimResult", "Context",
           "claim_1", "claim_2", "claim_3", "claim_4", "claim_5", "claim_6", "claim_7",
           "combine_parts", "evaluate_claims", "overall_verdict", "verdict_from"]

MODULES = (claim1_sweet_spot, claim2_parking_over_delta, claim3_step_multiplier, claim4_horizon,
           claim5_rl_beats_mpc, claim6_sql_beats_rql, claim7_long_horizon)
CLAIMS = (claim_1, claim_2, claim_3, claim_4, claim_5, claim_6, claim_7)
CLAIM_TEXTS = {m.NUMBER: m.TEXT for m in MODULES}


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
                r.sensitivity.insert(0, alt("runs missing", UNDECIDABLE, note))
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
