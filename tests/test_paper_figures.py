"""The committed paper results and the analysis code cannot drift apart: regenerating each paper
study from its committed runs.parquet (no raw runs) reproduces the committed summary.csv,
paired.csv and claims.json to the last character, and the figures draw what pandas and scipy
compute from runs.parquet (their plotted data, not their pixels)."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from analysis.__main__ import main

PAPER = Path(__file__).resolve().parent.parent / "results" / "paper"
STUDIES = ("sampling", "step", "horizon", "sensitivity", "kinematic/horizon", "pendulum/step")
KEYS = ("sampling_time", "step_multiplier", "horizon")
BASE = {"sampling_time": 0.01, "step_multiplier": 2.0, "horizon": 5}
COMPARED = ("summary.csv", "summary.md", "paired.csv", "comparison.csv", "claims.json",
            "CLAIMS.md")


def regenerate(tmp: Path, study: str, *flags: str) -> Path:
    d = tmp / study  # the same folder name: claims.json records it
    d.mkdir(parents=True)
    shutil.copy(PAPER / study / "runs.parquet", d / "runs.parquet")
    assert main([str(d), "--no-trajectories", *flags]) == 0
    return d


@pytest.fixture(scope="module", params=STUDIES)
def regenerated(request, tmp_path_factory):
    """Each paper study regenerated, its figures as SVG only (the tables, claims and figure
    data do not depend on the format; PNG and PDF cost a raster and a second drawing)."""
    study = request.param
    return study, regenerate(tmp_path_factory.mktemp("paper"), study, "--format", "svg")


def test_tables_and_claims_reproduce_the_committed_files(regenerated):
    study, d = regenerated
    for name in COMPARED:
        got, want = (d / name).read_text(), (PAPER / study / name).read_text()
        assert got == want, f"{study}/{name} regenerated from runs.parquet differs from the " \
                            f"committed file (rerun `make paper-figures` and commit)"
    # the source is read, never rewritten
    assert (d / "runs.parquet").read_bytes() == (PAPER / study / "runs.parquet").read_bytes()
    rep = (d / "REPORT.md").read_text()
    assert "from [runs.parquet](runs.parquet)" in rep and "raw runs/ folder is absent" in rep


# ------------------------------------------------------------------ independent references

def slice_level(runs: pd.DataFrame, key: str) -> float:
    """Most common value (by runs); ties go to the baseline, else to the smallest."""
    counts = runs[key].value_counts()
    tied = sorted(counts[counts == counts.max()].index)
    return next((v for v in tied if math.isclose(v, BASE[key])), tied[0])


def variants(runs: pd.DataFrame):
    hashes = sorted(runs["config_hash"].unique())
    for h in hashes:
        yield (f"_{h}" if len(hashes) > 1 else ""), runs[runs["config_hash"] == h]


def slices(runs: pd.DataFrame):
    for suffix, vr in variants(runs):
        for key in [k for k in KEYS if vr[k].nunique() > 1]:
            sl = vr
            for k in KEYS:
                if k != key:
                    sl = sl[sl[k] == slice_level(vr, k)]
            yield f"{key}{suffix}", key, sl


def mean_t_interval(g: pd.DataFrame) -> pd.Series:
    x = g.loc[(g["status"] == "ok") & np.isfinite(g["total_cost"]), "total_cost"]
    lo, hi = stats.t.interval(0.95, len(x) - 1, loc=x.mean(), scale=stats.sem(x))
    return pd.Series({"n": len(x), "center": x.mean(), "ci_low": lo, "ci_high": hi})


def test_cost_figures_draw_the_mean_and_t_interval_of_the_runs(regenerated):
    study, d = regenerated
    runs = pd.read_parquet(PAPER / study / "runs.parquet")
    seen = 0
    for name, key, sl in slices(runs):
        drawn = pd.read_csv(d / "figures" / f"cost_vs_{name}.csv")
        want = sl.groupby(["agent", key]).apply(mean_t_interval, include_groups=False)
        got = drawn.set_index(["agent", key])
        assert sorted(got.index) == sorted(want.index)
        got = got.loc[want.index]
        assert (got["n"].to_numpy() == want["n"].to_numpy()).all()
        for c in ("center", "ci_low", "ci_high"):
            np.testing.assert_allclose(got[c], want[c], rtol=1e-9, err_msg=f"{name} {c}")
        # the band as drawn: log axis when the means span > 2 decades, cut at a tenth of the
        # smallest mean there; on a linear axis cut at 0 (costs are non-negative)
        m = want["center"][want["center"] > 0]
        if m.max() / m.min() > 100:
            floor = m.min() / 10
        else:
            floor = 0.0
        assert (sl["total_cost"].dropna() >= 0).all()
        np.testing.assert_allclose(got["band_low"], np.maximum(want["ci_low"], floor),
                                   rtol=1e-9)
        np.testing.assert_allclose(got["band_high"], want["ci_high"], rtol=1e-9)
        seen += 1
    assert seen == (4 if study == "sensitivity" else 1)


def test_parking_figures_count_the_runs(regenerated):
    study, d = regenerated
    runs = pd.read_parquet(PAPER / study / "runs.parquet")
    for name, key, sl in slices(runs):
        drawn = pd.read_csv(d / "figures" / f"parking_vs_{name}.csv").set_index(["agent", key])
        want = sl.groupby(["agent", key]).agg(runs=("run", "size"), parked=("parked", "sum"),
                                               parked_at_end=("parked_at_end", "sum"))
        assert sorted(drawn.index) == sorted(want.index)
        for c in want.columns:
            assert (drawn.loc[want.index, c].to_numpy() == want[c].to_numpy()).all(), name


def test_paired_figures_draw_the_paired_table(regenerated):
    """The paired curves are the paired table's mean difference and CI in % of B's mean."""
    study, d = regenerated
    runs = pd.read_parquet(PAPER / study / "runs.parquet")
    paired = pd.read_csv(d / "paired.csv")
    for name, key, sl in slices(runs):
        drawn = pd.read_csv(d / "figures" / f"paired_vs_{name}.csv")
        cell = paired[paired["config_hash"] == sl["config_hash"].iloc[0]] \
            if "config_hash" in paired.columns else paired
        for k in KEYS:
            if k != key:
                cell = cell[np.isclose(cell[k], sl[k].iloc[0])]
        m = drawn.merge(cell, on=["comparison", key], suffixes=("", "_t"))
        assert len(m) == len(drawn) == len(cell) > 0
        for c, src in (("rel", "mean_diff"), ("rel_low", "ci_low"), ("rel_high", "ci_high")):
            np.testing.assert_allclose(m[c], 100 * m[src] / m["mean_cost_b"], rtol=1e-9)
        # the paired mean difference itself, from the runs: both runs of a pair ok
        for r in m.itertuples():
            g = sl[sl[key] == getattr(r, key)]
            a = g[(g["agent"] == r.a) & (g["status"] == "ok")].set_index("run")["total_cost"]
            b = g[(g["agent"] == r.b) & (g["status"] == "ok")].set_index("run")["total_cost"]
            diff = (a - b).dropna()
            assert math.isclose(r.mean_diff, diff.mean(), rel_tol=1e-9, abs_tol=1e-9)


def test_comparison_against_mpc_from_the_runs(regenerated):
    """Each agent against MPC per cell: the HL estimate (median of the Walsh averages, computed
    here by a double loop), the wins and the Wilcoxon p (scipy) of the pairs of ok runs; the
    comparison figure plots the table's rows."""
    study, d = regenerated
    runs = pd.read_parquet(PAPER / study / "runs.parquet")
    table = pd.read_csv(d / "comparison.csv")
    assert set(table["agent"]) == {"rql", "sql"} and set(table["baseline"]) == {"mpc"}
    cells = runs.groupby(["config_hash", *KEYS]).ngroups
    assert len(table) == 2 * cells
    for r in table.sample(min(6, len(table)), random_state=0).itertuples():
        g = runs[(runs["config_hash"] == r.config_hash) & np.isclose(runs["sampling_time"],
                 r.sampling_time) & (runs["step_multiplier"] == r.step_multiplier)
                 & (runs["horizon"] == r.horizon) & (runs["status"] == "ok")]
        a = g[g["agent"] == r.agent].set_index("run")["total_cost"]
        b = g[g["agent"] == "mpc"].set_index("run")["total_cost"]
        diff = (a - b).dropna().to_numpy()
        walsh = [(diff[i] + diff[j]) / 2 for i in range(len(diff)) for j in range(i, len(diff))]
        assert r.n_pairs == len(diff) and r.wins == int((diff < 0).sum())
        assert math.isclose(r.hl, float(np.median(walsh)), rel_tol=1e-9)
        assert math.isclose(r.wilcoxon_p, stats.wilcoxon(diff).pvalue, rel_tol=1e-6)
    drawn = pd.concat([pd.read_csv(f) for f in sorted((d / "figures").glob("comparison*.csv"))])
    drawn = drawn.sort_values(["agent", "config_hash", *KEYS]).reset_index(drop=True)
    table = table.sort_values(["agent", "config_hash", *KEYS]).reset_index(drop=True)
    assert len(drawn) == len(table)
    np.testing.assert_allclose(drawn["hl_rel"], table["hl_rel"], rtol=1e-9)


