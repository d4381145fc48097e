"""Analyse one study folder end to end, and combine several studies into one report.

`analyse(study_dir)` writes into the study folder:
    summary.csv, summary.md   per agent × (δ, s, N) statistics (analysis.stats.summarize)
    paired.csv                paired agent comparisons (analysis.stats.paired_comparisons)
    runs.parquet              one row per run (the run summaries read from the metadata) and
                              the resolved configs; not rewritten when it is the source
    claims.json               the claim verdicts (analysis.claims), read by `combine`
    figures/                  cost_vs_<key>, parking_vs_<key>, paired_vs_<key>, trajectories_*
    REPORT.md                 all of the above explained, figures embedded
A study without runs/ is analysed from its runs.parquet (tables, curves, claims); the trajectory
figures need the raw runs and are skipped (`trajectory_note` says how to recompute them) unless
`compute_trajectories` runs them again (analysis.recompute).
When a study holds runs of more than one config hash (e.g. two solver settings), every per-key
figure and the claims are made per config ("variant"), with the hash in the file names.
"""

from __future__ import annotations

import json
import math
import os
import platform
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from analysis import figures as F
from analysis import paper as C
from analysis import recompute as R
from analysis import trajectories as T
from analysis.agentsettings import pooled_lines
from analysis.comparison import baseline_comparison, check_baseline
from analysis.comparison import figure as comparison_figure
from analysis.completeness import missing_runs, newer_files
from analysis.design import (
    NAMES,
    SYMBOLS,
    describe_levels,
    fixed_levels,
    fmt_value,
    on_slice,
    swept_keys,
)
from analysis.load import (
    HP_KEYS,
    LEGACY_SYSTEM,
    SCHEMA_VERSION,
    SUMMARY_FILE,
    AnalysisError,
    Study,
    agents_in,
    flatten_config,
    load_study,
    variant_labels,
    write_summary_table,
)
from analysis.options import FigureOptions
from analysis.outputs import Staging, write_atomic
from analysis.stats import LEVEL, paired_comparisons, summarize


@dataclass
class Variant:
    config_hash: str
    label: str  # "" when the study has a single config
    runs: pd.DataFrame
    summary: pd.DataFrame
    paired: pd.DataFrame
    claims: list = field(default_factory=list)
    figures: dict = field(default_factory=dict)  # key -> [png paths]
    adjusted: dict = field(default_factory=dict)  # see claims.Context.adjusted
    # each agent against the baseline (analysis.comparison) and its figure's paths
    comparison: pd.DataFrame = field(default_factory=pd.DataFrame)
    comparison_figures: list = field(default_factory=list)

    @property
    def suffix(self) -> str:
        return f"_{self.config_hash}" if self.label else ""


@dataclass
class Outcome:
    study: Study
    summary: pd.DataFrame
    paired: pd.DataFrame
    variants: list[Variant]
    trajectory_figures: list[Path]
    written: list[Path]
    trajectory_note: str = ""  # why trajectory figures are missing, and how to get them
    options: FigureOptions = field(default_factory=FigureOptions)
    missing: pd.DataFrame = field(default_factory=pd.DataFrame)  # runs missing (completeness)
    newer_files: list[Path] = field(default_factory=list)
    baseline: str | None = None  # the agent the others are compared with (None: no comparison)
    comparison: pd.DataFrame = field(default_factory=pd.DataFrame)  # analysis.comparison


# ---------------------------------------------------------------------------- markdown

def _num(x, digits: int = 4) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    return f"{x:.{digits}g}"


def md_table(rows: list[list], header: list[str], align: str | None = None) -> str:
    align = align or ("l" * len(header))
    sep = ["---:" if a == "r" else "---" for a in align]
    esc = [[str(c).replace("|", "\\|") for c in r] for r in rows]
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join(sep) + " |"]
    lines += ["| " + " | ".join(r) + " |" for r in esc]
    return "\n".join(lines)


def summary_markdown(summary: pd.DataFrame, labels: dict[str, str] | None = None) -> str:
    has_var = "config_hash" in summary.columns
    header = ["agent", "δ [s]", "s", "N", *(["config"] if has_var else []), "runs", "n",
              "mean cost", "95 % CI", "median", "parked", "parked at end", "diverged", "failed",
              "solver iter.", "failed solves", "degenerate"]
    rows = []
    for r in summary.itertuples():
        ci = (f"[{_num(r.ci_low)}, {_num(r.ci_high)}]" if math.isfinite(r.ci_low) else "–")
        fr = r.solver_failed_fraction
        rows.append([r.agent.upper(), fmt_value("sampling_time", r.sampling_time),
                     fmt_value("step_multiplier", r.step_multiplier),
                     fmt_value("horizon", r.horizon),
                     *([(labels or {}).get(r.config_hash, r.config_hash)] if has_var else []),
                     r.runs, r.n, _num(r.mean_cost), ci, _num(r.median_cost), r.parked,
                     r.parked_at_end, r.diverged, r.failed, _num(r.solver_iterations_mean, 3),
                     "–" if not math.isfinite(fr) else f"{100 * fr:.2g} %",
                     "**flat objective**" if getattr(r, "degenerate", False) else ""])
    align = "lrrr" + ("l" if has_var else "") + "rrrlrrrrrrrl"
    return md_table(rows, header, align)


def paired_markdown(paired: pd.DataFrame) -> str:
    header = ["A − B", "δ [s]", "s", "N", "pairs", "mean diff", "95 % CI", "rel. [%]",
              "median diff", "HL", "Wilcoxon p", "A wins", "B wins", "ties", "parked A",
              "parked B", "McNemar p", "degenerate"]
    rows = []
    for r in paired.itertuples():
        rel = 100 * r.mean_diff / r.mean_cost_b if r.mean_cost_b else math.nan
        ci = f"[{_num(r.ci_low)}, {_num(r.ci_high)}]" if math.isfinite(r.ci_low) else "–"
        rows.append([f"{r.a.upper()} − {r.b.upper()}",
                     fmt_value("sampling_time", r.sampling_time),
                     fmt_value("step_multiplier", r.step_multiplier),
                     fmt_value("horizon", r.horizon), r.n_pairs, _num(r.mean_diff), ci,
                     _num(rel, 3), _num(r.median_diff), _num(r.hl_diff), _num(r.wilcoxon_p, 2),
                     r.a_wins, r.b_wins, r.ties, r.a_parked, r.b_parked, _num(r.parking_p, 2),
                     ", ".join(x.upper() for x, d in ((r.a, r.degenerate_a), (r.b, r.degenerate_b))
                               if d)])
    return md_table(rows, header, "lrrrrrlrrrrrrrrrrl")


