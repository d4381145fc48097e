"""Old against new speed choices, side by side in one process (docs/speed.md): µs per control
step of run 0's compiled closed loop and the actor's iterations per step, for each agent and
horizon, under today's defaults and under `agent.hessian=modified agent.critic.eigen=jacobi`
(the bench's `_time_loop`), and the critic alone (`_time_critic`) for RQL and SQL."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd

from predrl.tools.bench import _cpu_model, _markdown, _time_critic, _time_loop

# the variants compared: name -> overrides
VARIANTS = {
    "old": [],
    "new": ["agent.hessian=modified", "agent.critic.eigen=jacobi"],
}
BASE = ["sampling_time=0.01", "step_multiplier=2"]


def _row(agent: str, N: int, t_final: float, repeats: int) -> dict:
    """One agent × horizon row: old and new µs per step, iterations per step, critic µs."""
    row: dict = {"agent": agent, "N": N}
    common = [*BASE, f"agent={agent}", f"horizon={N}", f"experiment.t_final={t_final}"]
    for name, extra in VARIANTS.items():
        us, _, s = _time_loop([*common, *extra], repeats=repeats)
        row[f"{name}_us"] = round(us, 2)
        row[f"{name}_iters"] = round(s["solver"]["iterations_mean"], 2)
        if agent != "mpc":
            row[f"{name}_critic_us"] = round(_time_critic([*common, *extra], repeats), 2)
    return row


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--agents", nargs="+", default=["mpc", "rql", "sql"])
    p.add_argument("--horizons", type=int, nargs="+", default=[5, 10])
    p.add_argument("--t-final", type=float, default=60.0, help="seconds of run 0 timed")
    p.add_argument("--repeats", type=int, default=3, help="best of this many loops")
    p.add_argument("--out", default="results/bench/speed.md")
    args = p.parse_args(argv)
    rows = []
    for agent in args.agents:
        for N in args.horizons:
            rows.append(_row(agent, N, args.t_final, args.repeats))
            print(rows[-1], file=sys.stderr, flush=True)
    df = pd.DataFrame(rows)
    text = (f"machine: {_cpu_model()}; δ = 0.01 s, s = 2; run 0 over {args.t_final:g} s, best "
            f"of {args.repeats}; old: the defaults, new: {' '.join(VARIANTS['new'])}\n\n"
            + _markdown(df))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
