"""An agent built from a config: its spec (`predrl.agents.spec`: the stage table of its actor
objective and its critic's feature mask) on the config's system, turned into the settings
records the compiled engine takes by one mapping from config keys to record fields
(ACTOR_KEYS, CRITIC_KEYS, PLANT_KEYS). It exposes the actor objective, its gradient and one
actor solve for a given state; the closed loop itself (critic updates included) runs compiled
in `engine.loop.episode`.
"""

from __future__ import annotations

import numpy as np
from omegaconf import DictConfig, OmegaConf

from predrl.agents.choices import (
    Clock,
    Cost,
    CriticData,
    CriticEigen,
    CriticOptimizer,
    CriticPair,
    Hessian,
    Integrator,
    Predictor,
    PredictorStart,
    Solver,
)
from predrl.agents.spec import spec_of
from predrl.engine import actor as A
from predrl.engine import calf as F
from predrl.engine import critic as C
from predrl.engine import critic_variants as V
from predrl.engine import model as M
from predrl.engine.loop import RunSettings, Uncertainty
from predrl.experiment.uncertainty import draws, model_params
from predrl.systems import from_config

# the actor's work per solve in `Agent.last_solve`, in the order of actor.TALLY_*
WORK = ("objectives", "hessians", "qps", "qp_iterations", "qp_failed")
_NOGRAD = np.empty((0, 0))


def _floats(v) -> np.ndarray:
    return np.array(list(v), dtype=float)


def _coded(enum):
    return lambda v: int(enum[v])


def _equals(value):
    return lambda v: v == value


# record field: (config key, conversion). The fields not listed are derived from the system
# and the agent's spec (`Agent._derived`).
ACTOR_KEYS = {
    "solver": ("agent.solver", _coded(Solver)),
    "method": ("agent.predictor", _coded(Predictor)),
    "warm_start": ("agent.warm_start", bool),
    "init_action": ("agent.initial_action", _floats),
    "R": ("cost.R", _floats),
    "gamma": ("agent.gamma", float),
    "max_iter": ("agent.max_iter", int),
    "tol": ("agent.tol", float),
    "horizon": ("horizon", int),
    "predictor_start": ("agent.predictor_start", _coded(PredictorStart)),
    "fallback": ("agent.fallback", bool),
    "slsqp_numerical": ("agent.slsqp.gradient", _equals("numerical")),
    "slsqp_physical": ("agent.slsqp.variables", _equals("physical")),
    "hessian": ("agent.hessian", _coded(Hessian)),
}
CRITIC_KEYS = {
    "buffer_size": ("agent.critic.buffer_size", int),
    "period": ("agent.critic.period", int),
    "ridge": ("agent.critic.ridge", float),
    "weight_min": ("agent.critic.weight_min", float),
    "weight_max": ("agent.critic.weight_max", float),
    "initial_weight": ("agent.critic.initial_weight", float),
    "psd_projection": ("agent.critic.psd_projection", bool),
    "eigenvalue_max": ("agent.critic.eigenvalue_max", float),
    "learning": ("agent.critic.learning", bool),
    "optimizer": ("agent.critic.optimizer", _coded(CriticOptimizer)),
    "data": ("agent.critic.data", _coded(CriticData)),
    "buffer_rows": ("agent.critic.buffer_rows", int),
    "pair": ("agent.critic.pair", _coded(CriticPair)),
    "slsqp_restart_initial": ("agent.critic.slsqp.restart", _equals("initial")),
    "slsqp_tol": ("agent.critic.slsqp.tol", float),
    "slsqp_max_iter": ("agent.critic.slsqp.max_iter", int),
    "slsqp_numerical": ("agent.critic.slsqp.gradient", _equals("numerical")),
    "eigen": ("agent.critic.eigen", _coded(CriticEigen)),
    "td_n": ("agent.critic.td_n", int),
}
PLANT_KEYS = {
    "dt": ("sampling_time", float),
    "integrator": ("plant.integrator", _coded(Integrator)),
    "rtol": ("plant.rtol", float),
    "atol": ("plant.atol", float),
    "first_step": ("plant.first_step", float),
    "clock": ("plant.clock", _coded(Clock)),
    "cost": ("plant.cost", _coded(Cost)),
}


def record(cls, keys: dict, cfg: DictConfig, **derived):
    """The settings record `cls` (a namedtuple) of cfg: every field of `keys` read from its
    config key and converted, the others from `derived`."""
    values = {f: conv(OmegaConf.select(cfg, key)) for f, (key, conv) in keys.items()}
    return cls(**values, **derived)


