"""`python -m analysis.equivalence A B`: the study-level equivalence check.

The statistics are checked against scipy called directly and against values derived by hand;
the pairs: the committed sampling study against itself (identical), with one cell shifted (not
equivalent), with a sign-alternating perturbation far below any effect (equivalent), with a
cell changed so that claim 1 moves, hand-built unpaired and too-small sets, designs that do not
match (exit 2), and the same tiny study run by predrl's CLI under n_jobs 1 and 2 (identical)."""

import contextlib
import io
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from analysis import equivalence as E
from analysis.load import EXTRA_COLUMNS, RUN_COLUMNS, read_summary_table, write_summary_table

try:
    from test_cli import checkout_env
except ImportError:  # run as a package (python -m pytest from the root)
    from tests.test_cli import checkout_env

ROOT = Path(__file__).resolve().parent.parent
SAMPLING = ROOT / "results" / "paper" / "sampling"


@pytest.fixture(scope="module")
def sampling():
    return read_summary_table(SAMPLING / "runs.parquet")


def _save(runs, configs, folder: Path) -> Path:
    folder.mkdir(parents=True)
    write_summary_table(runs, configs, folder / "runs.parquet")
    return folder


def _run(tmp_path, a, b, name="out"):
    """(exit code, stdout, stderr, out dir) of the CLI, in-process."""
    out = tmp_path / name
    o, e = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(o), contextlib.redirect_stderr(e):
        code = E.main([str(a), str(b), "--out", str(out)])
    return code, o.getvalue(), e.getvalue(), out


def _run_process(tmp_path, a, b, name="out"):
    """The same through `python -m analysis.equivalence` in a subprocess."""
    out = tmp_path / name
    proc = subprocess.run([sys.executable, "-m", "analysis.equivalence", str(a), str(b),
                           "--out", str(out)], text=True, capture_output=True, timeout=300,
                          cwd=tmp_path, env=checkout_env())
    return proc.returncode, proc.stdout, proc.stderr, out


def _cell(cells, agent, delta):
    r = cells[(cells["agent"] == agent) & np.isclose(cells["sampling_time"], delta)]
    assert len(r) == 1
    return r.iloc[0]


def test_committed_sampling_study_against_itself_is_identical(tmp_path):
    code, stdout, stderr, out = _run(tmp_path, SAMPLING, SAMPLING)
    assert code == 0, stderr
    assert stdout.startswith("identical:")
    md = (out / "EQUIVALENCE.md").read_text()
    assert md.splitlines()[2].startswith("**Identical**: every one of the 450 runs in 15 cells")
    doc = json.loads((out / "equivalence.json").read_text())
    assert doc["verdict"] == "identical"
    assert doc["differences"]["identical_runs"] == doc["differences"]["runs"] == 450
    assert all(c["paired"] and c["p"] == 1.0 and c["parking_p"] == 1.0 for c in doc["cells"])
    assert len(doc["claims"]) == 7 and not any(c["moved"] for c in doc["claims"])
    # the medians and CIs are the seeded bootstrap of the project's stats, on the ok costs
    runs = read_summary_table(SAMPLING / "runs.parquet")[0]
    g = runs[(runs["agent"] == "rql") & np.isclose(runs["sampling_time"], 0.01)]
    c = next(c for c in doc["cells"] if c["agent"] == "rql" and
             math.isclose(c["sampling_time"], 0.01))
    assert c["median_a"] == float(np.median(g.loc[g["status"] == "ok", "total_cost"]))
    boot = stats.bootstrap((g.loc[g["status"] == "ok", "total_cost"].to_numpy(),), np.median,
                           n_resamples=2000, method="percentile",
                           random_state=np.random.default_rng(0)).confidence_interval
    assert (c["ci_low_a"], c["ci_high_a"]) == (boot.low, boot.high)


