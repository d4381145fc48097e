"""One closed-loop run: start state, compiled loop, trajectory table and summary."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from omegaconf import DictConfig

from predrl.agents import Agent
from predrl.engine.model import STATUS_NOT_FINITE, STATUS_OK
from predrl.store.runformat import TRAJECTORY_COLUMNS as COLUMNS  # noqa: F401  (ENDI's)
from predrl.store.runformat import trajectory_columns


class ObjectiveNotFinite(RuntimeError):
    """The actor objective was NaN or infinite at a sample (the run is stored as failed with
    this message)."""


def start_angle(seed: int, run: int) -> float:
    """Polar angle θ of run `run`'s start point, in [0, 2π), from a generator seeded by
    (seed, run): run j starts in the same state for every agent and hyper-parameter."""
    rng = np.random.default_rng([int(seed), int(run)])
    return float(rng.uniform(0.0, 2.0 * math.pi))


def start_state(radius: float, theta: float) -> np.ndarray:
    """ENDI's start: on the circle of `radius` at polar angle θ, heading away, at rest."""
    return np.array([radius * math.cos(theta), radius * math.sin(theta), theta, 0.0, 0.0])


def simulate(cfg: DictConfig, x0, run: int = 0) -> tuple[pd.DataFrame, dict]:
    """Run the closed loop of cfg from state x0, with run `run`'s noise and disturbance draws
    (`predrl.experiment.uncertainty`, none by default); returns (trajectory, summary)."""
    agent = Agent(cfg)
    sysm = agent.system
    res = sysm.engine.loop.episode(np.ascontiguousarray(x0, dtype=float),
                                   *agent.settings(cfg, run))
    df = pd.DataFrame(np.array(res.log[:res.n_rows]),
                      columns=list(trajectory_columns(sysm.state_names, sysm.action_names)))

    if res.status == STATUS_NOT_FINITE:
        raise ObjectiveNotFinite(
            f"agent {agent.name}: the actor objective is not finite at sample {int(res.steps)} "
            f"(t = {res.steps * agent.plant_settings.dt:g} s), even at the previous plan; "
            "nothing was applied from then on")
    st = res.stats
    solves = int(st.solves)
    ok = res.status == STATUS_OK
    summary = {
        "total_cost": float(res.total_cost),
        "cost_integral": float(res.cost_integral),
        "cost_control": float(res.cost_control),
        "cost_integrator": float(res.cost_integrator),
        "parked": bool(res.k_park >= 0),
        "t_park": float(res.t_park) if res.k_park >= 0 else None,
        "parked_at_end": bool(res.parked_at_end) and ok,
        "status": "ok" if ok else "diverged",
        "steps": int(res.steps),
        "t_end": float(res.t_end),
        "solver": {
            "solves": solves,
            "iterations_mean": float(st.iterations_sum) / solves if solves else 0.0,
            "iterations_max": int(st.iterations_max),
            "not_converged": int(st.not_converged),
            "failed": int(st.failed),
            "integrator_steps": int(st.integrator_steps),
        },
        "critic": {"updates": int(st.critic_updates), "failed": int(st.critic_failed)},
    }
    if agent.spec.certificate:  # CALF: samples the actor acted at, and π₀'s
        summary["critic"]["certified"] = int(st.certified)
        summary["critic"]["fallbacks"] = int(st.fallbacks)
    if agent.uses_critic:
        summary["critic"]["final_weights"] = [float(v) for v in res.weights]
    return df, summary


def run_episode(cfg: DictConfig, run: int) -> tuple[pd.DataFrame, dict]:
    """Run `run` of the experiment cfg: the system's start state of the draw
    `start_angle(experiment.seed, run)`."""
    from predrl.systems import from_config

    draw = start_angle(cfg.experiment.seed, run)
    df, summary = simulate(cfg, from_config(cfg).start_state(draw), run)
    return df, {"run": int(run), "start_angle": draw, **summary}
