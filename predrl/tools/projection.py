"""The whole-paper projection: the CPU time of the three paper studies predicted from a short
timed window of every experiment cell, next to the measured `make paper`.

For each cell of sweeps/sampling.yaml, step.yaml and horizon.yaml (agent × δ × s × N, as the
study's sweep expands it), the compiled closed loop (`engine.loop.episode`) of run 0 (`--runs K`:
runs 0 .. K-1, pooled) is timed in process CPU time over the whole run (`--window full`, the
default, once) or its first `--window` seconds (best of 3); the cell's projected CPU time is
runs × (t_final/δ control steps × that µs per step + the per-run setup). A study's wall time on
n_jobs workers is Σ over its cells (run one after another, as Hydra's sweep does) of
⌈runs / n_jobs⌉ × one run's time. A cell that two studies share (the baseline δ = 0.01, s = 2,
N = 5) is timed once; `make paper` computes it once and links it into the others.
Where results/paper/<study>/runs.parquet holds the measured runs, every cell's measured CPU
(Σ of its runs' wall_time_s) stands beside the projection, and results/paper/timings.json's
wall time beside each study's.

    python -m predrl.tools.projection [--window full|SECONDS] [--runs 1] [--n-jobs 2]
                                [--paper results/paper] [--out results/bench] [overrides]
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np
import pandas as pd
from omegaconf import DictConfig, OmegaConf

from predrl.episode import simulate, start_angle
from predrl.experiment import progress
from predrl.experiment.config import CONF_DIR, SWEEPS_DIR, validate
from predrl.experiment.limits import effective_n_jobs
from predrl.studies import PAPER_STUDIES as STUDIES
from predrl.systems import from_config
from predrl.tools.bench import time_episode

CELL = ["agent", "sampling_time", "step_multiplier", "horizon"]


def study_cells(study: str, overrides: list[str] = ()) -> list[DictConfig]:
    """The experiment configs of sweeps/<study>.yaml, expanded as its Hydra sweep does."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.override_parser.overrides_parser import OverridesParser

    search = f"hydra.searchpath=[file://{CONF_DIR}]"
    if GlobalHydra.instance().is_initialized():
        GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(SWEEPS_DIR), version_base="1.3"):
        head = compose(config_name=study, overrides=[search, *overrides],
                       return_hydra_config=True)
        params = OmegaConf.to_container(head.hydra.sweeper.params) or {}
        parsed = OverridesParser.create().parse_overrides([f"{k}={v}" for k, v in params.items()])
        combos = [[]]
        for ov in parsed:
            values = list(ov.sweep_string_iterator()) if ov.is_sweep_override() else [ov.value()]
            combos = [c + [f"{ov.key_or_group}={v}"] for c in combos for v in values]
        cells = []
        for combo in combos:
            cfg = compose(config_name=study, overrides=[search, *overrides, *combo])
            validate(cfg)
            cells.append(cfg)
    GlobalHydra.instance().clear()
    return cells


def cell_key(cfg: DictConfig) -> tuple:
    return (str(cfg.agent.name), float(cfg.sampling_time), float(cfg.step_multiplier),
            int(cfg.horizon))


def time_cell(cfg: DictConfig, window: float | None, repeats: int = 3, runs: int = 1) -> dict:
    """CPU µs (process time: what the core spends, whatever else runs on the machine) per
    control step of runs 0 .. runs-1 of cfg over their first `window` seconds (None: the whole
    run), each the best of `repeats`, pooled (Σ time / Σ steps); the per-run setup in ms (a
    1-step run through `simulate`, which also loads the compiled engine before the timing);
    the solver iterations per step (Σ iterations / Σ steps). One run per cell mirrors its
    run 0 alone, which the RL agents' chaotic closed loops make a noisy sample of the cell."""
    t_final = float(cfg.experiment.t_final)
    short = cfg if window is None else OmegaConf.merge(
        cfg, {"experiment": {"t_final": min(window, t_final)}})
    one = OmegaConf.merge(cfg, {"experiment": {"t_final": 1.5 * float(cfg.sampling_time)}})
    system = from_config(cfg)
    loop_sum, steps_sum, iters_sum = 0.0, 0, 0
    setup = float("inf")
    simulate(one, system.start_state(start_angle(cfg.experiment.seed, 0)))  # load the engine
    for run in range(runs):
        x0 = system.start_state(start_angle(cfg.experiment.seed, run))
        loop, run_setup, res = time_episode(short, one, x0, repeats, clock=time.process_time)
        setup = min(setup, run_setup)
        loop_sum += loop
        steps_sum += max(int(res.steps), 1)
        iters_sum += int(res.stats.iterations_sum)
    return {"us_step": loop_sum / steps_sum * 1e6, "setup_ms": setup * 1e3,
            "iters": float(iters_sum) / steps_sum}