# ------------------------------------------------------------------ the figure options

def test_median_with_seeded_bootstrap_linear_axis_and_svg(tmp_path):
    d = regenerate(tmp_path, "sampling", "--stat", "median", "--cost-axis", "linear",
                   "--format", "svg")
    figs = sorted(p.name for p in (d / "figures").iterdir())
    assert "cost_vs_sampling_time.svg" in figs and not any(f.endswith((".png", ".pdf"))
                                                          for f in figs)
    runs = pd.read_parquet(d / "runs.parquet")
    drawn = pd.read_csv(d / "figures" / "cost_vs_sampling_time.csv")
    for r in drawn.itertuples():
        x = runs[(runs.agent == r.agent) & (runs.sampling_time == r.sampling_time)
                 & (runs.status == "ok")]["total_cost"].to_numpy()
        # (the figure CSVs hold 12 significant digits: analysis.figures.CSV_FLOAT_FORMAT)
        assert r.center == pytest.approx(np.median(x), rel=1e-11)
        ci = stats.bootstrap((x,), np.median, n_resamples=9999, confidence_level=0.95,
                             method="BCa", rng=np.random.default_rng(0)).confidence_interval
        assert (r.ci_low, r.ci_high) == pytest.approx((ci.low, ci.high), rel=1e-9)
        assert r.ci_low <= r.center <= r.ci_high
        assert r.band_low == max(r.ci_low, 0.0)
    svg = (d / "figures" / "cost_vs_sampling_time.svg").read_text()
    assert "median" in svg and "bootstrap" in svg
    rep = (d / "REPORT.md").read_text()
    assert "![cost_vs_sampling_time](figures/cost_vs_sampling_time.svg)" in rep


