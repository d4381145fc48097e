"""The run-file contract, in one place: layout, columns, metadata keys and types, the checks.

Layout (below a study folder `<results_dir>/<study>`)::

    runs/agent-<a>/sampling_time-<δ>/step_multiplier-<s>/horizon-<N>/config-<hash>/run=<jj>.parquet

Values are formatted with `format_value`; the earlier hive layout (`agent=<a>/...`) is read the
same way. A run file holds the identity columns `ID_COLUMNS` (the same value on every row), then
the float64 trajectory columns `trajectory_columns(states, actions)` (ENDI: t, x, y, alpha, v,
omega, F, M, stage_cost, cost); files of the earlier layout hold the trajectory columns only.
Under the Parquet key-value metadata key `META_KEY` (b"predrl") sits a JSON object with the run
summary and the resolved config: keys `META_KEYS` (required) and `OPTIONAL_META_KEYS`, of the
types in `META_TYPES`, schema version `SCHEMA_VERSION`.

Legacy names (`LEGACY_NAMES`): the start angle was stored as `theta0` until it became
`start_angle`; `upgrade_meta` and the analysis's runs.parquet reader map the old name.

Standard library only: the writer (`predrl.store.storage`) and the analysis (`analysis.load`) both
import it, and the analysis does not load the engine.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, fields
from pathlib import PurePath

from predrl.studies.baseline import HP_KEYS

SCHEMA_VERSION = 1
SUPPORTED_SCHEMA_VERSIONS = (1,)
META_KEY = b"predrl"
RUNS_DIR = "runs"

# ----------------------------------------------------------------------------- layout

PARTITION_KEYS = ("agent", *HP_KEYS)  # folders below runs/, then the config hash's folder
PATH_KEYS = (*PARTITION_KEYS, "config")
SEPARATORS = ("-", "=")  # key-value folder names: predrl's layout | the earlier hive layout
RUN_FILE_RE = re.compile(r"^run=(\d+)\.parquet$")
TEMP_FILE_RE = re.compile(r"^\.run=\d+\.parquet\..+\.tmp$")


def format_value(v) -> str:
    """Canonical text of a hyper-parameter value in paths: 0.01 -> '0.01', 2.0 -> '2'."""
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, int):
        return str(v)
    return f"{float(v):.12g}"


def experiment_parts(values: dict, sep: str = "-") -> list[str]:
    """The folder names of one experiment below runs/, from its partition values and config
    hash (`values` maps PATH_KEYS to values)."""
    return [f"{k}{sep}{values[k] if k in _TEXT_KEYS else format_value(values[k])}"
            for k in PATH_KEYS]


_TEXT_KEYS = ("agent", "config")  # path values written as they are


def run_filename(run: int) -> str:
    """`run=07.parquet`: two digits at least, wider from run 100 on. The name does not depend on
    experiment.runs, so run j of a 5-run experiment is the same file as run j of a 30-run one."""
    return f"run={run:02d}.parquet"


def run_index(name: str) -> int | None:
    """The run index of a run file name, None if the name is not `run=<jj>.parquet`."""
    m = RUN_FILE_RE.match(PurePath(name).name)
    return int(m.group(1)) if m else None


def split_part(part: str) -> tuple[str, str] | None:
    """('horizon', '5') for a folder name 'horizon-5' or 'horizon=5'; None for other names."""
    for sep in SEPARATORS:
        k, s, v = part.partition(sep)
        if s and k in PATH_KEYS and v:
            return k, v
    return None


def path_parts(path) -> dict[str, str]:
    """The partition values and config hash in the folder names of a run file's path, as text
    (only the keys found)."""
    parts = PurePath(path).parts[-1 - len(PATH_KEYS):-1]
    return dict(filter(None, (split_part(p) for p in parts)))


def path_values(path) -> dict:
    """The partition values, config hash and run index a run file's path encodes, typed.
    Raises FormatError when the path is not inside the layout."""
    kv = path_parts(path)
    run = run_index(str(path))
    try:
        if run is None:
            raise ValueError("not a run file name (run=<jj>.parquet)")
        return {"agent": kv["agent"], "sampling_time": float(kv["sampling_time"]),
                "step_multiplier": float(kv["step_multiplier"]), "horizon": int(kv["horizon"]),
                "config": kv["config"], "run": run}
    except (KeyError, ValueError) as e:
        raise FormatError(f"{path}: not inside the results layout ({e})") from None


# ----------------------------------------------------------------------------- columns

# identity columns: name -> (Arrow type as pyarrow prints it, metadata key holding its value)
ID_FIELDS = {
    "agent": ("string", "agent"),
    "sampling_time": ("double", "sampling_time"),
    "step_multiplier": ("double", "step_multiplier"),
    "horizon": ("int64", "horizon"),
    "config": ("string", "config_hash"),
    "run": ("int64", "run"),
}
ID_COLUMNS = tuple(ID_FIELDS)
TRAJECTORY_TYPE = "double"
STATE_NAMES = ("x", "y", "alpha", "v", "omega")  # ENDI's state
ACTION_NAMES = ("F", "M")  # ENDI's action


def trajectory_columns(states=STATE_NAMES, actions=ACTION_NAMES) -> tuple[str, ...]:
    """The trajectory columns of a run file: time, the state, the action, ρ and the cumulative
    cost."""
    return ("t", *states, *actions, "stage_cost", "cost")


TRAJECTORY_COLUMNS = trajectory_columns()


def file_columns(states=STATE_NAMES, actions=ACTION_NAMES) -> tuple[str, ...]:
    return ID_COLUMNS + trajectory_columns(states, actions)


def identity(meta: dict) -> dict:
    """The identity column values of a run, from its metadata."""
    return {col: meta[key] for col, (_, key) in ID_FIELDS.items()}


def check_columns(fields, states=STATE_NAMES, actions=ACTION_NAMES) -> bool:
    """`fields`: (name, Arrow type text) of a file's columns. True for predrl's layout
    (identity + trajectory columns), False for the earlier one (trajectory columns only);
    FormatError for anything else."""
    fields = [(str(n), str(t)) for n, t in fields]
    traj = trajectory_columns(states, actions)
    names = tuple(n for n, _ in fields)
    if names == ID_COLUMNS + traj:
        want, current = [ID_FIELDS[c][0] for c in ID_COLUMNS] + [TRAJECTORY_TYPE] * len(traj), True
    elif names == traj:
        want, current = [TRAJECTORY_TYPE] * len(traj), False
    else:
        raise FormatError(f"columns {names} != {ID_COLUMNS + traj}")
    bad = [n for (n, t), w in zip(fields, want, strict=True) if t != w]
    if bad:
        raise FormatError(f"columns of the wrong type: {', '.join(bad)}")
    return current


# ----------------------------------------------------------------------------- metadata

STATUSES = ("ok", "diverged", "failed")
SOLVER_KEYS = ("iterations_mean", "iterations_max", "not_converged", "failed", "solves")
CRITIC_KEYS = ("updates", "failed")
_NUM, _INT, _STR, _BOOL, _OBJ, _NULL = (int, float), (int,), (str,), (bool,), (dict,), (type(None),)
# key -> allowed JSON types (numbers may be null when they are not finite or not known)
META_TYPES = {
    "schema_version": _INT, "predrl_version": _STR, "agent": _STR,
    "sampling_time": _NUM, "step_multiplier": _NUM, "horizon": _INT, "run": _INT, "seed": _INT,
    "config_hash": _STR, "start_angle": _NUM + _NULL, "total_cost": _NUM + _NULL,
    "parked": _BOOL + _NULL, "t_park": _NUM + _NULL, "parked_at_end": _BOOL + _NULL,
    "status": _STR, "error": _STR + _NULL, "steps": _INT + _NULL, "t_end": _NUM + _NULL,
    "wall_time_s": _NUM + _NULL, "solver": _OBJ, "critic": _OBJ, "config": _OBJ,
}
META_KEYS = tuple(META_TYPES)
# written by later versions of predrl (the engine fingerprint, ∫ρ dt, the two cost sums);
# files without them still read
# and the system: {"name", "states", "actions"} (files without it are ENDI's)
OPTIONAL_META_TYPES = {"engine": _STR, "cost_integral": _NUM + _NULL,
                       "cost_control": _NUM + _NULL, "cost_integrator": _NUM + _NULL,
                       "system": _OBJ}
DEFAULT_SYSTEM = "endi"
OPTIONAL_META_KEYS = tuple(OPTIONAL_META_TYPES)
LEGACY_NAMES = {"theta0": "start_angle"}  # old name -> current name (metadata, runs.parquet)


class FormatError(ValueError):
    """A run file's path, columns or metadata do not follow the contract (one line)."""


