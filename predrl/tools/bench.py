"""Benchmark: microseconds per control step for each agent × solver, fast vs slsqp.

Both solvers run the same closed loop (run 0 of the default experiment, δ = 0.01, s = 2) over
the same first `--window` seconds, in this process; `fast` is also timed over a whole run
(`--long`, 600 s). What is timed is the compiled closed loop (`engine.loop.episode`); the per-run
setup around it (config to arrays, the trajectory table) is timed apart and reported once per
row, as it does not grow with the run. For RQL and SQL the critic's share of a step (the same
for both solvers) is timed by replaying the critic on the fast run's applied pairs
(`engine.critic.critic_replay`). Prints a Markdown table and writes it to results/bench/ (bench.md
and bench.csv).

    python -m predrl.tools.bench [--window 3] [--long 600] [--horizons 3 5 10] [--out results/bench]
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from predrl.agents import WORK, Agent
from predrl.episode import simulate, start_angle
from predrl.experiment.config import load_config
from predrl.store.runformat import format_value
from predrl.studies.baseline import BASELINE
from predrl.systems import from_config
from predrl.tools import bench_casadi

# the agent of docs/example_agent/ (a module from outside the package), timed beside the
# built-in ones when the checkout has it
EXAMPLE_AGENT = "mpcq"
_EXAMPLE_DIR = Path(__file__).resolve().parents[2] / "docs" / "example_agent"


def agent_overrides(agent: str) -> list[str]:
    """The overrides that choose `agent`: its config group, and for the example agent its
    conf folder on hydra.searchpath and its module."""
    if agent == EXAMPLE_AGENT:
        return [f"hydra.searchpath=[file://{_EXAMPLE_DIR / 'conf'}]", f"agent={agent}",
                f"agent.module={_EXAMPLE_DIR / 'mpcq.py'}"]
    return [f"agent={agent}"]


def default_agents(system: str = "endi") -> list[str]:
    """Every built-in agent that runs on `system` (calf: where it has a nominal policy), and
    the example agent if the checkout has it."""
    from predrl.agents.spec import names_on
    from predrl.systems import module_of

    names = names_on(module_of(load_config([f"system={system}"]).system))
    return [*names, *([EXAMPLE_AGENT] if (_EXAMPLE_DIR / "mpcq.py").is_file() else [])]


def time_episode(cfg, one_step, x0, repeats: int, clock=time.perf_counter) -> tuple:
    """Best of `repeats` of the compiled closed loop of cfg from x0 and, apart, of the per-run
    setup (`simulate` of the short run one_step), in seconds of `clock`; with the last
    loop's `EpisodeResult`."""
    loop = setup = float("inf")
    for _ in range(repeats):
        agent = Agent(cfg)
        settings, episode = agent.settings(cfg), agent.system.engine.loop.episode
        t0 = clock()
        res = episode(x0, *settings)
        t1 = clock()
        simulate(one_step, x0)
        t2 = clock()
        loop, setup = min(loop, t1 - t0), min(setup, t2 - t1)
    return loop, setup, res


def _time_loop(overrides: list[str], repeats: int) -> tuple[float, float, dict]:
    """µs per control step of the compiled closed loop of run 0 (best of `repeats`), ms of
    the per-run setup around it (`simulate` of a 1–2 step run, best of the same repeats), the
    run's summary, with "work": the actor's work per control step (`Agent.WORK`, from the
    loop's `EpisodeStats`)."""
    cfg = load_config(overrides)
    x0 = from_config(cfg).start_state(start_angle(cfg.experiment.seed, 0))
    _, summary = simulate(cfg, x0)  # compile / load the cached engine outside the timing
    one_step = load_config([*overrides, f"experiment.t_final={1.5 * cfg.sampling_time}"])
    loop, setup, res = time_episode(cfg, one_step, x0, repeats)
    steps = max(int(res.steps), 1)
    summary["work"] = {k: getattr(res.stats, k) / steps for k in WORK}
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


def _time_casadi(overrides: list[str], repeats: int) -> dict:
    """The CasADi + IPOPT anchor over the closed loop of `overrides` (run 0): µs per control
    step of the whole loop (best of `repeats`), of IPOPT's calls alone, IPOPT's iterations
    per step (mean, max) and its unsuccessful steps by return status (of the best repeat)."""
    cfg = load_config(overrides)
    x0 = from_config(cfg).start_state(start_angle(cfg.experiment.seed, 0))
    n_steps = int(round(cfg.experiment.t_final / cfg.sampling_time))
    mpc = bench_casadi.CasadiMPC(cfg)  # the NLP is built once, outside the timing
    mpc.loop(x0, 2)  # first calls outside the timing
    best = None
    for _ in range(repeats):
        res = mpc.loop(x0, n_steps)
        if best is None or res["us_per_step"] < best["us_per_step"]:
            best = res
    return best


