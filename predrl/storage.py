"""Results storage: one Parquet file per run, in a hive-partitioned tree.

Layout (values formatted with `predrl.config.format_value`)::

    <results_dir>/<study>/runs/agent=<a>/sampling_time=<δ>/step_multiplier=<s>/horizon=<N>/
        config=<config_hash>/run=<jj>.parquet

Each file holds the run's trajectory (float64 columns `COLUMNS`) and, under the file key-value
metadata key `predrl`, a JSON object with the run summary and the full resolved config
(`SCHEMA_VERSION` 1; keys listed in `META_KEYS`).

Writes are atomic: the table goes to a hidden temporary file in the target directory which is
then renamed over the final name, so a reader never sees a partial file. Hidden files (leading
'.') are ignored by pyarrow datasets; leftovers of a killed process are removed by
`clean_temp_files` when the experiment runs again.
"""

from __future__ import annotations

import json
import math
import os
import re
import secrets
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.dataset as pads
import pyarrow.parquet as pq

from predrl.config import config_hash, format_value
from predrl.engine.fingerprint import engine_fingerprint  # noqa: F401  (stored as `engine`)

SCHEMA_VERSION = 1
META_KEY = b"predrl"
COLUMNS = ("t", "x", "y", "alpha", "v", "omega", "F", "M", "stage_cost", "cost")
STATUSES = ("ok", "diverged", "failed")
META_KEYS = (
    "schema_version", "predrl_version", "agent", "sampling_time", "step_multiplier", "horizon",
    "run", "seed", "config_hash", "theta0", "total_cost", "parked", "t_park", "parked_at_end",
    "status", "error", "steps", "t_end", "wall_time_s", "solver", "critic", "config",
)
# written by predrl since the engine fingerprint; files without them still read
OPTIONAL_META_KEYS = ("engine",)
SOLVER_KEYS = ("iterations_mean", "iterations_max", "not_converged", "failed", "solves")
CRITIC_KEYS = ("updates", "failed")

# Types of the partition columns, for readers that want them typed (pyarrow infers int32 or
# string from the directory names only; a hash made of digits alone would come out as a number).
PARTITION_SCHEMA = pa.schema([
    ("agent", pa.string()),
    ("sampling_time", pa.float64()),
    ("step_multiplier", pa.float64()),
    ("horizon", pa.int64()),
    ("config", pa.string()),
])
TRAJECTORY_SCHEMA = pa.schema([(c, pa.float64()) for c in COLUMNS])

_RUN_FILE_RE = re.compile(r"^run=(\d+)\.parquet$")
_TMP_RE = re.compile(r"^\.run=\d+\.parquet\..+\.tmp$")
RUNS_DIR = "runs"


class StorageError(Exception):
    """A results file is missing, unreadable or does not follow the schema."""


# ----------------------------------------------------------------------------- paths

def study_dir(results_dir: str | os.PathLike, study: str) -> Path:
    return Path(results_dir) / study


def experiment_dir(results_dir: str | os.PathLike, cfg) -> Path:
    """Directory of one experiment (one resolved config): the partitions plus the config hash."""
    return (study_dir(results_dir, cfg.study) / RUNS_DIR
            / f"agent={cfg.agent.name}"
            / f"sampling_time={format_value(cfg.sampling_time)}"
            / f"step_multiplier={format_value(cfg.step_multiplier)}"
            / f"horizon={format_value(cfg.horizon)}"
            / f"config={config_hash(cfg)}")


def run_filename(run: int) -> str:
    """`run=07.parquet`: two digits at least, wider from run 100 on. The name does not depend on
    experiment.runs, so run j of a 5-run experiment is the same file as run j of a 30-run one."""
    return f"run={run:02d}.parquet"


def run_path(results_dir: str | os.PathLike, cfg, run: int) -> Path:
    return experiment_dir(results_dir, cfg) / run_filename(run)


