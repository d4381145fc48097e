"""Verdicts that rest on one paired statistic, say when they cannot decide, leave degenerate
cells out, and show how they depend on the rule (issues 11 and 15)."""

from __future__ import annotations

import itertools
import json
import os
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from analysis import paper as C
from analysis import stats as S
from analysis.__main__ import main
from analysis.load import load_study
from analysis.options import FigureOptions
from analysis.report import analyse
from analysis.stats import paired_comparisons, summarize

try:
    from test_analysis_synth import make_study, noisy, summary_dict, write_run
except ImportError:  # tests/ collected as a package
    from tests.test_analysis_synth import make_study, noisy, summary_dict, write_run

ROOT = Path(__file__).resolve().parents[1]
NS = [1, 3, 5, 7, 9]  # short {1, 3}, long {7, 9}
SVG = FigureOptions(formats=("svg",))


def _ctx(path):
    st = load_study(path)
    r = st.runs
    try:
        from analysis.completeness import missing_runs
    except ImportError:  # before the completeness check existed
        return C.Context(r, summarize(r), paired_comparisons(r))
    return C.Context(r, summarize(r), paired_comparisons(r), missing_runs(r, st.configs))


# ------------------------------------------------------------------ statistics

def test_min_p_and_holm_against_references():
    # all n differences of one sign: the exact two-sided Wilcoxon / binomial p
    for n in (3, 5, 6, 10):
        assert S.min_p(n) == pytest.approx(stats.wilcoxon(np.arange(1.0, n + 1)).pvalue)
        assert S.min_p(n) == pytest.approx(stats.binomtest(n, n, 0.5).pvalue)
    assert S.min_p(3) == 0.25 and S.min_p(0) == 1.0
    # Holm by hand: sorted 0.01, 0.03, 0.04 → 3·0.01, max(0.03, 2·0.03), max(0.06, 1·0.04)
    assert S.holm([0.01, 0.04, 0.03, np.nan])[:3] == pytest.approx([0.03, 0.06, 0.06])
    assert np.isnan(S.holm([0.01, np.nan])[1])


def test_hodges_lehmann_is_the_median_of_walsh_averages():
    d = np.array([3.0, -1.0, 7.0, 2.0, 100.0])
    walsh = [(d[i] + d[j]) / 2 for i, j in itertools.combinations_with_replacement(range(5), 2)]
    assert S.hodges_lehmann(d) == pytest.approx(np.median(walsh))


# ------------------------------------------------------------------ mean vs paired median

def _outliers(a, dt, s, n, j):
    """MPC cheaper in 28 of 30 pairs (RL = 1.2 × MPC) but two huge MPC outliers (runs 0, 1)
    at N = 3: the mean difference RL − MPC is negative, the paired median positive."""
    mpc = 100.0 / n * (1 + 0.01 * j)
    if a == "mpc":
        return mpc * (2e4 if n == 3 and j < 2 else 1.0)
    return 1.2 * mpc


def test_direction_comes_from_the_paired_statistic_not_the_mean(tmp_path):
    c = _ctx(make_study(tmp_path, "out", {"horizon": NS}, 30, _outliers, rows=2))
    row = c.paired[(c.paired.comparison == "rql-mpc") & (c.paired.horizon == 3)].iloc[0]
    runs = c.runs[c.runs.horizon == 3]
    x = runs[runs.agent == "rql"].sort_values("run").total_cost.to_numpy()
    y = runs[runs.agent == "mpc"].sort_values("run").total_cost.to_numpy()
    d = x - y
    walsh = [(d[i] + d[j]) / 2 for i, j in itertools.combinations_with_replacement(range(30), 2)]
    assert row.mean_diff < 0 < row.median_diff  # the two statistics disagree
    assert row.hl_diff == pytest.approx(np.median(walsh)) and row.hl_diff > 0
    assert (row.a_wins, row.b_wins) == (2, 28)
    r = C.claim_5(c)
    cell = next(e for e in r.evidence if e.startswith("N = 3, RQL"))
    assert cell.endswith("MPC better")
    old = next(s for s in r.sensitivity if s["rule"].startswith("earlier rule"))
    assert "RL better in 2" in old["numbers"]  # the mean sign called RQL and SQL better at N = 3


