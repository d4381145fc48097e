"""Statistics of a study: per-configuration summary and paired agent comparisons.

* Confidence interval of a mean: Student t with n − 1 degrees of freedom,
  mean ± t_{0.975, n−1} · sd / √n (sd with ddof = 1); undefined (NaN) for n < 2.
* Cost statistics use the runs with status `ok` and a finite accumulated cost; runs that
  diverged or failed are counted (columns `diverged`, `failed`) and count as not parked.
* Paired comparison A − B: run j starts in the same state for every agent, so the runs of two
  agents are paired by run index within the same (δ, s, N, config hash). Cost differences of the
  pairs where both runs are `ok`: mean, Student-t 95 % CI, Wilcoxon signed-rank p-value
  (scipy.stats.wilcoxon, two-sided, zero differences discarded; all differences zero → p = 1),
  win counts. Parking: McNemar's exact test on the discordant pairs (binomial test of
  "A parked, B not" against "B parked, A not" with p = ½; no discordant pair → p = 1).
* One paired statistic decides a comparison: the Hodges–Lehmann estimate (median of the Walsh
  averages of the differences) gives direction and size, the Wilcoxon signed-rank test its
  significance; `min_p` is the smallest two-sided p the exact test can give with n pairs
  (2 · 2⁻ⁿ: 0.25 with 3 pairs), so a comparison with min_p ≥ 0.05 cannot decide anything.
  McNemar's smallest attainable p from k discordant pairs is 2 · 2⁻ᵏ (`parking_min_p`).
* A cell is *degenerate* for an agent when every one of its runs ended with
  solver.iterations_max = 0: the optimizer never moved from its start at any solve, i.e. the
  objective was flat (MPC at N = 1, 2 under the default R).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pandas as pd
from scipy import stats

from analysis.load import HP_KEYS, agents_in, sort_runs
from predrl.studies.baseline import AGENTS

LEVEL = 0.95
ALPHA = 1 - LEVEL



def agent_pairs(agents) -> list[tuple[str, str]]:
    """Every pair (A, B) of `agents` (in the study's order, `analysis.load.agents_in`), compared
    as A − B with A listed after B: for each B in order, the later agents from the last one back
    (mpc, rql, sql: sql − mpc, rql − mpc, sql − rql)."""
    agents = list(agents)
    return [(a, b) for i, b in enumerate(agents) for a in reversed(agents[i + 1:])]


# the pairs of the built-in agents (predrl.studies.baseline.AGENTS): sql − mpc, rql − mpc, sql − rql
COMPARISONS = tuple(agent_pairs(AGENTS))


def mean_ci(values, level: float = LEVEL) -> tuple[int, float, float, float, float]:
    """(n, mean, ci_low, ci_high, half_width) of the finite values; Student t, n − 1 dof."""
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    n = int(x.size)
    if n == 0:
        return 0, math.nan, math.nan, math.nan, math.nan
    m = float(x.mean())
    if n < 2:
        return n, m, math.nan, math.nan, math.nan
    sd = float(x.std(ddof=1))
    half = float(stats.t.ppf(0.5 + level / 2, n - 1) * sd / math.sqrt(n))
    return n, m, m - half, m + half, half


def wilcoxon_p(d) -> float:
    """Two-sided Wilcoxon signed-rank p-value of paired differences d (NaN if no pair;
    1.0 if every difference is zero: no evidence of a difference)."""
    d = np.asarray(d, dtype=float)
    d = d[np.isfinite(d)]
    if d.size == 0:
        return math.nan
    if not np.any(d != 0):
        return 1.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # small-sample / ties notes from scipy
        return float(stats.wilcoxon(d).pvalue)


def min_p(n: int) -> float:
    """Smallest two-sided p-value an exact sign-type test (Wilcoxon signed-rank, McNemar) can
    give on n pairs / discordant pairs: all n of one sign, 2 · 2⁻ⁿ (1.0 for n = 0)."""
    n = int(n)
    return 1.0 if n <= 0 else min(1.0, 2.0 * 0.5**n)


def hodges_lehmann(d) -> float:
    """Hodges–Lehmann estimate of the location of paired differences: median of the Walsh
    averages (d_i + d_j) / 2, i ≤ j (NaN if no finite difference)."""
    d = np.asarray(d, dtype=float)
    d = d[np.isfinite(d)]
    if d.size == 0:
        return math.nan
    i, j = np.triu_indices(d.size)
    return float(np.median((d[i] + d[j]) / 2))


def holm(pvalues) -> np.ndarray:
    """Holm step-down adjusted p-values (NaN entries stay NaN and are not counted)."""
    p = np.asarray(pvalues, dtype=float)
    out = np.full(p.shape, math.nan)
    ok = np.flatnonzero(np.isfinite(p))
    m = ok.size
    if m == 0:
        return out
    order = ok[np.argsort(p[ok], kind="stable")]
    running = 0.0
    for k, idx in enumerate(order):
        running = max(running, min(1.0, (m - k) * p[idx]))
        out[idx] = running
    return out


def tost_log_ratio(a, b, margin: float) -> float:
    """Equivalence p-value (two one-sided Wilcoxon signed-rank tests) of the paired log cost
    ratios log(a / b) against the bounds ±log(1 + margin): the larger of the two one-sided
    p-values; small p: the ratio lies within the margin. NaN without a positive pair."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    ok = np.isfinite(a) & np.isfinite(b) & (a > 0) & (b > 0)
    if not ok.any():
        return math.nan
    r = np.log(a[ok] / b[ok])
    bound = math.log1p(margin)
    return max(_one_sided(r + bound, "greater"), _one_sided(r - bound, "less"))


def _one_sided(x: np.ndarray, alternative: str) -> float:
    """One-sided Wilcoxon signed-rank p of x against 0 (1.0 when every x is 0)."""
    if not np.any(x != 0):
        return 1.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return float(stats.wilcoxon(x, alternative=alternative).pvalue)


def geo_mean_ci(values, level: float = LEVEL) -> tuple[float, float, float]:
    """Geometric mean of the positive finite values with the Student-t CI of the mean log,
    exponentiated: (gm, low, high); NaN CI for fewer than 2 values."""
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x) & (x > 0)]
    if x.size == 0:
        return math.nan, math.nan, math.nan
    n, m, lo, hi, _ = mean_ci(np.log(x), level)
    return float(np.exp(m)), float(np.exp(lo)), float(np.exp(hi))


