"""Study-level equivalence check: are two result sets of the same design the same science?

    python -m analysis.equivalence A B [--out DIR]

A and B are study folders (holding runs/ or a runs.parquet, read by analysis.load.load_study)
of the same design; A is the reference ("before"), B the candidate ("after": another version,
another machine, another n_jobs). DIR (default: B's folder) receives EQUIVALENCE.md (one page)
and equivalence.json (the same, machine-readable).

Design. A *cell* is agent × (δ, s, N) × config variant. The sets must hold the same system, the
same cells, the same run indices in every cell and the same experiment.t_final (when the configs
are known); otherwise the check stops with one line and exit 2. Config variants are matched by
config hash when both sets hold the same hashes, else by their labels (analysis.load.
variant_labels); a set with one config matches the other's one config whatever its hash (an
upgrade may change a default). Other settings may differ: the report lists them.

Per cell (A = reference, B = candidate; costs of the runs with status ok and a finite cost):

* Medians of A and B with seeded percentile-bootstrap 95 % CIs (analysis.stats.median_boot_ci).
  The cell *moved beyond its CI* when B's median lies outside A's CI (without a CI: when the
  medians differ).
* Pairing: the cell is *paired* when every run index has the same seed and the same start
  (start_angle) in A and B: run j then starts in the same state in both sets. Paired: Wilcoxon
  signed-rank on the differences B − A of the runs ok in both (analysis.stats.wilcoxon_p; all
  differences zero → p = 1), Hodges–Lehmann estimate of the shift; parking (parked at some
  time): exact McNemar on the discordant runs (analysis.stats.mcnemar_p). Unpaired:
  Mann–Whitney U (scipy.stats.mannwhitneyu, two-sided), the two-sample Hodges–Lehmann shift
  (median of all differences b − a); parking: Fisher's exact test (scipy.stats.fisher_exact).
* Holm over cells (analysis.stats.holm), the cost tests and the parking tests each as one
  family; a test is *significant* when its Holm-adjusted p < α = 0.05.
* The cost test of a cell *can decide* when its smallest attainable p (paired: 2 · 2⁻ⁿ with n
  pairs; unpaired, exact Mann–Whitney: 2 / C(n_A + n_B, n_A)) is below α / m, m = the number
  of cost tests: otherwise no difference, however large, could be significant after Holm.
* A run is *identical* when every result column (RESULT_COLUMNS: status, costs, parking,
  steps, solver and critic counters; not wall time, file or version) is equal, NaN equal to
  NaN, bit for bit.

Claims: every claim (analysis.paper.evaluate_claims, per config variant, with the runs missing
compared with the configs) is decided on A and on B; a claim *moved* when its verdict, the
verdict of one of its parts, or the verdict of one of its rule-sensitivity rows differs.

Verdict, the first that applies:

* **identical**: every run of every cell is identical and no claim moved.
* **not equivalent**: some cost test or some parking test is significant after Holm, or some
  claim moved.
* **undecidable**: nothing significant and no claim moved, but some cell that is not identical
  has a cost test that cannot decide (too few runs) or has ok costs in only one of the sets.
* **equivalent**: otherwise: no cost test and no parking test significant after Holm at
  α = 0.05, every verdict and rule-sensitivity row equal, every test able to decide.

Exit codes: 0 identical or equivalent; 1 not equivalent or undecidable; 2 bad input (missing or
unreadable study, unreadable run files, different designs): one line on stderr, nothing written.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

from analysis import paper as C
from analysis.completeness import missing_runs
from analysis.design import fmt_value
from analysis.load import (
    HP_KEYS,
    AnalysisError,
    Study,
    agent_sort_key,
    flatten_config,
    load_study,
    variant_labels,
)
from analysis.stats import (
    ALPHA,
    hodges_lehmann,
    holm,
    mcnemar_p,
    median_boot_ci,
    min_p,
    paired_comparisons,
    summarize,
    wilcoxon_p,
)

IDENTICAL = "identical"
EQUIVALENT = "equivalent"
NOT_EQUIVALENT = "not equivalent"
UNDECIDABLE = "undecidable"
VERDICTS = (IDENTICAL, EQUIVALENT, NOT_EQUIVALENT, UNDECIDABLE)

REPORT_FILE = "EQUIVALENCE.md"
JSON_FILE = "equivalence.json"

# What a run computed (compared bit for bit); not how long it took or where it was written.
RESULT_COLUMNS = (
    "status", "start_angle", "total_cost", "cost_integral", "cost_control", "cost_integrator",
    "parked", "t_park", "parked_at_end", "steps", "t_end", "solver_iterations_mean",
    "solver_iterations_max", "solver_not_converged", "solver_failed", "solver_solves",
    "critic_updates", "critic_failed",
)
CELL_KEYS = ("agent", *HP_KEYS)
# Settings that make two sets different designs when they differ (the cells and runs aside).
DESIGN_SETTINGS = ("experiment.t_final",)
# Settings never reported as differing: where and how the runs were produced.
_NOT_SETTINGS = ("runner.", "results_dir", "study", "experiment.runs")
# Most cell rows EQUIVALENCE.md shows (all of them are in equivalence.json).
MAX_ROWS = 20

RULE = (f"identical: every run's results equal bit for bit and no claim moved; not equivalent: "
        f"a cost or parking test significant after Holm over cells (α = {ALPHA:g}) or a claim's "
        f"verdict, part or rule-sensitivity row moved; undecidable: neither, but a cell that is "
        f"not identical has too few runs for its test to reach α / m; equivalent: otherwise")


class DesignError(AnalysisError):
    """The two sets are not of the same design (one line)."""


@dataclass
class Variant:
    key: str  # "" when both sets hold one config, else the hash or label they share
    hash_a: str
    hash_b: str
    label: str


@dataclass
class Outcome:
    a: Study
    b: Study
    variants: list[Variant]
    cells: pd.DataFrame
    claims: list[dict]
    settings: dict[str, list] | None  # setting -> [value in A, value in B]; None: unknown
    verdict: str
    reason: str
    differences: dict = field(default_factory=dict)


# ------------------------------------------------------------------------------- design


def _system(study: Study) -> str:
    systems = sorted(study.runs["system"].unique())
    if len(systems) != 1:
        raise DesignError(f"{study.path} holds runs of {len(systems)} systems "
                          f"({', '.join(systems)}): give each system its own study folder")
    return str(systems[0])


def _load(path: Path) -> Study:
    study = load_study(path)
    if study.bad_files:
        raise AnalysisError(f"{path}: {len(study.bad_files)} unreadable run file(s), first: "
                            f"{study.bad_files[0].line()}")
    if study.runs.empty:
        raise AnalysisError(f"{path}: no run to compare")
    return study


def match_variants(a: Study, b: Study) -> list[Variant]:
    """The config variants of A and B, matched (see the module docstring)."""
    ha, hb = sorted(a.runs["config_hash"].unique()), sorted(b.runs["config_hash"].unique())
    if len(ha) == 1 and len(hb) == 1:
        return [Variant("", ha[0], hb[0], "")]
    la, lb = variant_labels(a.configs, ha), variant_labels(b.configs, hb)
    if ha == hb:
        return [Variant(h, h, h, la[h]) for h in ha]
    by_a, by_b = {v: h for h, v in la.items()}, {v: h for h, v in lb.items()}
    if len(by_a) == len(ha) and len(by_b) == len(hb) and set(by_a) == set(by_b):
        return [Variant(lab, by_a[lab], by_b[lab], lab) for lab in sorted(by_a)]
    raise DesignError(f"different designs: A holds {len(ha)} config variant(s) "
                      f"({'; '.join(la[h] or h for h in ha)}), B {len(hb)} "
                      f"({'; '.join(lb[h] or h for h in hb)}); allowed: the same variants")


def _cell_text(key) -> str:
    agent, d, s, n = key
    return (f"{agent.upper()} δ = {fmt_value('sampling_time', d)}, "
            f"s = {fmt_value('step_multiplier', s)}, N = {fmt_value('horizon', n)}")


def _variant_text(v: Variant) -> str:
    return f" [{v.label or v.key}]" if v.key else ""


def check_design(a: Study, b: Study, variants: list[Variant]) -> None:
    """Raise DesignError (one line) unless A and B hold the same system, cells, run indices and
    design settings."""
    sa, sb = _system(a), _system(b)
    if sa != sb:
        raise DesignError(f"different designs: A's system is {sa}, B's {sb}; allowed: the same "
                          f"system")
    for v in variants:
        ra = a.runs[a.runs["config_hash"] == v.hash_a]
        rb = b.runs[b.runs["config_hash"] == v.hash_b]
        ca = {k: set(g["run"]) for k, g in ra.groupby(list(CELL_KEYS))}
        cb = {k: set(g["run"]) for k, g in rb.groupby(list(CELL_KEYS))}
        only_a, only_b = sorted(set(ca) - set(cb)), sorted(set(cb) - set(ca))
        if only_a or only_b:
            side, cells = ("A", only_a) if only_a else ("B", only_b)
            raise DesignError(
                f"different designs: {len(only_a)} cell(s) only in A, {len(only_b)} only in B"
                f"{_variant_text(v)} (e.g. {_cell_text(cells[0])} only in {side}); allowed: the "
                f"same cells agent × (δ, s, N)")
        for k in sorted(ca):
            if ca[k] != cb[k]:
                raise DesignError(
                    f"different designs: {_cell_text(k)}{_variant_text(v)} holds {len(ca[k])} "
                    f"runs in A and {len(cb[k])} in B ({len(ca[k] ^ cb[k])} run indices in only "
                    f"one); allowed: the same run indices")
        fa = flatten_config(a.configs.get(v.hash_a) or {})
        fb = flatten_config(b.configs.get(v.hash_b) or {})
        for key in DESIGN_SETTINGS:
            if key in fa and key in fb and fa[key] != fb[key]:
                raise DesignError(f"different designs: {key} is {fa[key]} in A and {fb[key]} in "
                                  f"B{_variant_text(v)}; allowed: the same {key}")


def differing_settings(a: Study, b: Study, variants: list[Variant]) -> dict[str, list] | None:
    """Settings whose values differ between A's and B's configs ({key: [A, B]}; a setting only
    one side's config has is shown with None on the other); None when a config is unknown."""
    out = {}
    for v in variants:
        fa = flatten_config(a.configs.get(v.hash_a) or {})
        fb = flatten_config(b.configs.get(v.hash_b) or {})
        if not fa or not fb:
            return None
        for k in sorted(set(fa) | set(fb)):
            if k.startswith(_NOT_SETTINGS) or k in ("agent.name", *HP_KEYS):
                continue
            if json.dumps(fa.get(k), sort_keys=True) != json.dumps(fb.get(k), sort_keys=True):
                out[f"{k}{_variant_text(v)}"] = [fa.get(k), fb.get(k)]
    return out


# ------------------------------------------------------------------------------- cells


def _same(x: pd.Series, y: pd.Series) -> np.ndarray:
    """Element-wise equality, NaN/None equal to NaN/None."""
    xv, yv = x.to_numpy(object), y.to_numpy(object)
    out = np.empty(len(xv), bool)
    for i, (p, q) in enumerate(zip(xv, yv, strict=True)):
        pn = p is None or (isinstance(p, float) and math.isnan(p))
        qn = q is None or (isinstance(q, float) and math.isnan(q))
        out[i] = (pn and qn) or (not pn and not qn and p == q)
    return out


def _ok_costs(g: pd.DataFrame) -> np.ndarray:
    c = g["total_cost"].to_numpy(float)
    return np.where((g["status"] == "ok").to_numpy() & np.isfinite(c), c, np.nan)


def mann_whitney(a, b) -> tuple[float, float, float]:
    """(p, shift, min_p) of B against A unpaired: two-sided Mann–Whitney U p (NaN without
    values on both sides; 1 when all values are equal), the two-sample Hodges–Lehmann shift
    (median of b_i − a_j) and the smallest p the exact test can give, 2 / C(n_a + n_b, n_a)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    a, b = a[np.isfinite(a)], b[np.isfinite(b)]
    if a.size == 0 or b.size == 0:
        return math.nan, math.nan, math.nan
    shift = float(np.median(np.subtract.outer(b, a)))
    mp = min(1.0, 2.0 / math.comb(a.size + b.size, a.size))
    if np.all(np.concatenate([a, b]) == a[0]):
        return 1.0, shift, mp
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        p = float(stats.mannwhitneyu(b, a, alternative="two-sided").pvalue)
    return p, shift, mp


def fisher_p(parked_a: int, runs_a: int, parked_b: int, runs_b: int) -> float:
    """Two-sided Fisher exact p of the parking counts (parked / not parked) of A and B."""
    table = [[parked_a, runs_a - parked_a], [parked_b, runs_b - parked_b]]
    return float(stats.fisher_exact(table).pvalue)


def _ci_text(med, lo, hi) -> str:
    if not np.isfinite(med):
        return "–"
    if not (np.isfinite(lo) and np.isfinite(hi)):
        return f"{med:.4g} (no CI)"
    return f"{med:.4g} [{lo:.4g}, {hi:.4g}]"


def compare_cell(ga: pd.DataFrame, gb: pd.DataFrame) -> dict:
    """The statistics of one cell (the runs of A and of B, the same run indices)."""
    ga, gb = ga.sort_values("run").reset_index(drop=True), gb.sort_values("run").reset_index(
        drop=True)
    same = np.ones(len(ga), bool)
    differing = []
    for col in RESULT_COLUMNS:
        eq = _same(ga[col], gb[col])
        same &= eq
        if not eq.all():
            differing.append(col)
    seed_a = pd.to_numeric(ga["seed"], errors="coerce")
    seed_b = pd.to_numeric(gb["seed"], errors="coerce")
    paired = bool(_same(seed_a, seed_b).all() and _same(ga["start_angle"], gb["start_angle"]).all())
    ca, cb = _ok_costs(ga), _ok_costs(gb)
    ma, la, ha = median_boot_ci(ca)
    mb, lb, hb = median_boot_ci(cb)
    if np.isfinite(la) and np.isfinite(ha):
        beyond = bool(np.isfinite(mb) and not la <= mb <= ha)
    else:
        beyond = bool(not _same(pd.Series([ma]), pd.Series([mb]))[0])
    pa, pb = ga["parked"].to_numpy(bool), gb["parked"].to_numpy(bool)
    if paired:
        both = np.isfinite(ca) & np.isfinite(cb)
        d = cb[both] - ca[both]
        n = int(d.size)
        test = "Wilcoxon signed-rank"
        p = wilcoxon_p(d) if n else math.nan
        shift = hodges_lehmann(d)
        mp = min_p(n) if n else math.nan
        a_only, b_only = int(np.sum(pa & ~pb)), int(np.sum(pb & ~pa))
        park_test, park_p = "McNemar exact", mcnemar_p(a_only, b_only)
    else:
        n = int(min(np.isfinite(ca).sum(), np.isfinite(cb).sum()))
        test = "Mann–Whitney U"
        p, shift, mp = mann_whitney(ca, cb)
        a_only = b_only = None
        park_test, park_p = "Fisher exact", fisher_p(int(pa.sum()), len(pa), int(pb.sum()),
                                                     len(pb))
    return {
        "runs": len(ga), "paired": paired, "identical_runs": int(same.sum()),
        "identical": bool(same.all()), "differing_columns": differing,
        "n_a": int(np.isfinite(ca).sum()), "n_b": int(np.isfinite(cb).sum()),
        "median_a": ma, "ci_low_a": la, "ci_high_a": ha,
        "median_b": mb, "ci_low_b": lb, "ci_high_b": hb, "beyond_ci": beyond,
        "cost_test": test if np.isfinite(p) else "none", "n_test": n, "shift": shift,
        "rel_shift": shift / abs(ma) if np.isfinite(shift) and np.isfinite(ma) and ma != 0
        else math.nan,
        "p": p, "min_p": mp,
        "parked_a": int(pa.sum()), "parked_b": int(pb.sum()),
        "a_only_parked": a_only, "b_only_parked": b_only,
        "parking_test": park_test, "parking_p": park_p,
        "ok_a": int((ga["status"] == "ok").sum()), "ok_b": int((gb["status"] == "ok").sum()),
    }


def compare_cells(a: Study, b: Study, variants: list[Variant]) -> pd.DataFrame:
    """One row per cell (variant, agent, δ, s, N), Holm over cells for the cost tests and the
    parking tests (each one family), and whether each cost test can decide."""
    rows = []
    for v in variants:
        ra = a.runs[a.runs["config_hash"] == v.hash_a]
        rb = b.runs[b.runs["config_hash"] == v.hash_b]
        gb = dict(iter(rb.groupby(list(CELL_KEYS))))
        for key, ga in ra.groupby(list(CELL_KEYS)):
            rows.append({"variant": v.key, **dict(zip(CELL_KEYS, key, strict=True)),
                         **compare_cell(ga, gb[key])})
    cells = pd.DataFrame(rows)
    cells = cells.sort_values(["variant", "agent", *HP_KEYS],
                              key=lambda s: s.map(agent_sort_key) if s.name == "agent" else s,
                              kind="stable").reset_index(drop=True)
    cells["p_holm"] = holm(cells["p"].to_numpy(float))
    cells["parking_p_holm"] = holm(cells["parking_p"].to_numpy(float))
    m = int(np.isfinite(cells["p"].to_numpy(float)).sum())
    cells["can_decide"] = np.isfinite(cells["min_p"].to_numpy(float)) & (
        cells["min_p"].to_numpy(float) < ALPHA / max(m, 1))
    cells["significant"] = cells["p_holm"].to_numpy(float) < ALPHA
    cells["parking_significant"] = cells["parking_p_holm"].to_numpy(float) < ALPHA
    return cells


# ------------------------------------------------------------------------------- claims


def study_claims(study: Study, config_hash: str) -> list:
    """The claims of one config variant of a study, decided as `python -m analysis` does."""
    vr = study.runs[study.runs["config_hash"] == config_hash].reset_index(drop=True)
    missing = missing_runs(vr, study.configs)
    ctx = C.Context(vr, summarize(vr), paired_comparisons(vr),
                    missing[missing["config_hash"] == config_hash])
    return C.evaluate_claims(ctx)


def compare_claims(a: Study, b: Study, variants: list[Variant]) -> list[dict]:
    """Per variant and claim: the verdicts, parts and rule-sensitivity rows of A and B."""
    out = []
    for v in variants:
        for x, y in zip(study_claims(a, v.hash_a), study_claims(b, v.hash_b), strict=True):
            parts = [{"part": k, "a": x.parts.get(k), "b": y.parts.get(k)}
                     for k in dict.fromkeys([*x.parts, *y.parts])]
            n = max(len(x.sensitivity), len(y.sensitivity))
            rows = []
            for i in range(n):
                ra = x.sensitivity[i] if i < len(x.sensitivity) else {}
                rb = y.sensitivity[i] if i < len(y.sensitivity) else {}
                rows.append({"rule": ra.get("rule") or rb.get("rule"),
                             "a": ra.get("verdict"), "b": rb.get("verdict"),
                             "same_rule": ra.get("rule") == rb.get("rule")})
            moved_rows = [r for r in rows if r["a"] != r["b"] or not r["same_rule"]]
            moved_parts = [p for p in parts if p["a"] != p["b"]]
            out.append({"variant": v.key, "number": x.number, "claim": x.claim,
                        "a": x.verdict, "b": y.verdict, "parts": parts, "sensitivity": rows,
                        "summary_a": x.summary, "summary_b": y.summary,
                        "moved": bool(x.verdict != y.verdict or moved_rows or moved_parts),
                        "moved_rows": len(moved_rows), "moved_parts": len(moved_parts)})
    return out


# ------------------------------------------------------------------------------- verdict


def _claim_name(c: dict) -> str:
    return f"claim {c['number']}" + (f" [{c['variant']}]" if c["variant"] else "")


def decide(cells: pd.DataFrame, claims: list[dict]) -> tuple[str, str, dict]:
    """(verdict, one-sentence reason, the differences) under the rule of the module docstring."""
    runs = int(cells["runs"].sum())
    ident = int(cells["identical_runs"].sum())
    sig = cells[cells["significant"]]
    psig = cells[cells["parking_significant"]]
    moved = [c for c in claims if c["moved"]]
    open_ = cells[~cells["identical"] & (
        (np.isfinite(cells["p"].to_numpy(float)) & ~cells["can_decide"])
        | ((cells["n_a"] > 0) != (cells["n_b"] > 0)))]
    beyond = cells[cells["beyond_ci"]]
    diff = {"runs": runs, "identical_runs": ident, "cells": len(cells),
            "cells_beyond_ci": len(beyond), "cost_significant": len(sig),
            "parking_significant": len(psig), "claims_moved": len(moved),
            "cells_undecidable": len(open_)}
    if ident == runs and not moved:
        return IDENTICAL, (f"every one of the {runs} runs in {len(cells)} cells has the same "
                           f"results in both sets, bit for bit, and every claim's verdict and "
                           f"rule-sensitivity row is the same"), diff
    if len(sig) or len(psig) or moved:
        why = []
        if len(sig):
            why.append(f"{len(sig)} of {len(cells)} cells differ in cost (Holm p < {ALPHA:g})")
        if len(psig):
            why.append(f"{len(psig)} cells differ in parking count (Holm p < {ALPHA:g})")
        if moved:
            why.append(f"{len(moved)} claim(s) moved ("
                       + ", ".join(_claim_name(c) for c in moved) + ")")
        return NOT_EQUIVALENT, "; ".join(why), diff
    if len(open_):
        return UNDECIDABLE, (f"nothing differs significantly and no claim moved, but "
                             f"{len(open_)} cell(s) that are not identical have too few runs "
                             f"for their test to reach α / m = {ALPHA:g} / "
                             f"{int(np.isfinite(cells['p'].to_numpy(float)).sum())} (or ok "
                             f"costs in one set only)"), diff
    return EQUIVALENT, (f"{runs - ident} of {runs} runs differ, but no cell differs "
                        f"significantly in cost or parking count (Holm over {len(cells)} cells, "
                        f"α = {ALPHA:g}) and every claim's verdict and rule-sensitivity row is "
                        f"the same"), diff


def compare(path_a: str | Path, path_b: str | Path) -> Outcome:
    """Load A and B, check the design (DesignError), compare cells and claims."""
    a, b = _load(Path(path_a)), _load(Path(path_b))
    variants = match_variants(a, b)
    check_design(a, b, variants)
    cells = compare_cells(a, b, variants)
    claims = compare_claims(a, b, variants)
    verdict, reason, diff = decide(cells, claims)
    return Outcome(a, b, variants, cells, claims, differing_settings(a, b, variants), verdict,
                   reason, diff)


# ------------------------------------------------------------------------------- report


def _n(x, digits: int = 4) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    return f"{x:.{digits}g}"


def _pt(p) -> str:
    if p is None or not np.isfinite(p):
        return "–"
    return f"{p:.2g}" if p >= 1e-3 else f"{p:.1e}"


def _table(rows: list[list], header: list[str]) -> list[str]:
    esc = [[str(c).replace("|", "\\|") for c in r] for r in rows]
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header),
            *("| " + " | ".join(r) + " |" for r in esc)]


def _cell_name(r) -> str:
    return (f"{r.agent.upper()} δ = {fmt_value('sampling_time', r.sampling_time)}, s = "
            f"{fmt_value('step_multiplier', r.step_multiplier)}, N = "
            f"{fmt_value('horizon', r.horizon)}" + (f" [{r.variant}]" if r.variant else ""))


def _source(s: Study) -> str:
    versions = sorted({str(v) for v in s.runs["predrl_version"].dropna().unique()})
    return (f"`{s.path}` ({s.source}, {len(s.runs)} runs"
            + (f", predrl {', '.join(versions)}" if versions else "") + ")")


def _bold(text: str, yes: bool) -> str:
    return f"**{text}**" if yes else text


def _cell_row(r) -> list[str]:
    shift = _n(r.shift)
    if np.isfinite(r.rel_shift) and r.shift != 0:
        shift += f" ({100 * r.rel_shift:+.3g} %)"
    test = r.cost_test + ("" if r.can_decide or r.identical or r.cost_test == "none"
                          else " (cannot decide)")
    return [_cell_name(r), "yes" if r.identical else f"{r.identical_runs}/{r.runs}",
            _ci_text(r.median_a, r.ci_low_a, r.ci_high_a),
            _ci_text(r.median_b, r.ci_low_b, r.ci_high_b), _bold("yes", True) if r.beyond_ci
            else "no", test, shift, _pt(r.p), _bold(_pt(r.p_holm), r.significant),
            f"{r.parked_a} / {r.parked_b} of {r.runs}", _pt(r.parking_p),
            _bold(_pt(r.parking_p_holm), r.parking_significant)]


def report_markdown(o: Outcome) -> str:
    c = o.cells
    paired = int(c["paired"].sum())
    lines = [f"# Equivalence: {o.a.name} (A) against {o.b.name} (B)", "",
             f"**{o.verdict.capitalize()}**: {o.reason}.", "",
             f"- A (reference): {_source(o.a)}", f"- B (candidate): {_source(o.b)}",
             f"- Design: {_system(o.a)}, {len(c)} cells (agent × δ, s, N"
             + (f" × {len(o.variants)} config variants" if len(o.variants) > 1 else "")
             + f"), {int(c['runs'].sum())} runs; paired (same seed and start per run index) in "
               f"{paired} of {len(c)} cells"]
    if o.settings:
        shown = list(o.settings.items())[:8]
        lines.append("- Settings that differ (A → B): " + "; ".join(
            f"`{k}` {json.dumps(va)} → {json.dumps(vb)}" for k, (va, vb) in shown)
            + (f"; … {len(o.settings) - 8} more (equivalence.json)" if len(o.settings) > 8
               else ""))
    elif o.settings is None:
        lines.append("- Settings that differ: not known (a set holds no resolved config)")
    else:
        lines.append("- Settings that differ: none")
    lines += ["", f"Rule: {RULE}. Per cell, costs of the ok runs: the paired Wilcoxon signed-rank "
                  f"test on B − A when the cell is paired, else Mann–Whitney U; parking counts: "
                  f"McNemar exact when paired, else Fisher exact; Holm over cells, costs and "
                  f"parking each one family. \"Beyond CI\": B's median outside A's bootstrap "
                  f"95 % CI. Details: docs/equivalence.md.", "", "## What differs", ""]
    d = o.differences
    ident = d["identical_runs"]
    lines.append(f"- Runs identical bit for bit: {ident} of {d['runs']}"
                 + ("" if ident == d["runs"] else " (columns that differ: " + ", ".join(
                     sorted({x for cols in c["differing_columns"] for x in cols})) + ")"))

    def cells_line(what: str, sub: pd.DataFrame) -> str:
        if sub.empty:
            return f"- {what}: none"
        names = "; ".join(_cell_name(r) for r in sub.head(6).itertuples())
        more = f"; … {len(sub) - 6} more" if len(sub) > 6 else ""
        return f"- {what}: {len(sub)} of {len(c)} ({names}{more})"

    lines.append(cells_line("Cells whose median moved beyond A's 95 % CI", c[c["beyond_ci"]]))
    lines.append(cells_line(f"Cost tests significant after Holm (α = {ALPHA:g})",
                            c[c["significant"]]))
    lines.append(cells_line("Parking-count tests significant after Holm",
                            c[c["parking_significant"]]))
    und = c[~c["identical"] & np.isfinite(c["p"].to_numpy(float)) & ~c["can_decide"]]
    lines.append(cells_line("Cells not identical whose cost test cannot decide (too few runs)",
                            und))
    moved = [x for x in o.claims if x["moved"]]
    if moved:
        lines.append("- Claims that moved: " + "; ".join(
            f"{_claim_name(x)}: {x['a']} → {x['b']}"
            + (f" ({x['moved_rows']} sensitivity row(s) moved)" if x["moved_rows"] else "")
            for x in moved))
    else:
        lines.append(f"- Claims that moved: none of {len(o.claims)}")
    show = c if len(c) <= MAX_ROWS else c[~c["identical"] & (
        c["beyond_ci"] | c["significant"] | c["parking_significant"] | ~c["can_decide"])]
    lines += ["", "## Cells", ""]
    if len(show) < len(c):
        lines += [f"{min(len(show), MAX_ROWS)} of {len(c)} cells shown (those not identical that "
                  f"moved beyond the CI, differ significantly or cannot decide; at most "
                  f"{MAX_ROWS}); every cell is in {JSON_FILE}.", ""]
    rows = [_cell_row(r) for r in show.head(MAX_ROWS).itertuples()]
    if rows:
        lines += _table(rows, ["cell", "identical", "median A [95 % CI]", "median B [95 % CI]",
                               "beyond CI", "cost test", "shift B − A", "p", "Holm p",
                               "parked A / B", "parking p", "Holm p"])
    lines += ["", "## Claims", ""]
    shown = o.claims if len(o.claims) <= 2 * len(C.CLAIMS) else moved
    if len(shown) < len(o.claims):
        lines += [f"{len(shown)} of {len(o.claims)} claims (claim × config variant) shown: those "
                  f"that moved; every claim is in {JSON_FILE}.", ""]
    rows = [[_claim_name(x)[len("claim "):], x["a"], x["b"],
             "same" if not x["moved_rows"] else f"**{x['moved_rows']} moved**",
             "**moved**" if x["moved"] else "same"] for x in shown]
    if rows:
        lines += _table(rows, ["claim", "verdict A", "verdict B", "rule-sensitivity rows",
                               "overall"])
    return "\n".join(lines) + "\n"


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.bool_,)):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    return x


def report_document(o: Outcome) -> dict:
    return _jsonable({
        "verdict": o.verdict, "reason": o.reason, "rule": RULE, "alpha": ALPHA,
        "a": {"path": str(o.a.path), "source": o.a.source, "runs": len(o.a.runs)},
        "b": {"path": str(o.b.path), "source": o.b.source, "runs": len(o.b.runs)},
        "variants": [{"key": v.key, "config_hash_a": v.hash_a, "config_hash_b": v.hash_b,
                      "label": v.label} for v in o.variants],
        "settings_differ": o.settings, "differences": o.differences,
        "cells": o.cells.to_dict(orient="records"), "claims": o.claims,
    })


def write(o: Outcome, out: Path) -> list[Path]:
    """EQUIVALENCE.md and equivalence.json in `out` (created)."""
    md = report_markdown(o)
    doc = json.dumps(report_document(o), indent=1, ensure_ascii=False) + "\n"
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / REPORT_FILE, out / JSON_FILE]
    paths[0].write_text(md)
    paths[1].write_text(doc)
    return paths


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m analysis.equivalence",
        description="Are two result sets of the same design equivalent? Cell by cell: medians "
                    "with bootstrap CIs, a two-sample test per cell with Holm over cells, "
                    "parking counts, every claim's verdict and rule-sensitivity row. Exit 0: "
                    "identical or equivalent; 1: not equivalent or undecidable; 2: bad input.")
    ap.add_argument("a", type=Path, metavar="A", help="reference study folder (runs/ or "
                                                      "runs.parquet)")
    ap.add_argument("b", type=Path, metavar="B", help="candidate study folder, same design")
    ap.add_argument("--out", type=Path, metavar="DIR",
                    help=f"folder for {REPORT_FILE} and {JSON_FILE} (default: B's folder)")
    args = ap.parse_args(argv)
    try:
        o = compare(args.a, args.b)
    except AnalysisError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        paths = write(o, args.out or args.b)
    except OSError as exc:
        print(f"error: cannot write the report to {args.out or args.b}: {exc}", file=sys.stderr)
        return 2
    print(f"{o.verdict}: {o.reason}")
    print(f"wrote {paths[0]} and {paths[1]}")
    return 0 if o.verdict in (IDENTICAL, EQUIVALENT) else 1


if __name__ == "__main__":
    sys.exit(main())
