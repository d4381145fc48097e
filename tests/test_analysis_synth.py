"""Synthetic study data for the analysis tests, written by predrl's own writer in the layout of
the run-file contract (`predrl.store.runformat`):

<study>/runs/agent-<a>/sampling_time-<δ>/step_multiplier-<s>/horizon-<N>/config-<hash>/run=<jj>.parquet
with the identity and float64 trajectory columns and the run summary as JSON under the metadata
key `predrl`. The metadata is not checked here, so that tests can write bad files on purpose.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from predrl.experiment.config import Config
from predrl.store import runformat
from predrl.store.storage import run_table

HASH = "a380007a58"


def run_path(study: Path, agent, dt, s, n, run, config_hash=HASH, sep: str = "-") -> Path:
    values = {"agent": agent, "sampling_time": float(dt), "step_multiplier": float(s),
              "horizon": int(n), "config": config_hash}
    return study.joinpath(runformat.RUNS_DIR, *runformat.experiment_parts(values, sep),
                          runformat.run_filename(run))


def summary_dict(agent, dt, s, n, run, total_cost, parked=True, parked_at_end=None,
                 status="ok", t_park=None, config_hash=HASH, start_angle=None, schema_version=1,
                 solver=None, runs=30, t_final=600.0, wall_time_s=0.5, **config_overrides):
    cfg = dataclasses.asdict(Config())
    # the schema names no system: these synthetic runs are ENDI's (conf/system/endi.yaml)
    cfg["system"].update(name="endi", module="predrl.systems.endi")
    cfg["cost"]["R"] = [1.0, 10.0, 1.0, 0.0, 0.0, 0.0, 0.0]
    cfg["agent"]["initial_action"] = [-30.0, -10.0]
    cfg["agent"]["name"] = agent
    cfg["sampling_time"], cfg["step_multiplier"], cfg["horizon"] = float(dt), float(s), int(n)
    cfg["experiment"]["runs"] = runs
    cfg["experiment"]["t_final"] = t_final
    for k, v in config_overrides.items():
        sect, key = k.split("__")
        cfg[sect][key] = v
    if start_angle is None:
        start_angle = 2 * math.pi * run / runs
    if parked_at_end is None:
        parked_at_end = parked
    if parked and t_park is None:
        t_park = 10.0 + run
    steps = int(round(t_final / dt))
    return {
        "schema_version": schema_version, "predrl_version": "0.1.0", "agent": agent,
        "sampling_time": float(dt), "step_multiplier": float(s), "horizon": int(n),
        "run": int(run), "seed": 0, "config_hash": config_hash, "start_angle": start_angle,
        "total_cost": None if status == "failed" else total_cost,
        "parked": bool(parked), "t_park": t_park if parked else None,
        "parked_at_end": bool(parked_at_end), "status": status,
        "error": "RuntimeError: boom" if status == "failed" else None,
        "steps": steps, "t_end": t_final, "wall_time_s": wall_time_s,
        "solver": solver or {"iterations_mean": 3.0, "iterations_max": 40, "not_converged": 0,
                             "failed": 0, "solves": steps},
        "critic": {"updates": steps if agent != "mpc" else 0, "failed": 0},
        "config": cfg,
    }


def trajectory(meta: dict, rows: int = 40) -> dict:
    """A plausible path from the start circle towards the origin (or not, if unparked)."""
    if meta["status"] == "failed":
        return {c: np.zeros(0) for c in runformat.TRAJECTORY_COLUMNS}
    t = np.linspace(0.0, meta["t_end"], rows)
    th = runformat.upgrade_meta(meta)["start_angle"]
    r_end = 0.2 if meta["parked_at_end"] else 3.0
    r = r_end + (5.0 - r_end) * np.exp(-t / 60.0)
    x, y = r * np.cos(th), r * np.sin(th)
    stage = x**2 + 10 * y**2
    cost = np.cumsum(stage)
    cost *= (meta["total_cost"] or 1.0) / cost[-1]
    return {"t": t, "x": x, "y": y, "alpha": np.full(rows, th), "v": -np.gradient(r, t),
            "omega": np.zeros(rows), "F": np.sin(t), "M": np.cos(t), "stage_cost": stage,
            "cost": cost}


def write_run(study: Path, meta: dict, rows: int = 40, path: Path | None = None) -> Path:
    path = path or run_path(study, meta["agent"], meta["sampling_time"],
                            meta["step_multiplier"], meta["horizon"], meta["run"],
                            meta["config_hash"])
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(run_table(pd.DataFrame(trajectory(meta, rows)), meta), path)
    return path


def make_study(root: Path, name: str, grid: dict, runs: int, cost, parked=None, status=None,
               agents=("mpc", "rql", "sql"), rows: int = 40, **kw) -> Path:
    """Write one file per agent × grid point × run. `grid` maps sampling_time, step_multiplier,
    horizon to lists (missing keys: the baseline 0.01, 2, 5). `cost(agent, dt, s, n, run)` gives
    the total cost; `parked(...)` a bool (default True); `status(...)` ok|diverged|failed."""
    study = root / name
    dts = grid.get("sampling_time", [0.01])
    ss = grid.get("step_multiplier", [2.0])
    ns = grid.get("horizon", [5])
    for a, dt, s, n, j in itertools.product(agents, dts, ss, ns, range(runs)):
        p = parked(a, dt, s, n, j) if parked else True
        st = status(a, dt, s, n, j) if status else "ok"
        meta = summary_dict(a, dt, s, n, j, float(cost(a, dt, s, n, j)), parked=p, status=st,
                            runs=runs, **kw)
        write_run(study, meta, rows)
    return study


def noisy(base: dict, sd: float = 0.05, seed: int = 0):
    """cost(agent, dt, s, n, run) = base value of (agent, key value) × (1 + sd·z), z seeded by
    the run index only (so paired runs share their noise, as the same start states do)."""
    def cost(a, dt, s, n, j):
        z = np.random.default_rng([seed, j]).standard_normal()
        return base(a, dt, s, n) * (1 + sd * z)
    return cost


def test_synthetic_layout_matches_the_contract(tmp_path):
    """The helper writes the documented path, columns and metadata (guards the other tests'
    inputs), and predrl's own reader accepts the file."""
    from predrl.store import storage
    meta = summary_dict("sql", 0.005, 3.0, 7, 7, 12.5)
    p = write_run(tmp_path / "st", meta)
    rel = p.relative_to(tmp_path / "st").as_posix()
    assert rel == ("runs/agent-sql/sampling_time-0.005/step_multiplier-3/horizon-7/"
                   f"config-{HASH}/run=07.parquet")
    f = pq.ParquetFile(p)
    names = ["agent", "sampling_time", "step_multiplier", "horizon", "config", "run",
             "t", "x", "y", "alpha", "v", "omega", "F", "M", "stage_cost", "cost"]
    assert [fld.name for fld in f.schema_arrow] == names
    assert all(fld.type == pa.float64() for fld in f.schema_arrow if fld.name not in
               ("agent", "config", "horizon", "run"))
    back = json.loads(f.schema_arrow.metadata[b"predrl"])
    assert back["run"] == 7 and back["config"]["agent"]["name"] == "sql"
    df, read = storage.read_run(p)
    assert read == back and len(df) == 40
