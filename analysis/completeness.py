"""Whether a study is complete: runs missing compared with its configs, files newer than the
analysis start.

Each experiment (agent × δ × s × N × config hash) should hold `experiment.runs` runs (from the
resolved config stored in the run files; when no config is known, the largest number of runs of
any experiment of the same config hash). A run index below that count without a readable run
file is *missing*, e.g. while a sweep is still writing.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from analysis.load import HP_KEYS, run_files

CELL = ("agent", *HP_KEYS, "config_hash")


def expected_runs(configs: dict[str, dict], config_hash: str) -> int | None:
    cfg = configs.get(config_hash) or {}
    n = (cfg.get("experiment") or {}).get("runs")
    return int(n) if isinstance(n, (int, float)) and n > 0 else None


def missing_runs(runs: pd.DataFrame, configs: dict[str, dict]) -> pd.DataFrame:
    """One row per experiment with missing runs: the cell, expected, present, missing (count)
    and missing_runs (the absent run indices, as text)."""
    cols = [*CELL, "expected", "present", "missing", "missing_runs"]
    if runs.empty:
        return pd.DataFrame(columns=cols)
    rows = []
    fallback = runs.groupby(list(CELL)).size().groupby(level="config_hash").max().to_dict()
    for key, g in runs.groupby(list(CELL), sort=True):
        exp = expected_runs(configs, key[-1]) or int(fallback[key[-1]])
        have = set(g["run"].astype(int))
        absent = [j for j in range(exp) if j not in have]
        if absent:
            shown = ", ".join(map(str, absent[:10])) + (" …" if len(absent) > 10 else "")
            rows.append({**dict(zip(CELL, key, strict=True)), "expected": exp,
                         "present": len(have), "missing": len(absent), "missing_runs": shown})
    return pd.DataFrame(rows, columns=cols)


def newer_files(study_dir: Path, since: float) -> list[Path]:
    """Run files under <study>/runs/ modified after `since` (a time.time() value)."""
    out = []
    for p in run_files(Path(study_dir)):
        try:
            if p.stat().st_mtime > since:
                out.append(p)
        except OSError:  # vanished meanwhile: a writer is at work, which this reports anyway
            continue
    return out
