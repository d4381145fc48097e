"""`python -m predrl.tools.warmup [system ...]`: compile (and cache) the engine of each named
system (default: ENDI's, then the other built-in ones and the example) by a few steps of every
agent and solver, the way the test suite and the sweeps call it; prints `warmed <system> in
<s> s` as each is done. The test suite starts two of them in the background at its beginning
(tests/conftest.py), one per core (ENDI and the pendulum; the example and the kinematic robot),
while it runs the analysis tests, which need no engine, and waits for an engine before the
first test that needs it. A system is a conf/system/ name or `example`."""

from __future__ import annotations

import sys
import time

import numpy as np

EXAMPLE = "docs/example_system"  # the own-system example of a checkout (README, Other systems)


def system_overrides(system: str) -> list[str] | None:
    """The config overrides that choose `system`: a conf/system/ name, or `example` for the
    double integrator of docs/example_system/ (None outside a checkout, which has no example)."""
    from pathlib import Path

    if system != "example":
        return [f"system={system}"]
    ex = Path(__file__).resolve().parents[2] / EXAMPLE
    if not ex.is_dir():
        return None
    return ["system=double_integrator", f"hydra.searchpath=[file://{ex / 'conf'}]",
            f"system.module={ex / 'double_integrator.py'}"]


def is_warm(system: str) -> bool:
    """True when the closed loop of `system` is in numba's cache already (compiles nothing;
    `predrl.experiment.compiling.is_compiled`)."""
    from predrl.experiment.compiling import is_compiled
    from predrl.experiment.config import load_config
    from predrl.systems import module_of

    over = system_overrides(system)
    return over is None or is_compiled(module_of(load_config(over).system))


def warm(system: str) -> None:
    """Compile the engine of `system`: a conf/system/ name, or `example` for the double
    integrator of docs/example_system/ (in a checkout)."""
    from predrl.agents import Agent
    from predrl.episode import run_episode
    from predrl.experiment.config import load_config

    over = system_overrides(system)
    if over is None:
        return
    for agent in ("mpc", "rql", "sql"):
        for solver in ("fast", "slsqp"):
            cfg = load_config([*over, f"agent={agent}", f"agent.solver={solver}",
                               "experiment.t_final=0.03"])
            run_episode(cfg, 0)
            ag = Agent(cfg)
            x = ag.system.start_state(0.5)
            U = ag.center + 0.5 * ag.radius * np.ones((ag.horizon, ag.nu))
            ag.objective(x, U)
            ag.gradient(x, U)
            ag.plan(x)
    eng = ag.system.engine
    n = ag.horizon * ag.nu
    W = np.zeros((ag.horizon, ag.nu))
    eng.actor.model_hessian(x, x, W, ag.actor_settings, ag.work, np.empty((n, n)),
                            np.empty((n, n)))
    eng.model.plant_step(x, U[0], 0.01, ag.params, np.empty_like(x))


def main(argv: list[str] | None = None) -> int:
    # in the order the test suite needs them (the first engine tests, test_own_system,
    # test_readme, test_systems)
    import argparse

    from predrl.systems import BUILTIN

    ap = argparse.ArgumentParser(prog="python -m predrl.tools.warmup",
                                 description="compile (and cache) the engine of each system")
    ap.add_argument("systems", nargs="*", metavar="system",
                    help=f"{', '.join(BUILTIN)} or example (default: all, in the order the "
                         "test suite needs them)")
    names = (ap.parse_args(argv if argv is not None else sys.argv[1:]).systems
             or ["endi", "example", *(s for s in reversed(BUILTIN) if s != "endi")])
    for s in names:
        t0 = time.perf_counter()
        warm(s)
        # one line per system as it is done (the test suite waits for it: tests/conftest.py)
        print(f"warmed {s} in {time.perf_counter() - t0:.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