def test_one_cell_shifted_is_not_equivalent_and_matches_scipy(tmp_path, sampling):
    runs, configs = sampling
    b = runs.copy()
    m = (b["agent"] == "mpc") & np.isclose(b["sampling_time"], 0.01)
    b.loc[m, "total_cost"] *= 2.0
    code, stdout, stderr, out = _run(tmp_path, SAMPLING, _save(b, configs, tmp_path / "b"))
    assert code == 1, stderr
    assert stdout.startswith("not equivalent: 1 of 15 cells differ in cost")
    doc = json.loads((out / "equivalence.json").read_text())
    cells = pd.DataFrame(doc["cells"])
    r = _cell(cells, "mpc", 0.01)
    a_cost = runs.loc[m].sort_values("run")["total_cost"].to_numpy()
    d = 2.0 * a_cost - a_cost  # B − A, every run ok in this cell
    p = stats.wilcoxon(d).pvalue
    assert p == pytest.approx(2.0 * 0.5**30, rel=1e-9)  # all 30 differences positive
    assert r["cost_test"] == "Wilcoxon signed-rank" and r["paired"]
    assert r["p"] == pytest.approx(p, rel=1e-12)
    assert r["p_holm"] == pytest.approx(15 * p, rel=1e-12)  # the 14 others have p = 1
    assert r["significant"] and r["beyond_ci"] and not r["identical"]
    walsh = [(d[i] + d[j]) / 2 for i in range(len(d)) for j in range(i, len(d))]
    assert r["shift"] == pytest.approx(float(np.median(walsh)), rel=1e-12)  # Hodges–Lehmann
    others = cells.drop(index=r.name)
    assert (others["p"] == 1.0).all() and others["identical"].all()
    assert not others["significant"].any() and not cells["parking_significant"].any()
    md = (out / "EQUIVALENCE.md").read_text()
    assert "**Not equivalent**" in md
    assert ("Cost tests significant after Holm (α = 0.05): 1 of 15 (MPC δ = 0.01, s = 2, N = 5)"
            in md)
    assert "Cells whose median moved beyond A's 95 % CI: 1 of 15 (MPC δ = 0.01" in md


def test_a_moved_claim_is_not_equivalent(tmp_path, sampling):
    """MPC's costs at the largest δ × 10: its lowest median is now at δ = 0.015, inside the
    range, and both ends cost more in every pair: claim 1 goes from 'does not hold' (sweet spot
    for no agent) to 'mixed' (for MPC alone)."""
    runs, configs = sampling
    b = runs.copy()
    b.loc[(b["agent"] == "mpc") & np.isclose(b["sampling_time"], 0.02), "total_cost"] *= 10.0
    o = E.compare(SAMPLING, _save(b, configs, tmp_path / "b"))
    assert o.verdict == E.NOT_EQUIVALENT
    c1 = o.claims[0]
    assert (c1["number"], c1["a"], c1["b"], c1["moved"]) == (1, "does not hold", "mixed", True)
    rows = {r["rule"]: (r["a"], r["b"]) for r in c1["sensitivity"]}
    assert rows["project's rule"] == ("does not hold", "mixed")
    assert not any(c["moved"] for c in o.claims[1:])
    md = E.report_markdown(o)
    assert "claim 1: does not hold → mixed" in md


def test_a_perturbation_without_direction_is_equivalent(tmp_path, sampling):
    """Costs × (1 ± 1e-9), the sign alternating with the run index: not identical, no cell
    significant (p from scipy), parking and every verdict unchanged: equivalent, exit 0."""
    runs, configs = sampling
    b = runs.copy()
    sign = np.where(b["run"] % 2 == 0, 1.0, -1.0)
    b["total_cost"] = b["total_cost"] * (1.0 + 1e-9 * sign)
    code, stdout, stderr, out = _run(tmp_path, SAMPLING, _save(b, configs, tmp_path / "b"))
    assert code == 0, stderr
    doc = json.loads((out / "equivalence.json").read_text())
    assert doc["verdict"] == "equivalent" and stdout.startswith("equivalent: 450 of 450 runs")
    cells = pd.DataFrame(doc["cells"])
    for r in cells.itertuples():
        sel = ((runs["agent"] == r.agent) & np.isclose(runs["sampling_time"], r.sampling_time)
               & (runs["status"] == "ok"))
        ca = runs.loc[sel].sort_values("run")["total_cost"].to_numpy()
        cb = b.loc[sel].sort_values("run")["total_cost"].to_numpy()
        assert r.p == pytest.approx(stats.wilcoxon(cb - ca).pvalue, rel=1e-12)
    assert (cells["p_holm"] >= 0.05).all() and cells["can_decide"].all()
    assert not cells["beyond_ci"].any() and (cells["parking_p"] == 1.0).all()
    assert doc["differences"]["identical_runs"] == 0
    assert (out / "EQUIVALENCE.md").read_text().splitlines()[2].startswith("**Equivalent**")


