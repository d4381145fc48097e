"""Results storage: one Parquet file per run, in a tree of one folder per experiment.

The file contract (layout, columns, metadata keys and types, schema version, the checks) is
`predrl.store.runformat`; this module writes and reads run files by it::

    <results_dir>/<study>/runs/agent-<a>/sampling_time-<δ>/step_multiplier-<s>/horizon-<N>/
        config-<config_hash>/run=<jj>.parquet

The folder names are not hive partitions (no '='), so `pd.read_parquet(<study>/runs)` and
`pyarrow.dataset` read the typed columns of the files and nothing else.

Files of the earlier layout (hive folders `agent=<a>/sampling_time=<δ>/...`, no identity
columns) are still read; running their experiment again converts them (`migrate_legacy`).

Writes are atomic: the table goes to a hidden temporary file in the target directory which is
then renamed over the final name, so a reader never sees a partial file. Hidden files (leading
'.') are ignored by pyarrow datasets; leftovers of a killed process are removed by
`clean_temp_files` when the experiment runs again.
"""

from __future__ import annotations

import json
import math
import os
import secrets
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from predrl.engine.fingerprint import engine_fingerprint  # noqa: F401  (stored as `engine`)
from predrl.experiment.config import config_hash
from predrl.store import runformat as F
from predrl.store.runformat import (  # noqa: F401  (the contract, re-exported for the writer's users)
    CRITIC_KEYS,
    ID_COLUMNS,
    META_KEY,
    META_KEYS,
    OPTIONAL_META_KEYS,
    RUNS_DIR,
    SCHEMA_VERSION,
    SOLVER_KEYS,
    STATUSES,
    expected_rows,
    run_filename,
)

COLUMNS = F.TRAJECTORY_COLUMNS
FILE_COLUMNS = F.file_columns()
# the Arrow schemas of the contract's columns
ID_SCHEMA = pa.schema([(c, pa.type_for_alias(F.ID_FIELDS[c][0])) for c in ID_COLUMNS])
TRAJECTORY_SCHEMA = pa.schema([(c, pa.type_for_alias(F.TRAJECTORY_TYPE)) for c in COLUMNS])
FILE_SCHEMA = pa.unify_schemas([ID_SCHEMA, TRAJECTORY_SCHEMA])


class StorageError(Exception):
    """A results file is missing, unreadable or does not follow the schema."""


# ----------------------------------------------------------------------------- paths

def study_dir(results_dir: str | os.PathLike, study: str) -> Path:
    return Path(results_dir) / study


def _experiment_parts(cfg, sep: str, cfg_hash: str | None = None) -> list[str]:
    return F.experiment_parts({"agent": cfg.agent.name, "sampling_time": cfg.sampling_time,
                               "step_multiplier": cfg.step_multiplier, "horizon": cfg.horizon,
                               "config": cfg_hash or config_hash(cfg)}, sep)


def experiment_dir(results_dir: str | os.PathLike, cfg, cfg_hash: str | None = None) -> Path:
    """Directory of one experiment (one resolved config): the partition values plus the config
    hash (`cfg_hash` when the caller has it), as `key-value` folder names."""
    return study_dir(results_dir, cfg.study).joinpath(
        RUNS_DIR, *_experiment_parts(cfg, "-", cfg_hash))


def legacy_experiment_dir(results_dir: str | os.PathLike, cfg) -> Path:
    """The same experiment's folder in the earlier, hive-style layout (`key=value`)."""
    return study_dir(results_dir, cfg.study).joinpath(RUNS_DIR, *_experiment_parts(cfg, "="))


def run_path(results_dir: str | os.PathLike, cfg, run: int) -> Path:
    return experiment_dir(results_dir, cfg) / run_filename(run)


def run_index(path: str | os.PathLike) -> int:
    j = F.run_index(str(path))
    if j is None:
        raise StorageError(f"{path}: not a run file name (run=<jj>.parquet)")
    return j


def list_runs(study: str | os.PathLike) -> list[Path]:
    """Every run file of a study directory (`<results_dir>/<study>`), sorted by partition and
    run index. Temporary and other hidden files are not listed."""
    root = Path(study) / RUNS_DIR
    files = []
    for sep in F.SEPARATORS:
        pattern = "/".join(f"{k}{sep}*" for k in F.PATH_KEYS) + "/run=*.parquet"
        files += [p for p in root.glob(pattern) if F.run_index(p.name) is not None
                  and p.is_file()]
    return sorted(files, key=lambda p: (str(p.parent), run_index(p)))


def partition_values(path: str | os.PathLike) -> dict:
    """The partition keys, config hash and run index encoded in a run file's path, typed."""
    try:
        return F.path_values(path)
    except F.FormatError as e:
        raise StorageError(str(e)) from None


