"""Results storage: one Parquet file per run, in a tree of one folder per experiment.

Layout (values formatted with `predrl.config.format_value`)::

    <results_dir>/<study>/runs/agent-<a>/sampling_time-<δ>/step_multiplier-<s>/horizon-<N>/
        config-<config_hash>/run=<jj>.parquet

Each file holds the run's identity as typed columns (`ID_COLUMNS`: agent, sampling_time,
step_multiplier, horizon, config, run; the same value on every row) and its trajectory (float64
columns `COLUMNS`), and, under the file key-value metadata key `predrl`, a JSON object with the
run summary and the full resolved config (`SCHEMA_VERSION` 1; keys listed in `META_KEYS`).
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
import re
import secrets
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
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
# written by later versions: the engine fingerprint, ∫ρ dt and the two cost sums
OPTIONAL_META_KEYS = ("engine", "cost_integral", "cost_control", "cost_integrator")
SOLVER_KEYS = ("iterations_mean", "iterations_max", "not_converged", "failed", "solves")
CRITIC_KEYS = ("updates", "failed")

# The identity of a run, stored as columns of its file (constant: they compress to nothing).
ID_SCHEMA = pa.schema([
    ("agent", pa.string()),
    ("sampling_time", pa.float64()),
    ("step_multiplier", pa.float64()),
    ("horizon", pa.int64()),
    ("config", pa.string()),
    ("run", pa.int64()),
])
ID_COLUMNS = tuple(ID_SCHEMA.names)
TRAJECTORY_SCHEMA = pa.schema([(c, pa.float64()) for c in COLUMNS])
FILE_SCHEMA = pa.unify_schemas([ID_SCHEMA, TRAJECTORY_SCHEMA])
FILE_COLUMNS = ID_COLUMNS + COLUMNS

_RUN_FILE_RE = re.compile(r"^run=(\d+)\.parquet$")
_TMP_RE = re.compile(r"^\.run=\d+\.parquet\..+\.tmp$")
RUNS_DIR = "runs"


class StorageError(Exception):
    """A results file is missing, unreadable or does not follow the schema."""


# ----------------------------------------------------------------------------- paths

def study_dir(results_dir: str | os.PathLike, study: str) -> Path:
    return Path(results_dir) / study


def _experiment_parts(cfg, sep: str) -> list[str]:
    return [f"agent{sep}{cfg.agent.name}",
            f"sampling_time{sep}{format_value(cfg.sampling_time)}",
            f"step_multiplier{sep}{format_value(cfg.step_multiplier)}",
            f"horizon{sep}{format_value(cfg.horizon)}",
            f"config{sep}{config_hash(cfg)}"]


def experiment_dir(results_dir: str | os.PathLike, cfg) -> Path:
    """Directory of one experiment (one resolved config): the partition values plus the config
    hash, as `key-value` folder names."""
    return study_dir(results_dir, cfg.study).joinpath(RUNS_DIR, *_experiment_parts(cfg, "-"))


def legacy_experiment_dir(results_dir: str | os.PathLike, cfg) -> Path:
    """The same experiment's folder in the earlier, hive-style layout (`key=value`)."""
    return study_dir(results_dir, cfg.study).joinpath(RUNS_DIR, *_experiment_parts(cfg, "="))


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
    files = []
    for sep in "-=":
        pattern = "/".join(f"{k}{sep}*" for k in _PATH_KEYS) + "/run=*.parquet"
        files += [p for p in root.glob(pattern) if _RUN_FILE_RE.match(p.name) and p.is_file()]
    return sorted(files, key=lambda p: (str(p.parent), run_index(p)))


_PATH_KEYS = ("agent", "sampling_time", "step_multiplier", "horizon", "config")


def _split_part(part: str) -> tuple[str, str] | None:
    for sep in "-=":
        k, s, v = part.partition(sep)
        if s and k in _PATH_KEYS:
            return k, v
    return None