def median_boot_ci(values, level: float = LEVEL, seed: int = 0,
                   n_resamples: int = 2000) -> tuple[float, float, float]:
    """Median with a seeded percentile-bootstrap CI (scipy.stats.bootstrap): (med, low, high);
    NaN CI for fewer than 2 values or no spread."""
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return math.nan, math.nan, math.nan
    med = float(np.median(x))
    if x.size < 2 or np.all(x == x[0]):
        return med, math.nan, math.nan
    r = stats.bootstrap((x,), np.median, confidence_level=level, n_resamples=n_resamples,
                        method="percentile", random_state=np.random.default_rng(seed))
    return med, float(r.confidence_interval.low), float(r.confidence_interval.high)


def mcnemar_p(a_only: int, b_only: int) -> float:
    """Exact McNemar p-value from the discordant pair counts (1.0 when there are none)."""
    n = int(a_only) + int(b_only)
    if n == 0:
        return 1.0
    return float(stats.binomtest(int(a_only), n, 0.5).pvalue)


def group_columns(runs: pd.DataFrame) -> list[str]:
    """Grouping of runs into configurations: agent × (δ, s, N), and the config hash when a study
    holds more than one (e.g. two solver settings)."""
    cols = ["agent", *HP_KEYS]
    if "config_hash" in runs.columns and runs["config_hash"].nunique() > 1:
        cols.append("config_hash")
    return cols


def _ok_costs(g: pd.DataFrame) -> np.ndarray:
    ok = g[(g["status"] == "ok") & np.isfinite(g["total_cost"])]
    return ok["total_cost"].to_numpy(float)


SUMMARY_STATS = (
    "runs", "n", "mean_cost", "ci_low", "ci_high", "ci_half", "sd_cost", "median_cost",
    "parked", "parked_at_end", "ok", "diverged", "failed", "t_park_median",
    "solver_iterations_mean", "solver_failed_fraction", "degenerate",
)


def is_degenerate(g: pd.DataFrame) -> bool:
    """Every run of the cell ended with solver.iterations_max = 0 (and at least one solve):
    the optimizer never left its starting point, the objective was flat at every solve."""
    it = g["solver_iterations_max"].to_numpy(float)
    solves = g["solver_solves"].to_numpy(float)
    return bool(len(g) and np.all(np.isfinite(it)) and np.all(it == 0)
                and np.all(np.nan_to_num(solves) > 0))


