"""Recompute the raw runs a figure needs (`python -m analysis STUDY --trajectories-compute`):
the selected rows of a study analysed from runs.parquet are run again through predrl's runner
(`predrl.experiment.runner.run_experiment`), each experiment from the resolved config stored with
runs.parquet, into the study's own runs/ folder. Only the missing run files are computed (the
runner reuses the others), and the config must still hash to the stored config hash, so the new
files are the runs the table describes (same engine permitting: the results are compared).
"""

from __future__ import annotations

import copy
import math

import pandas as pd

from analysis.agentsettings import OWN_HASH
from analysis.load import HP_KEYS, AnalysisError, Study


def command(study: Study) -> str:
    return f"python -m analysis {study.path} --trajectories-compute"


def describe(rows: pd.DataFrame) -> str:
    """'90 runs (MPC, RQL, SQL at δ = 0.01 s, s = 2, N = 5)'."""
    agents = ", ".join(a.upper() for a in dict.fromkeys(rows["agent"]))
    cells = sorted({(r.sampling_time, r.step_multiplier, int(r.horizon))
                    for r in rows.itertuples()})
    where = "; ".join(f"δ = {d:g} s, s = {s:g}, N = {n}" for d, s, n in cells)
    return f"{len(rows)} runs ({agents} at {where})"


def experiment_config(study: Study, agent: str, values: dict, config_hash: str, runs: int):
    """The runner's config of one experiment of the study, rebuilt from the stored config."""
    from omegaconf import OmegaConf

    from predrl.experiment.config import Config, validate
    from predrl.experiment.config import config_hash as hash_of

    stored = study.configs.get(config_hash)
    if not stored:
        raise AnalysisError(f"{study.path}: no resolved config of config {config_hash} is "
                            f"stored with the runs, so its runs cannot be recomputed")
    d = copy.deepcopy(stored)
    d["agent"]["name"] = agent
    for k in HP_KEYS:
        d[k] = int(values[k]) if k == "horizon" else float(values[k])
    d["experiment"]["runs"] = int(runs)
    d["study"] = study.path.name
    d["results_dir"] = str(study.path.parent.absolute())
    d.setdefault("runner", {})["progress"] = False
    try:
        cfg = OmegaConf.merge(OmegaConf.structured(Config), d)
    except Exception as exc:  # a key this predrl's schema does not know
        msg = (getattr(exc, "msg", None) or str(exc)).strip().splitlines()[0]
        raise AnalysisError(f"{study.path}: the stored config {config_hash} does not fit this "
                            f"predrl's schema ({msg})") from None
    validate(cfg)
    now = hash_of(cfg)
    if now != config_hash:
        raise AnalysisError(f"{study.path}: the stored config {config_hash} hashes to {now} "
                            f"under this predrl (its settings changed): recompute the whole "
                            f"study instead")
    return cfg


def recompute(study: Study, rows: pd.DataFrame, log=print) -> int:
    """Compute the runs in `rows` (rows of `study.runs`) into the study folder. Returns how
    many of them came out with other results than `rows` says (0: all reproduced)."""
    from predrl.experiment.runner import run_experiment

    differ = 0
    keys = ["agent", *HP_KEYS, OWN_HASH if OWN_HASH in rows.columns else "config_hash"]
    for (agent, *vals, cfg_hash), g in rows.groupby(keys, sort=False):
        values = dict(zip(HP_KEYS, vals, strict=True))
        cfg = experiment_config(study, agent, values, cfg_hash, int(g["run"].max()) + 1)
        res = run_experiment(cfg)
        got = {r["run"]: r for r in res.runs}
        for r in g.itertuples():
            new = got.get(r.run, {})
            same = new.get("status") == r.status and _same(new.get("total_cost"), r.total_cost)
            differ += not same
        log(f"  {agent} δ={values['sampling_time']:g} s={values['step_multiplier']:g} "
            f"N={int(values['horizon'])}: {res.computed} computed, "
            f"{res.reused} reused, {res.linked} linked, wall {res.wall_time_s:.1f} s")
    return differ


def _same(a, b) -> bool:
    if a is None or b is None or not math.isfinite(float(a)) or not math.isfinite(float(b)):
        return (a is None or not math.isfinite(float(a))) and \
            (b is None or not math.isfinite(float(b)))
    return float(a) == float(b)