# ------------------------------------------------------------------------ hand-built sets

def _table(cells: dict, seed: int, config_hash: str = "h0") -> pd.DataFrame:
    """A runs table: {(agent, δ): [(cost, parked), ...]}; run j starts at angle 0.1 j + seed."""
    rows = []
    for (agent, delta), values in cells.items():
        for j, (cost, parked) in enumerate(values):
            row = dict.fromkeys(RUN_COLUMNS)
            row.update(EXTRA_COLUMNS)
            row.update(agent=agent, sampling_time=delta, step_multiplier=2.0, horizon=5,
                       config_hash=config_hash, run=j, seed=seed, start_angle=0.1 * j + seed,
                       status="ok", total_cost=float(cost), parked=bool(parked),
                       t_park=1.0 if parked else math.nan, parked_at_end=bool(parked),
                       steps=200.0, t_end=2.0, wall_time_s=1.0, solver_iterations_mean=1.0,
                       solver_iterations_max=2.0, solver_not_converged=0.0,
                       solver_failed=0.0, solver_solves=200.0, critic_updates=0.0,
                       critic_failed=0.0, predrl_version="0", schema_version=1,
                       file=f"runs/{agent}/{delta}/run={j:02d}.parquet")
            rows.append(row)
    return pd.DataFrame(rows)


CONFIG = {"h0": {"experiment": {"runs": 8, "t_final": 2.0, "seed": 0}}}


def test_unpaired_cells_mann_whitney_and_fisher_match_scipy(tmp_path):
    """B was run with another seed: no cell pairs. Cell 1: B costs 20 more, 1 of 8 parked
    against 8 of 8; cell 2: the same costs shifted by 0.5."""
    a = _table({("mpc", 0.01): [(10 + i, True) for i in range(8)],
                ("mpc", 0.02): [(1 + i, True) for i in range(8)]}, seed=0)
    b = _table({("mpc", 0.01): [(30 + i, i == 0) for i in range(8)],
                ("mpc", 0.02): [(1.5 + i, True) for i in range(8)]}, seed=1)
    cfg_b = {"h0": {"experiment": {"runs": 8, "t_final": 2.0, "seed": 1}}}
    o = E.compare(_save(a, CONFIG, tmp_path / "a"), _save(b, cfg_b, tmp_path / "b"))
    c1, c2 = (_cell(o.cells, "mpc", d) for d in (0.01, 0.02))
    assert not c1["paired"] and not c2["paired"]
    assert c1["cost_test"] == c2["cost_test"] == "Mann–Whitney U"
    p1 = stats.mannwhitneyu([30 + i for i in range(8)], [10 + i for i in range(8)]).pvalue
    p2 = stats.mannwhitneyu([1.5 + i for i in range(8)], [1 + i for i in range(8)]).pvalue
    assert p1 == pytest.approx(2 / math.comb(16, 8), rel=1e-12)  # complete separation, exact
    assert (c1["p"], c2["p"]) == (pytest.approx(p1, rel=1e-12), pytest.approx(p2, rel=1e-12))
    assert c1["min_p"] == pytest.approx(2 / 12870)
    # Holm by hand over the 2 cells: the smaller p × 2, the larger max(that, p)
    assert c1["p_holm"] == pytest.approx(2 * p1) and c2["p_holm"] == pytest.approx(max(2 * p1, p2))
    assert c1["shift"] == 20.0 and c2["shift"] == 0.5  # medians of b_i − a_j, by hand
    assert c1["parking_test"] == "Fisher exact" and c1["a_only_parked"] is None
    assert c1["parking_p"] == pytest.approx(stats.fisher_exact([[8, 0], [1, 7]]).pvalue)
    assert c1["parking_p"] == pytest.approx(2 * 8 / math.comb(16, 7))  # hypergeometric, by hand
    assert c2["parking_p"] == 1.0
    assert c1["significant"] and c1["parking_significant"] and not c2["significant"]
    assert o.verdict == E.NOT_EQUIVALENT
    assert o.settings == {"experiment.seed": [0, 1]}
    assert "`experiment.seed` 0 → 1" in E.report_markdown(o)


