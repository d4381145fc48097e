"""Benchmark: microseconds per control step for each agent × solver, fast vs slsqp.

Both solvers run the same closed loop (run 0 of the default experiment, δ = 0.01, s = 2) over
the same first `--window` seconds, in this process; `fast` is also timed over a whole 600 s
run. Prints a Markdown table and writes it to results/bench/ (bench.md and bench.csv).

    python -m predrl.bench [--window 3] [--horizons 3 5 10] [--out results/bench]
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import pandas as pd

from predrl.config import load_config
from predrl.episode import simulate, start_angle, start_state


def _time_episode(overrides: list[str], repeats: int) -> tuple[float, dict]:
    cfg = load_config(overrides)
    x0 = start_state(cfg.experiment.radius, start_angle(cfg.experiment.seed, 0))
    simulate(cfg, x0)  # compile / load the cached kernels outside the timing
    best = float("inf")
    summary: dict = {}
    for _ in range(repeats):
        t0 = time.perf_counter()
        _, summary = simulate(cfg, x0)
        best = min(best, time.perf_counter() - t0)
    return best / summary["steps"] * 1e6, summary


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--window", type=float, default=3.0,
                   help="seconds of closed loop timed for both solvers (default 3)")
    p.add_argument("--horizons", type=int, nargs="+", default=[3, 5, 10])
    p.add_argument("--agents", nargs="+", default=["mpc", "rql", "sql"])
    p.add_argument("--out", default="results/bench")
    args = p.parse_args(argv)
    base = ["sampling_time=0.01", "step_multiplier=2", "log.interval=1"]
    rows = []
    for agent in args.agents:
        for N in args.horizons:
            common = base + [f"agent={agent}", f"horizon={N}"]
            window = common + [f"experiment.t_final={args.window}"]
            fast_us, _ = _time_episode(window + ["agent.solver=fast"], repeats=5)
            slsqp_us, _ = _time_episode(window + ["agent.solver=slsqp"], repeats=1)
            full_us, s = _time_episode(common + ["agent.solver=fast"], repeats=1)
            rows.append({
                "agent": agent, "N": N,
                "fast_us": round(fast_us, 2), "slsqp_us": round(slsqp_us, 1),
                "slsqp/fast": round(slsqp_us / fast_us, 1),
                "fast_600s_us": round(full_us, 2),
                "fast_600s_iters": round(s["solver"]["iterations_mean"], 2),
                "status_600s": s["status"],
            })
            print(rows[-1], flush=True)
    df = pd.DataFrame(rows)
    head = (f"machine: {os.cpu_count()} cores, {_cpu_model()}; δ = 0.01 s, s = 2; "
            f"fast and slsqp over the first {args.window:g} s of run 0, fast also over 600 s "
            f"(µs per control step, best of 5 for the short fast window)")
    table = "\n".join(["| " + " | ".join(df.columns) + " |",
                       "|" + "---|" * len(df.columns)]
                      + ["| " + " | ".join(str(v) for v in r) + " |"
                         for r in df.itertuples(index=False)])
    print()
    print(head)
    print(table)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    df.to_csv(out / "bench.csv", index=False)
    (out / "bench.md").write_text(head + "\n\n" + table + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