def system_meta(name: str, states, actions) -> dict:
    """The metadata entry `system` naming a run's system and its trajectory's state and action
    columns."""
    return {"name": str(name), "states": list(states), "actions": list(actions)}


def system_of(meta: dict) -> tuple[str, tuple[str, ...], tuple[str, ...]]:
    """(name, state names, action names) of a run's metadata; ENDI's for files written before
    systems were plugins."""
    s = meta.get("system") if isinstance(meta, dict) else None
    if not s:
        return DEFAULT_SYSTEM, STATE_NAMES, ACTION_NAMES
    return str(s["name"]), tuple(s["states"]), tuple(s["actions"])


def upgrade_meta(meta: dict) -> dict:
    """`meta` with legacy key names (`LEGACY_NAMES`) replaced by the current ones."""
    if not isinstance(meta, dict) or not any(k in meta for k in LEGACY_NAMES):
        return meta
    out = dict(meta)
    for old, new in LEGACY_NAMES.items():
        if old in out:
            v = out.pop(old)
            out.setdefault(new, v)
    return out


def _type_text(types) -> str:
    names = {int: "an integer", float: "a number", str: "a string", bool: "true/false",
             dict: "an object", type(None): "null"}
    return " or ".join(dict.fromkeys(names[t] for t in types))