def test_too_few_runs_is_undecidable(tmp_path):
    """3 paired runs a cell: the signed-rank test cannot go below 2 · 2⁻³ = 0.25, so a clear
    shift is not significant, and the check says it cannot decide (exit 1)."""
    a = _table({("mpc", 0.01): [(1, True), (2, True), (3, True)],
                ("mpc", 0.02): [(1, True), (2, True), (3, True)]}, seed=0)
    b = _table({("mpc", 0.01): [(101, True), (102, True), (103, True)],
                ("mpc", 0.02): [(1, True), (2, True), (3, True)]}, seed=0)
    cfg = {"h0": {"experiment": {"runs": 3, "t_final": 2.0, "seed": 0}}}
    pa, pb = _save(a, cfg, tmp_path / "a"), _save(b, cfg, tmp_path / "b")
    o = E.compare(pa, pb)
    c1 = _cell(o.cells, "mpc", 0.01)
    assert c1["paired"] and c1["p"] == pytest.approx(stats.wilcoxon([100, 100, 100]).pvalue)
    assert c1["min_p"] == 0.25 and not c1["can_decide"] and not c1["significant"]
    assert o.verdict == E.UNDECIDABLE
    code, stdout, _, _ = _run(tmp_path, pa, pb)
    assert code == 1 and stdout.startswith("undecidable:")


def _variants(names, hashes, shift):
    """Two config variants (named as the ablation names them), 8 paired runs of MPC each;
    the costs of the second variant + shift."""
    costs = [3.0, 1.0, 4.0, 1.5, 5.0, 9.0, 2.0, 6.0]
    runs = pd.concat([_table({("mpc", 0.01): [(c + (shift if k else 0.0), True) for c in costs]},
                             seed=0, config_hash=h) for k, h in enumerate(hashes)])
    configs = {h: {"variant": n, "experiment": {"runs": 8, "t_final": 2.0}}
               for n, h in zip(names, hashes, strict=True)}
    return runs, configs


def test_config_variants_are_matched_by_name_when_the_hashes_differ(tmp_path):
    a = _save(*_variants(["fast", "slsqp"], ["h0", "h1"], 0.0), tmp_path / "a")
    b = _save(*_variants(["fast", "slsqp"], ["g0", "g1"], 7.0), tmp_path / "b")
    o = E.compare(a, b)
    assert [(v.key, v.hash_a, v.hash_b) for v in o.variants] == [("fast", "h0", "g0"),
                                                                  ("slsqp", "h1", "g1")]
    fast, slsqp = (o.cells[o.cells["variant"] == k].iloc[0] for k in ("fast", "slsqp"))
    assert fast["identical"] and fast["p"] == 1.0
    p = stats.wilcoxon(np.full(8, 7.0)).pvalue  # 8 equal positive differences
    assert slsqp["p"] == pytest.approx(p) and slsqp["p_holm"] == pytest.approx(min(1, 2 * p))
    assert slsqp["significant"] and o.verdict == E.NOT_EQUIVALENT
    assert "MPC δ = 0.01, s = 2, N = 5 [slsqp]" in E.report_markdown(o)
    c = tmp_path / "c"
    _save(*_variants(["fast", "ipopt"], ["g0", "g1"], 0.0), c)
    code, stdout, stderr, out = _run(tmp_path, a, c)
    assert code == 2 and not out.exists()
    assert stderr.strip().splitlines() == [
        "error: different designs: A holds 2 config variant(s) (fast; slsqp), B 2 (fast; "
        "ipopt); allowed: the same variants"]


