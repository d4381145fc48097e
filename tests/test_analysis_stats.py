"""Statistics of the analysis against scipy.stats as the independent reference."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy import stats

from analysis.load import load_study
from analysis.stats import mcnemar_p, mean_ci, paired_comparisons, summarize, wilcoxon_p

try:
    from test_analysis_synth import make_study, noisy, summary_dict, write_run
except ImportError:  # tests/ collected as a package
    from tests.test_analysis_synth import make_study, noisy, summary_dict, write_run


@pytest.mark.parametrize("n", [2, 3, 7, 30])
def test_mean_ci_matches_scipy_t_interval(n):
    x = np.random.default_rng(n).lognormal(3.0, 1.0, n)
    got_n, m, lo, hi, half = mean_ci(x)
    ref = stats.t.interval(0.95, n - 1, loc=x.mean(), scale=stats.sem(x))
    assert got_n == n
    assert m == pytest.approx(x.mean(), rel=1e-12)
    assert (lo, hi) == pytest.approx(ref, rel=1e-12)
    assert half == pytest.approx((ref[1] - ref[0]) / 2, rel=1e-12)


def test_mean_ci_other_level_and_nonfinite_values_dropped():
    x = np.array([1.0, 2.0, np.nan, 4.0, np.inf, 8.0])
    n, m, lo, hi, _ = mean_ci(x, level=0.9)
    fin = np.array([1.0, 2.0, 4.0, 8.0])
    assert n == 4 and m == pytest.approx(fin.mean())
    assert (lo, hi) == pytest.approx(stats.t.interval(0.9, 3, loc=fin.mean(),
                                                      scale=stats.sem(fin)))


def test_mean_ci_degenerate_sizes():
    n, m, lo, hi, half = mean_ci([5.0])
    assert n == 1 and m == 5.0 and all(math.isnan(v) for v in (lo, hi, half))
    n, m, *_ = mean_ci([])
    assert n == 0 and math.isnan(m)
    n, m, lo, hi, half = mean_ci([3.0, 3.0, 3.0])
    assert (lo, hi, half) == (3.0, 3.0, 0.0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_wilcoxon_p_matches_scipy(seed):
    d = np.random.default_rng(seed).normal(0.3, 1.0, 25)
    assert wilcoxon_p(d) == pytest.approx(stats.wilcoxon(d).pvalue, rel=1e-12)


def test_wilcoxon_all_zero_differences_do_not_crash():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert wilcoxon_p(np.zeros(10)) == 1.0
    assert math.isnan(wilcoxon_p([]))
    # zeros mixed with non-zeros: scipy's default (zeros discarded)
    d = np.array([0.0, 0.0, 1.5, -0.2, 2.0, 3.1, 0.7, 1.1])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = stats.wilcoxon(d).pvalue
    assert wilcoxon_p(d) == pytest.approx(ref)


def test_mcnemar_matches_binomial_test():
    assert mcnemar_p(8, 1) == pytest.approx(stats.binomtest(8, 9, 0.5).pvalue)
    assert mcnemar_p(0, 6) == pytest.approx(2 * 0.5**6)
    assert mcnemar_p(0, 0) == 1.0


def _status(a, dt, s, n, j):
    if a == "mpc" and j == 1:
        return "diverged"
    if a == "rql" and j == 2:
        return "failed"
    return "ok"


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    root = tmp_path_factory.mktemp("stats")
    base = {"mpc": 100.0, "rql": 90.0, "sql": 70.0}
    path = make_study(root, "st", {"sampling_time": [0.005, 0.01]}, 8,
                      noisy(lambda a, dt, s, n: base[a] * (1 + 50 * dt), 0.2, seed=3),
                      parked=lambda a, dt, s, n, j: j % 3 != 0, status=_status, rows=5)
    return load_study(path)


def test_summary_counts_and_statistics(study):
    runs = study.runs
    summ = summarize(runs)
    assert list(summ.columns[:4]) == ["agent", "sampling_time", "step_multiplier", "horizon"]
    assert len(summ) == 6
    for r in summ.itertuples():
        g = runs[(runs.agent == r.agent) & (runs.sampling_time == r.sampling_time)]
        ok = g[g.status == "ok"]["total_cost"].to_numpy()
        ref = stats.t.interval(0.95, len(ok) - 1, loc=ok.mean(), scale=stats.sem(ok))
        assert r.runs == 8
        assert r.n == len(ok) == (7 if r.agent in ("mpc", "rql") else 8)
        assert r.mean_cost == pytest.approx(ok.mean())
        assert (r.ci_low, r.ci_high) == pytest.approx(ref)
        assert r.median_cost == pytest.approx(np.median(ok))
        assert r.diverged == (1 if r.agent == "mpc" else 0)
        assert r.failed == (1 if r.agent == "rql" else 0)
        assert r.parked == sum(j % 3 != 0 for j in range(8))
        assert r.solver_iterations_mean == pytest.approx(3.0)
        assert r.solver_failed_fraction == 0.0


def test_solver_fractions_weighted_by_solves(tmp_path):
    st = tmp_path / "w"
    for j, (it, solves, failed) in enumerate([(2.0, 100, 5), (10.0, 300, 0)]):
        write_run(st, summary_dict("mpc", 0.01, 2, 5, j, 1.0, solver={
            "iterations_mean": it, "iterations_max": 50, "not_converged": 0, "failed": failed,
            "solves": solves}), rows=3)
    r = summarize(load_study(st).runs).iloc[0]
    assert r.solver_iterations_mean == pytest.approx((2 * 100 + 10 * 300) / 400)
    assert r.solver_failed_fraction == pytest.approx(5 / 400)


def test_paired_differences_match_scipy(study):
    runs = study.runs
    pc = paired_comparisons(runs)
    assert set(pc["comparison"]) == {"sql-mpc", "rql-mpc", "sql-rql"}
    for r in pc.itertuples():
        ga = runs[(runs.agent == r.a) & (runs.sampling_time == r.sampling_time)].set_index("run")
        gb = runs[(runs.agent == r.b) & (runs.sampling_time == r.sampling_time)].set_index("run")
        keep = [j for j in ga.index if ga.status[j] == "ok" and gb.status[j] == "ok"]
        d = ga.total_cost[keep].to_numpy() - gb.total_cost[keep].to_numpy()
        assert r.n_pairs == len(keep)
        assert r.mean_diff == pytest.approx(d.mean())
        ref = stats.t.interval(0.95, len(d) - 1, loc=d.mean(), scale=stats.sem(d))
        assert (r.ci_low, r.ci_high) == pytest.approx(ref)
        assert r.wilcoxon_p == pytest.approx(stats.wilcoxon(d).pvalue)
        assert r.a_wins == int((d < 0).sum()) and r.b_wins == int((d > 0).sum())
        assert r.a_wins + r.b_wins + r.ties == r.n_pairs
    # SQL − MPC excludes MPC's diverged run 1; RQL − MPC also RQL's failed run 2
    row = pc[(pc.comparison == "rql-mpc") & (pc.sampling_time == 0.01)].iloc[0]
    assert row.n_pairs == 6
    assert row.mean_diff < 0 and row.a_wins == 6


def test_paired_identical_agents_give_zero_differences(tmp_path):
    st = make_study(tmp_path, "same", {}, 6, lambda a, dt, s, n, j: 10.0 + j, rows=3)
    pc = paired_comparisons(load_study(st).runs)
    assert (pc["mean_diff"] == 0).all() and (pc["wilcoxon_p"] == 1.0).all()
    assert (pc["ties"] == 6).all() and (pc["parking_p"] == 1.0).all()


def test_wilcoxon_with_ties_and_zeros_is_scipys():
    """The vectorised permutation branch (ties or zeros, n <= 13) gives scipy's wilcoxon p
    bit for bit, as do the branches left to scipy (no ties: exact; n > 13: asymptotic)."""
    from analysis.stats import signed_rank_p, tost_log_ratio
    rng = np.random.default_rng(3)
    cases = [(np.r_[np.zeros(2), np.full(3, 0.3), -0.1, 0.7],  # zeros and ties
              ("greater", "less", "two-sided")),
             (np.full(8, np.log(1.2)) - np.log(1.05), ("greater", "two-sided")),  # all tied
             (rng.integers(-3, 4, 13) * 0.25, ("less",)),  # n = 13, the last permutation size
             (rng.normal(size=9), ("greater", "two-sided")),  # no ties: scipy's exact distribution
             (rng.integers(-3, 4, 20) * 0.5, ("greater",))]  # n > 13 with ties: asymptotic
    for x, alternatives in cases:
        for alt in alternatives:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                ref = stats.wilcoxon(x, alternative=alt).pvalue
            assert signed_rank_p(x, alt) == ref, (x, alt)
    a = np.full(12, 120.0)
    assert tost_log_ratio(a, a / 1.2, 0.05) == 1.0  # ratio 1.2 is outside ±5 %
