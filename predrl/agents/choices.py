"""Every choice of the agent's config as one enum whose member names are the config's values
and whose values are the engine's integer codes (`Agent` maps the config through them; the
schema's allowed values are their names; tests/test_agents.py checks each code against the
engine's constant of the same meaning).

Standard library only: the config schema imports it without loading the engine.
"""

from __future__ import annotations

from enum import IntEnum


def _choice(name: str, doc: str, *values: str) -> type[IntEnum]:
    """An enum of the config values `values` whose codes are 0, 1, … in that order."""
    enum = IntEnum(name, {v: i for i, v in enumerate(values)})
    enum.__doc__ = doc
    return enum


Solver = _choice("Solver", "agent.solver: the compiled box SQP (engine.actor.FAST) | scipy's "
                 "SLSQP (SLSQP)", "fast", "slsqp")
Predictor = _choice("Predictor", "agent.predictor: Φ by Euler (engine.model.EULER) | "
                    "classical RK4 (RK4)", "euler", "rk4")
PredictorStart = _choice("PredictorStart", "agent.predictor_start: from the current state | "
                         "from the plant state one integrator step older (rcognita); "
                         "engine.actor.PREDICT_FROM_*", "current", "stale")
CriticOptimizer = _choice("CriticOptimizer", "agent.critic.optimizer: exact box least squares "
                          "| rcognita's SLSQP (engine.critic_variants.OPT_*)", "lsq", "slsqp")
CriticData = _choice("CriticData", "agent.critic.data: the latest transitions | rcognita's "
                     "oldest rows (engine.critic_variants.DATA_*)", "latest", "oldest")
CriticPair = _choice("CriticPair", "agent.critic.pair: (x_k, u_k) | rcognita's (x_k, u_{k-1}) "
                     "(engine.critic_variants.PAIR_*)", "applied", "previous_action")
Integrator = _choice("Integrator", "plant.integrator: exact sample-and-hold step | RK45 "
                     "(engine.model.PLANT_*)", "exact", "rk45")
Clock = _choice("Clock", "plant.clock: samples at kδ | rcognita's clock (engine.model.CLOCK_*)",
                "exact", "rcognita")
Cost = _choice("Cost", "plant.cost: Σ ρ δ per sample | rcognita's sum after every integrator "
               "step (engine.model.COST_*)", "control", "integrator")
# the speed choices (docs/speed.md), today's computation first
Hessian = _choice("Hessian", "agent.hessian: the fast solver's answer to an exact Hessian "
                  "indefinite on the free set: the Gauss–Newton fallback | Newton on the "
                  "exact Hessian made positive-definite (engine.actor.HESSIAN_*)",
                  "fallback", "modified")
CriticEigen = _choice("CriticEigen", "agent.critic.eigen: the projection's eigen-solver, "
                      "LAPACK's | cyclic Jacobi (engine.critic.EIGEN_*)", "lapack", "jacobi")

# config key -> its enum (the keys whose values the engine receives as codes)
CODED = {
    "agent.solver": Solver,
    "agent.predictor": Predictor,
    "agent.predictor_start": PredictorStart,
    "agent.critic.optimizer": CriticOptimizer,
    "agent.critic.data": CriticData,
    "agent.critic.pair": CriticPair,
    "plant.integrator": Integrator,
    "plant.clock": Clock,
    "plant.cost": Cost,
    "agent.hessian": Hessian,
    "agent.critic.eigen": CriticEigen,
}


def names(enum: type[IntEnum]) -> tuple[str, ...]:
    """The config values of a choice, in code order (the first is the default's)."""
    return tuple(m.name for m in enum)


def code(enum: type[IntEnum], value: str) -> int:
    """The engine's code of a config value (KeyError for a value the schema would refuse)."""
    return int(enum[value])