# ----------------------------------------------------------------------------- metadata

def plain_json(value):
    """`value` with numpy scalars/arrays turned into Python objects and non-finite floats into
    None, so that it serializes as strict JSON."""
    if isinstance(value, dict):
        return {str(k): plain_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain_json(v) for v in value]
    if isinstance(value, np.ndarray):
        return [plain_json(v) for v in value.tolist()]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else None
    if value is None or isinstance(value, str):
        return value
    raise TypeError(f"not JSON-serializable: {type(value).__name__}")


def dumps_meta(meta: dict) -> str:
    return json.dumps(plain_json(meta), allow_nan=False, separators=(",", ":"))


def check_meta(meta: dict) -> None:
    """Raise StorageError unless `meta` follows the contract
    (`predrl.store.runformat.check_meta`)."""
    try:
        F.check_meta(meta)
    except F.FormatError as e:
        raise StorageError(str(e)) from None


# ----------------------------------------------------------------------------- write / read

def trajectory_columns(meta: dict | None = None) -> tuple[str, ...]:
    """The trajectory columns of a run of `meta`'s system (ENDI's without `meta`)."""
    _, states, actions = F.system_of(meta or {})
    return F.trajectory_columns(states, actions)


def empty_trajectory(meta: dict | None = None) -> pd.DataFrame:
    return pd.DataFrame({c: np.empty(0, dtype=np.float64) for c in trajectory_columns(meta)})


def run_table(df: pd.DataFrame, meta: dict) -> pa.Table:
    """The Arrow table of one run file: identity columns from `meta`, the trajectory columns of
    `df` (those of `meta`'s system), `meta` as JSON under META_KEY (not checked: `write_run`
    checks it first)."""
    cols = trajectory_columns(meta)
    missing = [c for c in cols if c not in df.columns]
    if missing:
        raise StorageError(f"trajectory lacks columns {', '.join(missing)}")
    n = len(df)
    ident = F.identity(meta)
    arrays = [pa.array([ident[f.name]] * n, type=f.type) for f in ID_SCHEMA]
    arrays += [pa.array(np.ascontiguousarray(df[c].to_numpy(dtype=np.float64))) for c in cols]
    traj = pa.schema([(c, pa.type_for_alias(F.TRAJECTORY_TYPE)) for c in cols])
    schema = pa.unify_schemas([ID_SCHEMA, traj]).with_metadata(
        {META_KEY: dumps_meta(meta).encode()})
    return pa.Table.from_arrays(arrays, schema=schema)


def temp_name(path: Path) -> Path:
    return path.parent / f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"


def write_run(path: str | os.PathLike, df: pd.DataFrame, meta: dict) -> Path:
    """Write one run atomically: temporary file in the same directory, then os.replace."""
    path = Path(path)
    check_meta(meta)
    table = run_table(df, meta)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_name(path)
    try:
        pq.write_table(table, tmp)
        os.replace(tmp, path)
    except BaseException:
        # also on KeyboardInterrupt / SIGTERM raised while writing: leave no partial file
        tmp.unlink(missing_ok=True)
        raise
    return path


def read_meta(path: str | os.PathLike) -> dict:
    """The `predrl` metadata of a run file (reads the footer only)."""
    try:
        schema = pq.read_schema(path)
    except Exception as e:  # any reader error means the file is unusable
        raise StorageError(f"{path}: unreadable Parquet file ({type(e).__name__}: {e})") from e
    return _meta_from_schema(path, schema)


def _meta_from_schema(path, schema: pa.Schema) -> dict:
    try:
        return F.decode_meta(schema.metadata)
    except F.FormatError as e:
        raise StorageError(f"{path}: {e}") from None


def read_run(path: str | os.PathLike) -> tuple[pd.DataFrame, dict]:
    """Read and validate one run file: returns (trajectory columns of its system, metadata). Raises
    StorageError when the file is unreadable (truncated, corrupt), lacks the metadata, has other
    columns or types, or identity columns that disagree with the metadata. Files of the earlier
    layout (trajectory columns only) are read too."""
    try:
        table = pq.read_table(path)
    except Exception as e:
        raise StorageError(f"{path}: unreadable Parquet file ({type(e).__name__}: {e})") from e
    meta = _meta_from_schema(path, table.schema)
    _, states, actions = F.system_of(meta)
    try:
        current = F.check_columns(((f.name, f.type) for f in table.schema), states, actions)
    except F.FormatError as e:
        raise StorageError(f"{path}: {e}") from None
    if meta["status"] == "failed" and table.num_rows:
        raise StorageError(f"{path}: a failed run must have an empty trajectory")
    if current and table.num_rows:
        for k, v in F.identity(meta).items():
            col = table.column(k)
            if col.null_count or len(set(col.to_pylist())) != 1 or col[0].as_py() != v:
                raise StorageError(f"{path}: column {k} disagrees with the metadata ({v!r})")
    df = table.select(list(F.trajectory_columns(states, actions))).replace_schema_metadata(
        None).to_pandas()
    return df, meta


