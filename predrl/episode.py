"""One closed-loop parking run: start state, compiled loop, trajectory table and summary."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from omegaconf import DictConfig

from predrl import kernels as K
from predrl.agents import Agent

COLUMNS = ["t", "x", "y", "alpha", "v", "omega", "F", "M", "stage_cost", "cost"]


def start_angle(seed: int, run: int) -> float:
    """Polar angle θ of run `run`'s start point, in [0, 2π), from a generator seeded by
    (seed, run): run j starts in the same state for every agent and hyper-parameter."""
    rng = np.random.default_rng([int(seed), int(run)])
    return float(rng.uniform(0.0, 2.0 * math.pi))


def start_state(radius: float, theta: float) -> np.ndarray:
    """On the circle of `radius` at polar angle θ, heading away from the origin, at rest."""
    return np.array([radius * math.cos(theta), radius * math.sin(theta), theta, 0.0, 0.0])


def simulate(cfg: DictConfig, x0) -> tuple[pd.DataFrame, dict]:
    """Run the closed loop of cfg from state x0; returns (trajectory, summary)."""
    agent = Agent(cfg)
    args = agent.episode_arguments(cfg, np.asarray(x0, float))
    log, n_rows, status, steps, total, k_park, parked_end, stats, theta = K.episode(*args)
    df = pd.DataFrame(np.array(log[:n_rows]), columns=COLUMNS)
    dt = agent.dt
    solves = int(stats[0])
    summary = {
        "total_cost": float(total),
        "parked": bool(k_park >= 0),
        "t_park": float(k_park * dt) if k_park >= 0 else None,
        "parked_at_end": bool(parked_end) and status == K.STATUS_OK,
        "status": "ok" if status == K.STATUS_OK else "diverged",
        "steps": int(steps),
        "t_end": float(steps * dt),
        "solver": {
            "solves": solves,
            "iterations_mean": float(stats[1]) / solves if solves else 0.0,
            "iterations_max": int(stats[2]),
            "not_converged": int(stats[3]),
            "failed": int(stats[4]),
        },
        "critic": {"updates": int(stats[5]), "failed": int(stats[6])},
    }
    if agent.uses_critic:
        summary["critic"]["final_weights"] = [float(v) for v in theta]
    return df, summary


def run_episode(cfg: DictConfig, run: int) -> tuple[pd.DataFrame, dict]:
    """Run `run` of the experiment cfg: start angle from (experiment.seed, run)."""
    theta0 = start_angle(cfg.experiment.seed, run)
    df, summary = simulate(cfg, start_state(cfg.experiment.radius, theta0))
    return df, {"run": int(run), "theta0": theta0, **summary}
