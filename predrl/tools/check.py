"""`python -m predrl.tools.check system=<name> [overrides] [options]`: check a plugin module and run
short closed loops on it, one line per check (docs/plugin-checks.md).

1. The module, in this process, nothing compiled: the config composes; the system module
   imports (an error names its file and line); its names and sizes fit the contract
   (`predrl.contracts.system`); the config's system settings fit the module; start_state and
   goal_params give finite arrays of the right shape; each compiled function, called through
   its Python source on arrays of the engine's sizes, stays within them and writes every
   output entry; the rest of the config is valid.
2. Short closed loops of every agent × solver in plain Python (a subprocess with
   NUMBA_DISABLE_JIT=1: the whole engine runs as Python, numpy checks every index, and an
   error names the file and line it came from); seconds.
3. The same closed loops compiled with numba's bounds checking (a subprocess with
   NUMBA_BOUNDSCHECK=1 and a fresh numba cache folder, so that nothing compiled without the
   checks is reused; and without LLVM's optimisation, NUMBA_OPT=0, which compiles faster):
   an index out of range raises IndexError instead of reading or writing past an array.
   Compiles the engine for the system once: about 2 min of CPU.

The checks stop at the first failure. Exit codes: 0 every check passed, 2 the module or the
config failed a check (nothing compiled), 3 a closed loop failed.

    python -m predrl.tools.check system=pendulum
    python -m predrl.tools.check hydra.searchpath=[file:///abs/conf] system=double_integrator \\
        --agents mpc --solvers fast --steps 5
    python -m predrl.check hydra.searchpath=[file:///abs/conf] agent.module=/abs/mpcq.py \\
        --agents mpcq
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path

EXIT_OK, EXIT_MODULE, EXIT_LOOP = 0, 2, 3
PASS, FAIL = "ok  ", "FAIL"
PACKAGE_ROOT = Path(__file__).resolve().parents[2]  # the folder holding predrl/


class CheckFailed(Exception):
    """A check failed; the message is its one line."""


def line(status: str, name: str, detail: str) -> None:
    print(f"{status} {name}: {detail}", flush=True)


# ----------------------------------------------------------------------------- module checks

def _config_error(key, value, rule):
    raise CheckFailed(f"{key}={value!r}: {rule}")


def system_checks(state: dict):
    """The checks of the system module, in order: (name, function of `state` returning the
    detail of an ok line, raising CheckFailed or SystemModuleError on a failure). `state`
    holds the composed config under "cfg"; the checks add "module"."""
    from predrl.contracts import system as contract
    from predrl.engine.binding import load_module
    from predrl.systems import check_functions, check_settings

    def imports(st):
        st["module"] = load_module(str(st["cfg"].system.module))
        return contract.where(st["module"])

    def names(st):
        m = st["module"]
        contract.check_names(m)
        return (f"NAME {m.NAME!r}, NX = {m.NX} ({', '.join(m.STATE_NAMES)}), NU = {m.NU} "
                f"({', '.join(m.ACTION_NAMES)}), PARAMS ({', '.join(m.PARAMS)}), START "
                f"({', '.join(m.START)}), GOAL ({', '.join(m.GOAL)})")

    def settings(st):
        check_settings(st["cfg"], st["module"], _config_error)
        return ("system.name, params, start, goal, action_bounds, agent.initial_action and "
                "cost.R fit the module")

    def start(st):
        m, s = st["module"], st["cfg"].system
        xs = contract.start_states(m, {k: float(s.start[k]) for k in m.START})
        return f"shape ({m.NX},), finite, at {len(xs)} draws in [0, 2π)"

    def goal(st):
        m, s = st["module"], st["cfg"].system
        g = contract.goal_parameters(m, {k: float(s.goal[k]) for k in m.GOAL})
        return f"{g.tolist()}"

    def functions(st):
        check_functions(st["cfg"], st["module"], _config_error)
        m = st["module"]
        fs = [f for f in contract.COMPILED if f != "euler_curvature"
              or (getattr(m, "HAS_CURVATURE", False) and hasattr(m, f))]
        return (f"{', '.join(fs)} called in plain Python at 2 start states x 3 actions: "
                "indices in range, every output written and finite")

    return [("system module imports", imports), ("names and sizes", names),
            ("config fits the module", settings), ("start_state", start),
            ("goal_params", goal), ("compiled functions, in plain Python", functions)]


# The plugin kinds whose modules are checked, in this order; the closed loops then run them
# together. Each agent is checked against its contract (`predrl.contracts.agent`) when its
# config is loaded for its closed loops (a failure is the loop's one FAIL line).
PLUGINS = (("system", system_checks),)


def module_checks(overrides: list[str], agent: str | None = None) -> dict | None:
    """Run the checks of every plugin module and of the config (with `agent`, the first
    agent of the closed loops, if given), one line each; the state (config, modules) if all
    passed, else None."""
    from predrl.experiment.config import ConfigError, compose_config, validate

    try:
        from predrl.experiment.cli import _one_line

        cfg = compose_config([*overrides, *([f"agent={agent}"] if agent else [])])
    except Exception as e:  # noqa: BLE001  (Hydra's composition errors)
        line(FAIL, "config composes", _one_line(e))
        return None
    line(PASS, "config composes", f"system={cfg.system.name}, module {cfg.system.module}")
    state = {"cfg": cfg}
    for _kind, checks in PLUGINS:
        for name, fn in checks(state):
            try:
                detail = fn(state)
            except (CheckFailed, ValueError) as e:
                line(FAIL, name, str(e).replace("\n", " "))
                return None
            line(PASS, name, detail)
    try:
        validate(cfg)
    except ConfigError as e:
        line(FAIL, "whole config", str(e))
        return None
    line(PASS, "whole config", "valid")
    return state


# ----------------------------------------------------------------------------- closed loops

MODES = {
    "python": ("closed loop in plain Python", {"NUMBA_DISABLE_JIT": "1"}),
    "compiled": ("closed loop compiled, bounds checked", {"NUMBA_BOUNDSCHECK": "1"}),
}


def _where(e: BaseException, module_file: str | None) -> str:
    """` at <file>:<line> (<code>)`: the innermost frame of the module's file in e's
    traceback, else the innermost frame; '' without one."""
    frames = traceback.extract_tb(e.__traceback__)
    mine = [f for f in frames if module_file and Path(f.filename).resolve() == Path(module_file)]
    fr = (mine or frames)[-1] if frames else None
    return f" at {fr.filename}:{fr.lineno} ({(fr.line or '').strip()})" if fr else ""


def loop_child(spec: dict) -> int:
    """The closed loops of `spec` in this process (numba configured by the environment):
    one line per agent × solver; EXIT_LOOP at the first that raises."""
    from predrl.contracts.system import where
    from predrl.episode import run_episode
    from predrl.experiment.config import compose_config, load_config
    from predrl.systems import module_of

    title = MODES[spec["mode"]][0]
    base = compose_config(spec["overrides"])
    t_final = spec["steps"] * float(base.sampling_time)
    module_file = where(module_of(base.system))
    first = True
    for agent in spec["agents"]:
        for solver in spec["solvers"]:
            name = f"{title} {agent}/{solver}"
            t0 = time.perf_counter()
            try:
                cfg = load_config([*spec["overrides"], f"agent={agent}", f"agent.solver={solver}",
                                   f"experiment.t_final={t_final!r}", "log.interval=0"])
                df, s = run_episode(cfg, 0)
            except Exception as e:  # noqa: BLE001  (reported, one line)
                msg = str(e).strip().splitlines()[0] if str(e).strip() else ""
                hint = ""
                if spec["mode"] == "compiled" and isinstance(e, IndexError):
                    hint = ("; a compiled function read or wrote past the end of an array "
                            "(numba gives no line: see docs/plugin-checks.md)")
                line(FAIL, name, f"{type(e).__name__}{': ' + msg if msg else ''}"
                     f"{_where(e, module_file) if spec['mode'] == 'python' else ''}{hint}")
                return EXIT_LOOP
            dt = time.perf_counter() - t0
            took = f"{dt:.1f} s" + (", compiling the engine" if first and
                                    spec["mode"] == "compiled" else "")
            first = False
            cost = s["total_cost"]
            if not math.isfinite(cost) and s["status"] == "ok":
                line(FAIL, name, f"{s['steps']} steps, status ok but total cost {cost}")
                return EXIT_LOOP
            line(PASS, name, f"{s['steps']} steps, status {s['status']}, total cost "
                 f"{cost:.6g}, {len(df)} rows ({took})")
    return EXIT_OK


def run_loops(mode: str, overrides: list[str], agents, solvers, steps: int,
              cache: str | None) -> int:
    """`loop_child` in a subprocess whose environment sets numba up for `mode`, in a numba
    cache folder of its own (`cache`, else a fresh temporary one, removed after)."""
    from predrl.engine.fingerprint import CACHE_ENV

    env = dict(os.environ)
    env.pop("NUMBA_DISABLE_JIT", None)
    env.pop("NUMBA_BOUNDSCHECK", None)
    env.update(MODES[mode][1])
    env["PYTHONPATH"] = os.pathsep.join([str(PACKAGE_ROOT),
                                         *filter(None, [env.get("PYTHONPATH")])])
    tmp = None
    if cache is None:
        tmp = tempfile.mkdtemp(prefix=f"predrl-check-{mode}-")
        if mode == "compiled":
            # without LLVM's optimisation: the loops are short, and the compile takes about a
            # quarter less CPU (measured on the pendulum: 124 s against 159 s); the engine so
            # compiled cannot be cached, so not with a kept cache folder
            env["NUMBA_OPT"] = "0"
    env[CACHE_ENV] = cache or tmp
    spec = {"mode": mode, "overrides": overrides, "agents": list(agents),
            "solvers": list(solvers), "steps": steps}
    try:
        proc = subprocess.Popen([sys.executable, "-m", "predrl.tools.check", "--loop-child",
                                 json.dumps(spec)], env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        failed = False
        for ln in proc.stdout:
            failed |= ln.startswith(FAIL)
            print(ln, end="", flush=True)
        err = proc.stderr.read()
        rc = proc.wait()
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    if rc != 0 and not failed:
        last = [ln for ln in err.strip().splitlines() if ln.strip()][-1:] or [f"exit code {rc}"]
        line(FAIL, MODES[mode][0], f"the subprocess ended with exit code {rc}: {last[0]}")
    return EXIT_OK if rc == 0 else EXIT_LOOP


# ----------------------------------------------------------------------------- entry point

def _agents_on(overrides) -> tuple[str, ...]:
    """The built-in agents that run on the overrides' system (all, if it cannot be loaded:
    the module checks then say why)."""
    from predrl.agents.spec import NAMES, names_on
    from predrl.experiment.config import compose_config
    from predrl.systems import module_of

    try:
        return names_on(module_of(compose_config(list(overrides)).system))
    except Exception:  # noqa: BLE001
        return NAMES


def parse_args(argv):
    from predrl.agents.spec import NAMES as AGENTS
    from predrl.studies.baseline import SOLVERS

    p = argparse.ArgumentParser(prog="python -m predrl.tools.check",
                                description=__doc__.splitlines()[0])
    p.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. system=pendulum")
    p.add_argument("--agents", default=None,
                   help=f"comma-separated, of {', '.join(AGENTS)} (default: all that run on the "
                        "system; calf needs its nominal policy) or your own "
                        "(its conf/agent/<name>.yaml on hydra.searchpath)")
    p.add_argument("--solvers", default=",".join(SOLVERS),
                   help=f"comma-separated, of {', '.join(SOLVERS)} (default: all)")
    p.add_argument("--steps", type=int, default=10,
                   help="control steps per closed loop (>= 2; default 10)")
    p.add_argument("--no-compiled", action="store_true",
                   help="skip the compiled, bounds-checked loops (no compile)")
    p.add_argument("--cache", default=None,
                   help="numba cache folder of the bounds-checked engine, kept between checks "
                        "(use it for nothing else); default: a fresh temporary one")
    args = p.parse_intermixed_args(argv)
    if args.agents is None:
        args.agents = ",".join(_agents_on(args.overrides))
    args.agents = [a for a in args.agents.split(",") if a]
    args.solvers = [s for s in args.solvers.split(",") if s]
    own = any(o.startswith("hydra.searchpath=") for o in args.overrides)
    for key, got, allowed in (("--agents", args.agents, None if own else AGENTS),
                              ("--solvers", args.solvers, SOLVERS)):
        bad = [v for v in got if allowed is not None and v not in allowed]
        if bad or not got:
            names = ", ".join(allowed or AGENTS)
            p.error(f"{key} {','.join(bad) or '(none)'}: allowed are {names}"
                    + (", or an agent of your own on hydra.searchpath" if key == "--agents"
                       else ""))
    if args.steps < 2:
        p.error(f"--steps {args.steps}: must be >= 2")
    picked = [o for o in args.overrides if o.split("=", 1)[0] in ("agent", "agent.solver")]
    if picked:
        p.error(f"{' '.join(picked)}: choose agents and solvers with --agents and --solvers")
    return args


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["--loop-child"]:
        return loop_child(json.loads(argv[1]))
    args = parse_args(argv)
    if module_checks(args.overrides, args.agents[0]) is None:
        return EXIT_MODULE
    rc = run_loops("python", args.overrides, args.agents, args.solvers, args.steps, None)
    if rc or args.no_compiled:
        return rc
    print(f"compiling the engine with bounds checking in "
          f"{'a fresh numba cache' if args.cache is None else args.cache} (a few minutes "
          "the first time)", flush=True)
    return run_loops("compiled", args.overrides, args.agents, args.solvers, args.steps,
                     args.cache)


if __name__ == "__main__":
    raise SystemExit(main())