def test_linear_axis_cuts_a_band_that_crosses_zero(tmp_path):
    """SQL's mean cost at δ = 0.001 has a t-interval reaching below 0: on a linear axis its band
    stops at 0, and the legend says so."""
    d = regenerate(tmp_path, "sampling", "--cost-axis", "linear", "--format", "svg")
    drawn = pd.read_csv(d / "figures" / "cost_vs_sampling_time.csv")
    below = drawn[drawn["ci_low"] < 0]
    assert len(below) > 0
    assert (below["band_low"] == 0).all()
    assert (drawn["band_low"] >= 0).all()
    svg = (d / "figures" / "cost_vs_sampling_time.svg").read_text()
    assert "band cut at 0" in svg


@pytest.mark.parametrize("flags, what", [
    (["--stat", "mode"], "--stat mode"), (["--cost-axis", "symlog"], "--cost-axis symlog"),
    (["--format", "png,gif"], "--format png,gif"), (["--figsize", "3"], "--figsize 3"),
    (["--figsize", "0,2"], "--figsize 0,2")])
def test_bad_figure_option_one_line_nothing_written(tmp_path, capsys, flags, what):
    d = tmp_path / "sampling"
    d.mkdir()
    shutil.copy(PAPER / "sampling" / "runs.parquet", d / "runs.parquet")
    assert main([str(d), *flags]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and what in err[0]
    assert sorted(p.name for p in d.iterdir()) == ["runs.parquet"]


def test_column_preset_and_figsize(tmp_path):
    from PIL import Image

    d = regenerate(tmp_path, "step", "--column", "--format", "png")
    w, h = Image.open(d / "figures" / "cost_vs_step_multiplier.png").size
    # bbox_inches="tight" trims or grows the canvas a little around the 3.4 x 2.6 in axes
    assert 2.5 * 200 < w < 5.0 * 200 and 2.0 * 200 < h < 4.5 * 200
    d2 = regenerate(tmp_path / "big", "step", "--figsize", "12,8", "--format", "png")
    w2, h2 = Image.open(d2 / "figures" / "cost_vs_step_multiplier.png").size
    assert w2 > 11 * 200 and h2 > 6.5 * 200 and w2 > 2 * w


def test_committed_reports_have_no_prose_line_over_300_characters():
    files = sorted(PAPER.rglob("REPORT.md")) + sorted(PAPER.rglob("CLAIMS.md"))
    assert len(files) >= 26
    for f in files:
        long = [ln for ln in f.read_text().splitlines()
                if len(ln) > 300 and not ln.startswith("|")]
        assert not long, f"{f}: {long[0][:80]}…"
