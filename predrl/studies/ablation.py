"""`python -m predrl.studies.ablation`: which reproduction choice decides each of the paper's
claims.

Starting from `profile=paper`, every reproduction switch is set to rcognita's value one at a
time; starting from `profile=rcognita`, each is set back to predrl's value one at a time; and
both profiles are run with the critic frozen at its initial weights (the control for "does
learning add anything"). Every variant runs the cells that decide the claims, for the three
agents: N = 1…10 at δ = 0.01, s = 2; δ ∈ {0.001, 0.005, 0.01, 0.015, 0.02} at s = 2, N = 5;
s ∈ {2, …, 6} at δ = 0.01, N = 5. All runs go to one study, results/paper/ablation (one
experiment per variant, agent and cell; the variant's name is the config key `variant`), then
`python -m analysis` analyses it per variant and `analysis.ablation` tabulates the verdicts.

    python -m predrl.studies.ablation --side paper       # results/paper/ablation (10 runs x 60 s)
    python -m predrl.studies.ablation --side rcognita  # results/paper/ablation-rcognita (10 x 60 s)
    python -m predrl.studies.ablation [--root results/paper] [--runs 10] [--t-final 120]
                              [--variants a,b] [--cells horizon=3,...] [--quick] [overrides]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time

from predrl.experiment import progress
from predrl.experiment.config import load_config
from predrl.studies import QUICK, quick_text
from predrl.studies.baseline import AGENTS, BASELINE

# Each reproduction switch as the overrides that give rcognita's behaviour (README,
# "Reproduction choices"; conf/profile/rcognita.yaml holds all of them at once).
SWITCHES: dict[str, list[str]] = {
    "critic_optimizer": [  # SLSQP on the TD cost from the initial weights, box [0, 1e3]
        "agent.critic.optimizer=slsqp", "agent.critic.slsqp.restart=initial",
        "agent.critic.slsqp.tol=1e-7", "agent.critic.slsqp.max_iter=200",
        "agent.critic.slsqp.gradient=numerical", "agent.critic.weight_min=0",
        "agent.critic.weight_max=1000", "agent.critic.ridge=0"],
    "critic_data": ["agent.critic.data=oldest", "agent.critic.buffer_rows=200"],
    "td_pair": ["agent.critic.pair=previous_action"],
    "psd_projection": ["agent.critic.psd_projection=false"],
    "actor": [  # SLSQP, numerical gradients, physical units, cold start, no fallback
        "agent.solver=slsqp", "agent.warm_start=false", "agent.max_iter=300",
        "agent.fallback=false", "agent.slsqp.gradient=numerical",
        "agent.slsqp.variables=physical", "agent.slsqp.ftol=1e-7"],
    "plant": ["plant.integrator=rk45"],
    "clock": ["plant.clock=rcognita"],
    "predictor_start": ["agent.predictor_start=stale"],
    "cost_bookkeeping": ["plant.cost=integrator"],
}
CRITIC_SWITCHES = ("critic_optimizer", "critic_data", "td_pair", "psd_projection")
FROZEN = ["agent.critic.learning=false"]


def paper_values(overrides: list[str]) -> list[str]:
    """The same keys at the paper profile's values (schema defaults)."""
    from omegaconf import OmegaConf

    cfg = load_config(["profile=paper"])
    out = []
    for o in overrides:
        key = o.split("=", 1)[0]
        v = OmegaConf.select(cfg, key)
        out.append(f"{key}={'null' if v is None else v}")
    return out


def variants() -> dict[str, list[str]]:
    """name -> overrides, in the order of the report."""
    out = {"paper": ["profile=paper"]}
    for name, ovr in SWITCHES.items():
        out[f"paper+{name}"] = ["profile=paper", *ovr]
    out["paper+frozen_critic"] = ["profile=paper", *FROZEN]
    out["rcognita"] = ["profile=rcognita"]
    for name, ovr in SWITCHES.items():
        out[f"rcognita-{name}"] = ["profile=rcognita", *paper_values(ovr)]
    out["rcognita+frozen_critic"] = ["profile=rcognita", *FROZEN]
    return out


LINES = {  # the cells, as three lines through the baseline (δ = 0.01, s = 2, N = 5)
    "horizon": [f"horizon={n}" for n in range(1, 11)],
    "sampling_time": [f"sampling_time={d}" for d in (0.001, 0.005, 0.015, 0.02)],
    "step_multiplier": [f"step_multiplier={s}" for s in (3, 4, 5, 6)],
}


