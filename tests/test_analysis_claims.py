"""The claim decision rules on constructed studies: each claim holds on data built to satisfy it
and does not hold (or is mixed / not applicable) on data built to contradict it."""

from __future__ import annotations

import numpy as np
import pytest

from analysis import paper as C
from analysis.load import load_study
from analysis.stats import paired_comparisons, summarize

try:
    from test_analysis_synth import make_study, noisy
except ImportError:  # tests/ collected as a package
    from tests.test_analysis_synth import make_study, noisy

DTS = [0.001, 0.005, 0.01, 0.015, 0.02]
SS = [2.0, 3.0, 4.0, 5.0, 6.0]
NS = [1, 3, 5, 7, 9]  # median 5: short {1, 3}, long {7, 9}
KEYS = {"sampling_time": DTS, "step_multiplier": SS, "horizon": NS}


def ctx(tmp_path, name, key, base, parked=None, runs=12, sd=0.05):
    """Study over `key`; cost = base(agent, value) × (1 + sd·z_run)."""
    idx = {"sampling_time": 0, "step_multiplier": 1, "horizon": 2}[key]

    def b(a, dt, s, n):
        return base(a, (dt, s, n)[idx])

    park = (lambda a, dt, s, n, j: parked(a, (dt, s, n)[idx], j)) if parked else None
    path = make_study(tmp_path, name, {key: KEYS[key]}, runs, noisy(b, sd), parked=park, rows=2)
    runs_df = load_study(path).runs
    return C.Context(runs_df, summarize(runs_df), paired_comparisons(runs_df))


def test_verdict_combinators():
    assert C.verdict_from([True, True]) == C.HOLDS
    # an undecided result counts when it could change the verdict
    assert C.verdict_from([False, None]) == C.UNDECIDABLE
    assert C.verdict_from([True, False, None]) == C.MIXED
    assert C.verdict_from([None]) == C.UNDECIDABLE
    assert C.verdict_from([]) == C.NA
    # a claim with a part that is not applicable never holds
    assert C.combine_parts([C.HOLDS, C.NA]) == C.UNDECIDABLE
    assert C.combine_parts([C.MIXED, C.NA]) == C.MIXED
    assert C.combine_parts([C.NOT_HOLD, C.NOT_HOLD]) == C.NOT_HOLD
    assert C.combine_parts([C.HOLDS, C.NOT_HOLD]) == C.MIXED
    assert C.combine_parts([C.NA, C.NA]) == C.NA


# ------------------------------------------------------------------ claims 1, 2 (δ study)

def v_shape(a, dt):
    return 100.0 * (1 + ((dt - 0.01) / 0.005) ** 2)


def rising(a, dt):
    return 100.0 * (1 + 100 * dt)


def test_claim1_sweet_spot_holds(tmp_path):
    r = C.claim_1(ctx(tmp_path, "v", "sampling_time", v_shape))
    assert r.verdict == C.HOLDS
    assert "3 of 3" in r.summary
    assert all("lowest median at δ = 0.01" in e for e in r.evidence)


def test_claim1_monotone_cost_does_not_hold(tmp_path):
    r = C.claim_1(ctx(tmp_path, "up", "sampling_time", rising))
    assert r.verdict == C.NOT_HOLD
    assert all("lowest median at the smallest δ" in e for e in r.evidence)


def test_claim1_mixed_and_insignificant_dip(tmp_path):
    r = C.claim_1(ctx(tmp_path, "mix", "sampling_time",
                      lambda a, dt: rising(a, dt) if a == "mpc" else v_shape(a, dt)))
    assert r.verdict == C.MIXED and "(RQL, SQL)" in r.summary
    # a dip of 0.1 % inside independent noise of 20 % (each δ its own noise, so the pairs do
    # not cancel it): interior minimum, but the ends are not significantly costlier
    def indep(a, dt, s, n, j):
        z = np.random.default_rng([7, j, int(round(dt * 1e4))]).standard_normal()
        return 100 * (1 + 0.001 * ((dt - 0.01) / 0.005) ** 2) * (1 + 0.2 * z)

    p = make_study(tmp_path, "flat", {"sampling_time": DTS}, 12, indep, rows=2)
    r = load_study(p).runs
    flat = C.Context(r, summarize(r), paired_comparisons(r))
    assert C.claim_1(flat).verdict == C.NOT_HOLD