def run_index(path: str | os.PathLike) -> int:
    m = _RUN_FILE_RE.match(Path(path).name)
    if not m:
        raise StorageError(f"{path}: not a run file name (run=<jj>.parquet)")
    return int(m.group(1))


def list_runs(study: str | os.PathLike) -> list[Path]:
    """Every run file of a study directory (`<results_dir>/<study>`), sorted by partition and
    run index. Temporary and other hidden files are not listed."""
    root = Path(study) / RUNS_DIR
    pattern = "agent=*/sampling_time=*/step_multiplier=*/horizon=*/config=*/run=*.parquet"
    files = [p for p in root.glob(pattern) if _RUN_FILE_RE.match(p.name) and p.is_file()]
    return sorted(files, key=lambda p: (str(p.parent), run_index(p)))


def open_dataset(study: str | os.PathLike) -> pads.Dataset:
    """All trajectories of a study as one pyarrow dataset with typed partition columns."""
    root = Path(study) / RUNS_DIR
    return pads.dataset(str(root), format="parquet", schema=pa.unify_schemas(
        [TRAJECTORY_SCHEMA, PARTITION_SCHEMA]),
        partitioning=pads.partitioning(PARTITION_SCHEMA, flavor="hive"))


def partition_values(path: str | os.PathLike) -> dict:
    """The partition keys, config hash and run index encoded in a run file's path, typed."""
    p = Path(path)
    kv = dict(part.split("=", 1) for part in p.parts[-6:-1] if "=" in part)
    try:
        return {"agent": kv["agent"], "sampling_time": float(kv["sampling_time"]),
                "step_multiplier": float(kv["step_multiplier"]), "horizon": int(kv["horizon"]),
                "config": kv["config"], "run": run_index(p)}
    except (KeyError, ValueError) as e:
        raise StorageError(f"{path}: not inside the results layout ({e})") from e


def read_trajectories(study: str | os.PathLike, columns=COLUMNS) -> pd.DataFrame:
    """Every trajectory of a study in one table, with columns agent, sampling_time,
    step_multiplier, horizon, config and run in front of the trajectory `columns`."""
    frames = []
    for p in list_runs(study):
        df = pq.read_table(p, columns=list(columns)).replace_schema_metadata(None).to_pandas()
        for i, (k, v) in enumerate(partition_values(p).items()):
            df.insert(i, k, v)
        frames.append(df)
    if not frames:
        empty = {k: pd.Series(dtype=t) for k, t in [
            ("agent", object), ("sampling_time", float), ("step_multiplier", float),
            ("horizon", "int64"), ("config", object), ("run", "int64")]}
        return pd.DataFrame({**empty, **{c: pd.Series(dtype=float) for c in columns}})
    return pd.concat(frames, ignore_index=True)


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
    """Raise StorageError unless `meta` follows schema version 1."""
    if not isinstance(meta, dict):
        raise StorageError("metadata is not a JSON object")
    if meta.get("schema_version") != SCHEMA_VERSION:
        raise StorageError(f"schema_version {meta.get('schema_version')!r} != {SCHEMA_VERSION}")
    missing = [k for k in META_KEYS if k not in meta]
    if missing:
        raise StorageError(f"metadata lacks {', '.join(missing)}")
    if meta["status"] not in STATUSES:
        raise StorageError(f"status {meta['status']!r} not in {STATUSES}")
    if not isinstance(meta["config"], dict):
        raise StorageError("metadata config is not an object")


# ----------------------------------------------------------------------------- write / read

def empty_trajectory() -> pd.DataFrame:
    return pd.DataFrame({c: np.empty(0, dtype=np.float64) for c in COLUMNS})


def _table(df: pd.DataFrame, meta: dict) -> pa.Table:
    missing = [c for c in COLUMNS if c not in df.columns]
    if missing:
        raise StorageError(f"trajectory lacks columns {', '.join(missing)}")
    arrays = [pa.array(np.ascontiguousarray(df[c].to_numpy(dtype=np.float64))) for c in COLUMNS]
    schema = TRAJECTORY_SCHEMA.with_metadata({META_KEY: dumps_meta(meta).encode()})
    return pa.Table.from_arrays(arrays, schema=schema)


