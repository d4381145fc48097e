"""Read a study's run summaries from the `predrl` key-value metadata of its Parquet files, or,
when the raw runs/ folder is absent, from the study's `runs.parquet` (one row per run, written by
the analysis; the resolved configs ride along in its `predrl_configs` metadata key).

The layout, columns, metadata keys and their checks are predrl's run-file contract,
`predrl.store.runformat` (standard library only: the analysis does not load the engine)::

    <study>/runs/agent-<a>/sampling_time-<δ>/step_multiplier-<s>/horizon-<N>/config-<hash>/run=<jj>.parquet

(or the earlier `agent=<a>/sampling_time=<δ>/...`, read the same way).

Only the file footers are read (no trajectory), one tidy row per run. A file that cannot be read,
has no or malformed `predrl` metadata, an unknown schema version, or whose metadata disagrees with
its path is a `BadFile`: it is named (one line each) and counted, never dropped without a trace.
Hidden files (name starting with '.', e.g. a writer's temporary file) are not run files.

Which source is used (`Study.source`): the raw runs when runs/ holds run files, except when they
are a strict subset of the rows of runs.parquet and agree with them (e.g. only the runs of the
trajectory figures were recomputed): then the tables come from runs.parquet. `Study.note` says
which, in one line. A runs.parquet written before a column was renamed (`theta0`, now
`start_angle`: `predrl.store.runformat.LEGACY_NAMES`) reads under the current name.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq

from predrl.store import runformat
from predrl.store.runformat import (  # noqa: F401  (re-exported: the analysis names them)
    LEGACY_NAMES,
    RUNS_DIR,
    SCHEMA_VERSION,
    STATUSES,
    TRAJECTORY_COLUMNS,
)
from predrl.studies.baseline import AGENTS, HP_KEYS

# the system of the run files written before systems were plugins (their metadata names none)
LEGACY_SYSTEM = runformat.DEFAULT_SYSTEM
CONFIGS_KEY = b"predrl_configs"  # runs.parquet: {config hash: resolved config}
SUMMARY_FILE = "runs.parquet"

# Tidy columns of one run, in order: the fields of the run record (`runformat.RunRecord`);
# the columns added later (the system, the reproduction profile, the config's variant name, the
# two cost sums and ∫ρ dt): a runs.parquet written before them reads with these defaults.
RUN_COLUMNS = runformat.RUN_COLUMNS
EXTRA_COLUMNS = runformat.LATER_DEFAULTS

# The type each column of a runs.parquet must have (checked on read: one line naming the file,
# the column, its type and this). "number": any integer or floating type; "null" allowed means
# a column whose every value is missing (pyarrow then stores the null type).
_STRING, _NUMBER, _INTEGER, _BOOL = "string", "number", "integer", "bool"
_BY_KIND = {
    _STRING: ("agent", "config_hash", "status", "file", "system", "profile", "variant", "error",
              "predrl_version"),
    _INTEGER: ("horizon", "run", "schema_version"),
    _BOOL: ("parked", "parked_at_end"),
    _NUMBER: ("sampling_time", "step_multiplier", "seed", "start_angle", "total_cost", "t_park",
              "steps", "t_end", "wall_time_s", "solver_iterations_mean", "solver_iterations_max",
              "solver_not_converged", "solver_failed", "solver_solves", "critic_updates",
              "critic_failed", "cost_integral", "cost_control", "cost_integrator"),
}
COLUMN_TYPES = {c: kind for kind, cols in _BY_KIND.items() for c in cols}
_NULL_ALLOWED = {"seed", "error", "predrl_version"}


class AnalysisError(Exception):
    """Input the analysis cannot work with; the message is one line naming the path."""


@dataclass
class BadFile:
    path: Path
    reason: str

    def line(self) -> str:
        return f"unreadable run file {self.path}: {self.reason}"


@dataclass
class Study:
    """The runs of one study folder: tidy run table, the config of each config hash, bad files."""

    path: Path
    runs: pd.DataFrame
    configs: dict[str, dict] = field(default_factory=dict)
    bad_files: list[BadFile] = field(default_factory=list)
    source: str = "runs"  # "runs" (the raw run files) or "runs.parquet"
    note: str = ""  # one line on the source when it is not simply runs/
    # {own config hash: the hash its runs are compared under} (analysis.agentsettings)
    pooled: dict[str, str] = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.path.name


def read_metadata(path: Path) -> dict:
    """The decoded, checked `predrl` metadata of one run file
    (`predrl.store.runformat.decode_meta`);
    raises AnalysisError (one line) if bad."""
    try:
        footer = pq.read_schema(path).metadata
    except Exception as exc:  # any pyarrow/OS error: the file is not readable Parquet
        raise AnalysisError(f"not a readable Parquet file ({type(exc).__name__}: "
                            f"{str(exc).splitlines()[0] if str(exc) else ''})") from None
    try:
        return runformat.decode_meta(footer)
    except runformat.FormatError as exc:
        raise AnalysisError(str(exc)) from None


def _check_path(d: dict, path: Path, parts: dict[str, str]) -> None:
    """The partition values in the path must be those in the metadata."""
    j = runformat.run_index(path.name)
    if j != int(d["run"]):
        raise AnalysisError(f"file name says run {j}, metadata says {d['run']}")
    if "agent" in parts and parts["agent"] != d["agent"]:
        raise AnalysisError(f"path says agent={parts['agent']}, metadata says {d['agent']!r}")
    for k in HP_KEYS:
        if k in parts:
            try:
                pv = float(parts[k])
            except ValueError:
                raise AnalysisError(f"path value {k}={parts[k]!r} is not a number") from None
            if not math.isclose(pv, float(d[k]), rel_tol=1e-9, abs_tol=0.0):
                raise AnalysisError(f"path says {k}={parts[k]}, metadata says {d[k]!r}")
    cfg_hash = d.get("config_hash")
    if "config" in parts and cfg_hash is not None and parts["config"] != cfg_hash:
        raise AnalysisError(f"path says config={parts['config']}, metadata says {cfg_hash!r}")


def _row(d: dict, rel: str, parts: dict[str, str]) -> dict:
    return runformat.RunRecord.from_meta(d, rel, parts.get("config", "")).row()


def run_files(study_dir: Path) -> list[Path]:
    """Every run file candidate under <study>/runs/ (sorted; hidden files excluded)."""
    runs_dir = study_dir / RUNS_DIR
    return sorted(p for p in runs_dir.rglob("*.parquet")
                  if not p.name.startswith(".") and p.is_file())


def load_study(study_dir: str | Path) -> Study:
    """Load every run summary of a study folder: from runs/ (the raw run files) or, when it is
    absent or holds no run file, from runs.parquet (see the module docstring for the choice).
    Configs that differ only in an agent's own settings are pooled
    (analysis.agentsettings).

    Raises AnalysisError if the folder is missing or holds neither. Individual bad run files
    are returned in `Study.bad_files` (the caller names them).
    """
    from analysis.agentsettings import pool

    return pool(_load(Path(study_dir)))


def _load(study_dir: Path) -> Study:
    """`load_study` before pooling."""
    if study_dir.is_file():
        raise AnalysisError(f"{study_dir} is a file, not a study folder (give the folder that "
                            f"holds runs/ or {SUMMARY_FILE})")
    if not study_dir.is_dir():
        raise AnalysisError(f"study folder {study_dir} does not exist")
    runs_dir = study_dir / RUNS_DIR
    table = study_dir / SUMMARY_FILE
    files = run_files(study_dir) if runs_dir.is_dir() else []
    if not files:
        if table.is_file():
            runs, configs = read_summary_table(table)
            why = "no runs/ folder" if not runs_dir.is_dir() else "no run file under runs/"
            return Study(path=study_dir, runs=runs, configs=configs, source=SUMMARY_FILE,
                         note=f"{study_dir}: {why}, analysing {SUMMARY_FILE} "
                              f"({len(runs)} runs, one row each)")
        if not runs_dir.is_dir():
            raise AnalysisError(f"study folder {study_dir} has no runs/ folder and no "
                                f"{SUMMARY_FILE} (nothing to analyse)")
        raise AnalysisError(f"no run files (*.parquet) under {runs_dir}")
    study = _load_run_files(study_dir, files)
    if table.is_file() and not study.bad_files:
        runs, configs = read_summary_table(table)
        if _strict_agreeing_subset(study.runs, runs):
            return Study(path=study_dir, runs=runs, configs={**configs, **study.configs},
                         source=SUMMARY_FILE,
                         note=f"{study_dir}: runs/ holds {len(study.runs)} of the {len(runs)} "
                              f"runs of {SUMMARY_FILE}, with the same results: tables from "
                              f"{SUMMARY_FILE}, trajectories from runs/")
    return study


def _load_run_files(study_dir: Path, files: list[Path]) -> Study:
    rows, bad, configs = [], [], {}
    for path in files:
        rel = path.relative_to(study_dir).as_posix()
        if runformat.run_index(path.name) is None:
            bad.append(BadFile(path, "file name is not run=<jj>.parquet"))
            continue
        parts = runformat.path_parts(path.relative_to(study_dir / RUNS_DIR))
        try:
            d = read_metadata(path)
            _check_path(d, path, parts)
            row = _row(d, rel, parts)
        except AnalysisError as exc:
            bad.append(BadFile(path, str(exc)))
            continue
        except (TypeError, ValueError) as exc:
            bad.append(BadFile(path, f"malformed metadata value ({exc})"))
            continue
        rows.append(row)
        cfg = d.get("config")
        if isinstance(cfg, dict) and row["config_hash"] not in configs:
            configs[row["config_hash"]] = cfg
    runs = _typed(pd.DataFrame(rows, columns=[*RUN_COLUMNS, *EXTRA_COLUMNS]))
    return Study(path=study_dir, runs=runs, configs=configs, bad_files=bad)


def _typed(runs: pd.DataFrame) -> pd.DataFrame:
    if len(runs):
        runs = runs.astype({"sampling_time": "float64", "step_multiplier": "float64",
                            "horizon": "int64", "run": "int64", "parked": "bool",
                            "parked_at_end": "bool"})
        runs = sort_runs(runs)
    return runs


# columns that a recomputed run must reproduce (not wall time, file or version)
_KEY_COLUMNS = ("agent", *HP_KEYS, "config_hash", "run")
_RESULT_COLUMNS = ("status", "total_cost", "parked", "t_park", "parked_at_end", "steps",
                   "t_end", "start_angle")


def _strict_agreeing_subset(raw: pd.DataFrame, table: pd.DataFrame) -> bool:
    """True when every raw run is a row of `table` with the same results, and `table` has more."""
    if len(raw) >= len(table):
        return False
    m = raw.merge(table, on=list(_KEY_COLUMNS), how="left", suffixes=("", "_t"),
                  indicator=True)
    if len(m) != len(raw) or (m["_merge"] != "both").any():
        return False
    for c in _RESULT_COLUMNS:
        a, b = m[c], m[f"{c}_t"]
        same = (a == b) | (a.isna() & b.isna())
        if not bool(same.all()):
            return False
    return True


def read_summary_table(path: str | Path) -> tuple[pd.DataFrame, dict[str, dict]]:
    """The run table of a runs.parquet (as `load_study` builds it from the run files) and the
    resolved configs stored with it ({} when the file has none)."""
    path = Path(path)
    try:
        table = pq.read_table(path)
    except Exception as exc:  # any pyarrow/OS error
        raise AnalysisError(f"{path} is not a readable Parquet file ({type(exc).__name__})") \
            from None
    legacy = {old: new for old, new in LEGACY_NAMES.items()
              if old in table.column_names and new not in table.column_names}
    if legacy:  # (renaming drops the schema metadata: keep it)
        table = table.rename_columns([legacy.get(c, c) for c in table.column_names]) \
            .replace_schema_metadata(table.schema.metadata)
    missing = [c for c in RUN_COLUMNS if c not in table.column_names]
    if missing:
        raise AnalysisError(f"{path} lacks the run columns {', '.join(missing)} "
                            f"(written by another version of the analysis?)")
    check_column_types(table.schema, path)
    runs = table.to_pandas()
    for c, default in EXTRA_COLUMNS.items():
        if c not in runs.columns:
            runs[c] = default
    runs = runs[[*RUN_COLUMNS, *EXTRA_COLUMNS]]
    if runs.empty:
        raise AnalysisError(f"{path} holds no run")
    bad = sorted(set(runs["status"]) - set(STATUSES))
    if bad:
        raise AnalysisError(f"{path}: unknown status {bad[0]!r} (allowed: {', '.join(STATUSES)})")
    configs = {}
    blob = (table.schema.metadata or {}).get(CONFIGS_KEY)
    if blob:
        try:
            configs = json.loads(blob.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise AnalysisError(f"{path}: metadata {CONFIGS_KEY.decode()} is not JSON "
                                f"({exc})") from None
    return _typed(runs.reset_index(drop=True)), configs


def _is(kind: str, t) -> bool:
    import pyarrow as pa

    if pa.types.is_dictionary(t):
        t = t.value_type
    if kind == _STRING:
        return pa.types.is_string(t) or pa.types.is_large_string(t)
    if kind == _INTEGER:
        return pa.types.is_integer(t)
    if kind == _NUMBER:
        return pa.types.is_integer(t) or pa.types.is_floating(t)
    return pa.types.is_boolean(t)


def check_column_types(schema, path: Path) -> None:
    """Raise AnalysisError (one line: file, column, its type, the expected type) unless every
    known column of a runs.parquet schema has its type (COLUMN_TYPES)."""
    import pyarrow as pa

    for f in schema:
        kind = COLUMN_TYPES.get(f.name)
        if kind is None or _is(kind, f.type):
            continue
        if f.name in _NULL_ALLOWED and pa.types.is_null(f.type):
            continue
        expected = {_NUMBER: "a number (integer or floating)", _INTEGER: "an integer",
                    _STRING: "a string", _BOOL: "a bool"}[kind]
        if f.name in _NULL_ALLOWED:
            expected += " or all missing"
        raise AnalysisError(f"{path}: column {f.name} has type {f.type}, expected {expected} "
                            f"(a runs.parquet written by `python -m analysis`)")


def write_summary_table(runs: pd.DataFrame, configs: dict[str, dict], path: str | Path) -> None:
    """runs.parquet: one row per run, the resolved config of each config hash in the metadata."""
    import pyarrow as pa

    from analysis.agentsettings import own_runs

    runs = own_runs(runs)  # each run under its own config hash, as in its run file
    table = pa.Table.from_pandas(runs, preserve_index=False)
    used = {cfg_hash: configs[cfg_hash] for cfg_hash in sorted(set(runs["config_hash"]))
            if cfg_hash in configs}
    meta = dict(table.schema.metadata or {})
    meta[CONFIGS_KEY] = json.dumps(used).encode("utf-8")
    pq.write_table(table.replace_schema_metadata(meta), path)


def agent_sort_key(agent: str) -> tuple[int, str]:
    return (AGENTS.index(agent) if agent in AGENTS else len(AGENTS), agent)


def agents_in(df: pd.DataFrame) -> list[str]:
    return sorted(df["agent"].unique(), key=agent_sort_key)


def agent_slots(agents) -> dict[str, int]:
    """A style slot (colour, marker) per agent, the same in every figure and page of a study: a
    built-in agent keeps its own slot (its index in predrl.studies.baseline.AGENTS), the other
    agents take the slots after those, in the order given (`agents_in` order), so any number of
    agents get distinct slots."""
    agents = list(agents)
    others = [a for a in agents if a not in AGENTS]
    return {a: AGENTS.index(a) if a in AGENTS else len(AGENTS) + others.index(a)
            for a in agents}


def sort_runs(df: pd.DataFrame) -> pd.DataFrame:
    order = df["agent"].map(lambda a: agent_sort_key(a)[0])
    cols = [c for c in ("config_hash", *HP_KEYS, "run") if c in df.columns]
    return (df.assign(_a=order).sort_values(["_a", "agent", *cols], kind="stable")
            .drop(columns="_a").reset_index(drop=True))


def read_trajectory(path: str | Path) -> pd.DataFrame:
    """The trajectory columns of one run file, without its identity columns (may have 0 rows
    for a failed run)."""
    table = pq.ParquetFile(path).read()
    ident = [c for c in runformat.ID_COLUMNS if c in table.column_names]
    return table.drop_columns(ident).replace_schema_metadata(None).to_pandas()


# ---------------------------------------------------------------------------- variants

_NON_VARIANT_KEYS = {"agent.name", *HP_KEYS, "experiment.runs", "study", "results_dir"}


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def flatten_config(cfg: dict) -> dict:
    return _flatten(cfg)


def _text(v) -> str:
    return v if isinstance(v, str) else json.dumps(v)


def variant_labels(configs: dict[str, dict], hashes) -> dict[str, str]:
    """A short label per config hash naming the settings in which the hashes differ
    (e.g. 'agent.solver=slsqp'); the hash itself when the configs are unknown or equal."""
    hashes = sorted(set(hashes))
    if len(hashes) <= 1:
        return {cfg_hash: "" for cfg_hash in hashes}
    named = {cfg_hash: str((configs.get(cfg_hash) or {}).get("variant") or "")
             for cfg_hash in hashes}
    if all(named.values()) and len(set(named.values())) == len(hashes):
        return named  # the configs' own names (e.g. the ablation's variants)
    flat = {cfg_hash: {k: v for k, v in flatten_config(configs.get(cfg_hash, {})).items()
                       if k not in _NON_VARIANT_KEYS and not k.startswith("runner.")}
            for cfg_hash in hashes}
    keys = sorted(set().union(*(f.keys() for f in flat.values())))
    differing = [k for k in keys if len({json.dumps(f.get(k), sort_keys=True)
                                          for f in flat.values()}) > 1]
    labels = {}
    for cfg_hash in hashes:
        if not configs.get(cfg_hash) or not differing:
            labels[cfg_hash] = f"config={cfg_hash}"
        else:
            labels[cfg_hash] = ", ".join(f"{k}={_text(flat[cfg_hash].get(k))}" for k in differing)
    return labels