# The two sides as committed in results/paper: study, variants, runs, length, cells (None: all).
# Both sides run the same design (all 18 cells, 10 runs x 60 s). The rcognita side does not run
# rcognita-cost_bookkeeping: the bookkeeping changes no trajectory, so analysis.ablation derives
# it from the rcognita runs' other stored sum. That side takes about 4.7 hours on 2 cores (the
# paper side 35 min): its SLSQP actor and critic, compiled, take 0.3-2.5 ms a step (predrl's
# loop 5-30 µs): docs/rcognita-speed.md.
SIDES = {
    "paper": ("ablation", ["paper", *(f"paper+{n}" for n in SWITCHES if n != "actor"
                                      and n != "critic_optimizer"), "paper+frozen_critic"],
              10, 60.0, None),
    "rcognita": ("ablation-rcognita",
                 ["paper", "paper+actor", "paper+critic_optimizer", "rcognita",
                  "rcognita+frozen_critic",
                  *(f"rcognita-{n}" for n in SWITCHES if n != "cost_bookkeeping")],
                 10, 60.0, None),
}


def cells() -> list[list[str]]:
    return [[c] for line in LINES.values() for c in line]


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--root", default="results/paper")
    p.add_argument("--side", choices=sorted(SIDES),
                   help="one committed side's study, variants, runs, length and cells "
                        "(explicit options still win)")
    p.add_argument("--runs", type=int)
    p.add_argument("--t-final", type=float)
    p.add_argument("--variants", help="comma-separated variant names (default: all)")
    p.add_argument("--quick", action="store_true",
                   help=f"{quick_text()}, into <root>/ablation-quick")
    p.add_argument("--n-jobs", type=int, default=2)
    p.add_argument("--study", help="study folder name under --root (default: ablation)")
    p.add_argument("--agents", default=",".join(AGENTS), help="comma-separated agents")
    p.add_argument("--cells", help="comma-separated cells, e.g. horizon=3,sampling_time=0.02 "
                   "(default: all three lines)")
    p.add_argument("overrides", nargs="*")
    a = p.parse_args(argv)
    side = SIDES.get(a.side)
    if side is not None:
        a.study = a.study or side[0]
        a.variants = a.variants or ",".join(side[1])
        a.runs = a.runs if a.runs is not None else side[2]
        a.t_final = a.t_final if a.t_final is not None else side[3]
        a.cells = a.cells or (",".join(side[4]) if side[4] else None)
    a.runs = 10 if a.runs is None else a.runs
    a.t_final = 120.0 if a.t_final is None else a.t_final
    known = variants()
    if a.variants:
        names = a.variants.split(",")
        bad = [n for n in names if n not in known]
        if bad:
            p.error(f"unknown variant {', '.join(bad)}: allowed are {', '.join(known)}")
        a.names = names
    else:
        a.names = list(known)
    a.agent_list = a.agents.split(",")
    if any(x not in AGENTS for x in a.agent_list):
        p.error(f"unknown agent in {a.agents}: allowed are {', '.join(AGENTS)}")
    a.cell_list = [[c] for c in a.cells.split(",")] if a.cells else cells()
    return a


def main(argv=None) -> int:
    from predrl.experiment.runner import run_experiment

    a = parse_args(argv)
    study = (a.study or "ablation") + ("-quick" if a.quick else "")
    runs, t_final = (QUICK["runs"], QUICK["t_final"]) if a.quick else (a.runs, a.t_final)
    table = variants()
    common = [f"results_dir={a.root}", f"study={study}", f"experiment.runs={runs}",
              f"experiment.t_final={t_final}", f"runner.n_jobs={a.n_jobs}",
              "runner.progress=false", *a.overrides]
    t0 = time.perf_counter()
    failed = 0

    def steps(cell):  # control steps of one experiment, for the overall progress bar
        dt = next((float(c.split("=", 1)[1]) for c in cell if c.startswith("sampling_time=")),
                  float(BASELINE["sampling_time"]))
        return runs * max(1, round(t_final / dt))

    overall = progress.Overall(len(a.names) * len(a.agent_list)
                               * sum(map(steps, a.cell_list)), desc="ablation")
    for name in a.names:
        tv = time.perf_counter()
        for agent in a.agent_list:
            for cell in a.cell_list:
                cfg = load_config([f"agent={agent}", *table[name], *cell, *common,
                                   f"variant={name}"])
                res = run_experiment(cfg)
                failed += sum(1 for r in res.runs if r.get("status") == "failed")
                overall.advance(steps(cell))
        overall.bar.write(f"{name}: {time.perf_counter() - tv:.1f} s")
    overall.close()
    print(f"ablation: {time.perf_counter() - t0:.1f} s, {failed} failed runs", flush=True)
    root = f"{a.root}/{study}"
    rc = subprocess.call([sys.executable, "-m", "analysis", root, "--no-trajectories"])
    rc2 = subprocess.call([sys.executable, "-m", "analysis.ablation", root])
    return 10 + min(failed, 100) if failed else (rc or rc2)


if __name__ == "__main__":
    raise SystemExit(main())