def partition_values(path: str | os.PathLike) -> dict:
    """The partition keys, config hash and run index encoded in a run file's path, typed."""
    p = Path(path)
    kv = dict(filter(None, (_split_part(part) for part in p.parts[-6:-1])))
    try:
        return {"agent": kv["agent"], "sampling_time": float(kv["sampling_time"]),
                "step_multiplier": float(kv["step_multiplier"]), "horizon": int(kv["horizon"]),
                "config": kv["config"], "run": run_index(p)}
    except (KeyError, ValueError) as e:
        raise StorageError(f"{path}: not inside the results layout ({e})") from e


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
    n = len(df)
    ident = {"agent": meta["agent"], "sampling_time": meta["sampling_time"],
             "step_multiplier": meta["step_multiplier"], "horizon": meta["horizon"],
             "config": meta["config_hash"], "run": meta["run"]}
    arrays = [pa.array([ident[f.name]] * n, type=f.type) for f in ID_SCHEMA]
    arrays += [pa.array(np.ascontiguousarray(df[c].to_numpy(dtype=np.float64))) for c in COLUMNS]
    schema = FILE_SCHEMA.with_metadata({META_KEY: dumps_meta(meta).encode()})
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
    """Read and validate one run file: returns (trajectory columns `COLUMNS`, metadata). Raises
    StorageError when the file is unreadable (truncated, corrupt), lacks the metadata, has other
    columns or types, or identity columns that disagree with the metadata. Files of the earlier
    layout (trajectory columns only) are read too."""
    try:
        table = pq.read_table(path)
    except Exception as e:
        raise StorageError(f"{path}: unreadable Parquet file ({type(e).__name__}: {e})") from e
    meta = _meta_from_schema(path, table.schema)
    names = tuple(table.schema.names)
    if names == FILE_COLUMNS:
        want = FILE_SCHEMA
    elif names == COLUMNS:  # earlier layout
        want = TRAJECTORY_SCHEMA
    else:
        raise StorageError(f"{path}: columns {names} != {FILE_COLUMNS}")
    bad = [f.name for f, w in zip(table.schema, want, strict=True) if f.type != w.type]
    if bad:
        raise StorageError(f"{path}: columns of the wrong type: {', '.join(bad)}")
    if meta["status"] == "failed" and table.num_rows:
        raise StorageError(f"{path}: a failed run must have an empty trajectory")
    if want is FILE_SCHEMA and table.num_rows:
        ident = {"agent": meta["agent"], "sampling_time": meta["sampling_time"],
                 "step_multiplier": meta["step_multiplier"], "horizon": meta["horizon"],
                 "config": meta["config_hash"], "run": meta["run"]}
        for k, v in ident.items():
            col = table.column(k)
            if col.null_count or len(set(col.to_pylist())) != 1 or col[0].as_py() != v:
                raise StorageError(f"{path}: column {k} disagrees with the metadata ({v!r})")
    df = table.select(list(COLUMNS)).replace_schema_metadata(None).to_pandas()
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


def expected_rows(steps: int, log_every: int) -> int:
    """Rows the closed loop logs over `steps` control steps: every log_every-th step from
    step 0, and the last step always."""
    if steps < 1:
        return 0
    return (steps - 1) // log_every + 1 + (1 if (steps - 1) % log_every else 0)


def trajectory_disagreement(df: pd.DataFrame, meta: dict) -> str:
    """'' if an ok / diverged run's summary agrees with its own trajectory (row count from
    steps and the log interval, last `cost` row equal to total_cost, last `t` at step
    steps - 1), else what disagrees."""
    steps, total = meta.get("steps"), meta.get("total_cost")
    cfg = meta.get("config") or {}
    try:
        dt = float(cfg["sampling_time"])
        interval = float(cfg["log"]["interval"])
        steps = int(steps)
    except (KeyError, TypeError, ValueError):
        return "steps, sampling_time or log.interval missing"
    log_every = max(1, int(round(interval / dt))) if interval > 0 else 1
    want = expected_rows(steps, log_every)
    if len(df) != want:
        return f"{len(df)} rows, {want} expected for {steps} steps logged every {log_every}"
    last = float(df["cost"].iloc[-1])
    t_last = float(df["t"].iloc[-1])
    if (cfg.get("plant") or {}).get("clock", "exact") != "exact":
        # rcognita's clock: samples at the integrator's times; the run goes on (and, with
        # plant.cost=integrator, its cost grows) after the last sample up to t_end
        t_end = meta.get("t_end")
        if total is None or t_end is None:
            return "total_cost or t_end null"
        if not last <= float(total) * (1 + 1e-12) + 1e-300:
            return f"last cost row {last!r} > total_cost {total!r}"
        if not t_last <= float(t_end) + 1e-12:
            return f"last t {t_last!r} > t_end {t_end!r}"
        return ""
    if total is None:
        if math.isfinite(last):
            return f"total_cost null, last cost row {last!r}"
    elif last != float(total):
        return f"total_cost {total!r} != last cost row {last!r}"
    if not math.isclose(t_last, (steps - 1) * dt, rel_tol=1e-9, abs_tol=1e-12):
        return f"last t {t_last!r} != (steps - 1) * sampling_time"
    return ""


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
        if _TMP_RE.match(p.name):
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
        if not _RUN_FILE_RE.match(p.name) or not p.is_file():
            if _TMP_RE.match(p.name):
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