def measured_cells(paper: Path, study: str) -> pd.DataFrame | None:
    """Σ wall_time_s (CPU s: each run is one worker's) per cell of a stored study, or None."""
    f = paper / study / "runs.parquet"
    if not f.is_file():
        return None
    df = pd.read_parquet(f, columns=[*CELL, "wall_time_s"])
    g = df.groupby(CELL, as_index=False).agg(measured_cpu_s=("wall_time_s", "sum"))
    g["horizon"] = g["horizon"].astype(int)
    return g


def project(window: float | None, n_jobs: int | None, paper: Path, overrides: list[str] = (),
            studies=STUDIES, log=print, timed_runs: int = 1
            ) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame, dict]:
    """The per-cell table (every study's cells), the per-study and per-agent tables, and the
    totals. n_jobs None: each cell's runner.n_jobs; timed_runs: how many of each cell's runs
    are timed (`time_cell`)."""
    timed: dict[tuple, dict] = {}
    rows = []
    todo = [(study, cfg) for study in studies for cfg in study_cells(study, list(overrides))]

    def weight(cfg):  # the control steps a cell's timing runs, for the overall progress bar
        t = float(cfg.experiment.t_final) if window is None else min(window, cfg.experiment.t_final)
        return max(1, round(t / float(cfg.sampling_time)))

    unique = {cell_key(cfg): cfg for _, cfg in todo}
    bar = progress.Overall(sum(map(weight, unique.values())), desc="projection")
    if log is print:  # lines above the bar
        def log(line, **_):
            bar.bar.write(line)
    measured_by = {study: measured_cells(paper, study) for study in studies}
    for study, cfg in todo:
        measured = measured_by[study]
        key = cell_key(cfg)
        shared = key in timed
        if not shared:
            timed[key] = time_cell(cfg, window, repeats=1 if window is None else 3,
                                   runs=timed_runs)
            bar.advance(weight(cfg))
        t = timed[key]
        runs = int(cfg.experiment.runs)
        steps = int(round(float(cfg.experiment.t_final) / float(cfg.sampling_time)))
        run_s = steps * t["us_step"] * 1e-6 + t["setup_ms"] * 1e-3
        jobs = effective_n_jobs(int(cfg.runner.n_jobs if n_jobs is None else n_jobs))
        row = dict(zip(CELL, key, strict=True), study=study, runs=runs, steps=runs * steps,
                   us_step=round(t["us_step"], 2), iters=round(t["iters"], 2),
                   cpu_s=runs * run_s, wall_s=math.ceil(runs / min(jobs, runs)) * run_s,
                   n_jobs=jobs, shared=shared, measured_cpu_s=np.nan)
        if measured is not None:
            want = pd.Series(dict(zip(CELL, key, strict=True)))
            m = measured[(measured[CELL] == want).all(axis=1)]
            if len(m):
                row["measured_cpu_s"] = float(m["measured_cpu_s"].iloc[0])
        rows.append(row)
        log(f"{study}: {', '.join(f'{k}={v}' for k, v in zip(CELL, key, strict=True))}: "
            f"{t['us_step']:.2f} µs/step{' (timed in an earlier study)' if shared else ''}",
            flush=True)
    bar.close()
    cells = pd.DataFrame(rows)
    timings = {}
    tfile = paper / "timings.json"
    if tfile.is_file():
        timings = json.loads(tfile.read_text())

    def summarize(g: pd.DataFrame) -> dict:
        return {"cells": len(g), "steps_M": round(g["steps"].sum() / 1e6, 1),
                "cpu_min": round(g["cpu_s"].sum() / 60, 1),
                "measured_cpu_min": round(g["measured_cpu_s"].sum(min_count=1) / 60, 1),
                "wall_min": round(g["wall_s"].sum() / 60, 1)}

    per_study = []
    for study, g in cells.groupby("study", sort=False):
        r = {"study": study, **summarize(g)}
        w = timings.get(study, {}).get("wall_time_s")
        r["measured_wall_min"] = round(w / 60, 1) if w is not None else None
        per_study.append(r)
    per_study = pd.DataFrame(per_study)
    per_agent = pd.DataFrame([{"agent": a, **summarize(g)}
                              for a, g in cells.groupby("agent", sort=False)])
    once = cells[~cells["shared"]]
    totals = {"all": summarize(cells), "shared_once": summarize(once),
              "measured_wall_min": round(sum(timings[s]["wall_time_s"] for s in studies
                                             if s in timings) / 60, 1) if timings else None}
    return cells, per_study, per_agent, totals