# ---------------------------------------------------------------------------- machine

def machine_info() -> dict:
    model = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count()
    return {"nproc": usable, "cpu_count": os.cpu_count(), "cpu_model": model,
            # the OS and architecture, not the kernel release (a report regenerated on the
            # same machine stays byte-identical across kernel updates)
            "platform": f"{platform.system()} {platform.machine()}",
            "python": platform.python_version()}


def _hours(s: float) -> str:
    if not math.isfinite(s):
        return "–"
    if s < 120:
        return f"{s:.1f} s"
    if s < 7200:
        return f"{s / 60:.1f} min"
    return f"{s / 3600:.2f} h"


# ---------------------------------------------------------------------------- analysis

def _write_csv(df: pd.DataFrame, path: Path) -> None:
    df.to_csv(path, index=False, float_format="%.10g")


def _variant_title(v: Variant) -> str:
    return f"config {v.config_hash} ({v.label})" if v.label else ""


def analyse(study: str | Path | Study, trajectories: bool = True,
            options: FigureOptions | None = None, compute_trajectories: bool = False,
            log=None, started: float | None = None, html: bool = False,
            baseline: str | None = None) -> Outcome:
    """Analyse one study folder, or an already loaded Study (see the module docstring).
    Raises AnalysisError when the folder is missing or holds no readable run, or when
    `baseline` (the agent every other is compared with, analysis.comparison; default: mpc
    if the study has it) is not in the study; unreadable files are in
    `Outcome.study.bad_files`. `log(line)` gets progress lines of a recomputation.
    `started` (time.time() at the analysis start; default: now) dates the run files: newer
    ones are warned about (except those a recomputation writes). Missing runs (compared with
    the configs' experiment.runs) and newer files are warned about on stderr and in REPORT.md."""
    opts = options or FigureOptions()
    started = time.time() if started is None else started
    if not isinstance(study, Study):
        study = load_study(study)
    if study.runs.empty:
        raise AnalysisError(f"no readable run file in {study.path / 'runs'} "
                            f"({len(study.bad_files)} unreadable)")
    systems = sorted(study.runs["system"].unique())
    if len(systems) > 1:
        raise AnalysisError(f"{study.path} holds runs of several systems ({', '.join(systems)}): "
                            "the claims compare agents on one system; give each system its "
                            "own study folder (e.g. results/<system>/<study>)")
    base = check_baseline(study.runs, baseline, study.path)  # before anything is written
    with Staging(study.path) as stage:  # every output moves into place at the end, together
        outcome = _analyse(study, stage, trajectories, opts, compute_trajectories, log, started,
                           base)
    if html:  # REPORT.html (analysis.html) reads the figures' data in place, so it comes after
        from analysis.html import study_page

        write_atomic(study.path / "REPORT.html", study_page(outcome))
        outcome.written.append(study.path / "REPORT.html")
    return outcome


def _analyse(study: Study, stage: Staging, trajectories: bool, opts: FigureOptions,
             compute_trajectories: bool, log, started: float, baseline: str | None) -> Outcome:
    """`analyse` writing into the stage folder `out`; the paths in the Outcome (and those the
    report names) are the final ones, under the study folder."""
    out = stage.dir
    runs = study.runs
    labels = variant_labels(study.configs, runs["config_hash"])
    summary, paired = summarize(runs), paired_comparisons(runs)
    missing = missing_runs(runs, study.configs)
    written = _write_tables(study, out, summary, paired, labels)
    comparison = baseline_comparison(runs, baseline) if baseline else pd.DataFrame()
    if baseline:
        _write_csv(comparison, out / "comparison.csv")
        written.append(out / "comparison.csv")
    variants = [_variant(study, runs[runs["config_hash"] == h].reset_index(drop=True), h,
                         labels[h], missing, comparison, out / "figures", opts)
                for h in sorted(runs["config_hash"].unique())]
    for v in variants:
        written += [p for ps in v.figures.values() for p in ps] + v.comparison_figures
    _write_csv(_with_adjusted(_with_variant(paired, labels), variants), out / "paired.csv")
    written.append(out / "paired.csv")
    newer = newer_files(study.path, started)  # before a recomputation writes run files
    traj, traj_note, drawn = [], "", []
    if trajectories:
        traj, traj_note, drawn = _trajectory_figures(study, out / "figures", opts,
                                                     compute_trajectories, log)
    written, traj = stage.final_paths(written + drawn), stage.final_paths(traj)
    for v in variants:
        v.figures = {k: stage.final_paths(p) for k, p in v.figures.items()}
        v.comparison_figures = stage.final_paths(v.comparison_figures)
    outcome = Outcome(study, summary, paired, variants, traj, written, traj_note, opts,
                      missing, newer, baseline=baseline, comparison=comparison)
    for line in warning_lines(outcome):
        print(f"warning: {line}", file=sys.stderr)
    _write_reports(outcome, stage)
    return outcome


def _with_variant(df: pd.DataFrame, labels: dict[str, str]) -> pd.DataFrame:
    """A table with its config variant's label after its config_hash column (when it has one)."""
    df = df.copy()
    if "config_hash" in df.columns:
        df.insert(df.columns.get_loc("config_hash") + 1, "variant", df["config_hash"].map(labels))
    return df


def named_system(runs: pd.DataFrame) -> str:
    """The system of a study's runs as the reports name it: '' for the system of the run files
    written before systems were plugins (`analysis.load.LEGACY_SYSTEM`), whose reports never
    named it."""
    system = str(runs["system"].iloc[0])
    return "" if system == LEGACY_SYSTEM else system


def _write_tables(study: Study, out: Path, summary: pd.DataFrame, paired: pd.DataFrame,
                  labels: dict[str, str]) -> list[Path]:
    """summary.csv, summary.md and (unless it is the source) runs.parquet."""
    s_out = _with_variant(summary, labels)
    system = named_system(study.runs)
    if system:  # the tables name a system other than the legacy one
        s_out.insert(0, "system", system)
    _write_csv(s_out, out / "summary.csv")
    (out / "summary.md").write_text((f"System: {system}\n\n" if system else "")
                                    + summary_markdown(summary, labels) + "\n")
    written = [out / "summary.csv", out / "summary.md"]
    if study.source != SUMMARY_FILE:  # never overwrite the source itself
        write_summary_table(study.runs, study.configs, out / SUMMARY_FILE)
        written.append(out / SUMMARY_FILE)
    return written


# the agents the claims are judged on (the paper's: the claims' context leaves out the others,
# which are compared with the baseline)
CLAIM_AGENTS = C.PAPER_AGENTS


