"""`python -m analysis.ablation STUDY`: the ablation's verdict table (variant × claim) and, per
claim, the reproduction choices whose switch flips its verdict.

Reads the study's run summaries (runs.parquet, written by `python -m analysis STUDY`, or the raw
runs) and evaluates the claims per variant (the config key `variant`, set by
`python -m predrl.studies.ablation`). The cost-bookkeeping switch changes no trajectory, only
which sum
is reported: its two variants are derived from the runs of their base variant by taking the
other stored sum (`cost_integrator` or `cost_control`) as the total cost.
Writes STUDY/ablation.json and STUDY/ABLATION.md.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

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


def _order(names) -> list[str]:
    def key(v):
        side = 0 if v.startswith("paper") else 1
        return (side, 0 if v in BASES else 1, v)
    return sorted(names, key=key)


def markdown(results: dict[str, list], fl: dict) -> str:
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
    lines += ["", "## Deciding numbers per variant", ""]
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
    doc = {"variants": {v: [c.to_dict() for c in cl] for v, cl in results.items()},
           "flips": {str(k): v for k, v in fl.items()}}
    try:
        with Staging(a.study) as stage:  # the two files move into place together
            (stage.dir / "ablation.json").write_text(json.dumps(doc, indent=1,
                                                                ensure_ascii=False) + "\n")
            (stage.dir / "ABLATION.md").write_text(markdown(results, fl))
    except OSError as exc:
        print(f"error: {a.study}: {error_text(exc)} (the previous outputs are left as they "
              f"were)", file=sys.stderr)
        return 3
    print(f"wrote {a.study / 'ABLATION.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