def summarize(runs: pd.DataFrame, level: float = LEVEL) -> pd.DataFrame:
    """One row per configuration (see `group_columns`) with the columns of SUMMARY_STATS:

    runs: run files; n: runs in the cost statistics (status ok, finite cost); mean_cost,
    ci_low/ci_high/ci_half: Student-t CI of the mean; sd_cost, median_cost; parked: runs that
    parked at some time; parked_at_end: runs parked at the end; ok/diverged/failed counts;
    t_park_median over the parked runs; solver_iterations_mean: mean iterations per solve
    (per-run means weighted by their solve counts); solver_failed_fraction:
    Σ solver.failed / Σ solver.solves.
    """
    cols = group_columns(runs)
    rows = []
    for key, g in runs.groupby(cols, sort=False):
        key = key if isinstance(key, tuple) else (key,)
        n, m, lo, hi, half = mean_ci(_ok_costs(g), level)
        costs = _ok_costs(g)
        solves = g["solver_solves"].to_numpy(float)
        it = g["solver_iterations_mean"].to_numpy(float)
        okw = np.isfinite(solves) & np.isfinite(it) & (solves > 0)
        if okw.any():
            iters = float(np.sum(it[okw] * solves[okw]) / np.sum(solves[okw]))
        else:
            iters = float(np.nanmean(it)) if np.isfinite(it).any() else math.nan
        fs = g["solver_failed"].to_numpy(float)
        okf = np.isfinite(fs) & np.isfinite(solves)
        total_solves = float(np.sum(solves[okf]))
        failed_frac = float(np.sum(fs[okf]) / total_solves) if total_solves > 0 else math.nan
        tpark = g.loc[g["parked"], "t_park"].to_numpy(float)
        tpark = tpark[np.isfinite(tpark)]
        rows.append({
            **dict(zip(cols, key, strict=True)),
            "runs": len(g),
            "n": n,
            "mean_cost": m,
            "ci_low": lo,
            "ci_high": hi,
            "ci_half": half,
            "sd_cost": float(np.std(costs, ddof=1)) if n > 1 else math.nan,
            "median_cost": float(np.median(costs)) if n else math.nan,
            "parked": int(g["parked"].sum()),
            "parked_at_end": int(g["parked_at_end"].sum()),
            "ok": int((g["status"] == "ok").sum()),
            "diverged": int((g["status"] == "diverged").sum()),
            "failed": int((g["status"] == "failed").sum()),
            "t_park_median": float(np.median(tpark)) if tpark.size else math.nan,
            "solver_iterations_mean": iters,
            "solver_failed_fraction": failed_frac,
            "degenerate": is_degenerate(g),
        })
    out = pd.DataFrame(rows, columns=[*cols, *SUMMARY_STATS])
    if len(out):
        out = sort_runs(out.assign(run=0)).drop(columns="run")
    return out


PAIRED_STATS = (
    "n_pairs", "mean_diff", "ci_low", "ci_high", "median_diff", "hl_diff", "wilcoxon_p",
    "min_p", "a_wins", "b_wins", "ties", "mean_cost_b", "a_parked", "b_parked", "a_only_parked",
    "b_only_parked", "n_runs_both", "parking_p", "parking_min_p", "a_parked_end", "b_parked_end",
    "a_only_parked_end", "b_only_parked_end", "parking_end_p", "degenerate_a", "degenerate_b",
)


# the columns of each run a pair carries (suffixed _a, _b in `paired_runs`)
PAIR_COLUMNS = ("run", "seed", "start_angle", "status", "total_cost", "parked", "parked_at_end",
                "solver_iterations_max", "solver_solves")


def paired_runs(runs: pd.DataFrame, a: str, b: str, cols: list[str]) -> pd.DataFrame:
    """The runs of agents a and b side by side (columns PAIR_COLUMNS suffixed _a and _b), paired
    by run index within each configuration `cols` (run j starts in the same state for every
    agent); runs without a partner are left out."""
    keep = [*cols, *PAIR_COLUMNS]
    return runs.loc[runs["agent"] == a, keep].merge(
        runs.loc[runs["agent"] == b, keep], on=[*cols, "run"], how="inner",
        suffixes=("_a", "_b"))


