"""End to end: `python -m analysis` on synthetic studies writes every table, figure and report."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from analysis import trajectories as T
from analysis.__main__ import main
from analysis.figures import spans_decades
from analysis.load import load_study
from analysis.report import analyse, combine

try:
    from test_analysis_synth import make_study, noisy
except ImportError:  # tests/ collected as a package
    from tests.test_analysis_synth import make_study, noisy

PNG = b"\x89PNG\r\n\x1a\n"


def _assert_figure(path):
    assert path.is_file(), path
    data = path.read_bytes()
    assert len(data) > 5000, path
    assert data.startswith(PNG if path.suffix == ".png" else b"%PDF"), path


def _v(a, dt, s, n):
    return {"mpc": 100.0, "rql": 90.0, "sql": 80.0}[a] * (1 + ((dt - 0.01) / 0.005) ** 2)


def _status(a, dt, s, n, j):
    return "diverged" if (a == "mpc" and dt == 0.02 and j == 0) else "ok"


@pytest.fixture(scope="module")
def sampling(tmp_path_factory):
    root = tmp_path_factory.mktemp("rep")
    st = make_study(root, "sampling", {"sampling_time": [0.001, 0.005, 0.01, 0.015, 0.02]}, 6,
                    noisy(_v, 0.05), status=_status, rows=30)
    return st, analyse(st)


def test_outputs_written(sampling):
    st, o = sampling
    for name in ("summary.csv", "summary.md", "paired.csv", "comparison.csv", "runs.parquet",
                 "claims.json", "REPORT.md", "CLAIMS.md"):
        assert (st / name).is_file() and (st / name).stat().st_size > 0, name
    figs = {p.name for p in (st / "figures").iterdir()}
    expected = {f"{k}_vs_sampling_time.{e}" for k in ("cost", "parking", "paired")
                for e in ("png", "pdf")}
    expected |= {f"trajectories_{a}_d0.01_s2_N5.{e}" for a in ("mpc", "rql", "sql")
                 for e in ("png", "pdf")}
    expected |= {f"comparison.{e}" for e in ("png", "pdf")}  # every agent against MPC
    data = {f"{k}_vs_sampling_time.csv" for k in ("cost", "parking", "paired")}
    data.add("comparison.csv")
    assert figs == expected | data
    for f in expected:
        _assert_figure(st / "figures" / f)
    assert set(map(str, o.written)) >= {str(st / "figures" / f) for f in expected}


def test_summary_csv_matches_the_runs(sampling):
    st, _ = sampling
    df = pd.read_csv(st / "summary.csv")
    assert list(df.columns[:4]) == ["agent", "sampling_time", "step_multiplier", "horizon"]
    assert len(df) == 15
    runs = pd.read_parquet(st / "runs.parquet")
    assert len(runs) == 90
    row = df[(df.agent == "mpc") & (df.sampling_time == 0.02)].iloc[0]
    ok = runs[(runs.agent == "mpc") & (runs.sampling_time == 0.02) & (runs.status == "ok")]
    x = ok.total_cost.to_numpy()
    assert (row.runs, row.n, row.diverged, row.failed) == (6, 5, 1, 0)
    lo, hi = stats.t.interval(0.95, len(x) - 1, loc=x.mean(), scale=stats.sem(x))
    assert row.mean_cost == pytest.approx(x.mean(), rel=1e-9)
    assert (row.ci_low, row.ci_high) == pytest.approx((lo, hi), rel=1e-9)


def test_report_embeds_figures_and_decides_claims(sampling):
    st, o = sampling
    rep = (st / "REPORT.md").read_text()
    for link in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", rep):
        assert (st / link).is_file(), link
    assert "figures/cost_vs_sampling_time.png" in rep
    assert "figures/parking_vs_sampling_time.png" in rep
    assert "Student t" in rep and "Wilcoxon" in rep
    assert "nproc" in rep and "Total wall time" in rep
    assert "1 diverged" in rep
    doc = json.loads((st / "claims.json").read_text())
    verdicts = {c["number"]: c["verdict"] for c in doc["variants"][0]["claims"]}
    # the constructed sweet spot, but 6 runs (5 pairs for MPC at δ = 0.02) cannot reach
    # p < 0.05 / 6 (Holm over 3 agents × 2 ends): 2 · 2⁻⁶ = 0.031
    assert verdicts[1] == "undecidable"
    assert verdicts[4] == "not applicable" and verdicts[7] == "not applicable"
    assert "| 1 |" in rep and "**undecidable**" in rep
    assert doc["wall_time_s"] == pytest.approx(90 * 0.5)


def long_prose_lines(text: str, limit: int = 300) -> list[str]:
    """Lines of a markdown report longer than `limit` that are not table rows."""
    return [ln for ln in text.splitlines() if len(ln) > limit and not ln.startswith("|")]


def test_report_leads_with_the_answer(sampling):
    """REPORT.md: summary table, figures, paired comparisons, then the claims in one short line
    each; the deciding numbers in CLAIMS.md; no prose line over 300 characters."""
    st, o = sampling
    rep = (st / "REPORT.md").read_text()
    order = ["## Summary\n", "## Figures", "## Paired comparisons", "## The paper's claims",
             "## Summary table"]
    at = [rep.index(h) for h in order]
    assert at == sorted(at)
    # the summary: agent × δ, median cost of the ok runs [CI]; parked / runs
    header = next(ln for ln in rep.splitlines() if ln.startswith("| agent | δ = 0.001"))
    assert header.count("δ = ") == 5
    row = next(ln for ln in rep.splitlines() if ln.startswith("| MPC |"))
    cell = [c.strip() for c in row.strip("|").split("|")][5]  # δ = 0.02
    runs = o.study.runs
    g = runs[(runs.agent == "mpc") & (runs.sampling_time == 0.02)]
    ok = g[g.status == "ok"].total_cost.to_numpy()
    m = re.fullmatch(r"(\S+) \[(\S+), (\S+)\]; (\d+) / (\d+)", cell)
    assert m, cell
    med, lo, hi = (float(x) for x in m.groups()[:3])
    assert med == pytest.approx(np.median(ok), rel=5e-3)  # shown to 3 digits
    assert ok.min() * (1 - 5e-3) <= lo <= med <= hi <= ok.max() * (1 + 5e-3)  # 3 digits
    assert (int(m.group(4)), int(m.group(5))) == (int(g.parked.sum()), 6)
    # claims: the decided ones in the table, those that cannot apply on one line
    assert "### Claim" not in rep and "Rule sensitivity" not in rep
    na = [ln for ln in rep.splitlines() if ln.startswith("Not applicable to this study")]
    assert len(na) == 1
    named = {int(x) for x in re.findall(r"claims? ([\d, ]+) \(", na[0])
             for x in x.split(",") if x.strip()}
    verdicts = {c.number: c.verdict for c in o.variants[0].claims}
    assert named == {i for i, v in verdicts.items() if v == "not applicable"} == {3, 4, 6, 7}
    table = [ln for ln in rep.splitlines() if re.match(r"\| \d \| ", ln)]
    assert [int(ln.split("|")[1]) for ln in table] == [1, 2, 5]
    assert "[numbers](CLAIMS.md#claim-1)" in rep
    claims = (st / "CLAIMS.md").read_text()
    assert '<a id="claim-1"></a>' in claims and "## Claim 1: undecidable" in claims
    assert "Rule sensitivity" in claims and "## Claim 4" not in claims
    assert not long_prose_lines(rep) and not long_prose_lines(claims)


def test_log_scale_rule():
    assert spans_decades([1.0, 50.0, 101.0])
    assert not spans_decades([1.0, 99.0])
    assert not spans_decades([-5.0, 1.0, 50.0])


def test_two_swept_keys_and_two_configs(tmp_path):
    st = make_study(tmp_path, "grid", {"horizon": [3, 5], "step_multiplier": [2.0, 4.0]}, 3,
                    lambda a, dt, s, n, j: 10.0 * n + s + j, agents=("mpc", "sql"), rows=3)
    make_study(tmp_path, "grid", {"horizon": [3, 5], "step_multiplier": [2.0, 4.0]}, 3,
               lambda a, dt, s, n, j: 20.0 * n + s + j, agents=("mpc", "sql"), rows=3,
               config_hash="bbbbbbbbbb", agent__solver="slsqp")
    o = analyse(st, trajectories=False)
    assert len(o.variants) == 2
    labels = {v.config_hash: v.label for v in o.variants}
    assert labels["bbbbbbbbbb"] == "agent.solver=slsqp"
    names = {p.name for p in (st / "figures").iterdir()}
    for h in ("a380007a58", "bbbbbbbbbb"):
        for k in ("horizon", "step_multiplier"):
            assert f"cost_vs_{k}_{h}.png" in names and f"parking_vs_{k}_{h}.pdf" in names
    df = pd.read_csv(st / "summary.csv")
    assert {"config_hash", "variant"} <= set(df.columns) and len(df) == 16
    assert "agent.solver=slsqp" in (st / "REPORT.md").read_text()


def test_trajectory_cli_selection(tmp_path, capsys):
    st = make_study(tmp_path, "t", {"horizon": [3, 5]}, 4, lambda a, dt, s, n, j: 10.0 + j,
                    parked=lambda a, dt, s, n, j: j != 1, rows=20)
    out = tmp_path / "out"
    assert T.main([str(st), "--agent", "sql", "--horizon", "3", "--run", "2",
                   "--out", str(out)]) == 0
    _assert_figure(out / "trajectories_sql_d0.01_s2_N3.png")
    _assert_figure(out / "trajectories_sql_d0.01_s2_N3.pdf")
    assert T.main([str(st), "--horizon", "4"]) == 2
    err = capsys.readouterr().err
    assert "horizon=4 is not in the study" in err
    groups = T.select(load_study(st).runs)
    assert [g.agent.iloc[0] for g in groups] == ["mpc", "rql", "sql"]
    assert all((g.horizon == 5).all() and len(g) == 4 for g in groups)  # baseline N = 5


def test_combine_studies(tmp_path, capsys):
    root = tmp_path / "paper"
    make_study(root, "sampling", {"sampling_time": [0.001, 0.01, 0.02]}, 10,
               noisy(_v, 0.05), rows=3)  # 10 runs: 4 could not reach p < 0.05
    make_study(root, "horizon", {"horizon": [1, 3, 5, 7, 9]}, 4,
               lambda a, dt, s, n, j: 100.0 / n + j, rows=3)
    assert main(["--all", str(tmp_path), "--no-trajectories"]) == 0
    assert all((root / d / "REPORT.md").is_file() for d in ("sampling", "horizon"))
    assert not (root / "REPORT.md").exists()
    assert main(["--combine", str(root), "--no-trajectories"]) == 0
    rep = (root / "REPORT.md").read_text()
    assert "[sampling](sampling/REPORT.md)" in rep and "[horizon](horizon/REPORT.md)" in rep
    for link in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", rep):
        assert (root / link).is_file(), link
    # claim 1 rows: horizon not applicable, sampling holds → overall holds
    row = next(line for line in rep.splitlines() if line.startswith("| 1 |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[2:] == ["not applicable", "holds", "**holds**"]
    claims = (root / "CLAIMS.md").read_text()
    assert "## Claim 1: holds" in claims and "Rule sensitivity" in claims
    assert "Rule sensitivity" not in rep and rep.index("## Claims") < rep.index("## Studies")
    assert not long_prose_lines(rep) and not long_prose_lines(claims)
    assert main(["--combine", str(tmp_path / "missing")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert combine(root, only=["horizon"]).is_file()


def test_module_entry_point(tmp_path):
    st = make_study(tmp_path, "one", {}, 3, lambda a, dt, s, n, j: 5.0 + j,
                    agents=("mpc",), rows=3)
    p = subprocess.run([sys.executable, "-m", "analysis", str(st), "--no-trajectories"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert "3 runs, 0 unreadable" in p.stdout
    rep = (st / "REPORT.md").read_text()
    assert "No hyper-parameter varies" in rep
    assert np.isclose(pd.read_csv(st / "summary.csv").mean_cost.iloc[0], 6.0)