def _compiled_slsqp(actor, critic):
    """The records with scipy's SLSQP replaced by the compiled one (`agent.slsqp_impl`): the
    actor's solver and the critic's optimizer, where they are SLSQP."""
    if actor.solver == A.SLSQP:
        actor = actor._replace(solver=A.SLSQP_COMPILED)
    if critic.optimizer == V.OPT_SLSQP:
        critic = critic._replace(optimizer=V.OPT_SLSQP_COMPILED)
    return actor, critic


def _state(state, names) -> np.ndarray:
    """The state as a contiguous float array of the system's size; ValueError naming it
    otherwise."""
    x = np.ascontiguousarray(state, dtype=float)
    if x.shape != (len(names),) or not np.all(np.isfinite(x)):
        raise ValueError(f"state must be {len(names)} finite numbers ({', '.join(names)}), got "
                         f"{np.asarray(state).tolist()!r}")
    return x


class Agent:
    """A predictive agent on the config's system. `plan(state)` optimizes the N × NU action
    sequence of the actor objective with the current critic weights; `weights` are those critic
    weights (agents with a critic)."""

    def __init__(self, cfg: DictConfig):
        self.spec = spec_of(cfg.agent)
        self.name = self.spec.name
        self.system = sysm = from_config(cfg)
        eng = sysm.engine
        self._C, self._O, self._A = eng.critic, eng.objective, eng.actor
        self.nx, self.nu = len(sysm.state_names), len(sysm.action_names)
        # the predictor's parameters (agent.model: relative errors or absolute values)
        self.model_params = model_params(cfg, sysm.params, sysm.module.PARAMS)
        self.center = 0.5 * (sysm.hi + sysm.lo)
        self.radius = 0.5 * (sysm.hi - sysm.lo)
        self.actor_settings = record(A.ActorSettings, ACTOR_KEYS, cfg, **self._derived(cfg))
        self.critic_settings = record(C.CriticSettings, CRITIC_KEYS, cfg,
                             features=self.spec.mask(self.nx, self.nu))
        if self.spec.certificate:  # the critic's sums only: CALF solves its own problem
            self.critic_settings = self.critic_settings._replace(period=F.PERIOD_SUMS_ONLY)
        self.plant_settings = record(M.PlantSettings, PLANT_KEYS, cfg, params=sysm.params,
                            max_step=float(cfg.plant.max_step) * float(cfg.sampling_time))
        if cfg.agent.slsqp_impl == "compiled":  # SLSQP's compiled implementation (engine.slsqp)
            self.actor_settings, self.critic_settings = _compiled_slsqp(
                self.actor_settings, self.critic_settings)
        self.uses_critic = self.spec.uses_critic(self.horizon, self.actor_settings.gamma)
        # the actor's workspace (`engine.actor.ActorWork`) for `plan`: its stage matrices are
        # this agent's current ones (`_P`)
        self.work = self._A.actor_work(self.actor_settings, self.model_params)
        self.last_solve: dict = {}
        self.reset()

    def _derived(self, cfg) -> dict:
        """The actor's fields that are not one config key each."""
        a = cfg.agent
        return {"stages": self.spec.table(int(cfg.horizon), float(a.gamma)),
                "lo": self.system.lo, "hi": self.system.hi,
                "pred_step": float(cfg.step_multiplier) * float(cfg.sampling_time),
                "slsqp_ftol": float(a.tol) ** 2 if a.slsqp.ftol is None else float(a.slsqp.ftol),
                "calf": self._certificate(cfg)}

    def _certificate(self, cfg) -> F.CalfSettings:
        """The CALF agent's certificate settings (agent.calf); off for every other agent."""
        if not self.spec.certificate:
            return F.CALF_OFF
        c = cfg.agent.calf
        return F.CalfSettings(True, float(c.decay), float(c.lower_bound),
                              float(c.norm_threshold), F.CALF_OFF.margin)

    # ------------------------------------------------------------------ state
    @property
    def horizon(self) -> int:
        return self.actor_settings.horizon

    @property
    def params(self) -> np.ndarray:
        return self.system.params

    @property
    def method(self) -> int:
        return self.actor_settings.method

    @property
    def pred_step(self) -> float:
        return self.actor_settings.pred_step

    def reset(self) -> None:
        """Forget the previous plan and restore the initial critic weights."""
        self._plan = np.tile(self._scale(self.actor_settings.init_action), (self.horizon, 1))
        c = self.critic_settings
        self._theta = self._C.initial_weights(c.initial_weight, c.features)
        self._refresh_weights()

    @property
    def weights(self) -> np.ndarray:
        if not self.uses_critic:
            raise AttributeError(f"{self.name} has no critic weights")
        return self._theta.copy()

    @weights.setter
    def weights(self, value) -> None:
        if not self.uses_critic:
            raise AttributeError(f"{self.name} has no critic weights")
        v = np.asarray(value, float)
        mask = self.critic_settings.features
        if v.shape != mask.shape:
            raise ValueError(f"critic weights must have shape {mask.shape}, got {v.shape}")
        if np.any(v[mask == 0] != 0):
            raise ValueError(f"critic weights of the features agent {self.name} does not have "
                             f"(positions {np.flatnonzero(mask == 0).tolist()}) must be 0")
        self._theta = v.copy()
        self._refresh_weights()

    def _refresh_weights(self) -> None:
        nz = self.nx + self.nu
        PQ = np.zeros((nz, nz))
        self._C.critic_matrix(self._theta, PQ)
        self._P = self.work.P
        self._O.stage_weights(self.actor_settings.stages, self.actor_settings.R, PQ, self._P)

    # ------------------------------------------------------------------ math
    def _scale(self, actions):
        return (np.asarray(actions, float) - self.center) / self.radius

    def _actions(self, actions) -> np.ndarray:
        U = np.ascontiguousarray(actions, dtype=float)
        if U.shape != (self.horizon, self.nu):
            raise ValueError(f"actions must have shape ({self.horizon}, {self.nu}), got "
                             f"{U.shape}")
        return U

    def objective(self, state, actions) -> float:
        """The actor objective J(x_k | u_1..u_N) of this agent (its stage table, with the
        current critic weights)."""
        x = _state(state, self.system.state_names)
        a = self.actor_settings
        return float(self._O.objective(x, x, self._actions(actions), self._P, a.pred_step,
                                       self.model_params, a.method, _NOGRAD))

    def gradient(self, state, actions) -> np.ndarray:
        """∂J/∂u (N × NU) by the adjoint of the prediction."""
        x = _state(state, self.system.state_names)
        G = np.empty((self.horizon, self.nu))
        a = self.actor_settings
        self._O.objective(x, x, self._actions(actions), self._P, a.pred_step,
                          self.model_params, a.method, G)
        return G

    def plan(self, state) -> np.ndarray:
        """Solve the actor problem at `state`; returns the optimized actions (N × NU).
        Statistics of the solve are in `last_solve` (iterations, converged, failed, objective,
        and the work of `WORK`: objective evaluations, Hessian builds, box QPs, their
        active-set iterations, failed QPs; SLSQP's own evaluations not counted). A state
        that is not NX finite numbers raises ValueError."""
        x = _state(state, self.system.state_names)
        tally = np.zeros(self._A.NTALLY, dtype=np.int64)
        it, conv, failed, J = self._A.actor_step(x, x, self._plan, self.actor_settings,
                                                 self.work, tally)
        self.last_solve = {"iterations": int(it), "converged": bool(conv),
                           "failed": bool(failed), "objective": float(J),
                           **{k: int(v) for k, v in zip(WORK, tally, strict=True)}}
        return self.center + self.radius * self._plan

    # ------------------------------------------------------------------ closed loop
    def settings(self, cfg: DictConfig, run_index: int = 0) -> tuple:
        """The records `engine.loop.episode` takes after the start state, for run `run_index`
        of cfg: (PlantSettings, ActorSettings, CriticSettings, RunSettings, Uncertainty); the
        run's noise and disturbance are drawn here (`predrl.experiment.uncertainty.draws`)."""
        e = cfg.experiment
        dt = self.plant_settings.dt
        n_steps = int(round(e.t_final / dt))
        interval = float(cfg.log.interval)
        log_every = max(1, int(round(interval / dt))) if interval > 0 else 1
        run = RunSettings(n_steps=n_steps, t_final=float(e.t_final), log_every=log_every,
                          goal=self.system.goal, max_state_norm=float(e.max_state_norm))
        exact = self.plant_settings.clock == M.CLOCK_EXACT
        samples = n_steps if exact else int(run.t_final / dt) + 2
        noise, disturbance = draws(cfg, run_index, samples, self.nx, self.nu)
        world = Uncertainty(model_params=self.model_params, noise=noise,
                            disturbance=disturbance)
        return self.plant_settings, self.actor_settings, self.critic_settings, run, world

    def critic_replay(self, states, actions) -> np.ndarray:
        """The critic updates of a closed loop replayed on its applied pairs (rows of states,
        K × NX, and actions, K × NU) without the actor; returns the final weights."""
        if not self.uses_critic:
            raise AttributeError(f"{self.name} has no critic")
        if self.spec.certificate:
            raise AttributeError(f"{self.name}'s critic is solved under its certificate in the "
                                 "closed loop (engine.calf); it has no replay")
        return self._C.critic_replay(
            np.ascontiguousarray(states, dtype=float), np.ascontiguousarray(actions, dtype=float),
            self.actor_settings.R, self.actor_settings.gamma, self.critic_settings)


def make_agent(cfg: DictConfig) -> Agent:
    return Agent(cfg)
