"""A fixed set of reference closed loops, compared bit for bit after every engine change.

`python -m tests.reference_loops` (from the repository root) rewrites
tests/data/reference_loops.json from the current engine; do that only when a change is meant
to move the numbers, and say by how much (`--compare` prints the differences first).
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parent / "data" / "reference_loops.json"

# the solver statistics compared (later additions to the summary are not part of the digest)
SOLVER_KEYS = ("solves", "iterations_mean", "iterations_max", "not_converged", "failed")

# name -> (overrides, run); every step is logged so the hash covers the whole trajectory
CASES = {
    "mpc_N5_run0": (["agent=mpc", "experiment.t_final=5"], 0),
    "mpc_N10_rk4_run1": (["agent=mpc", "horizon=10", "agent.predictor=rk4",
                          "experiment.t_final=3"], 1),
    "rql_N5_run0": (["agent=rql", "experiment.t_final=5"], 0),
    "rql_N5_run1": (["agent=rql", "experiment.t_final=5"], 1),
    "rql_N3_slsqp_run0": (["agent=rql", "horizon=3", "agent.solver=slsqp",
                           "experiment.t_final=1.5"], 0),
    "rql_d0.005_s3_N4_cold_run2": (["agent=rql", "sampling_time=0.005", "step_multiplier=3",
                                    "horizon=4", "agent.warm_start=false",
                                    "experiment.t_final=3"], 2),
    "sql_N3_run1": (["agent=sql", "horizon=3", "experiment.t_final=5"], 1),
    "sql_N5_box_run0": (["agent=sql", "agent.critic.psd_projection=false",
                         "agent.critic.weight_min=0", "agent.critic.weight_max=1e3",
                         "experiment.t_final=3"], 0),
}


def _digest(obj) -> dict:
    df, summary = obj
    arr = np.ascontiguousarray(df.to_numpy(dtype=np.float64))
    out = {
        "rows": int(arr.shape[0]),
        "trajectory_sha256": hashlib.sha256(arr.tobytes()).hexdigest(),
        "final_row": [float(v).hex() for v in arr[-1]],
        "total_cost": float(summary["total_cost"]).hex(),
        "status": summary["status"],
        "steps": summary["steps"],
        "solver": {k: summary["solver"][k] for k in SOLVER_KEYS},
    }
    if "final_weights" in summary.get("critic", {}):
        out["final_weights"] = [float(v).hex() for v in summary["critic"]["final_weights"]]
    return out


def compute(names=None) -> dict:
    import predrl

    res = {}
    for name, (overrides, run) in CASES.items():
        if names is not None and name not in names:
            continue
        cfg = predrl.load_config([*overrides, "log.interval=0"])
        res[name] = _digest(predrl.run_episode(cfg, run))
    return res


def differences(stored: dict, now: dict) -> list[str]:
    """One line per case that differs: the largest relative change of the final row and cost."""
    lines = []
    for name, ref in stored.items():
        cur = now.get(name)
        if cur is None:
            lines.append(f"{name}: missing")
            continue
        if cur == ref:
            continue
        a = np.array([float.fromhex(v) for v in ref["final_row"]])
        b = np.array([float.fromhex(v) for v in cur["final_row"]])
        rel = (np.max(np.abs(a - b) / np.maximum(1e-300, np.abs(a)))
               if a.shape == b.shape else np.inf)
        ca, cb = float.fromhex(ref["total_cost"]), float.fromhex(cur["total_cost"])
        lines.append(f"{name}: final row max rel diff {rel:.3g}, total cost {ca:.6g} -> {cb:.6g}"
                     f" ({(cb - ca) / ca:+.3g}), rows {ref['rows']} -> {cur['rows']}")
    return lines


if __name__ == "__main__":
    now = compute()
    if DATA.exists():
        diff = differences(json.loads(DATA.read_text()), now)
        print("\n".join(diff) if diff else "bit-identical to the stored reference loops")
    if "--compare" not in sys.argv:
        DATA.write_text(json.dumps(now, indent=1, sort_keys=True) + "\n")
        print(f"wrote {DATA}")