# ------------------------------------------------------------------ symmetric cells

def test_five_five_split_is_mixed():
    from analysis.paper.claim5_rl_beats_mpc import earlier_cells_verdict
    from analysis.paper.verdicts import cells_verdict

    assert cells_verdict(["a"] * 5 + ["b"] * 5) == C.MIXED
    assert earlier_cells_verdict(["a"] * 5 + ["b"] * 5) == C.NOT_HOLD
    assert cells_verdict(["a"] * 3 + ["="]) == C.HOLDS
    assert cells_verdict(["="] * 4) == C.NOT_HOLD
    # an undecidable cell that could turn a win into a majority → undecidable
    assert cells_verdict(["a", "=", "?"]) == C.UNDECIDABLE
    assert cells_verdict(["b", "=", "?"]) == C.UNDECIDABLE
    assert cells_verdict(["a", "b", "?"]) == C.MIXED


# ------------------------------------------------------------------ robust vs flipping

def test_robust_claim_says_so(tmp_path):
    c = _ctx(make_study(tmp_path, "s", {"step_multiplier": [2.0, 3.0, 4.0, 5.0, 6.0]}, 12,
                        noisy(lambda a, dt, s, n: 100.0 * (1 - 0.05 * s)), rows=2))
    r = C.claim_3(c)
    assert r.verdict == C.HOLDS
    assert len(r.sensitivity) >= 3 and all(x["verdict"] == C.HOLDS for x in r.sensitivity)
    assert r.robustness.startswith("robust")
    doc = r.to_dict()
    assert doc["sensitivity"][0]["rule"] == "project's rule" and doc["robustness"]


def test_claim7_flips_between_rules(tmp_path):
    # RL costs 1.5 … 1.2 × MPC at long N: never within 5 % (does not hold), but the gap shrinks
    # steadily with N (Kendall's τ = −1 over N = 6 … 10) and both park in every run
    ratio = {6: 1.5, 7: 1.4, 8: 1.3, 9: 1.25, 10: 1.2}
    st = make_study(tmp_path, "f", {"horizon": list(range(1, 11))}, 12,
                    noisy(lambda a, dt, s, n: 100.0 / n * (ratio.get(n, 2.0) if a != "mpc"
                                                            else 1.0), 0.02), rows=2)
    r = C.claim_7(_ctx(st))
    assert r.verdict == C.NOT_HOLD
    by = {x["rule"]: x["verdict"] for x in r.sensitivity}
    assert by["the gap shrinks with N (Kendall's τ)"] == C.HOLDS
    assert by["parking alone (McNemar p ≥ 0.05)"] == C.HOLDS
    assert r.robustness.startswith("not robust")
    tau, p = stats.kendalltau(list(ratio), list(ratio.values()))
    assert tau == pytest.approx(-1.0) and p < 0.05  # the reference the rule should reproduce


# ------------------------------------------------------------------ degenerate cells

def _write(study, agent, n, j, cost, iters_max, runs=12):
    meta = summary_dict(agent, 0.01, 2.0, n, j, cost, runs=runs,
                        solver={"iterations_mean": float(iters_max > 0), "iterations_max":
                                iters_max, "not_converged": 0, "failed": 0, "solves": 100})
    write_run(study, meta, rows=2)


def test_degenerate_cell_is_flagged_and_left_out(tmp_path):
    st = tmp_path / "deg"
    for a, n, j in itertools.product(("mpc", "rql"), NS, range(12)):
        flat = a == "mpc" and n == 1
        cost = (1e9 if flat else 100.0 / n * (1.3 if a == "rql" else 1.0)) * (1 + 0.01 * j)
        _write(st, a, n, j, cost, 0 if flat else 7)
    c = _ctx(st)
    deg = c.summary[c.summary.degenerate]
    assert list(zip(deg.agent, deg.horizon, strict=True)) == [("mpc", 1)]
    row = c.paired[c.paired.horizon == 1].iloc[0]
    assert bool(row.degenerate_b) and not bool(row.degenerate_a)
    r = C.claim_5(c)
    # RQL "beats" the flat MPC at N = 1 only; left out, MPC wins the only remaining short cell
    assert r.parts["N"] == C.NOT_HOLD and "MPC degenerate" in r.summary
    counted = next(x for x in r.sensitivity if x["rule"] == "degenerate cells counted")
    assert counted["verdict"] == C.MIXED
    o = analyse(st, trajectories=False, options=SVG)
    assert "flat objective" in (st / "summary.md").read_text()
    assert pd.read_csv(st / "paired.csv")["degenerate_b"].astype(bool).sum() == 1
    assert o.variants[0].claims[4].parts["N"] == C.NOT_HOLD


