"""`python -m analysis.ablation STUDY`: the ablation's verdict table (variant × claim) and, per
claim, the reproduction choices whose switch flips its verdict.

Reads the study's run summaries (runs.parquet, written by `python -m analysis STUDY`, or the raw
runs) and evaluates the claims per variant (the config key `variant`, set by
`python -m predrl.studies.ablation`). The cost-bookkeeping switch changes no trajectory, only
which sum
is reported: its two variants are derived from the runs of their base variant by taking the
other stored sum (`cost_integrator` or `cost_control`) as the total cost.
When the study holds both profiles (`paper` and `rcognita`), it also compares them cell by cell
(agent × δ, s, N), the runs paired by run index (`profiles`): where the two settings disagree
beyond their confidence intervals.
Writes STUDY/ablation.json and STUDY/ABLATION.md.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from analysis import paper as C
from analysis.outputs import Staging, error_text
from analysis.stats import paired_comparisons, summarize

BASES = {"paper": "paper+", "rcognita": "rcognita-"}
DERIVED = {  # derived variant, when not run itself: (base, column taken as total_cost)
    "paper+cost_bookkeeping": ("paper", "cost_integrator"),
    "rcognita-cost_bookkeeping": ("rcognita", "cost_control"),
}
SHORT = {"holds": "holds", "does not hold": "no", "mixed": "mixed",
         "not applicable": "n/a", "undecidable": "undec."}


def _runs(study: Path) -> pd.DataFrame:
    from analysis.load import load_study

    return load_study(study).runs


def evaluate(runs: pd.DataFrame) -> dict[str, list]:
    """variant -> its ClaimResults (derived bookkeeping variants included)."""
    if "variant" not in runs.columns:
        raise SystemExit("error: the runs carry no `variant` (not an ablation study)")
    out = {}
    groups = {v: g.reset_index(drop=True) for v, g in runs.groupby("variant", sort=False)}
    for name, (base, col) in DERIVED.items():
        if (base in groups and name not in groups and col in groups[base].columns
                and groups[base][col].notna().all()):
            g = groups[base].copy()
            g["total_cost"] = g[col]
            g["variant"] = name
            groups[name] = g
    for v, g in groups.items():
        ctx = C.Context(g, summarize(g), paired_comparisons(g))
        out[v] = C.evaluate_claims(ctx)
    return out


def flips(results: dict[str, list]) -> dict[int, dict[str, list[str]]]:
    """claim number -> {base: [switches whose one-at-a-time change flips the verdict]}."""
    out: dict[int, dict[str, list[str]]] = {}
    for base in BASES:
        if base not in results:
            continue
        ref = {c.number: c.verdict for c in results[base]}
        for v, cl in results.items():
            if not (v.startswith(base + "-") or v.startswith(base + "+")):
                continue
            sw = v[len(base) + 1:]
            for c in cl:
                if c.verdict != ref.get(c.number):
                    out.setdefault(c.number, {}).setdefault(base, []).append(
                        f"{sw} ({ref.get(c.number)} → {c.verdict})")
    return out


PROFILES = ("paper", "rcognita")


SAME_SUM = "cost_control"  # the sum both profiles' costs are compared on


def profiles(runs: pd.DataFrame, cost: str = SAME_SUM) -> pd.DataFrame | None:
    """The two profiles' variants compared per agent and cell (None when the study lacks one).

    The profiles report different sums as their total cost (the cost-bookkeeping switch), so
    both are compared on the same stored sum `cost` (default: the sum over control steps that
    profile=paper reports): what differs is then the trajectories, not the bookkeeping. One
    row per agent × (δ, s, N): analysis.equivalence.compare_cell with A = `paper` and
    B = `rcognita` (medians with bootstrap 95 % CIs, the paired Wilcoxon test and
    Hodges–Lehmann shift of B − A, McNemar on parking). `disjoint`: both CIs exist and do not
    overlap, the cells where the settings disagree beyond their CIs. Holm per agent over its
    cells (cost and parking each one family), as in the report's baseline comparison."""
    from analysis.equivalence import CELL_KEYS, compare_cell
    from analysis.stats import ALPHA, holm

    if "variant" not in runs.columns or not set(PROFILES) <= set(runs["variant"]):
        return None
    if cost not in runs.columns:
        raise SystemExit(f"error: the runs carry no `{cost}` to compare the profiles on")
    runs = runs[runs["variant"].isin(PROFILES)].assign(total_cost=runs[cost])
    a = runs[runs["variant"] == PROFILES[0]]
    b = dict(iter(runs[runs["variant"] == PROFILES[1]].groupby(list(CELL_KEYS))))
    rows = [{**dict(zip(CELL_KEYS, key, strict=True)), **compare_cell(ga, b[key])}
            for key, ga in a.groupby(list(CELL_KEYS)) if key in b]
    if not rows:
        return None
    t = pd.DataFrame(rows)
    lo_a, hi_a, lo_b, hi_b = (t[c].to_numpy(float) for c in
                              ("ci_low_a", "ci_high_a", "ci_low_b", "ci_high_b"))
    with np.errstate(invalid="ignore"):
        t["disjoint"] = (np.isfinite(lo_a) & np.isfinite(lo_b)
                         & ((hi_a < lo_b) | (hi_b < lo_a)))
    t["p_holm"] = np.nan
    t["parking_p_holm"] = np.nan
    for _, idx in t.groupby("agent").groups.items():
        t.loc[idx, "p_holm"] = holm(t.loc[idx, "p"].to_numpy(float))
        t.loc[idx, "parking_p_holm"] = holm(t.loc[idx, "parking_p"].to_numpy(float))
    t["significant"] = t["p_holm"].to_numpy(float) < ALPHA
    t["parking_significant"] = t["parking_p_holm"].to_numpy(float) < ALPHA
    return t