def temp_name(path: Path) -> Path:
    return path.parent / f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"


def write_run(path: str | os.PathLike, df: pd.DataFrame, meta: dict) -> Path:
    """Write one run atomically: temporary file in the same directory, then os.replace."""
    path = Path(path)
    check_meta(meta)
    table = _table(df, meta)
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
    md = schema.metadata or {}
    if META_KEY not in md:
        raise StorageError(f"{path}: no '{META_KEY.decode()}' metadata")
    try:
        meta = json.loads(md[META_KEY])
    except ValueError as e:
        raise StorageError(f"{path}: metadata is not JSON ({e})") from e
    try:
        check_meta(meta)
    except StorageError as e:
        raise StorageError(f"{path}: {e}") from e
    return meta


def read_run(path: str | os.PathLike) -> tuple[pd.DataFrame, dict]:
    """Read and validate one run file: returns (trajectory, metadata). Raises StorageError when
    the file is unreadable (truncated, corrupt), lacks the metadata, or has other columns."""
    try:
        table = pq.read_table(path)
    except Exception as e:
        raise StorageError(f"{path}: unreadable Parquet file ({type(e).__name__}: {e})") from e
    meta = _meta_from_schema(path, table.schema)
    names = tuple(table.schema.names)
    if names != COLUMNS:
        raise StorageError(f"{path}: columns {names} != {COLUMNS}")
    bad = [f.name for f in table.schema if f.type != pa.float64()]
    if bad:
        raise StorageError(f"{path}: columns not float64: {', '.join(bad)}")
    if meta["status"] == "failed" and table.num_rows:
        raise StorageError(f"{path}: a failed run must have an empty trajectory")
    df = table.replace_schema_metadata(None).to_pandas()
    return df, meta


def reusable(path: Path, *, config_hash: str, run: int, version: str,
             engine: str | None = None) -> tuple[dict | None, str]:
    """Whether an existing file can stand for run `run` of the experiment with `config_hash`
    (and, if given, computed by the engine with fingerprint `engine`): (metadata, "") if so,
    else (None, reason). Failed runs are not reused (they are retried)."""
    if not path.exists():
        return None, "missing"
    try:
        _, meta = read_run(path)
    except StorageError as e:
        return None, f"corrupt: {e}"
    checks = [("config_hash", config_hash), ("run", run), ("predrl_version", version)]
    if engine is not None:
        checks.append(("engine", engine))
    for key, want in checks:
        if meta.get(key) != want:
            return None, f"stale: {key} {meta.get(key)!r} != {want!r}"
    try:
        part = partition_values(path)
    except StorageError:
        part = None
    if part is not None:
        for key in ("agent", "sampling_time", "step_multiplier", "horizon"):
            if meta.get(key) != part[key]:
                return None, f"stale: {key} {meta.get(key)!r} != {part[key]!r} of the path"
    if meta["status"] == "failed":
        return None, "failed before: retrying"
    return meta, ""


def clean_temp_files(directory: str | os.PathLike) -> list[Path]:
    """Remove leftover temporary run files (from a killed writer) in one experiment directory."""
    d = Path(directory)
    if not d.is_dir():
        return []
    removed = []
    for p in d.iterdir():
        if _TMP_RE.match(p.name):
            p.unlink(missing_ok=True)
            removed.append(p)
    return removed


def summaries(paths: Iterable[str | os.PathLike]) -> pd.DataFrame:
    """One row per run file with the scalar metadata fields (solver/critic flattened)."""
    rows = []
    for p in paths:
        meta = read_meta(p)
        row = {k: meta[k] for k in META_KEYS if k not in ("config", "solver", "critic")}
        for group in ("solver", "critic"):
            for k, v in (meta.get(group) or {}).items():
                row[f"{group}.{k}"] = v
        row["path"] = str(p)
        rows.append(row)
    return pd.DataFrame(rows)