def test_claim2_parking_peak(tmp_path):
    peak = {0.001: 3, 0.005: 8, 0.01: 12, 0.015: 8, 0.02: 4}
    c = ctx(tmp_path, "pk", "sampling_time", v_shape, parked=lambda a, dt, j: j < peak[dt])
    assert C.claim_2(c).verdict == C.HOLDS
    flat = ctx(tmp_path, "pf", "sampling_time", v_shape)  # all parked everywhere
    r = C.claim_2(flat)
    assert r.verdict == C.NOT_HOLD and "0 of 3" in r.summary


def test_delta_claims_not_applicable_on_horizon_study(tmp_path):
    c = ctx(tmp_path, "h", "horizon", lambda a, n: 100.0 / n)
    assert C.claim_1(c).verdict == C.NA and C.claim_2(c).verdict == C.NA
    assert C.claim_3(c).verdict == C.NA


# ------------------------------------------------------------------ claim 3 (s study)

def test_claim3_holds_when_larger_s_is_cheaper(tmp_path):
    c = ctx(tmp_path, "s1", "step_multiplier", lambda a, s: 100.0 * (1 - 0.03 * s))
    assert C.claim_3(c).verdict == C.HOLDS


def test_claim3_does_not_hold_when_larger_s_costs_more_or_parks_less(tmp_path):
    c = ctx(tmp_path, "s2", "step_multiplier", lambda a, s: 100.0 * (1 + 0.03 * s))
    assert C.claim_3(c).verdict == C.NOT_HOLD
    c = ctx(tmp_path, "s3", "step_multiplier", lambda a, s: 100.0 * (1 - 0.03 * s),
            parked=lambda a, s, j: j < 12 - s)
    assert C.claim_3(c).verdict == C.NOT_HOLD


# ------------------------------------------------------------------ claims 4–7 (N study)

def improving(a, n):
    return 1000.0 / n


def test_claim4_holds(tmp_path):
    c = ctx(tmp_path, "n1", "horizon", improving, parked=lambda a, n, j: n >= 5 or j < 4)
    r = C.claim_4(c)
    assert r.verdict == C.HOLDS
    assert "MPC 12/12, RQL 12/12, SQL 12/12" in r.summary


def test_claim4_mixed_when_one_agent_misses_a_parking_at_n5(tmp_path):
    c = ctx(tmp_path, "n2", "horizon", improving,
            parked=lambda a, n, j: not (a == "rql" and n == 5 and j == 0))
    r = C.claim_4(c)
    assert r.verdict == C.MIXED and "RQL 11/12" in r.summary


def test_claim4_does_not_hold(tmp_path):
    c = ctx(tmp_path, "n3", "horizon", lambda a, n: 100.0 * n,
            parked=lambda a, n, j: j % 2 == 0)
    assert C.claim_4(c).verdict == C.NOT_HOLD


def rl_better_short(a, n):
    return 1000.0 / n * (0.8 if a != "mpc" and n < 5 else 1.0)


def test_claim5_holds_when_rl_is_cheaper_at_short_horizons(tmp_path):
    r = C.claim_5(ctx(tmp_path, "c5", "horizon", rl_better_short))
    assert r.parts["N"] == C.HOLDS
    # parts δ and s are not in this study: the claim cannot hold on it
    assert r.verdict == C.UNDECIDABLE and "parts δ, s: not in this study" in r.summary
    assert "RL better in 4, MPC better in 0, undecidable 0 of 4 cells" in r.summary


def test_claim5_does_not_hold_when_mpc_is_cheaper(tmp_path):
    r = C.claim_5(ctx(tmp_path, "c5b", "horizon",
                      lambda a, n: 1000.0 / n * (1.2 if a != "mpc" else 1.0)))
    assert r.parts["N"] == C.NOT_HOLD
    assert "MPC better in 4" in r.summary


def test_claim5_parking_part_over_s(tmp_path):
    c = ctx(tmp_path, "c5s", "step_multiplier", lambda a, s: 100.0,
            parked=lambda a, s, j: a != "mpc" or j % 4 == 0)
    # 9 discordant pairs per cell: p = 2 · 2⁻⁹ = 0.0039; Holm over 10 cells: 0.039 < 0.05
    r = C.claim_5(c)
    assert r.parts["s"] == C.HOLDS and "parking: RL better in 10" in r.summary
    c = ctx(tmp_path, "c5t", "step_multiplier", lambda a, s: 100.0,
            parked=lambda a, s, j: a != "mpc" or j % 4 != 0)  # 3 discordant: not significant
    assert C.claim_5(c).parts["s"] == C.NOT_HOLD


