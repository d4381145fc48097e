"""`python -m predrl.studies.paper`: the paper's three studies at full size into results/paper/
(and,
with `--studies ... sensitivity`, the solver-sensitivity study), then the analysis: one
REPORT.md per study and a combined results/paper/REPORT.md.

Each study runs as its own `python -m predrl` process (resumable: a rerun reuses every stored
run); the wall time of each is written to <root>/timings.json and shown in the combined report.
The studies share <root>, so an experiment they have in common (the baseline δ = 0.01, s = 2,
N = 5 of each agent) is computed by the first and linked into the others (`runner.share_runs`).

    python -m predrl.studies.paper [--root results/paper] [--studies sampling step horizon]
                           [--system endi] [--quick] [overrides ...]

`--system kinematic` (or pendulum, or any conf/system/ name) runs the studies on that system
into <root>/<system>/ (default root results/paper), at the size its module's STUDY_SIZE gives
(runs, t_final), then its own combined report <root>/<system>/REPORT.md.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from predrl.experiment import progress
from predrl.experiment.config import SWEEPS_DIR
from predrl.studies import AGENT_STUDIES, PAPER_STUDIES, STUDIES, quick_overrides, quick_text

SWEEPS = SWEEPS_DIR


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The command line; overrides (key=value) may also follow `--studies`, which would
    otherwise take them for study names."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--root", default="results/paper")
    p.add_argument("--studies", nargs="+", default=None, metavar="STUDY",
                   help=f"any of {', '.join(STUDIES)} (default: the paper's three, and on "
                   f"ENDI also {', '.join(AGENT_STUDIES)})")
    p.add_argument("--quick", action="store_true", help=f"{quick_text()} per experiment")
    p.add_argument("--system", default="endi",
                   help="the system (conf/system/<name>.yaml); other than endi: into "
                        "<root>/<system>/ at the size of the system's STUDY_SIZE")
    p.add_argument("overrides", nargs="*", help="extra Hydra overrides for every study")
    args = p.parse_args(argv)
    if args.studies is None:
        args.studies = [*PAPER_STUDIES, *(AGENT_STUDIES if args.system == "endi" else ())]
    args.overrides = [*args.overrides, *(a for a in args.studies if "=" in a)]
    args.studies = [a for a in args.studies if "=" not in a]
    unknown = [a for a in args.studies if a not in STUDIES]
    if unknown or not args.studies:
        p.error(f"unknown study {', '.join(unknown) or '(none given)'}: allowed are "
                f"{', '.join(STUDIES)}")
    return args


def _study_size(system: str) -> dict:
    """The committed studies' size of a system: its module's STUDY_SIZE."""
    from predrl.experiment.config import load_config
    from predrl.systems import module_of, option

    return option(module_of(load_config([f"system={system}"]).system), "STUDY_SIZE")


def _study_steps(cmds: dict[str, list[str]]) -> dict[str, int]:
    """Control steps of each study's experiments (composed as `python -m predrl` will), for
    the overall progress bar; {} when a study does not compose (its process then says why)."""
    from predrl.experiment.cli import precheck
    from predrl.experiment.config import ConfigError
    from predrl.experiment.lock import LockHeld

    out = {}
    for study, argv in cmds.items():
        try:
            checked = precheck(argv)
        except (ConfigError, LockHeld):
            return {}
        out[study] = sum(progress.steps(j) for j in checked[0]) if checked else 0
    return out


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    root = Path(args.root)
    if args.system != "endi":
        root = root / args.system
        size = _study_size(args.system)
        sized = [f"experiment.runs={size['runs']}", f"experiment.t_final={size['t_final']}"]
        args.overrides = [f"system={args.system}", *([] if args.quick else sized),
                          *args.overrides]
    root.mkdir(parents=True, exist_ok=True)
    tfile = root / "timings.json"
    timings = json.loads(tfile.read_text()) if tfile.is_file() else {}
    worst = 0
    cmds = {study: ["--config-dir", str(SWEEPS), "--config-name", study, f"results_dir={root}",
                    *(quick_overrides() if args.quick else []), *args.overrides]
            for study in args.studies}
    sizes = _study_steps(cmds)
    done, total = 0, sum(sizes.values())
    for study in args.studies:
        cmd = [sys.executable, "-m", "predrl", *cmds[study]]
        print("+", " ".join(cmd), flush=True)
        t0 = time.perf_counter()
        # the overall bar of the study's process counts towards all the studies of this job
        env = {**os.environ, progress.ENV: f"{done} {total}"} if total else None
        rc = subprocess.call(cmd, env=env)
        done += sizes.get(study, 0)
        timings[study] = {"wall_time_s": round(time.perf_counter() - t0, 1), "exit_code": rc,
                          "finished": time.strftime("%Y-%m-%d %H:%M:%S")}
        tfile.write_text(json.dumps(timings, indent=2) + "\n")
        if rc == 2:
            return rc
        worst = max(worst, rc)
    # the combined report covers the paper's studies; the sensitivity study has its own report
    main_studies = [st for st in PAPER_STUDIES if (root / st / "runs").is_dir()]
    for st in args.studies:
        if st not in main_studies:
            cmd = [sys.executable, "-m", "analysis", str(root / st)]
            print("+", " ".join(cmd), flush=True)
            subprocess.call(cmd)
    cmd = [sys.executable, "-m", "analysis", "--combine", str(root), "--reanalyze",
           "--only", ",".join(main_studies)]
    print("+", " ".join(cmd), flush=True)
    rc = subprocess.call(cmd) if main_studies else 0
    return worst or rc


if __name__ == "__main__":
    raise SystemExit(main())