def _markdown(df: pd.DataFrame) -> str:
    def cell(v) -> str:
        return "–" if v is None or v != v else str(v)

    return "\n".join(["| " + " | ".join(df.columns) + " |", "|" + "---|" * len(df.columns)]
                     + ["| " + " | ".join(cell(v) for v in r) + " |"
                        for r in df.itertuples(index=False)])


def report(window: float | None, cells: pd.DataFrame, per_study: pd.DataFrame,
           per_agent: pd.DataFrame, totals: dict, timed_runs: int = 1) -> str:
    n_jobs = sorted(set(cells["n_jobs"]))
    a, o = totals["all"], totals["shared_once"]
    ratio = (cells["cpu_s"] / cells["measured_cpu_s"]).dropna()
    which = "run 0" if timed_runs == 1 else f"runs 0–{timed_runs - 1} (pooled)"
    span = (f"the whole {which} (once)" if window is None
            else f"the first {window:g} s of {which} (best of 3)")
    lines = [
        f"Projection of the paper's three studies: each cell's µs per control step timed over "
        f"{span}, × its runs × t_final/δ steps (+ the "
        f"per-run setup); wall on n_jobs = {', '.join(map(str, n_jobs))} workers: Σ over cells "
        f"of ⌈runs/n_jobs⌉ runs; measured: Σ wall_time_s of the runs in results/paper "
        f"(CPU), results/paper/timings.json (wall)",
        "", _markdown(per_study), "", _markdown(per_agent), "",
        f"All three studies: {a['cells']} cells, {a['steps_M']} M control steps, projected "
        f"{a['cpu_min']} CPU min ({a['wall_min']} wall min), measured "
        f"{a['measured_cpu_min']} CPU min ({totals['measured_wall_min']} wall min). The shared "
        f"baseline computed once: {o['cells']} cells, {o['cpu_min']} CPU min "
        f"({o['wall_min']} wall min).",
    ]
    if len(ratio):
        lines.append(f"Per cell, projected / measured CPU: median {ratio.median():.2f}, "
                     f"range {ratio.min():.2f}–{ratio.max():.2f} over {len(ratio)} cells.")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--window", default="full",
                   help="seconds of run 0 timed per cell, or full (the whole run; default)")
    p.add_argument("--n-jobs", type=int, default=None,
                   help="workers for the wall time (default: each cell's runner.n_jobs)")
    p.add_argument("--paper", default="results/paper",
                   help="the measured make paper (runs.parquet per study, timings.json)")
    p.add_argument("--runs", type=int, default=1,
                   help="how many of each cell's runs are timed, from run 0 (default 1)")
    p.add_argument("--out", default="results/bench")
    p.add_argument("overrides", nargs="*", help="Hydra overrides for every cell")
    args = p.parse_args(argv)
    window = None
    if args.window != "full":
        try:
            window = float(args.window)
        except ValueError:
            window = float("nan")
        if not (math.isfinite(window) and window > 0):
            p.error(f"--window must be full or a number of seconds > 0, got {args.window!r}")
    if args.n_jobs == 0:
        p.error("--n-jobs must be != 0 (-1 = all cores)")
    if args.runs < 1:
        p.error(f"--runs must be an integer >= 1, got {args.runs}")
    t0 = time.perf_counter()
    cells, per_study, per_agent, totals = project(window, args.n_jobs, Path(args.paper),
                                                  args.overrides, timed_runs=args.runs)
    text = report(window, cells, per_study, per_agent, totals, timed_runs=args.runs)
    text += f"(the projection took {time.perf_counter() - t0:.0f} s)\n"
    print()
    print(text, end="")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cells.round({"cpu_s": 2, "wall_s": 2, "measured_cpu_s": 2}).to_csv(
        out / "projection_cells.csv", index=False)
    (out / "projection.md").write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