def test_claim6_holds_and_does_not_hold(tmp_path):
    def cost(a, n):
        return 1000.0 / n * (0.7 if a == "sql" and n == 3 else 1.0)

    c = ctx(tmp_path, "c6", "horizon", cost,
            parked=lambda a, n, j: a == "sql" or n != 3 or j < 3)
    r = C.claim_6(c)
    assert r.verdict == C.HOLDS, r.evidence
    c = ctx(tmp_path, "c6m", "horizon", cost)  # cheaper, but both park in every run
    assert C.claim_6(c).verdict == C.MIXED
    c = ctx(tmp_path, "c6n", "horizon", improving)  # SQL ≡ RQL
    assert C.claim_6(c).verdict == C.NOT_HOLD


def test_claim6_not_applicable_without_n3(tmp_path):
    c = ctx(tmp_path, "c6x", "sampling_time", v_shape)  # N = 5 only
    assert C.claim_6(c).verdict == C.NA


def test_claim7_holds_when_identical_at_long_horizons(tmp_path):
    r = C.claim_7(ctx(tmp_path, "c7", "horizon", rl_better_short))
    assert r.verdict == C.HOLDS and "4 of 4 cells" in r.summary


@pytest.mark.parametrize("factor,verdict", [(1.2, C.NOT_HOLD), (1.02, C.HOLDS)])
def test_claim7_equivalence_margin(tmp_path, factor, verdict):
    # RL costs `factor` × MPC at long N: 20 % is outside the 5 % margin, 2 % inside
    r = C.claim_7(ctx(tmp_path, f"c7_{factor}", "horizon",
                      lambda a, n: 1000.0 / n * (factor if a != "mpc" else 1.0), sd=0.01))
    assert r.verdict == verdict


def test_evaluate_claims_returns_all_seven(tmp_path):
    res = C.evaluate_claims(ctx(tmp_path, "all", "horizon", rl_better_short))
    assert [r.number for r in res] == [1, 2, 3, 4, 5, 6, 7]
    assert all(r.verdict in C.VERDICTS and r.rule for r in res)


# ------------------------------------------------------------------ agents the paper lacks

FOURTH = "xql"  # an agent name the paper does not have
STUDIES = {  # key: (cost of the paper's agents, parked of the paper's agents, verdict decided)
    "sampling_time": (v_shape, lambda dt, j: j < {0.001: 3, 0.005: 8, 0.01: 10, 0.015: 8,
                                                   0.02: 4}[dt], (1, C.HOLDS)),
    "step_multiplier": (lambda a, s: 100.0 * (1 - 0.03 * s), lambda s, j: True, (3, C.HOLDS)),
    "horizon": (rl_better_short, lambda n, j: True, (7, C.HOLDS)),
}


@pytest.mark.parametrize("key", list(STUDIES))
def test_claims_are_judged_on_the_papers_agents_only(tmp_path, key):
    """A fourth agent that contradicts every claim (costlier at the paper's sweet spot and
    short horizons, never parking, a run missing) and its paired comparisons leave every
    verdict, summary and sensitivity row as they are without it; the claim text says so."""
    from analysis.completeness import missing_runs
    from analysis.stats import COMPARISONS

    base, park, (number, expected) = STUDIES[key]
    idx = {"sampling_time": 0, "step_multiplier": 1, "horizon": 2}[key]

    def cost(a, dt, s, n):
        v = (dt, s, n)[idx]
        return 50.0 * (1 + (3 - idx) * v) if a == FOURTH else base(a, v)

    def parked(a, dt, s, n, j):
        return a != FOURTH and park((dt, s, n)[idx], j)

    path = make_study(tmp_path, "four", {key: KEYS[key]}, 10, noisy(cost), parked=parked,
                      agents=("mpc", "rql", "sql", FOURTH), rows=2)
    next((path / "runs" / f"agent-{FOURTH}").rglob("run=00.parquet")).unlink()
    study = load_study(path)
    pairs = (*COMPARISONS, (FOURTH, "mpc"), ("sql", FOURTH))

    def claims(runs):
        c = C.Context(runs, summarize(runs), paired_comparisons(runs, pairs),
                      missing_runs(runs, study.configs))
        return C.evaluate_claims(c)

    assert FOURTH in set(study.runs["agent"])
    with_it = claims(study.runs)
    without = claims(study.runs[study.runs["agent"] != FOURTH].reset_index(drop=True))
    for w, o in zip(with_it, without, strict=True):
        assert o.claim == C.CLAIM_TEXTS[o.number]
        assert w.claim == f"{o.claim} (judged on MPC, RQL and SQL; left out: XQL)"
        assert {**w.to_dict(), "claim": ""} == {**o.to_dict(), "claim": ""}
    assert with_it[number - 1].verdict == expected
