"""`python -m predrl.tools.bench_rcognita`: profile=rcognita's SLSQP paths side by side in one
process (docs/rcognita-speed.md): process CPU time per control step of run 0's closed loop,
for each agent, horizon and path (scipy-driven, compiled, compiled with analytic gradients).
`--ablation`: instead, the per-step time of every cell of the ablation's design (the three
lines through the baseline, `predrl.studies.ablation.LINES`) under profile=rcognita on the
given path, and the CPU time of the design it projects (runs × t_final / δ steps per cell,
for each variant that runs SLSQP, all taken as costly as profile=rcognita itself)."""

from __future__ import annotations

import argparse
import json
import os
import time

from predrl.episode import simulate, start_angle
from predrl.experiment.config import load_config
from predrl.systems import from_config

# the paths compared: name -> overrides after profile=rcognita
PATHS = {
    "scipy": ["agent.slsqp_impl=scipy"],
    "compiled": ["agent.slsqp_impl=compiled"],
    "fast": ["agent.slsqp_impl=compiled", "agent.slsqp.gradient=analytic",
             "agent.critic.slsqp.gradient=analytic"],
}


def time_run(overrides: list[str]) -> tuple[float, dict]:
    """µs of process CPU time per control step of run 0 of `overrides` (after a short run
    that compiles or loads the engine), and the run's summary."""
    cfg = load_config(overrides)
    x0 = from_config(cfg).start_state(start_angle(cfg.experiment.seed, 0))
    simulate(load_config([*overrides, f"experiment.t_final={2 * cfg.sampling_time}"]), x0)
    t0 = time.process_time()
    _, summary = simulate(cfg, x0)
    return (time.process_time() - t0) / summary["steps"] * 1e6, summary


def project_ablation(path: str, t_final: float, runs: int, run_length: float,
                     variants: int) -> None:
    """Print each ablation cell's µs per step (run 0 over t_final s) and the projected CPU
    hours of the design."""
    from predrl.studies.ablation import LINES
    from predrl.studies.baseline import AGENTS

    total = 0.0
    for cell in [c for line in LINES.values() for c in line]:
        for agent in AGENTS:
            over = ["profile=rcognita", f"agent={agent}", cell,
                    f"experiment.t_final={t_final}", *PATHS[path]]
            us, _ = time_run(over)
            steps = run_length / float(load_config(over).sampling_time)
            cpu = us * 1e-6 * steps * runs * variants
            total += cpu
            print(json.dumps({"cell": cell, "agent": agent, "us_per_step": round(us, 1),
                              "projected_cpu_s": round(cpu)}), flush=True)
    print(json.dumps({"path": path, "runs": runs, "run_length_s": run_length,
                      "variants": variants, "projected_cpu_h": round(total / 3600, 2),
                      "load_average": os.getloadavg()}), flush=True)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--agents", default="mpc,rql,sql")
    p.add_argument("--horizons", default="5,10")
    p.add_argument("--paths", default=",".join(PATHS))
    p.add_argument("--t-final", type=float, default=5.0)
    p.add_argument("--ablation", action="store_true",
                   help="time the ablation's cells on the first path and project the design")
    p.add_argument("--runs", type=int, default=10, help="--ablation: runs per cell")
    p.add_argument("--run-length", type=float, default=60.0, help="--ablation: t_final")
    p.add_argument("--variants", type=int, default=12,
                   help="--ablation: variants that run SLSQP")
    args = p.parse_args(argv)
    if args.ablation:
        project_ablation(args.paths.split(",")[0], args.t_final, args.runs, args.run_length,
                         args.variants)
        return 0
    print(json.dumps({"load_average": os.getloadavg()}), flush=True)
    for agent in args.agents.split(","):
        for N in args.horizons.split(","):
            for path in args.paths.split(","):
                us, s = time_run(["profile=rcognita", f"agent={agent}", f"horizon={N}",
                                  f"experiment.t_final={args.t_final}", *PATHS[path]])
                print(json.dumps({"agent": agent, "N": int(N), "path": path,
                                  "us_per_step": round(us, 1), "steps": s["steps"],
                                  "total_cost": s["total_cost"],
                                  "actor_iterations": round(s["solver"]["iterations_mean"], 2),
                                  "critic_failed": s["critic"]["failed"]}), flush=True)
    print(json.dumps({"load_average": os.getloadavg()}), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
