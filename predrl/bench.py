"""Benchmark: microseconds per control step for each agent × solver, fast vs slsqp.

Both solvers run the same closed loop (run 0 of the default experiment, δ = 0.01, s = 2) over
the same first `--window` seconds, in this process; `fast` is also timed over a whole run
(`--long`, 600 s). What is timed is the compiled closed loop (`engine.loop.episode`); the per-run
setup around it (config to arrays, the trajectory table) is timed apart and reported once per
row, as it does not grow with the run. For RQL and SQL the critic's share of a step (the same
for both solvers) is timed by replaying the critic on the fast run's applied pairs
(`engine.critic.critic_replay`). Prints a Markdown table and writes it to results/bench/ (bench.md
and bench.csv).

    python -m predrl.bench [--window 3] [--long 600] [--horizons 3 5 10] [--out results/bench]
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import numpy as np
import pandas as pd

from predrl.agents import Agent
from predrl.config import load_config
from predrl.engine.loop import episode
from predrl.episode import simulate, start_angle
from predrl.systems import from_config


def _time_loop(overrides: list[str], repeats: int) -> tuple[float, float, dict]:
    """µs per control step of the compiled closed loop of run 0 (best of `repeats`), ms of
    the per-run setup around it (`simulate` of a 1–2 step run, best of the same repeats), the
    run's summary."""
    cfg = load_config(overrides)
    x0 = from_config(cfg).start_state(start_angle(cfg.experiment.seed, 0))
    _, summary = simulate(cfg, x0)  # compile / load the cached engine outside the timing
    one_step = load_config([*overrides, f"experiment.t_final={1.5 * cfg.sampling_time}"])
    loop = setup = float("inf")
    for _ in range(repeats):
        settings = Agent(cfg).settings(cfg)
        t0 = time.perf_counter()
        episode(x0, *settings)
        t1 = time.perf_counter()
        simulate(one_step, x0)
        t2 = time.perf_counter()
        loop = min(loop, t1 - t0)
        setup = min(setup, t2 - t1)
    return loop / summary["steps"] * 1e6, setup * 1e3, summary


def _time_critic(overrides: list[str], repeats: int) -> float:
    """µs per control step of the critic alone, replayed on the applied pairs of the run of
    `overrides` (logged at every step)."""
    cfg = load_config([*overrides, "log.interval=0"])
    x0 = from_config(cfg).start_state(start_angle(cfg.experiment.seed, 0))
    df, _ = simulate(cfg, x0)
    agent = Agent(cfg)
    # C-ordered copies made here, outside the timing
    states = np.ascontiguousarray(df[["x", "y", "alpha", "v", "omega"]].to_numpy())
    actions = np.ascontiguousarray(df[["F", "M"]].to_numpy())
    agent.critic_replay(states, actions)  # compiled outside the timing
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        agent.critic_replay(states, actions)
        best = min(best, time.perf_counter() - t0)
    return best / len(states) * 1e6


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
    p.add_argument("--long", type=float, default=600.0,
                   help="seconds of the whole run timed for fast (default 600)")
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
            fast_us, setup_ms, _ = _time_loop(window + ["agent.solver=fast"], repeats=10)
            slsqp_us, _, _ = _time_loop(window + ["agent.solver=slsqp"], repeats=3)
            full_us, _, s = _time_loop(common + ["agent.solver=fast",
                                                 f"experiment.t_final={args.long}"], repeats=1)
            row = {
                "agent": agent, "N": N,
                "fast_us": round(fast_us, 2), "slsqp_us": round(slsqp_us, 1),
                "slsqp/fast": round(slsqp_us / fast_us, 1),
                "critic_us": None, "actor slsqp/fast": None,
                "fast_long_us": round(full_us, 2),
                "fast_long_iters": round(s["solver"]["iterations_mean"], 2),
                "status_long": s["status"], "setup_ms": round(setup_ms, 2),
            }
            if agent != "mpc":
                critic_us = _time_critic(window + ["agent.solver=fast"], repeats=20)
                row["critic_us"] = round(critic_us, 2)
                if fast_us > critic_us:
                    row["actor slsqp/fast"] = round(
                        (slsqp_us - critic_us) / (fast_us - critic_us), 1)
            else:
                row["actor slsqp/fast"] = row["slsqp/fast"]
            rows.append(row)
            print(rows[-1], flush=True)
    df = pd.DataFrame(rows)
    head = (f"machine: {os.cpu_count()} cores, {_cpu_model()}; δ = 0.01 s, s = 2; µs per "
            f"control step of the compiled loop, fast and slsqp over the first {args.window:g} s "
            f"of run 0 (best of 10 for fast, of 3 for slsqp), fast also over {args.long:g} s "
            f"(fast_long_*); critic_us: the critic's share of a step (the same for both "
            f"solvers), replayed on the fast window's applied pairs (best of 20); actor "
            f"slsqp/fast: the ratio without it; setup_ms: per-run setup outside the loop "
            f"(config to arrays, trajectory table)")

    def cell(v) -> str:
        return "–" if v is None or v != v else str(v)  # no critic: MPC

    table = "\n".join(["| " + " | ".join(df.columns) + " |",
                       "|" + "---|" * len(df.columns)]
                      + ["| " + " | ".join(cell(v) for v in r) + " |"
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