def _anchor_rows(args, base: list[str], fast: dict) -> list[dict]:
    """The anchor table: predrl's MPC (fast) against CasADi + IPOPT per horizon, over the same
    window of run 0; "not installed" without casadi."""
    rows = []
    for N in args.horizons:
        row = {"N": N, "fast_us": fast[N]["us"], "fast_iters": fast[N]["iters"],
               "casadi_us": "not installed", "casadi/fast": None, "ipopt_us": None,
               "eval_us": None, "ipopt_iters": None, "ipopt_iters_max": None, "ipopt_failed": None}
        if bench_casadi.available():
            res = _time_casadi(base + ["agent=mpc", f"horizon={N}",
                                       f"experiment.t_final={args.window}"], repeats=3)
            failed = sum(res["failures"].values())
            row.update({
                "casadi_us": round(res["us_per_step"], 1),
                "casadi/fast": round(res["us_per_step"] / fast[N]["us"], 1),
                "ipopt_us": round(res["solver_us_per_step"], 1),
                "eval_us": round(res["eval_us_per_step"], 1),
                "ipopt_iters": round(float(res["iters"].mean()), 2),
                "ipopt_iters_max": int(res["iters"].max()),
                "ipopt_failed": f"{failed}/{len(res['iters'])}" + (
                    " (" + ", ".join(f"{k}: {v}" for k, v in res["failures"].items()) + ")"
                    if failed else "")})
        rows.append(row)
        print(rows[-1], flush=True)
    return rows


def _on_system(agents: list[str], system: str) -> list[str]:
    """Of `agents`, those that run on `system`; with the default agents (ENDI's, which has no
    nominal policy) also the certified built-in ones (CALF) that run on it."""
    from predrl.agents.spec import BUILTIN, names_on, runs_on
    from predrl.systems import module_of

    mod = module_of(load_config([f"system={system}"]).system)
    keep = [a for a in agents if a not in BUILTIN or runs_on(BUILTIN[a], mod)]
    if agents != default_agents():
        return keep
    return keep + [n for n in names_on(mod) if BUILTIN[n].certificate and n not in keep]


def _system_rows(args, base: list[str]) -> list[dict]:
    """The systems table: every agent at N = 5 on each of `args.systems`."""
    from predrl.systems import module_of, option

    rows = []
    for system in args.systems:
        t_long = option(module_of(load_config([f"system={system}"]).system),
                        "STUDY_SIZE")["t_final"]
        for agent in _on_system(args.agents, system):
            common = base + [f"system={system}", *agent_overrides(agent), "horizon=5",
                             "agent.solver=fast"]
            us, _, s = _time_loop(common + [f"experiment.t_final={args.window}"], repeats=10)
            us_long, _, sl = _time_loop(common + [f"experiment.t_final={t_long}"], repeats=1)
            rows.append({"system": system, "agent": agent, "fast_us": round(us, 2),
                         "iters": round(s["solver"]["iterations_mean"], 2),
                         "t_long_s": t_long, "fast_long_us": round(us_long, 2),
                         "iters_long": round(sl["solver"]["iterations_mean"], 2),
                         "parked_long": sl["parked"]})
            print(rows[-1], flush=True)
    return rows


def _markdown(df: pd.DataFrame) -> str:
    def cell(v) -> str:
        return "–" if v is None or v != v else str(v)  # not applicable (MPC: no critic)

    return "\n".join(["| " + " | ".join(df.columns) + " |", "|" + "---|" * len(df.columns)]
                     + ["| " + " | ".join(cell(v) for v in r) + " |"
                        for r in df.itertuples(index=False)])


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--window", type=float, default=3.0,
                   help="seconds of closed loop timed for both solvers (default 3)")
    p.add_argument("--long", type=float, default=600.0,
                   help="seconds of the whole run timed for fast (default 600)")
    p.add_argument("--horizons", type=int, nargs="+", default=[3, 5, 10])
    p.add_argument("--agents", nargs="+", default=default_agents(),
                   help=f"default: {' '.join(default_agents())}")
    p.add_argument("--systems", nargs="*", default=["kinematic", "pendulum"],
                   help="other systems timed at N = 5 (the systems table); none: skip it")
    p.add_argument("--out", default="results/bench")
    return p.parse_args(argv)