def _variant(study: Study, vr: pd.DataFrame, cfg_hash: str, label: str, missing: pd.DataFrame,
             comparison: pd.DataFrame, figdir: Path, opts: FigureOptions) -> Variant:
    """One config variant: its summary, paired comparisons, claims and per-key figures."""
    v = Variant(cfg_hash, label, vr, summarize(vr), paired_comparisons(vr))
    ctx = C.Context(vr, v.summary, v.paired, missing[missing["config_hash"] == cfg_hash])
    v.claims = C.evaluate_claims(ctx)
    v.adjusted = ctx.adjusted
    system = named_system(study.runs)
    note = ", ".join(x for x in (system, _variant_title(v)) if x)
    agents = agents_in(study.runs)
    for key in swept_keys(vr):
        levels = fixed_levels(vr, key)
        sl = on_slice(v.summary, levels)
        paths = F.cost_figure(sl, key, levels, figdir, f"cost_vs_{key}{v.suffix}", note,
                              runs=on_slice(vr, levels), opts=opts, agents=agents)
        paths += F.parking_figure(sl, key, levels, figdir, f"parking_vs_{key}{v.suffix}",
                                  note, opts=opts, agents=agents)
        ps = on_slice(v.paired, levels)
        if not ps.empty:
            paths += F.paired_figure(ps, key, levels, figdir, f"paired_vs_{key}{v.suffix}",
                                     note, opts=opts, agents=agents)
        v.figures[key] = paths
    if len(comparison):
        v.comparison = comparison[comparison["config_hash"] == cfg_hash].reset_index(drop=True)
        if len(v.comparison):
            v.comparison_figures = comparison_figure(v.comparison, figdir,
                                                     f"comparison{v.suffix}", note, opts,
                                                     agents)
    return v


def _trajectory_figures(study: Study, figdir: Path, opts: FigureOptions,
                        compute: bool, log) -> tuple[list[Path], str, list[Path]]:
    """The default trajectory figures: (shown, note, drawn now). Absent raw runs are recomputed
    when `compute` (analysis.recompute), else the figures are skipped (or the ones drawn
    earlier kept) and the note says how to get them."""
    groups = T.default_groups(study.runs)
    absent = T.missing_files(study, groups)
    note = ""
    if len(absent) and compute:
        differ = R.recompute(study, absent, log=log or (lambda line: None))
        if differ:
            note = (f"{differ} recomputed run(s) differ from {SUMMARY_FILE} (the engine "
                    f"changed since?): the trajectory figures show the recomputed runs")
        absent = T.missing_files(study, groups)
    if not len(absent):
        drawn = T.default_figures(study, figdir, formats=opts.formats)
        return drawn, note, drawn
    how = (f"they need {R.describe(absent)} whose raw run files are absent; "
           f"`{R.command(study)}` recomputes just those into {study.path / 'runs'} and draws "
           f"them")
    kept = T.existing_figures(study, study.path / "figures", formats=opts.formats)
    if kept:
        return kept, (f"trajectory figures not redrawn (the ones shown were drawn earlier "
                      f"from the raw runs): {how}"), []
    return [], f"trajectory figures skipped: {how}", []


def _write_reports(o: Outcome, stage: Staging) -> None:
    """claims.json, REPORT.md and CLAIMS.md of an analysed study, into the stage folder."""
    out = stage.dir
    (out / "claims.json").write_text(json.dumps(claims_document(o), indent=1,
                                                ensure_ascii=False) + "\n")
    (out / "REPORT.md").write_text(report_markdown(o))
    (out / "CLAIMS.md").write_text(claims_markdown(o))
    o.written += [stage.final_path(out / f) for f in ("claims.json", "REPORT.md", "CLAIMS.md")]


def step_us_median(g: pd.DataFrame) -> float:
    """Median over runs of each run's wall time per control step [µs] (runs with steps)."""
    ok = g[(g["steps"] > 0) & np.isfinite(g["wall_time_s"])]
    if ok.empty:
        return math.nan
    return float(np.median(1e6 * ok["wall_time_s"].to_numpy(float)
                           / ok["steps"].to_numpy(float)))


def _embedded(paths: list[Path]) -> str:
    """The suffix of the figures embedded in REPORT.md: PNG, else SVG, else none."""
    sfx = {p.suffix for p in paths}
    return ".png" if ".png" in sfx else (".svg" if ".svg" in sfx else "")


def _figure_links(paths: list[Path], base: Path) -> list[str]:
    emb = _embedded(paths)
    lines = []
    for p in paths:
        if p.suffix == emb:
            lines += [f"![{p.stem}]({_rel(p, base)})", ""]
    others = [p for p in paths if p.suffix not in (emb, ".csv")]
    if others:
        kinds = "/".join(dict.fromkeys(p.suffix[1:].upper() for p in others))
        lines += wrap(f"{kinds} versions: " + ", ".join(
            f"[{p.name}]({_rel(p, base)})" for p in others) + ".")
    data = [p for p in paths if p.suffix == ".csv"]
    if data:
        lines += wrap("Plotted data: " + ", ".join(
            f"[{p.name}]({_rel(p, base)})" for p in data) + ".")
    lines.append("")
    return lines


def _with_adjusted(p_out: pd.DataFrame, variants: list[Variant]) -> pd.DataFrame:
    """paired.csv with the Holm-adjusted p-values of the cells a claim pools (p_adj_cost,
    p_adj_parking, p_adj_tost) and the family each was adjusted in."""
    out = p_out.copy()
    for what in ("cost", "park", "tost"):
        out[f"p_adj_{'parking' if what == 'park' else what}"] = math.nan
    out["p_adj_family"] = ""
    for v in variants:
        for (comp, dt, s, n, what), (p, fam) in v.adjusted.items():
            m = ((out["comparison"] == comp) & (out["sampling_time"] == dt)
                 & (out["step_multiplier"] == s) & (out["horizon"] == n))
            if "config_hash" in out.columns:
                m &= out["config_hash"] == v.config_hash
            col = f"p_adj_{'parking' if what == 'park' else what}"
            out.loc[m, col] = p
            out.loc[m, "p_adj_family"] = out.loc[m, "p_adj_family"].map(
                lambda x, f=fam: f if not x else (x if f in x else f"{x}; {f}"))
    return out