def ok_pair_costs(g: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """The costs (A, B) of the pairs of `g` (a `paired_runs` table) where both runs are ok with a
    finite cost."""
    okp = ((g["status_a"] == "ok") & (g["status_b"] == "ok")
           & np.isfinite(g["total_cost_a"]) & np.isfinite(g["total_cost_b"]))
    return (g.loc[okp, "total_cost_a"].to_numpy(float),
            g.loc[okp, "total_cost_b"].to_numpy(float))


def cell_runs(runs: pd.DataFrame, agent: str, cols: list[str], key: tuple) -> pd.DataFrame:
    """The runs of `agent` in the configuration `key` (values of `cols`)."""
    m = runs["agent"] == agent
    for c, v in zip(cols, key, strict=True):
        m &= runs[c] == v
    return runs[m]


def paired_comparisons(runs: pd.DataFrame, comparisons=None,
                       level: float = LEVEL) -> pd.DataFrame:
    """Paired differences A − B per configuration (δ, s, N [, config hash]), for each pair of
    `comparisons` (default: every pair of the study's agents, `agent_pairs`).

    Columns: comparison ('sql-mpc'), a, b, the configuration, then PAIRED_STATS:
    n_pairs (runs present for both agents with both `ok`), mean_diff and its Student-t CI,
    median_diff, hl_diff (Hodges–Lehmann), wilcoxon_p, min_p (smallest attainable Wilcoxon p
    with n_pairs), a_wins (A cheaper), b_wins, ties, mean_cost_b (mean cost of B on the
    pairs, for relative differences); parking over every run index present for both agents
    (whatever the status; n_runs_both of them): a_parked, b_parked, a_only_parked,
    b_only_parked, parking_p (McNemar), parking_min_p (smallest attainable McNemar p with that
    many discordant pairs), the same for parked at the end (`*_end`); degenerate_a/_b: the
    agent's cell is degenerate (`is_degenerate`).
    """
    cols = [c for c in group_columns(runs) if c != "agent"]
    present = agents_in(runs) if len(runs) else []
    if comparisons is None:
        comparisons = agent_pairs(present)
    rows = []
    for a, b in comparisons:
        if a not in present or b not in present:
            continue
        both = paired_runs(runs, a, b, cols)
        for key, g in both.groupby(cols, sort=True):
            key = key if isinstance(key, tuple) else (key,)
            rows.append({"comparison": f"{a}-{b}", "a": a, "b": b,
                         **dict(zip(cols, key, strict=True)),
                         **_paired_stats(g, level),
                         "degenerate_a": is_degenerate(cell_runs(runs, a, cols, key)),
                         "degenerate_b": is_degenerate(cell_runs(runs, b, cols, key))})
    return pd.DataFrame(rows, columns=["comparison", "a", "b", *cols, *PAIRED_STATS])


def _paired_stats(g: pd.DataFrame, level: float) -> dict:
    """PAIRED_STATS of one configuration's pairs (a `paired_runs` table), degeneracy aside."""
    ca, cb = ok_pair_costs(g)
    d = ca - cb
    n, m, lo, hi, _ = mean_ci(d, level)
    pa, pb = g["parked_a"].to_numpy(bool), g["parked_b"].to_numpy(bool)
    a_only, b_only = int(np.sum(pa & ~pb)), int(np.sum(pb & ~pa))
    ea, eb = g["parked_at_end_a"].to_numpy(bool), g["parked_at_end_b"].to_numpy(bool)
    ea_only, eb_only = int(np.sum(ea & ~eb)), int(np.sum(eb & ~ea))
    return {
        "n_pairs": n, "mean_diff": m, "ci_low": lo, "ci_high": hi,
        "median_diff": float(np.median(d)) if n else math.nan,
        "hl_diff": hodges_lehmann(d),
        "wilcoxon_p": wilcoxon_p(d), "min_p": min_p(n),
        "a_wins": int(np.sum(d < 0)), "b_wins": int(np.sum(d > 0)),
        "ties": int(np.sum(d == 0)),
        "mean_cost_b": float(cb.mean()) if n else math.nan,
        "a_parked": int(pa.sum()), "b_parked": int(pb.sum()),
        "a_only_parked": a_only, "b_only_parked": b_only,
        "n_runs_both": len(g),
        "parking_p": mcnemar_p(a_only, b_only),
        "parking_min_p": min_p(a_only + b_only),
        "a_parked_end": int(ea.sum()), "b_parked_end": int(eb.sum()),
        "a_only_parked_end": ea_only, "b_only_parked_end": eb_only,
        "parking_end_p": mcnemar_p(ea_only, eb_only),
    }