def check_meta(meta: dict) -> None:
    """Raise FormatError unless `meta` (legacy names already upgraded) follows the schema."""
    if not isinstance(meta, dict):
        raise FormatError("metadata is not a JSON object")
    v = meta.get("schema_version")
    if v not in SUPPORTED_SCHEMA_VERSIONS or isinstance(v, bool):
        known = ", ".join(map(str, SUPPORTED_SCHEMA_VERSIONS))
        raise FormatError(f"unknown schema_version {v!r} (this version reads {known})")
    missing = [k for k in META_KEYS if k not in meta]
    if missing:
        raise FormatError(f"metadata lacks {', '.join(missing)}")
    for key, types in (META_TYPES | OPTIONAL_META_TYPES).items():
        if key not in meta:
            continue
        x = meta[key]
        wrong_bool = isinstance(x, bool) and bool not in types
        if wrong_bool or not isinstance(x, types):
            raise FormatError(f"metadata {key}={x!r} is not {_type_text(types)}")
    s = meta.get("system")
    if s is not None and not (
            isinstance(s.get("name"), str) and s["name"]
            and all(isinstance(s.get(k), list) and s[k] and all(isinstance(n, str) for n in s[k])
                    for k in ("states", "actions"))):
        raise FormatError(f"metadata system={s!r} is not {{name, states, actions}} with "
                          "non-empty lists of names")
    if meta["status"] not in STATUSES:
        raise FormatError(f"unknown status {meta['status']!r} (allowed: {', '.join(STATUSES)})")


def decode_meta(footer: dict | None) -> dict:
    """The checked, upgraded run metadata of a Parquet file's key-value metadata."""
    import json

    footer = footer or {}
    if META_KEY not in footer:
        raise FormatError(f"no '{META_KEY.decode()}' metadata")
    try:
        meta = json.loads(footer[META_KEY])
    except ValueError as e:
        raise FormatError(f"'{META_KEY.decode()}' metadata is not JSON ({e})") from None
    meta = upgrade_meta(meta)
    check_meta(meta)
    return meta


# ----------------------------------------------------------------------------- the run record

def _num(v) -> float:
    return math.nan if v is None else float(v)