def warning_lines(o: Outcome) -> list[str]:
    """Missing runs (compared with the configs) and run files newer than the analysis start."""
    lines = []
    m = o.missing
    if m is not None and len(m):
        lines.append(f"{o.study.path}: {int(m['missing'].sum())} runs missing in {len(m)} "
                     f"experiments compared with their configs (experiment.runs); verdicts on "
                     f"this study are undecidable")
        for r in m.head(10).itertuples():
            lines.append(f"  {r.agent} δ={fmt_value('sampling_time', r.sampling_time)} "
                         f"s={fmt_value('step_multiplier', r.step_multiplier)} N={r.horizon} "
                         f"config={r.config_hash}: {r.present} of {r.expected} runs (missing "
                         f"run {r.missing_runs})")
    if o.newer_files:
        lines.append(f"{o.study.path}: {len(o.newer_files)} run files are newer than the "
                     f"analysis start (a sweep may still be writing): e.g. {o.newer_files[0]}")
    return lines


def claims_document(o: Outcome) -> dict:
    runs = o.study.runs
    system = named_system(runs)
    return {
        "study": o.study.name,
        **({"system": system} if system else {}),
        "schema_version": SCHEMA_VERSION,
        "runs": len(runs),
        "unreadable_files": [str(b.path) for b in o.study.bad_files],
        "status_counts": {k: int(v) for k, v in runs["status"].value_counts().items()},
        "wall_time_s": float(np.nansum(runs["wall_time_s"])),
        "swept": swept_keys(runs),
        "agents": sorted(runs["agent"].unique()),
        "missing_runs": int(o.missing["missing"].sum()) if len(o.missing) else 0,
        "newer_files": [str(p) for p in o.newer_files],
        "warnings": warning_lines(o),
        "variants": [{"config_hash": v.config_hash, "label": v.label,
                      "claims": [c.to_dict() for c in v.claims]} for v in o.variants],
    }


def _rel(p: Path, base: Path) -> str:
    return p.relative_to(base).as_posix()


PROSE_WIDTH = 300  # longer prose lines are wrapped (markdown joins them); tables are not


def wrap(text: str, indent: str = "") -> list[str]:
    """A paragraph or list item as lines of at most PROSE_WIDTH characters (a word longer than
    that stays whole); continuation lines get `indent` (e.g. two spaces under "- ")."""
    import textwrap

    return textwrap.wrap(text, PROSE_WIDTH, subsequent_indent=indent, break_long_words=False,
                         break_on_hyphens=False) or [""]


def _bullets(items: list[str]) -> list[str]:
    return [ln for it in items for ln in wrap(f"- {it}", "  ")]


def _median_cell(costs) -> str:
    from analysis.curves import median_ci
    from analysis.options import FigureOptions as _Opts

    n, m, lo, hi = median_ci(costs, _Opts().seed)
    if n == 0:
        return "–"
    return _num(m, 3) + (f" [{_num(lo, 3)}, {_num(hi, 3)}]" if math.isfinite(lo) else "")


def answer_rows(v: Variant) -> list[tuple]:
    """What the study shows, first: per swept key (None: no key swept), (key, levels, header,
    rows) of agent × value: the median cost of the ok runs with its 95 % bootstrap CI, and
    parked / runs."""
    runs = v.runs
    out = []
    for key in swept_keys(runs) or [None]:
        levels = fixed_levels(runs, key) if key else {}
        sl = on_slice(runs, levels) if key else runs
        values = sorted(sl[key].unique()) if key else [None]
        header = ["agent", *([f"{SYMBOLS[key]} = {fmt_value(key, x)}" for x in values]
                            if key else ["median cost [95 % CI]; parked / runs"])]
        rows = []
        for a in sorted(sl["agent"].unique()):
            row = [a.upper()]
            for x in values:
                g = sl[(sl["agent"] == a) & ((sl[key] == x) if key else True)]
                ok = g[g["status"] == "ok"]["total_cost"]
                row.append(f"{_median_cell(ok)}; {int(g['parked'].sum())} / {len(g)}"
                           if len(g) else "–")
            rows.append(row)
        out.append((key, levels, header, rows))
    return out


def answer_caption(key, levels) -> str:
    if key is None:
        return "Median cost of the ok runs [95 % BCa bootstrap CI]; parked / runs."
    return (f"Over {NAMES[key]} {SYMBOLS[key]}, at {describe_levels(levels)}: median cost of "
            "the ok runs [95 % BCa bootstrap CI]; parked / runs.")


def answer_tables(v: Variant) -> list[str]:
    lines = []
    for key, levels, header, rows in answer_rows(v):
        if key:
            lines += wrap(answer_caption(key, levels)) + [""]
        lines += [md_table(rows, header, "l" + "r" * (len(header) - 1)), ""]
    return lines


def _short(text: str, width: int = 160) -> str:
    """One short line of a verdict's summary: its bracketed details dropped when it is long,
    then cut at a word before `width`."""
    import re

    if len(text) <= width:
        return text
    text = re.sub(r" \[[^\[\]]*\]", "", text)
    if len(text) <= width:
        return text
    cut = text.rfind(" ", 0, width - 2)
    return text[:cut if cut > 0 else width - 2].rstrip(" ,;:(") + " …"


def claims_table(claims: list, link: str = "CLAIMS.md", anchor: str = "") -> list[str]:
    """The claims this study can judge, one short line per verdict (the deciding numbers and
    rule sensitivity are in CLAIMS.md), and those it cannot as one line."""
    judged = [c for c in claims if c.verdict != C.NA]
    na = [c for c in claims if c.verdict == C.NA]
    lines = []
    if judged:
        lines += [md_table([[str(c.number), c.claim, f"**{c.verdict}**",
                             f"{_short(c.summary)} ([numbers]({link}#claim-{anchor}{c.number}))"]
                            for c in judged], ["#", "claim (paper)", "verdict", "in short"],
                           "rlll"), ""]
    if na:
        reasons = {}
        for c in na:
            reasons.setdefault(c.summary, []).append(str(c.number))
        lines += wrap("Not applicable to this study: " + "; ".join(
            f"claim{'s' if len(n) > 1 else ''} {', '.join(n)} ({r})"
            for r, n in reasons.items()) + ".")
        lines.append("")
    return lines


def sensitivity_markdown(rows: list[dict], robustness: str) -> list[str]:
    """The rule-sensitivity table of one claim and its robustness line."""
    if not rows:
        return []
    return ["Rule sensitivity:", "",
            md_table([[r["rule"], f"**{r['verdict']}**", r["numbers"]] for r in rows],
                     ["rule", "verdict", "deciding numbers"]), "", *wrap(f"*{robustness}*"), ""]


