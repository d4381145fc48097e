"""Reading a study: `read_runs` (one typed row per run, from the file metadata) and
`read_trajectories` (the trajectory rows, with the run's identity in front). Both skip a run file
that cannot be read, naming it on stderr in one line, as `python -m analysis` does.

A run's row is the run record (`runformat.RunRecord`): the same fields, under the same names,
as the analysis's run table and a study's runs.parquet. The trajectory rows carry the run
file's own identity columns (`runformat.ID_COLUMNS`, the config hash as `config`), as
`pd.read_parquet(<study>/runs)` shows them."""

from __future__ import annotations

import math
import os
import sys
from dataclasses import fields
from pathlib import Path

import pandas as pd

from predrl.store import runformat as F
from predrl.store import storage

RUN_COLUMNS = F.RECORD_COLUMNS  # the fields of `runformat.RunRecord`, as everywhere
# the pandas type of each record field, from its annotation (absent numbers are NaN)
_DTYPES = {"str": "string", "str | None": "string", "float": "float64", "int": "int64",
           "bool": "boolean"}
_TYPES = {f.name: _DTYPES[f.type] for f in fields(F.RunRecord)}
RUN_FILTERS = (*F.PARTITION_KEYS, "config_hash", "run")  # read_runs: the record's names
FILTER_KEYS = storage.ID_COLUMNS  # read_trajectories: the run file's identity columns
_ID_TYPES = {k: _TYPES["config_hash" if k == "config" else k] for k in FILTER_KEYS}
SUMMARY_FILE = "runs.parquet"  # a committed study's one row per run (written by the analysis)


def _warn(path, exc) -> None:
    reason = str(exc).removeprefix(f"{path}: ")
    print(f"predrl: skipping unreadable run file {path}: {reason}".replace("\n", " "),
          file=sys.stderr)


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
    it, `analysis.load.read_summary_table`)."""
    from analysis.load import AnalysisError, read_summary_table

    try:
        df, _ = read_summary_table(study / SUMMARY_FILE)
    except AnalysisError as e:
        raise FileNotFoundError(str(e)) from None
    if filters:
        df = df[[_matches(r, filters) for r in df[list(filters)].to_dict("records")]]
    return df[list(RUN_COLUMNS)].reset_index(drop=True).astype(_TYPES)


def _path_record(path: Path) -> dict:
    """The partition values, config hash and run index of a run file's path, under the
    record's names."""
    values = storage.partition_values(path)
    values["config_hash"] = values.pop("config")
    return values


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


def _check_filters(filters: dict, allowed) -> None:
    bad = [k for k in filters if k not in allowed]
    if bad:
        raise TypeError(f"unknown filter {', '.join(bad)} (allowed: {', '.join(allowed)})")


def read_runs(study_dir: str | os.PathLike, **filters) -> pd.DataFrame:
    """One row per run file of the study `<results_dir>/<study>`: the fields of
    `runformat.RunRecord` (`RUN_COLUMNS`, typed: sampling_time, step_multiplier float64;
    horizon, run int64; absent numbers NaN; `file` relative to the study folder), from the
    file footers only; `system` is the system each run controlled. A study without runs/ (a
    committed one) is read from its runs.parquet. `filters` (agent=, sampling_time=,
    step_multiplier=, horizon=, config_hash=, run=; a value or a list) select runs by their
    path."""
    _check_filters(filters, RUN_FILTERS)
    study = Path(study_dir)
    if not (study / storage.RUNS_DIR).is_dir() and (study / SUMMARY_FILE).is_file():
        return _summary_rows(study, filters)
    rows = []
    for p in _files(study_dir):
        try:
            values = _path_record(p)
            if filters and not _matches(values, filters):
                continue
            rel = p.relative_to(study).as_posix()
            rows.append(F.RunRecord.from_meta(storage.read_meta(p), rel,
                                              values["config_hash"]).row())
        except storage.StorageError as e:
            _warn(p, e)
    return pd.DataFrame(rows, columns=list(RUN_COLUMNS)).astype(_TYPES)


def read_trajectories(study_dir: str | os.PathLike, columns=None,
                      **filters) -> pd.DataFrame:
    """The trajectory rows of every (selected) run of a study: the identity columns agent,
    sampling_time, step_multiplier, horizon, config, run (typed), then `columns` (default: the
    trajectory columns of the runs' system, `storage.trajectory_columns`). Each file is
    validated (`storage.read_run`); `filters` take the identity columns' names."""
    _check_filters(filters, FILTER_KEYS)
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
        ident.update(F.identity(meta))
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
    empty = pd.DataFrame({k: pd.Series(dtype=_ID_TYPES[k]) for k in storage.ID_COLUMNS}
                         | {c: pd.Series(dtype="float64") for c in requested})
    if not frames:
        return empty
    return pd.concat(frames, ignore_index=True).astype(_ID_TYPES)