@dataclass(frozen=True)
class RunRecord:
    """One run as one row: the summary of its metadata, under the names every reader uses
    (`predrl.read_runs`, the analysis's run table, a study's runs.parquet). Absent numbers are
    NaN; `file` is the run file's path relative to the study folder."""

    agent: str
    sampling_time: float
    step_multiplier: float
    horizon: int
    config_hash: str
    run: int
    seed: int
    start_angle: float
    status: str
    total_cost: float
    parked: bool
    t_park: float
    parked_at_end: bool
    steps: float
    t_end: float
    wall_time_s: float
    solver_iterations_mean: float
    solver_iterations_max: float
    solver_not_converged: float
    solver_failed: float
    solver_solves: float
    critic_updates: float
    critic_failed: float
    error: str | None
    predrl_version: str | None
    schema_version: int
    file: str
    # added later (LATER_DEFAULTS: what a runs.parquet written before them reads as)
    system: str
    profile: str
    variant: str
    cost_integral: float
    cost_control: float
    cost_integrator: float

    @classmethod
    def from_meta(cls, meta: dict, file: str, path_config: str = "") -> RunRecord:
        """The record of a run file's (checked, upgraded) metadata; `path_config` is the config
        hash its path names (used when the metadata has none)."""
        solver, critic = meta.get("solver") or {}, meta.get("critic") or {}
        cfg = meta.get("config") if isinstance(meta.get("config"), dict) else {}
        return cls(
            agent=str(meta["agent"]), sampling_time=float(meta["sampling_time"]),
            step_multiplier=float(meta["step_multiplier"]), horizon=int(meta["horizon"]),
            config_hash=str(meta.get("config_hash") or path_config), run=int(meta["run"]),
            seed=meta.get("seed"), start_angle=_num(meta.get("start_angle")),
            status=meta["status"], total_cost=_num(meta.get("total_cost")),
            parked=bool(meta.get("parked") or False), t_park=_num(meta.get("t_park")),
            parked_at_end=bool(meta.get("parked_at_end") or False),
            steps=_num(meta.get("steps")), t_end=_num(meta.get("t_end")),
            wall_time_s=_num(meta.get("wall_time_s")),
            **{f"solver_{k}": _num(solver.get(k)) for k in SOLVER_KEYS},
            **{f"critic_{k}": _num(critic.get(k)) for k in CRITIC_KEYS},
            error=meta.get("error"), predrl_version=meta.get("predrl_version"),
            schema_version=int(meta["schema_version"]), file=file,
            system=system_of(meta)[0],
            profile=str(cfg.get("profile", LATER_DEFAULTS["profile"])),
            variant=str(cfg.get("variant", LATER_DEFAULTS["variant"])),
            cost_integral=_num(meta.get("cost_integral")),
            cost_control=_num(meta.get("cost_control")),
            cost_integrator=_num(meta.get("cost_integrator")))

    def row(self) -> dict:
        """The record as a dict (column -> value), in RECORD_COLUMNS order."""
        return {c: getattr(self, c) for c in RECORD_COLUMNS}


RECORD_COLUMNS = tuple(f.name for f in fields(RunRecord))
# the columns added later, with the value a runs.parquet written before them reads with
LATER_DEFAULTS = {"system": DEFAULT_SYSTEM, "profile": "paper", "variant": "",
                  "cost_integral": math.nan, "cost_control": math.nan,
                  "cost_integrator": math.nan}
assert RECORD_COLUMNS[-len(LATER_DEFAULTS):] == tuple(LATER_DEFAULTS)
RUN_COLUMNS = RECORD_COLUMNS[:-len(LATER_DEFAULTS)]  # every runs.parquet has these


# ------------------------------------------------------------------- trajectory vs summary

def expected_rows(steps: int, log_every: int) -> int:
    """Rows the closed loop logs over `steps` control steps: every log_every-th step from
    step 0, and the last step always."""
    if steps < 1:
        return 0
    return (steps - 1) // log_every + 1 + (1 if (steps - 1) % log_every else 0)


def trajectory_disagreement(rows: int, last_t: float, last_cost: float, meta: dict) -> str:
    """'' if an ok / diverged run's summary agrees with its own trajectory (`rows` rows, last
    `t` and `cost` values): row count from steps and the log interval, last `cost` equal to
    total_cost, last `t` at step steps - 1; else what disagrees."""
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
    if rows != want:
        return f"{rows} rows, {want} expected for {steps} steps logged every {log_every}"
    last, t_last = float(last_cost), float(last_t)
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