def _claims_markdown(claims: list, level: str = "##", anchor: str = "") -> list[str]:
    """Each claim the study can judge: its rule, deciding numbers and rule sensitivity."""
    lines = []
    for c in claims:
        if c.verdict == C.NA:
            continue
        lines += [f'<a id="claim-{anchor}{c.number}"></a>', "",
                  f"{level} Claim {c.number}: {c.verdict}", "", *wrap(f"*{c.claim}*"), "",
                  *wrap(f"Rule: {c.rule}"), ""]
        lines += _bullets([*c.evidence, f"In short: {c.summary}"])
        lines.append("")
        lines += sensitivity_markdown(c.sensitivity, c.robustness)
    na = [str(c.number) for c in claims if c.verdict == C.NA]
    if na:
        lines += [f"Not applicable to this study: claim{'s' if len(na) > 1 else ''} "
                  f"{', '.join(na)}.", ""]
    return lines


def claims_markdown(o: Outcome) -> str:
    """CLAIMS.md: how each verdict of REPORT.md was reached (rule, deciding numbers, rule
    sensitivity), per config variant."""
    lines = [f"# Claims: study `{o.study.name}`", "",
             *wrap("The verdicts of [REPORT.md](REPORT.md), each with its decision rule "
                   "(`analysis/claims.py`), the numbers that decide it and its verdict under "
                   "alternative rules. *Undecidable*: the data cannot decide (too few runs for "
                   "the test to reach p < 0.05, a part not applicable, runs missing). Paired "
                   "comparisons take direction and size from the Hodges–Lehmann estimate and "
                   "significance from Wilcoxon / McNemar; pooled cells are "
                   f"{C.MULTIPLICITY}-adjusted; degenerate cells (flat objective) are left out "
                   "of the comparisons between agents."), ""]
    for v in o.variants:
        if v.label:
            lines += [f"## Variant {_variant_title(v)}", ""]
        lines += _claims_markdown(v.claims, "###" if v.label else "##",
                                  f"{v.config_hash}-" if v.label else "")
    return "\n".join(lines)


def _config_markdown(study: Study, runs: pd.DataFrame) -> list[str]:
    lines = []
    values = {"agent": ", ".join(sorted(runs["agent"].unique()))}
    for k in HP_KEYS:
        values[f"{k} ({SYMBOLS[k]})"] = ", ".join(fmt_value(k, v) for v in sorted(runs[k].unique()))
    lines += ["Values in this study:", ""]
    lines += [f"- {k}: {v}" for k, v in values.items()]
    lines.append("")
    for cfg_hash in sorted(runs["config_hash"].unique()):
        cfg = study.configs.get(cfg_hash)
        if not cfg:
            lines += [f"Config {cfg_hash}: no resolved config in the metadata.", ""]
            continue
        flat = flatten_config(cfg)
        skip = {"agent.name", *HP_KEYS, "study", "results_dir"}
        rows = [[f"`{k}`", f"`{json.dumps(v)}`"] for k, v in flat.items() if k not in skip]
        lines += [f"<details><summary>Resolved config {cfg_hash} (all other settings, as in the "
                  f"run files)</summary>", "", md_table(rows, ["key", "value"]), "",
                  "</details>", ""]
    return lines


def report_markdown(o: Outcome) -> str:
    """REPORT.md: what the study shows first (summary table, figures, paired comparisons, each
    agent against the baseline), then the claims it can judge (one short line each; CLAIMS.md
    has the deciding numbers), then the full tables, wall time, configuration and statistics."""
    lines = _intro_lines(o)
    warn = warning_lines(o)
    if warn:
        lines += ["## Warnings", ""] + _bullets([w.strip() for w in warn]) + [""]
    lines += ["## Summary", ""] + _bullets(_overview_items(o)) + [""]
    for v in o.variants:
        if v.label:
            lines += [f"### {_variant_title(v)}", ""]
        lines += answer_tables(v)
    lines += _figures_lines(o)
    lines += _paired_lines(o)
    lines += comparison_lines(o)
    lines += _report_claims_lines(o)
    lines += ["## Summary table", ""]
    lines += wrap("Per agent and configuration. *runs*: run files; *n*: runs in the cost "
                  "statistics (status ok); *95 % CI*: Student-t interval of the mean cost with "
                  "n − 1 degrees of freedom; *parked*: runs that entered the goal disc within the "
                  "angle tolerance at some time; *parked at end*: parked at the final time; "
                  "*solver iter.*: mean actor iterations per control step; *failed solves*: "
                  "Σ failed / Σ solves. Also in [summary.csv](summary.csv).") + [""]
    lines += [summary_markdown(o.summary, {v.config_hash: v.label for v in o.variants}), ""]
    lines += _machine_lines(o.study.runs)
    lines += _wall_time_lines(o.study.runs)
    lines += ["## Configuration", ""] + _config_markdown(o.study, o.study.runs)
    lines += _statistics_lines()
    if o.study.bad_files:
        lines += ["## Unreadable files", "",
                  f"{len(o.study.bad_files)} file(s) under runs/ could not be used; they are "
                  f"not in any number above:", ""]
        lines += [f"- `{_rel(b.path, o.study.path)}`: {b.reason}" for b in o.study.bad_files]
        lines.append("")
    return "\n".join(lines)


def _intro_lines(o: Outcome) -> list[str]:
    """The title and where the numbers come from."""
    study, runs = o.study, o.study.runs
    system = named_system(runs)
    lines = [f"# Study `{study.name}`" + (f" on the {system} system" if system else ""), ""]
    if system:
        lines += wrap(f"System: **{system}** (docs/systems.md); the claims are the paper's, "
                      "about ENDI, checked on this system's runs.") + [""]
    if study.source == SUMMARY_FILE:
        lines += wrap(f"Generated by `python -m analysis {study.path}` from "
                      f"[{SUMMARY_FILE}]({SUMMARY_FILE}), the run summaries of {len(runs)} runs "
                      f"(one row each), because "
                      + ("the raw runs/ folder is absent" if not (study.path / "runs").is_dir()
                         else "runs/ holds only some of its runs (with the same results)")
                      + f" (schema version {SCHEMA_VERSION}).") + [""]
    else:
        lines += wrap(f"Generated by `python -m analysis {study.path}` from the run summaries "
                      f"stored in the metadata of {len(runs)} run files (schema version "
                      f"{SCHEMA_VERSION}).") + [""]
    return lines