def _drop_cell(runs):
    return runs[~((runs["agent"] == "sql") & np.isclose(runs["sampling_time"], 0.02))]


def _drop_run(runs):
    return runs[~((runs["agent"] == "rql") & np.isclose(runs["sampling_time"], 0.01)
                  & (runs["run"] == 29))]


def _other_t_final(configs):
    cfg = json.loads(json.dumps(configs))
    for c in cfg.values():
        c["experiment"]["t_final"] = 300.0
    return cfg


@pytest.mark.parametrize("change, message", [
    (lambda r, c: (_drop_cell(r), c),
     "error: different designs: 1 cell(s) only in A, 0 only in B (e.g. SQL δ = 0.02, s = 2, "
     "N = 5 only in A); allowed: the same cells agent × (δ, s, N)"),
    (lambda r, c: (_drop_run(r), c),
     "error: different designs: RQL δ = 0.01, s = 2, N = 5 holds 30 runs in A and 29 in B (1 "
     "run indices in only one); allowed: the same run indices"),
    (lambda r, c: (r, _other_t_final(c)),
     "error: different designs: experiment.t_final is 600.0 in A and 300.0 in B; allowed: the "
     "same experiment.t_final"),
])
def test_different_designs_one_line_exit_2_nothing_written(tmp_path, sampling, change, message):
    runs, configs = change(*sampling)
    code, stdout, stderr, out = _run(tmp_path, SAMPLING, _save(runs, configs, tmp_path / "b"))
    assert code == 2 and stdout == ""
    assert stderr.strip().splitlines() == [message]
    assert not out.exists()


def test_missing_study_folder_exit_2(tmp_path):
    code, _, stderr, out = _run_process(tmp_path, SAMPLING, tmp_path / "nowhere")
    assert code == 2 and stderr.strip().splitlines() == [
        f"error: study folder {tmp_path / 'nowhere'} does not exist"]
    assert not out.exists()


# ------------------------------------------------------------------ the runner, n_jobs 1 vs 2

def test_same_study_under_n_jobs_1_and_2_is_identical(tmp_path):
    """2 cells × 4 runs × 2 s on ENDI through predrl's CLI, under runner.n_jobs=1 and 2: one
    Hydra multirun over n_jobs (one process start), each n_jobs into its own results_dir."""
    p = subprocess.run([sys.executable, "-m", "predrl", "-m", "agent=mpc,sql", "runner.n_jobs=1,2",
                        "experiment.runs=4", "experiment.t_final=2", "runner.progress=false",
                        "runner.share_runs=false", "study=eq",
                        f"results_dir={tmp_path}/n${{runner.n_jobs}}"],
                       cwd=tmp_path, text=True, capture_output=True, timeout=600,
                       env=checkout_env())
    assert p.returncode == 0, p.stderr[-3000:]
    assert "4 experiments, 16 runs, 0 failed or missing" in p.stderr
    a, b = tmp_path / "n1" / "eq", tmp_path / "n2" / "eq"
    code, stdout, stderr, out = _run(tmp_path, a, b)
    assert code == 0, stderr
    md = (out / "EQUIVALENCE.md").read_text()
    assert md.splitlines()[2].startswith("**Identical**: every one of the 8 runs in 2 cells")
    assert "- Settings that differ: none" in md  # runner.n_jobs is not a setting of the runs
    doc = json.loads((out / "equivalence.json").read_text())
    assert doc["verdict"] == "identical" and all(c["paired"] for c in doc["cells"])
    assert doc["a"]["source"] == doc["b"]["source"] == "runs"
    assert {c["agent"] for c in doc["cells"]} == {"mpc", "sql"}
