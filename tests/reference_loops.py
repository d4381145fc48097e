"""A fixed set of reference closed loops, compared bit for bit after every engine change.

The engine's last bits depend on the machine, most likely through its Cholesky and
eigen-decompositions, which are LAPACK's (the OpenBLAS that scipy ships, whose kernels are
chosen for the processor at run time; not isolated further). The same engine on an Intel Xeon
and an AMD EPYC differs by 5e-13 in an MPC loop and, the RL loops being chaotic, by tens of
percent in total cost after 5 s. So the stored loops are kept per machine (`machine_key`: the
processor's model name), and a loop is compared bit for bit with the one stored for the
machine it runs on.

`python -m tests.reference_loops` (from the repository root) rewrites this machine's entry in
tests/data/reference_loops.json from the current engine; do that only when a change is meant
to move the numbers, and say by how much (`--compare` prints the differences first), or, on a
machine with no entry yet, from the unchanged engine of main before any engine change.
On a machine with no entry the test compares the first EARLY_ROW rows' end with every stored
machine's to EARLY_RTOL instead (before rounding differences have grown).
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parent / "data" / "reference_loops.json"

EARLY_ROW = 10     # the logged row (every step is logged) compared across machines
EARLY_RTOL = 1e-9  # its largest relative difference allowed across machines


def machine_key() -> str:
    """The processor's model name (what decides LAPACK's kernels here)."""
    from predrl.tools.bench import _cpu_model

    return _cpu_model()


def versions() -> dict:
    import numba
    import scipy

    return {"numpy": np.__version__, "scipy": scipy.__version__, "numba": numba.__version__}


def load() -> dict:
    """{machine key: {"versions": ..., "cases": {case: digest}}}."""
    return json.loads(DATA.read_text())["machines"]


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
        "early_row": [float(v).hex() for v in arr[min(EARLY_ROW, arr.shape[0] - 1)]],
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


def early_differences(stored: dict, now: dict) -> list[str]:
    """One line per case whose early row differs from the stored one by more than EARLY_RTOL
    (relative; cases stored without an early row are reported as such)."""
    lines = []
    for name, ref in stored.items():
        if "early_row" not in ref:
            lines.append(f"{name}: no early row stored")
            continue
        a = np.array([float.fromhex(v) for v in ref["early_row"]])
        b = np.array([float.fromhex(v) for v in now[name]["early_row"]])
        rel = np.max(np.abs(a - b) / np.maximum(1e-300, np.abs(a)))
        if not rel <= EARLY_RTOL:
            lines.append(f"{name}: row {EARLY_ROW} max rel diff {rel:.3g} > {EARLY_RTOL:g}")
    return lines


def differences(stored: dict, now: dict) -> list[str]:
    """One line per case that differs: the largest relative change of the final row and cost."""
    lines = []
    for name, ref in stored.items():
        cur = now.get(name)
        if cur is None:
            lines.append(f"{name}: missing")
            continue
        if all(cur.get(k) == v for k, v in ref.items()):  # keys stored before are compared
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
    key = machine_key()
    machines = load() if DATA.exists() else {}
    now = compute()
    if key in machines:
        diff = differences(machines[key]["cases"], now)
        print("\n".join(diff) if diff
              else f"bit-identical to the stored reference loops of {key}")
    else:
        print(f"no reference loops stored for this machine ({key})")
    if "--compare" not in sys.argv:
        machines[key] = {"versions": versions(), "cases": now}
        DATA.write_text(json.dumps({"machines": machines}, indent=1, sort_keys=True) + "\n")
        print(f"wrote the entry of {key} in {DATA}")
