"""Reading a study: `read_runs` (one typed row per run, from the file metadata) and
`read_trajectories` (the trajectory rows, with the run's identity in front). Both skip a run file
that cannot be read, naming it on stderr in one line, as `python -m analysis` does."""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path

import pandas as pd

from predrl.store import runformat as F
from predrl.store import storage

RUN_COLUMNS = (
    "system", "agent", "sampling_time", "step_multiplier", "horizon", "config", "run", "seed",
    "start_angle", "status", "total_cost", "parked", "t_park", "parked_at_end", "steps", "t_end",
    "wall_time_s", "solver_iterations_mean", "solver_iterations_max", "solver_not_converged",
    "solver_failed", "solver_solves", "critic_updates", "critic_failed", "error",
    "predrl_version", "path",
)
_TYPES = {"system": "string", "agent": "string", "sampling_time": "float64",
          "step_multiplier": "float64", "horizon": "int64", "config": "string", "run": "int64",
          "seed": "int64",
          "status": "string", "parked": "boolean", "parked_at_end": "boolean",
          "steps": "Int64", "error": "string", "predrl_version": "string", "path": "string"}
FILTER_KEYS = storage.ID_COLUMNS


def _warn(path, exc) -> None:
    reason = str(exc).removeprefix(f"{path}: ")
    print(f"predrl: skipping unreadable run file {path}: {reason}".replace("\n", " "),
          file=sys.stderr)


def _number(v) -> float:
    return math.nan if v is None else float(v)


SUMMARY_FILE = "runs.parquet"  # a committed study's one row per run (written by the analysis)


def _files(study_dir) -> list[Path]:
    study = Path(study_dir)
    if not (study / storage.RUNS_DIR).is_dir():
        if study.is_file():
            raise FileNotFoundError(f"{study} is a file, not a study folder (a study folder "
                                    f"holds {storage.RUNS_DIR}/ or {SUMMARY_FILE})")
        raise FileNotFoundError(f"{study} has no {storage.RUNS_DIR}/ folder (not a study)")
    return storage.list_runs(study)


def _summary_rows(study: Path, filters: dict) -> pd.DataFrame:
    """read_runs of a study without runs/: the rows of its runs.parquet (as the analysis reads
    it, `analysis.load.read_summary_table`), under read_runs's column names."""
    from analysis.load import AnalysisError, read_summary_table

    try:
        table, _ = read_summary_table(study / SUMMARY_FILE)
    except AnalysisError as e:
        raise FileNotFoundError(str(e)) from None
    df = table.rename(columns={"config_hash": "config"})
    df["path"] = [str(study / f) for f in table["file"]]
    if filters:
        df = df[[_matches(r, filters) for r in df[list(filters)].to_dict("records")]]
    return df[list(RUN_COLUMNS)].reset_index(drop=True).astype(_TYPES)


def _row(meta: dict, path: Path) -> dict:
    solver, critic = meta.get("solver") or {}, meta.get("critic") or {}
    row = {k: meta.get(k) for k in ("agent", "sampling_time", "step_multiplier", "horizon",
                                    "run", "seed", "status", "parked", "parked_at_end",
                                    "steps", "error", "predrl_version")}
    row["system"] = F.system_of(meta)[0]
    row["config"] = meta.get("config_hash")
    for k in ("start_angle", "total_cost", "t_park", "t_end", "wall_time_s"):
        row[k] = _number(meta.get(k))
    for k in ("iterations_mean", "iterations_max", "not_converged", "failed", "solves"):
        row[f"solver_{k}"] = _number(solver.get(k))
    for k in ("updates", "failed"):
        row[f"critic_{k}"] = _number(critic.get(k))
    row["path"] = str(path)
    return row


def _matches(values: dict, filters: dict) -> bool:
    for k, want in filters.items():
        allowed = want if isinstance(want, (list, tuple, set)) else [want]
        v = values[k]
        if isinstance(v, float):
            if not any(math.isclose(v, float(a), rel_tol=1e-9, abs_tol=0.0) for a in allowed):
                return False
        elif v not in allowed:
            return False
    return True


def _check_filters(filters: dict) -> None:
    bad = [k for k in filters if k not in FILTER_KEYS]
    if bad:
        raise TypeError(f"unknown filter {', '.join(bad)} (allowed: {', '.join(FILTER_KEYS)})")


def read_runs(study_dir: str | os.PathLike, **filters) -> pd.DataFrame:
    """One row per run file of the study `<results_dir>/<study>` (columns `RUN_COLUMNS`, typed:
    sampling_time, step_multiplier float64; horizon, run int64; absent numbers NaN), from the
    file footers only; `system` is the system each run controlled. A study without runs/ (a
    committed one) is read from its runs.parquet. `filters` (agent=, sampling_time=,
    step_multiplier=, horizon=, config=, run=; a value or a list) select runs by their path."""
    _check_filters(filters)
    study = Path(study_dir)
    if not (study / storage.RUNS_DIR).is_dir() and (study / SUMMARY_FILE).is_file():
        return _summary_rows(study, filters)
    rows = []
    for p in _files(study_dir):
        try:
            if filters and not _matches(storage.partition_values(p), filters):
                continue
            rows.append(_row(storage.read_meta(p), p))
        except storage.StorageError as e:
            _warn(p, e)
    return pd.DataFrame(rows, columns=list(RUN_COLUMNS)).astype(_TYPES)


def read_trajectories(study_dir: str | os.PathLike, columns=None,
                      **filters) -> pd.DataFrame:
    """The trajectory rows of every (selected) run of a study: columns agent, sampling_time,
    step_multiplier, horizon, config, run (typed), then `columns` (default: the trajectory
    columns of the runs' system, `storage.trajectory_columns`). Each file is validated
    (`storage.read_run`); `filters` as for `read_runs`."""
    _check_filters(filters)
    requested = None if columns is None else list(columns)
    frames = []
    for p in _files(study_dir):
        try:
            ident = storage.partition_values(p)
            if filters and not _matches(ident, filters):
                continue
            df, meta = storage.read_run(p)
        except storage.StorageError as e:
            _warn(p, e)
            continue
        ident.update(agent=meta["agent"], sampling_time=float(meta["sampling_time"]),
                     step_multiplier=float(meta["step_multiplier"]),
                     horizon=int(meta["horizon"]), config=meta["config_hash"],
                     run=int(meta["run"]))
        have = list(df.columns)
        columns = have if requested is None else requested
        unknown = [c for c in columns if c not in have]
        if unknown:
            raise ValueError(f"unknown trajectory columns {unknown} (allowed: {have})")
        df = df[columns]
        for i, k in enumerate(storage.ID_COLUMNS):
            df.insert(i, k, ident[k])
        frames.append(df)
    if requested is None:
        requested = list(storage.COLUMNS)
    empty = pd.DataFrame({k: pd.Series(dtype=_TYPES[k]) for k in storage.ID_COLUMNS}
                         | {c: pd.Series(dtype="float64") for c in requested})
    if not frames:
        return empty
    return pd.concat(frames, ignore_index=True).astype(
        {k: _TYPES[k] for k in storage.ID_COLUMNS})