def _time_cell(args, base: list[str], agent: str, N: int, fast_mpc: dict) -> tuple[dict, dict]:
    """One agent x horizon cell: the row of the table and the fast solver's work per step
    (`fast_mpc[N]` gets MPC's fast time for the anchor table)."""
    common = base + [*agent_overrides(agent), f"horizon={N}"]
    window = common + [f"experiment.t_final={args.window}"]
    fast_us, setup_ms, fs = _time_loop(window + ["agent.solver=fast"], repeats=10)
    if agent == "mpc":
        fast_mpc[N] = {"us": round(fast_us, 2),
                       "iters": round(fs["solver"]["iterations_mean"], 2)}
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
    if Agent(load_config(window)).uses_critic:
        critic_us = _time_critic(window + ["agent.solver=fast"], repeats=20)
        row["critic_us"] = round(critic_us, 2)
        if fast_us > critic_us:
            row["actor slsqp/fast"] = round(
                (slsqp_us - critic_us) / (fast_us - critic_us), 1)
    else:
        row["actor slsqp/fast"] = row["slsqp/fast"]
    work = {"agent": agent, "N": N, "iterations": row["fast_long_iters"],
            **{k: round(v, 2) for k, v in s["work"].items()}}
    return row, work


def _report(args, base: list[str], rows: list[dict], work: list[dict], fast_mpc: dict):
    """(bench.md's text, the tables: cells, work, anchor or None, systems or None)."""
    df = pd.DataFrame(rows)
    head = (f"machine: {os.cpu_count()} cores, {_cpu_model()}; δ = 0.01 s, s = 2; µs per "
            f"control step of the compiled loop, fast and slsqp over the first {args.window:g} s "
            f"of run 0 (best of 10 for fast, of 3 for slsqp), fast also over {args.long:g} s "
            f"(fast_long_*); critic_us: the critic's share of a step (the same for both "
            f"solvers), replayed on the fast window's applied pairs (best of 20); actor "
            f"slsqp/fast: the ratio without it; setup_ms: per-run setup outside the loop "
            f"(config to arrays, trajectory table)")

    table = _markdown(df)
    text = head + "\n\n" + table + "\n"
    work_df = pd.DataFrame(work)
    text += (f"\nThe fast solver's work per control step over the {args.long:g} s runs "
             "(fast_long_*): iterations; objective evaluations (each with its gradient); "
             "Hessian builds; box QPs solved, their active-set iterations (one Cholesky "
             "factorization each) and the QPs that failed (a model not positive-definite on "
             "the free set)\n\n" + _markdown(work_df) + "\n")
    anchor = None
    if "mpc" in args.agents:
        anchor = pd.DataFrame(_anchor_rows(args, base, fast_mpc))
        text += ("\nThe anchor: MPC as a CasADi + IPOPT NLP (`predrl.tools.bench_casadi`: single "
                 "shooting, exact Hessian, warm start from the previous solution and bound "
                 "multipliers shifted by one step, mu_init 1e-4, tol 1e-8) in the same closed "
                 f"loop on predrl's plant over the same first {args.window:g} s of run 0 (best "
                 "of 3); casadi_us: the whole step, ipopt_us: inside the solver call, "
                 "eval_us: of that, CasADi's evaluations of J, gradient and Hessian; "
                 "ipopt_failed: steps not ending in IPOPT's success; fast_iters: the fast "
                 "solver's iterations per step\n\n" + _markdown(anchor) + "\n")
    systems = None
    if args.systems:
        systems = pd.DataFrame(_system_rows(args, base))
        text += ("\nOther systems (docs/systems.md): µs per control step of the fast "
                 f"solver at N = 5, over the first {args.window:g} s of run 0 (best of 10) and "
                 "over the whole run of the system's committed studies (STUDY_SIZE t_final; "
                 "*_long), with the solver's iterations per step\n\n" + _markdown(systems) + "\n")
    return text, df, work_df, anchor, systems


def main(argv: list[str] | None = None) -> int:
    args = _parse_args(argv)
    base = [f"{k}={format_value(BASELINE[k])}" for k in ("sampling_time", "step_multiplier")]
    base.append("log.interval=1")
    rows, work, fast_mpc = [], [], {}
    from tqdm.auto import tqdm

    cells = [(agent, N) for agent in args.agents for N in args.horizons]
    bar = tqdm(cells, desc="bench", unit="cell", file=sys.stderr, dynamic_ncols=True,
               bar_format="{desc}: {n_fmt}/{total_fmt} cells |{bar}| "
                          "[{elapsed} elapsed, {remaining} left]")
    for agent, N in bar:
        row, w = _time_cell(args, base, agent, N, fast_mpc)
        rows.append(row)
        work.append(w)
        bar.write(str(rows[-1]))
    text, df, work_df, anchor, systems = _report(args, base, rows, work, fast_mpc)
    out = Path(args.out)
    print()
    print(text, end="")
    out.mkdir(parents=True, exist_ok=True)
    df.to_csv(out / "bench.csv", index=False)
    work_df.to_csv(out / "work.csv", index=False)
    if systems is not None:
        systems.to_csv(out / "systems.csv", index=False)
    if anchor is not None:
        anchor.to_csv(out / "casadi.csv", index=False)
    (out / "bench.md").write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