def _overview_items(o: Outcome) -> list[str]:
    """The bullets of the summary: runs, agents, what is swept, the variants."""
    study, runs = o.study, o.study.runs
    st = runs["status"].value_counts()
    items = [f"Runs: {len(runs)} ({int(st.get('ok', 0))} ok, {int(st.get('diverged', 0))} "
             f"diverged, {int(st.get('failed', 0))} failed); unreadable files: "
             f"{len(study.bad_files)}" + (" (listed at the end)" if study.bad_files else "")
             + ".",
             f"Agents: {', '.join(a.upper() for a in agents_in(runs))}."]
    swept = swept_keys(runs)
    for k in swept:
        vals = ", ".join(fmt_value(k, v) for v in sorted(runs[k].unique()))
        items.append(f"Swept: {NAMES[k]} {SYMBOLS[k]} ∈ {{{vals}}}, read at "
                     f"{describe_levels(fixed_levels(runs, k))}.")
    if not swept:
        one = runs.iloc[0]
        items.append("No hyper-parameter varies: one configuration, "
                     + describe_levels({k: one[k] for k in HP_KEYS}) + ".")
    if len(o.variants) > 1:
        items.append("Config variants (each analysed separately): "
                     + "; ".join(f"`{v.config_hash}`: {v.label}" for v in o.variants) + ".")
    items += pooled_lines(study)
    return items


def _figures_lines(o: Outcome) -> list[str]:
    """The per-key figures of every variant, then the trajectory figures."""
    base = o.study.path
    lines = ["## Figures", ""]
    for v in o.variants:
        for key, paths in v.figures.items():
            title = f"{NAMES[key]} {SYMBOLS[key]}" + (f" — {_variant_title(v)}" if v.label else "")
            lines += [f"### {title[0].upper()}{title[1:]}", ""]
            lines += _figure_links(paths, base)
    if not any(v.figures for v in o.variants):
        lines += ["No hyper-parameter is swept, so there are no cost or parking curves.", ""]
    note = (wrap(o.trajectory_note[0].upper() + o.trajectory_note[1:] + ".") + [""]
            if o.trajectory_note else [])
    if o.trajectory_figures:
        lines += ["### Trajectories", ""] + note
        lines += wrap("Left: x–y paths of all runs of one configuration (dashed: start circle; "
                      "green disc: goal; white dots: starts). Right: time series of one run "
                      "(dotted green line: first parking). Other configurations: `python -m "
                      f"analysis.trajectories {o.study.path} --agent A --sampling-time δ "
                      "--step-multiplier s --horizon N`.") + [""]
        for p in o.trajectory_figures:
            if p.suffix == _embedded(o.trajectory_figures):
                lines += [f"![{p.stem}]({_rel(p, base)})", ""]
    elif note:
        lines += ["### Trajectories", ""] + note
    return lines


def _paired_lines(o: Outcome) -> list[str]:
    lines = ["## Paired comparisons", ""]
    lines += wrap("Run j starts in the same state for every agent, so runs are paired by run "
                  "index within each configuration. *mean diff*: mean of cost(A) − cost(B) over "
                  "the pairs where both runs are ok (negative: A cheaper), with its Student-t "
                  "95 % CI; *rel.*: mean diff in % of B's mean cost; *Wilcoxon p*: two-sided "
                  "signed-rank test (scipy.stats.wilcoxon; zero differences discarded, p = 1 if "
                  "all are zero); *wins*: pairs where A (B) is cheaper; *McNemar p*: exact test "
                  "on the pairs where exactly one agent parked. Also in "
                  "[paired.csv](paired.csv).") + [""]
    if o.paired.empty:
        return lines + ["No pair of agents to compare.", ""]
    for v in o.variants:
        if v.label:
            lines += [f"### {_variant_title(v)}", ""]
        lines += [paired_markdown(v.paired), ""]
    return lines


def comparison_lines(o: Outcome) -> list[str]:
    """The section 'Each agent against <baseline>' (analysis.comparison): per variant, a tally
    per agent, the table of every cell and the figure."""
    from analysis.comparison import EXPLAINED, HEADER, table_rows, tally

    if o.baseline is None:
        return ["## Each agent against a baseline", "",
                *wrap("The study has no run of the default baseline agent (MPC): no "
                      "comparison; `python -m analysis STUDY --baseline NAME` names one."), ""]
    lines = [f"## Each agent against {o.baseline.upper()}", "",
             *wrap(f"{EXPLAINED} Also in [comparison.csv](comparison.csv)."), ""]
    if o.comparison.empty:
        return lines + [f"No agent other than {o.baseline.upper()} to compare.", ""]
    for v in o.variants:
        if v.label:
            lines += [f"### {_variant_title(v)}", ""]
        if v.comparison.empty:
            lines += [f"No agent other than {o.baseline.upper()} in this variant.", ""]
            continue
        lines += _bullets(tally(v.comparison)) + [""]
        lines += [md_table(table_rows(v.comparison), HEADER, "llrrrrrlrrl"), ""]
        lines += _figure_links(v.comparison_figures, o.study.path)
    return lines


def _report_claims_lines(o: Outcome) -> list[str]:
    """The claims section: one short line per verdict of each variant."""
    lines = ["## The paper's claims", ""]
    others = [a for a in agents_in(o.study.runs) if a not in CLAIM_AGENTS]
    if others:
        lines += wrap("The claims are judged on the paper's agents ("
                      + ", ".join(a.upper() for a in CLAIM_AGENTS) + ") only; "
                      + ", ".join(a.upper() for a in others) + " are compared with the "
                      "others in the tables above.") + [""]
    for v in o.variants:
        if v.label:
            lines += [f"### Variant {_variant_title(v)}", ""]
        lines += claims_table(v.claims, anchor=f"{v.config_hash}-" if v.label else "")
    lines += wrap("Each verdict comes from the decision rule in `analysis/claims.py`; the "
                  "deciding numbers and each claim's rule-sensitivity table are in "
                  "[CLAIMS.md](CLAIMS.md). *Undecidable*: the data cannot decide (too few runs "
                  "for the test to reach p < 0.05, a part not applicable, runs missing).") + [""]
    return lines


def _machine_lines(runs: pd.DataFrame) -> list[str]:
    mi = machine_info()
    wall = float(np.nansum(runs["wall_time_s"]))
    vers = sorted({str(v) for v in runs["predrl_version"].dropna()})
    return ["## Overview", "",
            *_bullets([f"Total wall time: {_hours(wall)} (sum of the runs' `wall_time_s`; with "
                       f"parallel workers the elapsed time is about this divided by their "
                       f"number).",
                       f"Machine running this analysis: {mi['nproc']} usable cores (nproc), "
                       f"CPU {mi['cpu_model']}, {mi['platform']}, Python {mi['python']}.",
                       f"predrl version in the run files: {', '.join(vers) or 'unknown'}."]),
            ""]