def profiles_markdown(t: pd.DataFrame) -> list[str]:
    """The section of ABLATION.md comparing the two profiles cell by cell."""
    from analysis.comparison import cell_label
    from analysis.comparison import fmt_g as _g
    from analysis.load import HP_KEYS

    n = len(t)
    dis, sig, park = (int(t[c].sum()) for c in ("disjoint", "significant",
                                                  "parking_significant"))
    lines = ["## Where rcognita's setting and predrl's disagree", "",
             f"`rcognita` against `paper` in each of the {n} agent × cell pairs, run j of both "
             "starting from the same seed and state, both on the same stored sum "
             f"(`{SAME_SUM}`, the cost profile=paper reports; rcognita's own bookkeeping "
             "reports another sum, see the variant `rcognita-cost_bookkeeping`). Median cost "
             "with its bootstrap 95 % CI per profile; HL: Hodges–Lehmann estimate of "
             "rcognita − paper over the pairs; "
             "Wilcoxon and McNemar p with Holm per agent over its cells. "
             f"**{dis} of {n}** cells have disjoint CIs (marked ◆); the paired cost test is "
             f"significant after Holm in {sig}, the parking test in {park}.", "",
             "![median cost per cell, both profiles](figures/profiles.png)", "",
             "| agent | cell | paper median [95 % CI] | rcognita median [95 % CI] | "
             "rcognita / paper | HL | Wilcoxon p (Holm) | parked paper / rcognita | "
             "McNemar p (Holm) |", "|---|---|---|---|---|---|---|---|---|"]
    for r in t.itertuples():
        cell = cell_label(r, list(HP_KEYS))
        ratio = (r.median_b / r.median_a if np.isfinite(r.median_a) and r.median_a != 0
                 else np.nan)
        mark = " ◆" if r.disjoint else ""
        lines.append(
            f"| {r.agent} | {cell} | {_g(r.median_a)} [{_g(r.ci_low_a)}, {_g(r.ci_high_a)}] | "
            f"{_g(r.median_b)} [{_g(r.ci_low_b)}, {_g(r.ci_high_b)}]{mark} | {_g(ratio)} | "
            f"{_g(r.shift)} | {_g(r.p)} ({_g(r.p_holm)}) | {r.parked_a} / {r.parked_b} | "
            f"{_g(r.parking_p)} ({_g(r.parking_p_holm)}) |")
    return lines + [""]