def test_committed_horizon_study_degenerate_cells():
    """The committed runs: MPC at N = 1, 2 has a flat objective (cost 3.9e14 in every run)."""
    runs = pd.read_parquet(ROOT / "results/paper/horizon/runs.parquet")
    s = summarize(runs)
    deg = s[s.degenerate]
    assert sorted(zip(deg.agent, deg.horizon, strict=True)) == [("mpc", 1), ("mpc", 2)]
    assert (runs[(runs.agent == "mpc") & (runs.horizon <= 2)].total_cost > 3.8e14).all()


# ------------------------------------------------------------------ undecidable

def test_three_runs_cannot_decide(tmp_path):
    st = make_study(tmp_path, "three", {"horizon": NS}, 3,
                    noisy(lambda a, dt, s, n: 100.0 / n * (0.5 if a == "sql" else 1.0)),
                    parked=lambda a, dt, s, n, j: a == "sql", rows=2)
    res = {r.number: r for r in C.evaluate_claims(_ctx(st))}
    assert res[6].verdict == C.UNDECIDABLE  # SQL cheaper and parks in all 3 pairs: p = 0.25
    assert "p = 0.25" in res[6].summary
    assert res[5].parts["N"] == C.UNDECIDABLE and res[7].verdict == C.UNDECIDABLE


def test_part_not_applicable_never_holds(tmp_path):
    """Issue 11: MPC at N = 5 and RQL at N = 3 only; both park in every run."""
    root = tmp_path / "default"
    make_study(tmp_path, "default", {"horizon": [5]}, 8, lambda *a: 10.0, agents=("mpc",),
               rows=2)
    make_study(tmp_path, "default", {"horizon": [3]}, 8, lambda *a: 20.0, agents=("rql",),
               rows=2)
    r = C.claim_4(_ctx(root))
    assert r.verdict == C.UNDECIDABLE
    assert r.parts == {"a": C.UNDECIDABLE, "b": C.UNDECIDABLE}
    assert "no runs at N = 5 for RQL" in r.summary


def test_missing_runs_and_newer_files_are_warned(tmp_path, capsys):
    started = time.time() - 1
    st = make_study(tmp_path, "part", {"horizon": NS}, 12,
                    noisy(lambda a, dt, s, n: 100.0 / n), rows=2)
    gone = sorted((st / "runs").rglob("run=05.parquet"))[0]
    gone.unlink()
    for p in (st / "runs").rglob("*.parquet"):
        os.utime(p, (started - 100, started - 100))
    # figures as SVG only (what is checked here does not depend on their format)
    assert main([str(st), "--no-trajectories", "--format", "svg"]) == 0
    err = capsys.readouterr().err
    assert "1 runs missing in 1 experiments" in err and "missing run 5" in err
    doc = json.loads((st / "claims.json").read_text())
    assert doc["missing_runs"] == 1
    verdicts = {c["number"]: c["verdict"] for c in doc["variants"][0]["claims"]}
    assert {verdicts[k] for k in (4, 5, 6, 7)} == {C.UNDECIDABLE}
    rep = (st / "REPORT.md").read_text()
    assert "## Warnings" in rep and "runs missing" in rep
    # files written after the analysis started
    o = analyse(st, trajectories=False, started=started, options=SVG)
    assert not o.newer_files
    fresh = sorted((st / "runs").rglob("run=04.parquet"))[0]
    os.utime(fresh, None)
    o = analyse(st, trajectories=False, started=started, options=SVG)
    assert o.newer_files == [fresh]
    assert "newer than the analysis start" in (st / "REPORT.md").read_text()
    assert "newer than the analysis start" in capsys.readouterr().err
