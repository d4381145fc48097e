"""Every agent against a baseline agent (analysis.comparison): the statistics against hand-derived
values and scipy, and a study of five agents through the report, the figures and the CLI."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy import stats

from analysis import comparison as K
from analysis import figures as F
from analysis.__main__ import main
from analysis.load import load_study
from analysis.report import analyse
from tests.test_analysis_synth import make_study, noisy

FIVE = ("mpc", "rql", "sql", "rpo", "calf")


def _exact_interval(d, alpha=0.05):
    """Reference: the signed-rank null distribution of n ranks enumerated over all 2ⁿ sign
    patterns; k = the first count of Walsh averages below θ whose two-sided p is ≥ alpha; the
    interval [W_(k), W_(M+1−k)]."""
    n = len(d)
    counts = np.zeros(n * (n + 1) // 2 + 1)
    for signs in itertools.product((0, 1), repeat=n):
        counts[sum(r for r, s in zip(range(1, n + 1), signs, strict=True) if s)] += 1
    cdf = np.cumsum(counts) / 2**n
    k = next(g for g in range(len(cdf)) if min(1.0, 2 * cdf[g]) >= alpha)
    w = sorted((d[i] + d[j]) / 2 for i in range(n) for j in range(i, n))
    return w[k - 1], w[len(w) - k]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_hl_interval_is_the_inverted_exact_signed_rank_test(seed):
    d = np.random.default_rng(seed).normal(0.5, 1.0, 10)
    lo, hi = K.hl_interval(d)
    assert (lo, hi) == pytest.approx(_exact_interval(list(d)), rel=1e-12)


def test_hl_of_six_pairs_by_hand():
    """d = (−3, −1, 2, −4, −6, 1.5): its 21 Walsh averages sorted are −6, −5, −4.5, −4, −3.5,
    −3.5, −3, −2.5, −2.25, −2, −2, −1.25, −1, −1, −0.75, −0.5, 0.25, 0.5, 1.5, 1.75, 2; the
    median (11th) is −2. With 6 pairs the smallest exact two-sided p is 2/64 < 0.05 and the next
    4/64 ≥ 0.05, so k = 1: the interval is [min, max] of the Walsh averages, [−6, 2]. With 5
    pairs no shift can be rejected (2/32 ≥ 0.05): no interval."""
    d = [-3.0, -1.0, 2.0, -4.0, -6.0, 1.5]
    assert K.hodges_lehmann(d) == -2.0
    assert K.hl_interval(d) == (-6.0, 2.0)
    assert all(math.isnan(x) for x in K.hl_interval(d[:5]))


def _tiny(tmp_path):
    """Two agents, two cells, 6 runs: cost(new) − cost(mpc) = D[j] at δ = 0.01 and D[j] + 10 at
    δ = 0.02; mpc parks the even runs, new every run but the last."""
    d = {0.01: [-3.0, -1.0, 2.0, -4.0, -6.0, 1.5]}
    d[0.02] = [x + 10 for x in d[0.01]]
    return load_study(make_study(
        tmp_path, "tiny", {"sampling_time": [0.01, 0.02]}, 6,
        lambda a, dt, s, n, j: 100.0 + j + (d[dt][j] if a == "new" else 0.0),
        parked=lambda a, dt, s, n, j: (j % 2 == 0) if a == "mpc" else j != 5,
        agents=("mpc", "new"), rows=3))


def test_tiny_study_by_hand_and_scipy(tmp_path):
    t = K.baseline_comparison(_tiny(tmp_path).runs, "mpc")
    assert list(t["agent"]) == ["new", "new"] and list(t["baseline"]) == ["mpc", "mpc"]
    r1, r2 = t.iloc[0], t.iloc[1]
    assert (r1.hl, r1.hl_low, r1.hl_high) == pytest.approx((-2.0, -6.0, 2.0))
    assert (r2.hl, r2.hl_low, r2.hl_high) == pytest.approx((8.0, 4.0, 12.0))
    assert (r1.wins, r1.losses, r1.ties) == (4, 2, 0) and (r2.wins, r2.losses) == (0, 6)
    assert r1.wilcoxon_p == pytest.approx(stats.wilcoxon([-3, -1, 2, -4, -6, 1.5]).pvalue)
    assert r2.wilcoxon_p == pytest.approx(2 / 64)  # all six of one sign, exact
    # Holm over the two cells: the smaller p × 2, the larger kept (not below the first)
    assert r2.wilcoxon_p_holm == pytest.approx(min(1, 2 * r2.wilcoxon_p))
    assert r1.wilcoxon_p_holm == pytest.approx(max(r1.wilcoxon_p, r2.wilcoxon_p_holm))
    # 2/64 < 0.05 alone, but not after Holm over the two cells: no significant difference
    assert r2.wilcoxon_p_holm == pytest.approx(4 / 64)
    assert r2.cost_verdict == K.SAME and r1.cost_verdict == K.SAME
    # parking: new only in runs 1 and 3, mpc only nowhere (run 5: neither): exact McNemar
    assert (r1.only_parked, r1.only_baseline_parked) == (2, 0)
    assert r1.mcnemar_p == pytest.approx(0.5) == stats.binomtest(2, 2, 0.5).pvalue
    assert r1.parking_verdict == K.SAME
    assert r1.baseline_median == pytest.approx(102.5)  # median of 100..105
    assert r1.hl_rel == pytest.approx(-200 / 102.5)


def test_pairs_with_other_start_states_are_not_pairs(tmp_path):
    runs = _tiny(tmp_path).runs.copy()
    m = (runs["agent"] == "new") & (runs["run"] == 0)
    runs.loc[m, "start_angle"] += 0.1
    t = K.baseline_comparison(runs, "mpc")
    assert list(t["unmatched"]) == [1, 1] and list(t["n_pairs"]) == [5, 5]


def _five(tmp_path):
    base = dict(zip(FIVE, (100.0, 90.0, 80.0, 70.0, 60.0), strict=True))
    return make_study(tmp_path, "five", {"horizon": [3, 5]}, 6,
                      noisy(lambda a, dt, s, n: base[a] * n, 0.1),
                      parked=lambda a, dt, s, n, j: a != "calf" or j < 3, agents=FIVE, rows=5)


def _captured(monkeypatch):
    """The figures drawn (F.save patched to keep them open)."""
    figs = {}

    def keep(fig, out_dir, stem, formats=("png", "pdf"), data=None):
        figs[stem] = fig
        return []

    monkeypatch.setattr(F, "save", keep)
    return figs


def _legend_styles(fig) -> dict:
    leg = fig.axes[0].get_legend()
    return {t.get_text(): (tuple(h.get_color()), h.get_marker())
            for h, t in zip(leg.legend_handles, leg.get_texts(), strict=True)
            if t.get_text() in {a.upper() for a in FIVE}}


def test_five_agents_in_the_figures_with_their_own_colours_and_markers(tmp_path, monkeypatch):
    figs = _captured(monkeypatch)
    analyse(_five(tmp_path), trajectories=False)
    for stem in ("cost_vs_horizon", "comparison"):
        styles = _legend_styles(figs[stem])
        want = set(FIVE) if stem == "cost_vs_horizon" else set(FIVE) - {"mpc"}
        assert set(styles) == {a.upper() for a in want}
        assert len({c for c, _ in styles.values()}) == len(want)  # distinct colours
        assert len({m for _, m in styles.values()}) == len(want)  # distinct markers
    for a in FIVE:  # the same agent has the same style in both
        if a != "mpc":
            assert (_legend_styles(figs["cost_vs_horizon"])[a.upper()]
                    == _legend_styles(figs["comparison"])[a.upper()])
    # the built-in agents keep their colours whatever the other agents
    assert F.agent_color("sql", FIVE) == F.agent_color("sql", ["sql"]) == F._PALETTE[2]


def test_five_agents_in_the_report_and_tables(tmp_path):
    o = analyse(_five(tmp_path), trajectories=False)
    text = (o.study.path / "REPORT.md").read_text()
    sec = text.split("## Each agent against MPC")[1].split("\n## ")[0]
    for a in FIVE[1:]:
        assert f"- {a.upper()} against MPC over 2 cells" in sec
        assert sum(line.startswith(f"| {a.upper()} | N = ") for line in sec.splitlines()) == 2
    assert "![comparison](figures/comparison.png)" in sec
    csv = (o.study.path / "comparison.csv").read_text()
    assert all(f"\n{a}," in csv for a in FIVE[1:])
    paired = o.paired["comparison"].unique()
    assert len(paired) == 10  # every pair of the five
    assert list(paired[:3]) == ["rpo-mpc", "calf-mpc", "sql-mpc"]
    assert "judged on the paper's agents (MPC, RQL, SQL) only; CALF, RPO" in text


def test_claims_judged_on_the_paper_agents_only(tmp_path):
    five = analyse(_five(tmp_path / "a"), trajectories=False)
    cost = dict(zip(FIVE, (100.0, 90.0, 80.0, 70.0, 60.0), strict=True))
    three = analyse(make_study(tmp_path / "b", "three", {"horizon": [3, 5]}, 6,
                               noisy(lambda a, dt, s, n: cost[a] * n, 0.1), rows=5),
                    trajectories=False)
    assert ([(c.number, c.verdict, c.summary) for c in five.variants[0].claims]
            == [(c.number, c.verdict, c.summary) for c in three.variants[0].claims])


def test_cli_baseline_other_agent_and_missing_one(tmp_path, capsys):
    study = _five(tmp_path)
    assert main([str(study), "--no-trajectories", "--baseline", "nope", "--format", "png"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--baseline nope" in err[0] and "rpo" in err[0]
    assert not (study / "REPORT.md").exists()  # nothing written
    assert main([str(study), "--no-trajectories", "--baseline", "rpo", "--format", "png"]) == 0
    text = (study / "REPORT.md").read_text()
    assert "## Each agent against RPO" in text and "- MPC against RPO over 2 cells" in text


def test_five_agents_in_the_html_page(tmp_path):
    import re

    o = analyse(_five(tmp_path), trajectories=False, html=True)
    page = (o.study.path / "REPORT.html").read_text()
    sec = page.split("<h2>Each agent against MPC</h2>")[1].split("<h2>")[0]
    for a in FIVE[1:]:
        assert f"<li>{a.upper()} against MPC over 2 cells" in sec
        assert sec.count(f"<td class=l>{a.upper()}</td>") == 2
    assert 'alt="comparison"' in sec
    # the cost chart: one trace per agent, each with its own colour
    traces = re.findall(r'"line":\{"color":"(#[0-9a-f]{6})"\},"mode":"lines\+markers","name":"'
                        r'([A-Z]+)"', page)
    assert {n for _, n in traces} == {a.upper() for a in FIVE}
    assert len({c for c, _ in traces}) == len(FIVE)