def profiles_figure(t: pd.DataFrame, out_dir: Path, formats=("png",)) -> list[Path]:
    """Median cost (the same sum, log scale) with its 95 % CI band against each swept key
    through the baseline, per agent: paper solid, rcognita dashed. Data: profiles.csv."""
    from analysis import figures as F
    from analysis.design import SYMBOLS, describe_levels
    from predrl.studies.baseline import BASELINE, HP_KEYS

    F._theme()
    fig, axes = F.plt.subplots(1, len(HP_KEYS), figsize=(13, 4.2), sharey=True)
    agents = sorted(t["agent"].unique(), key=lambda a: F.agent_label(a))
    for ax, key in zip(axes, HP_KEYS, strict=True):
        on_line = np.ones(len(t), bool)
        for other in HP_KEYS:
            if other != key:
                on_line &= np.isclose(t[other].to_numpy(float), float(BASELINE[other]))
        line = t[on_line].sort_values(key)
        for a in agents:
            g = line[line["agent"] == a]
            col, marker = F.agent_style(a, agents)
            x = g[key].to_numpy(float)
            for side, dash, face in (("a", "-", col), ("b", "--", "white")):
                ax.plot(x, g[f"median_{side}"], marker=marker, color=col, linestyle=dash,
                        markerfacecolor=face)
                ax.fill_between(x, g[f"ci_low_{side}"], g[f"ci_high_{side}"], color=col,
                                alpha=0.12 if side == "a" else 0.06, linewidth=0)
        ax.set_yscale("log")
        ax.set_xlabel(f"{SYMBOLS[key]} ({key})")
        F._x_ticks(ax, key, sorted(line[key].unique()))
    axes[0].set_ylabel(f"median cost ({SAME_SUM}), 95 % CI")
    handles = [F.plt.Line2D([], [], color=F.agent_color(a, agents),
                            marker=F.agent_marker(a, agents), label=F.agent_label(a))
               for a in agents]
    handles += [F.plt.Line2D([], [], color="0.3", linestyle="-", label="profile=paper"),
                F.plt.Line2D([], [], color="0.3", linestyle="--", markerfacecolor="white",
                             marker="o", label="profile=rcognita")]
    axes[-1].legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0),
                    frameon=False)
    through = describe_levels({k: BASELINE[k] for k in HP_KEYS})
    fig.suptitle(f"predrl's setting against rcognita's, per cell (lines through {through})",
                 fontsize=10)
    data = t[["agent", *HP_KEYS, "median_a", "ci_low_a", "ci_high_a", "median_b", "ci_low_b",
              "ci_high_b", "disjoint"]].rename(columns=lambda c: c.replace(
                  "_a", "_paper").replace("_b", "_rcognita"))
    return F.save(fig, out_dir, "profiles", formats, data)


def _order(names) -> list[str]:
    def key(v):
        side = 0 if v.startswith("paper") else 1
        return (side, 0 if v in BASES else 1, v)
    return sorted(names, key=key)


def markdown(results: dict[str, list], fl: dict, by_cell: pd.DataFrame | None = None) -> str:
    names = _order(results)
    nums = [c.number for c in next(iter(results.values()))]
    lines = ["# Ablation: which reproduction choice decides each claim", "",
             "Each row is one variant: `paper` and `rcognita` are the two profiles; "
             "`paper+X` switches X to rcognita's value, `rcognita-X` switches X back to "
             "predrl's (README, \"Reproduction choices\"); `+frozen_critic` keeps the critic at "
             "its initial weights. Verdicts as in REPORT.md (n/a: not applicable).", "",
             "| variant | " + " | ".join(f"claim {n}" for n in nums) + " |",
             "|---|" + "---|" * len(nums)]
    for v in names:
        cells = [SHORT.get(c.verdict, c.verdict) for c in results[v]]
        lines.append(f"| {v} | " + " | ".join(cells) + " |")
    lines += ["", "## What each verdict rests on", ""]
    for c in results.get("paper", next(iter(results.values()))):
        n = c.number
        lines.append(f"- **Claim {n}** ({c.claim}): paper profile: {c.verdict}; rcognita "
                     f"profile: {_verdict(results, 'rcognita', n)}.")
        for base in BASES:
            got = fl.get(n, {}).get(base)
            if base in results:
                lines.append(f"  - from `{base}`, flipped by: "
                             + (", ".join(got) if got else "no single switch"))
    lines.append("")
    if by_cell is not None:
        lines += profiles_markdown(by_cell)
    lines += ["## Deciding numbers per variant", ""]
    for v in names:
        lines += [f"### {v}", ""]
        for c in results[v]:
            lines.append(f"- claim {c.number}: **{c.verdict}** — {c.summary}")
        lines.append("")
    return "\n".join(lines) + "\n"


def _verdict(results, v, n) -> str:
    for c in results.get(v, []):
        if c.number == n:
            return c.verdict
    return "not run"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m analysis.ablation", description=__doc__)
    ap.add_argument("study", type=Path)
    a = ap.parse_args(argv)
    try:
        runs = _runs(a.study)
    except Exception as exc:  # noqa: BLE001 - one line for the user
        print(f"error: {exc}", file=sys.stderr)
        return 2
    results = evaluate(runs)
    fl = flips(results)
    cells = profiles(runs)
    doc = {"variants": {v: [c.to_dict() for c in cl] for v, cl in results.items()},
           "flips": {str(k): v for k, v in fl.items()}}
    if cells is not None:
        doc["profiles"] = json.loads(cells.to_json(orient="records"))
    try:
        with Staging(a.study) as stage:  # the files move into place together
            (stage.dir / "ablation.json").write_text(json.dumps(doc, indent=1,
                                                                ensure_ascii=False) + "\n")
            (stage.dir / "ABLATION.md").write_text(markdown(results, fl, cells))
            if cells is not None:
                profiles_figure(cells, stage.dir / "figures")
    except OSError as exc:
        print(f"error: {a.study}: {error_text(exc)} (the previous outputs are left as they "
              f"were)", file=sys.stderr)
        return 3
    print(f"wrote {a.study / 'ABLATION.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