def reusable(path: Path, *, config_hash: str, run: int, version: str,
             engine: str | None = None, where: Path | None = None) -> tuple[dict | None, str]:
    """Whether an existing file can stand for run `run` of the experiment with `config_hash`
    (and, if given, computed by the engine with fingerprint `engine`): (metadata, "") if so,
    else (None, reason). Failed runs are not reused (they are retried). `where` is the path
    whose folder names give the partition values to check (default: `path` itself; a temporary
    copy is checked against the name it will be renamed to)."""
    if not path.exists():
        return None, "missing"
    try:
        df, meta = read_run(path)
    except StorageError as e:
        return None, f"corrupt: {e}"
    checks = [("config_hash", config_hash), ("run", run), ("predrl_version", version)]
    if engine is not None:
        checks.append(("engine", engine))
    for key, want in checks:
        if meta.get(key) != want:
            return None, f"stale: {key} {meta.get(key)!r} != {want!r}"
    try:
        part = partition_values(where or path)
    except StorageError:
        part = None
    if part is not None:
        for key in ("agent", "sampling_time", "step_multiplier", "horizon"):
            if meta.get(key) != part[key]:
                return None, f"stale: {key} {meta.get(key)!r} != {part[key]!r} of the path"
    if meta["status"] == "failed":
        return None, "failed before: retrying"
    disagreement = trajectory_disagreement(df, meta)
    if disagreement:
        return None, f"stale: the trajectory disagrees with the summary ({disagreement})"
    return meta, ""


def trajectory_disagreement(df: pd.DataFrame, meta: dict) -> str:
    """'' if an ok / diverged run's summary agrees with its own trajectory, else what disagrees
    (`predrl.store.runformat.trajectory_disagreement`)."""
    last_t = float(df["t"].iloc[-1]) if len(df) else math.nan
    last_cost = float(df["cost"].iloc[-1]) if len(df) else math.nan
    return F.trajectory_disagreement(len(df), last_t, last_cost, meta)


def shared_candidates(results_dir: str | os.PathLike, cfg, run: int) -> list[Path]:
    """Run `run` of cfg's experiment in every other study directly under results_dir (same
    path below `runs/`: agent, δ, s, N and config hash), existing files only, sorted."""
    root = Path(results_dir)
    own = experiment_dir(root, cfg)
    rel = own.relative_to(study_dir(root, cfg.study)) / run_filename(run)
    if not root.is_dir():
        return []
    return [p for p in sorted(d / rel for d in root.iterdir()
                              if d.name != cfg.study and not d.name.startswith("."))
            if p.is_file()]


def link_or_copy(src: Path, tmp: Path) -> str:
    """Put `src` at `tmp` as a hard link ("linked") or, where the file system refuses one
    (another device, no hard links), as a byte copy ("copied")."""
    import shutil

    try:
        os.link(src, tmp)
        return "linked"
    except OSError:
        shutil.copyfile(src, tmp)
        return "copied"


def clean_temp_files(directory: str | os.PathLike) -> list[Path]:
    """Remove leftover temporary run files (from a killed writer) in one experiment directory."""
    d = Path(directory)
    if not d.is_dir():
        return []
    removed = []
    for p in d.iterdir():
        if F.TEMP_FILE_RE.match(p.name):
            p.unlink(missing_ok=True)
            removed.append(p)
    return removed


def migrate_legacy(results_dir: str | os.PathLike, cfg) -> int:
    """Move the run files of cfg's experiment from the earlier (hive) layout into its folder,
    adding the identity columns; a file that does not read is moved as it is (the runner then
    recomputes it). Returns the number of files moved. Call with the experiment's lock held."""
    old = legacy_experiment_dir(results_dir, cfg)
    if not old.is_dir():
        return 0
    new = experiment_dir(results_dir, cfg)
    new.mkdir(parents=True, exist_ok=True)
    moved = 0
    for p in sorted(old.iterdir()):
        if F.run_index(p.name) is None or not p.is_file():
            if F.TEMP_FILE_RE.match(p.name):
                p.unlink(missing_ok=True)
            continue
        target = new / p.name
        if not target.exists():
            try:
                df, meta = read_run(p)
            except StorageError:
                os.replace(p, target)
            else:
                write_run(target, df, meta)
            moved += 1
        p.unlink(missing_ok=True)
    root = study_dir(results_dir, cfg.study) / RUNS_DIR
    d = old
    while d != root and d.is_dir() and not any(d.iterdir()):
        d.rmdir()
        d = d.parent
    return moved