def _wall_time_lines(runs: pd.DataFrame) -> list[str]:
    rows = []
    for a, g in runs.groupby("agent"):
        w = float(np.nansum(g["wall_time_s"]))
        steps = float(np.nansum(g["steps"]))
        rows.append([a.upper(), len(g), _hours(w), _num(w / len(g), 3),
                     _num(step_us_median(g), 3),
                     _num(1e6 * w / steps, 3) if steps > 0 else "–"])
    return ["## Wall time", "",
            md_table(rows, ["agent", "runs", "total", "mean per run [s]",
                            "per control step, median over runs [µs]",
                            "Σ wall / Σ steps [µs]"], "lrrrrr"), "",
            *wrap("Wall time per run includes the whole episode (simulation, actor, critic). "
                  "The first run of each worker process also includes loading the compiled "
                  "kernels (numba's compile or cache load, up to a few seconds), which inflates "
                  "Σ wall / Σ steps for short studies; the median over runs of each run's wall "
                  "time per control step leaves it out and is the figure to quote."), ""]


def _statistics_lines() -> list[str]:
    return ["## Statistics used", "", *_bullets([
        f"Confidence intervals: Student t at {LEVEL:.0%}, n − 1 degrees of freedom, mean ± "
        "t·sd/√n (sd with ddof = 1); no interval for n < 2. The summary's median CI: BCa "
        "bootstrap (scipy.stats.bootstrap, seeded).",
        "Costs: runs with status ok only; diverged and failed runs are counted in the tables and "
        "marked in the figures. Parking counts are over all runs, as recorded in each run's "
        "metadata.",
        "Paired tests: Wilcoxon signed-rank (costs; direction and size: Hodges–Lehmann "
        "estimate), exact McNemar (parking), significance level 0.05; Holm correction over the "
        "cells a claim pools; a test whose smallest attainable p (2·2⁻ⁿ with n pairs) is not "
        "below the level is undecidable.",
        "Degenerate cell: every run ended with solver.iterations_max = 0 (the optimizer never "
        "moved: flat objective); flagged in the tables and figures."]), ""]


# ---------------------------------------------------------------------------- combining

def _timings_section(path: Path, mi: dict, studies: list[str]) -> list[str]:
    """Elapsed time of each of `studies` as measured by the driver that ran it (timings.json)."""
    if not path.is_file():
        return []
    try:
        t = {k: v for k, v in json.loads(path.read_text()).items() if k in studies}
    except (OSError, json.JSONDecodeError) as exc:
        raise AnalysisError(f"cannot read {path}: {exc}") from None
    if not t:
        return []
    rows = [[k, f"{v['wall_time_s'] / 60:.1f} min", v.get("exit_code", ""),
             v.get("finished", "")] for k, v in t.items()]
    total = sum(v["wall_time_s"] for v in t.values())
    return ["## Elapsed time", "",
            md_table(rows, ["study", "elapsed", "exit code", "finished"], "lrrl"), "",
            f"Elapsed in all: {total / 60:.1f} min on {mi['nproc']} cores ({mi['cpu_model']}).",
            ""]


def _overall_verdicts(cols: list[tuple[str, dict]]) -> dict[int, str]:
    """Each claim's overall verdict over the (name, variant) columns of a combined report."""
    out = {}
    for i in C.CLAIM_TEXTS:
        found = [c for _, v in cols for c in v["claims"] if c["number"] == i]
        out[i] = C.overall_verdict(found)
    return out


PAPER_STUDIES = ("sampling", "step", "horizon")


def _systems_section(paper_dir: Path, overall: dict[int, str], system: str) -> list[str]:
    """The claims per system: this report's overall verdicts (its system) beside those of each
    sub-folder holding the paper's studies run on another system
    (`predrl.studies.paper --system`)."""
    systems = []
    for d in sorted(p for p in paper_dir.iterdir() if p.is_dir()):
        docs = []
        for st in PAPER_STUDIES:
            f = d / st / "claims.json"
            if f.is_file():
                try:
                    docs.append((st, json.loads(f.read_text())))
                except (OSError, json.JSONDecodeError) as exc:
                    raise AnalysisError(f"cannot read {f}: {exc}") from None
        if docs:
            systems.append((d.name, docs))
    if not systems:
        return []
    per = {name: _overall_verdicts([(st, v) for st, doc in docs for v in doc["variants"]])
           for name, docs in systems}
    header = ["#", "claim (paper)", f"{system} (this report)",
              *[f"[{n}]({n}/REPORT.md)" for n, _ in systems]]
    rows = [[str(i), text, overall[i], *[per[n][i] for n, _ in systems]]
            for i, text in C.CLAIM_TEXTS.items()]
    sizes = [f"{n}: " + " / ".join(str(d.get("runs", 0)) for _, d in docs) + " runs ("
             + " / ".join(st for st, _ in docs) + ")" for n, docs in systems]
    return ["## Claims per system", "",
            *wrap("The overall verdicts of the paper's studies run on other systems "
                  "(sub-folders, `python -m predrl.paper --system <name>`; docs/systems.md), "
                  "beside this report's. Studies: " + "; ".join(sizes) + "."), "",
            md_table(rows, header, "rl" + "l" * (len(systems) + 1)), ""]


def combine(paper_dir: str | Path, only: list[str] | None = None, reanalyze: bool = False,
            trajectories: bool = True, options: FigureOptions | None = None,
            html: bool = False, baseline: str | None = None) -> Path:
    """Write <paper_dir>/REPORT.md from the studies in its sub-folders (their claims.json; a
    study with runs/ but no claims.json, or every study with `reanalyze`, is analysed first,
    with `baseline` as in `analyse`). The overall verdict of a claim combines the studies'
    verdicts (`claims.overall_verdict`)."""
    paper_dir = Path(paper_dir)
    docs = _study_documents(paper_dir, only, reanalyze, trajectories, options, html, baseline)
    mi = machine_info()
    lines = [f"# Combined report: {paper_dir.name}", "",
             *wrap(f"Studies: {', '.join(f'[{s.name}]({s.name}/REPORT.md)' for s, _ in docs)}. "
                   f"Generated by `python -m analysis --combine {paper_dir}`."), ""]
    cols = [(s.name + (f" ({v['label']})" if v["label"] else ""), v)
            for s, d in docs for v in d["variants"]]
    overall = _overall_verdicts(cols)
    warn = [w for _, d in docs for w in d.get("warnings", [])]
    if warn:
        lines += ["## Warnings", ""] + _bullets([w.strip() for w in warn]) + [""]
    lines += _combined_claims_lines(cols, overall)
    lines += _systems_section(paper_dir, overall, _docs_system(docs))
    from analysis.timeaxis import report_section as time_axis_section

    lines += time_axis_section(paper_dir, (options or FigureOptions()).formats)
    lines += ["## Figures", ""]
    for s, _ in docs:
        fd = s / "figures"
        ext = "png" if list(fd.glob("cost_vs_*.png")) else "svg"  # what REPORT.md can embed
        for f in sorted(fd.glob(f"cost_vs_*.{ext}")) + sorted(fd.glob(f"parking_vs_*.{ext}")):
            lines += [f"![{s.name}: {f.stem}]({s.name}/figures/{f.name})", ""]
    lines += _studies_lines(paper_dir, docs, mi)
    out = paper_dir / "REPORT.md"
    write_atomic(out, "\n".join(lines))
    write_atomic(paper_dir / "CLAIMS.md", "\n".join(_combined_claims_md(paper_dir, cols,
                                                                         overall)))
    if html:  # index.html: every study, the ablation and the other systems (analysis.html)
        from analysis.html import index_page

        write_atomic(paper_dir / "index.html", index_page(paper_dir, docs, overall))
    return out


def _docs_system(docs: list) -> str:
    """The system of combined studies as the reports show it: the name their claims.json give,
    or, if none, the legacy system's (`analysis.load.LEGACY_SYSTEM`) in capitals."""
    return next((d["system"] for _, d in docs if d.get("system")), LEGACY_SYSTEM.upper())


def _study_documents(paper_dir: Path, only, reanalyze: bool, trajectories: bool, options,
                     html: bool, baseline: str | None) -> list[tuple[Path, dict]]:
    """(folder, claims.json) of each study to combine, analysing those that need it first."""
    started = time.time()
    if not paper_dir.is_dir():
        raise AnalysisError(f"folder {paper_dir} does not exist")
    subs = sorted(p for p in paper_dir.iterdir() if p.is_dir()
                  and ((p / "claims.json").is_file() or (p / "runs").is_dir()
                       or (p / SUMMARY_FILE).is_file()))
    if only:
        missing = [s for s in only if not (paper_dir / s).is_dir()]
        if missing:
            raise AnalysisError(f"no study folder {paper_dir / missing[0]}")
        subs = [paper_dir / s for s in only]
    if not subs:
        raise AnalysisError(f"no study folder (with runs/ or claims.json) under {paper_dir}")
    docs = []
    for s in subs:
        if reanalyze or not (s / "claims.json").is_file():
            study = load_study(s)
            for b in study.bad_files:
                print(b.line(), file=sys.stderr)
            if study.note:
                print(study.note, file=sys.stderr)
            o = analyse(study, trajectories=trajectories, options=options, started=started,
                        html=html, baseline=baseline)
            if o.trajectory_note:
                print(o.trajectory_note, file=sys.stderr)
        try:
            docs.append((s, json.loads((s / "claims.json").read_text())))
        except (OSError, json.JSONDecodeError) as exc:
            raise AnalysisError(f"cannot read {s / 'claims.json'}: {exc}") from None
    return docs


def _studies_lines(paper_dir: Path, docs: list, mi: dict) -> list[str]:
    """The table of the combined studies, their wall time and elapsed times."""
    rows = []
    total = 0.0
    for s, d in docs:
        total += d.get("wall_time_s", 0.0)
        st = d.get("status_counts", {})
        rows.append([f"[{s.name}]({s.name}/REPORT.md)",
                     ", ".join(SYMBOLS.get(k, k) for k in d.get("swept", [])) or "–",
                     d.get("runs", 0), st.get("ok", 0), st.get("diverged", 0),
                     st.get("failed", 0), len(d.get("unreadable_files", [])),
                     _hours(d.get("wall_time_s", math.nan))])
    lines = ["## Studies", "",
             md_table(rows, ["study", "swept", "runs", "ok", "diverged", "failed",
                             "unreadable", "wall time (sum)"], "llrrrrrr"), "",
             *wrap(f"Total wall time (sum over runs): {_hours(total)}. Machine running "
                   f"the analysis: {mi['nproc']} cores, {mi['cpu_model']}."), ""]
    return lines + _timings_section(paper_dir / "timings.json", mi, [p.name for p, _ in docs])


def _combined_claims_lines(cols: list, overall: dict[int, str]) -> list[str]:
    """The claims table of a combined report: each study's verdict and the overall one."""
    rows = []
    for i, text in C.CLAIM_TEXTS.items():
        verdicts = []
        for _, v in cols:
            c = next((c for c in v["claims"] if c["number"] == i), None)
            verdicts.append(c["verdict"] if c else C.NA)
        rows.append([str(i), text, *verdicts, f"**{overall[i]}**"])
    return ["## Claims", "",
            md_table(rows, ["#", "claim (paper)", *[c for c, _ in cols], "overall"],
                     "rl" + "l" * (len(cols) + 1)), "",
            *wrap("Overall: each part of a claim is joined over the studies where it applies "
                  "(they must agree, else mixed), then the parts are combined (holds if every "
                  "part holds, does not hold if none does, mixed otherwise); undecidable when an "
                  "undecided part or study could change that; not applicable if no study has "
                  "what the claim needs. A study column reads *undecidable* for a claim whose "
                  "other parts belong to other studies. Each study's deciding numbers and "
                  "rule-sensitivity tables: [CLAIMS.md](CLAIMS.md)."), ""]


def _combined_claims_md(paper_dir: Path, cols: list, overall: dict[int, str]) -> list[str]:
    """CLAIMS.md of a combined report: per claim, each study's verdict, parts, deciding
    numbers and rule sensitivity."""
    lines = [f"# Claims: {paper_dir.name}", "",
             *wrap("Per claim, each study's verdict, its parts and deciding numbers, and "
                   "its rule-sensitivity table; the overall verdicts are in "
                   "[REPORT.md](REPORT.md)."), ""]
    for i, _text in C.CLAIM_TEXTS.items():
        lines += [f"## Claim {i}: {overall[i]}", "", *wrap(f"*{_text}*"), ""]
        for name, v in cols:
            c = next((c for c in v["claims"] if c["number"] == i), None)
            if c and c["verdict"] != C.NA:
                parts = ", ".join(f"{k}: {x}" for k, x in (c.get("parts") or {}).items() if k)
                lines += wrap(f"- {name}: **{c['verdict']}**"
                              + (f" ({parts})" if parts else "")
                              + f" — {c['summary']}", "  ") + [""]
                lines += sensitivity_markdown(c.get("sensitivity", []), c.get("robustness", ""))
        lines.append("")
    return lines
