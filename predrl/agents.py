"""Agents: MPC, roll-out Q-learning (RQL) and stacked Q-learning (SQL) built from a config.

An agent turns the resolved config into the settings records the compiled engine takes
(`Agent.settings`), and exposes the actor objective, its gradient and one actor solve for a
given state. The closed loop itself (critic updates included) runs compiled in
`predrl.engine.loop.episode`.
"""

from __future__ import annotations

import numpy as np
from omegaconf import DictConfig

from predrl.engine import actor as A
from predrl.engine import critic as C
from predrl.engine import critic_variants as V
from predrl.engine import model as M
from predrl.engine.loop import RunSettings, Uncertainty
from predrl.experiment.uncertainty import draws, model_params
from predrl.systems import from_config

# The settings records (PlantSettings, ActorSettings, CriticSettings, RunSettings) and codes are
# those of predrl.engine for every system: each system's compiled engine takes the same ones.

_KINDS = {"mpc": A.MPC, "rql": A.RQL, "sql": A.SQL}
# the actor's work per solve in `Agent.last_solve`, in the order of actor.TALLY_*
WORK = ("objectives", "hessians", "qps", "qp_iterations", "qp_failed")
_SOLVERS = {"fast": A.FAST, "slsqp": A.SLSQP}
_METHODS = {"euler": A.EULER, "rk4": A.RK4}
# the reproduction switches' values as the engine's codes
_CODES = {
    "predictor_start": {"current": A.PREDICT_FROM_CURRENT, "stale": A.PREDICT_FROM_STALE},
    "optimizer": {"lsq": V.OPT_LSQ, "slsqp": V.OPT_SLSQP},
    "data": {"latest": V.DATA_LATEST, "oldest": V.DATA_OLDEST},
    "pair": {"applied": V.PAIR_APPLIED, "previous_action": V.PAIR_PREVIOUS_ACTION},
    "integrator": {"exact": M.PLANT_EXACT, "rk45": M.PLANT_RK45},
    "clock": {"exact": M.CLOCK_EXACT, "rcognita": M.CLOCK_RCOGNITA},
    "cost": {"control": M.COST_CONTROL, "integrator": M.COST_INTEGRATOR},
    "hessian": {"fallback": A.HESSIAN_FALLBACK, "modified": A.HESSIAN_MODIFIED},
    "eigen": {"lapack": C.EIGEN_LAPACK, "jacobi": C.EIGEN_JACOBI},
}
_NOGRAD = np.empty((0, 0))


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
    weights (RQL, SQL)."""

    def __init__(self, cfg: DictConfig):
        a = cfg.agent
        self.system = from_config(cfg)
        eng = self.system.engine
        self._C, self._O, self._A, self._loop = eng.critic, eng.objective, eng.actor, eng.loop
        self.nx, self.nu = len(self.system.state_names), len(self.system.action_names)
        self.name = a.name
        self.kind = _KINDS[a.name]
        compiled = a.slsqp_impl == "compiled"
        self.solver = A.SLSQP_COMPILED if compiled and a.solver == "slsqp" else _SOLVERS[a.solver]
        self.method = _METHODS[a.predictor]
        self.warm_start = bool(a.warm_start)
        self.horizon = int(cfg.horizon)
        self.dt = float(cfg.sampling_time)
        self.pred_step = float(cfg.step_multiplier) * self.dt  # predictor step s·δ
        self.params = self.system.params  # the plant's
        # the predictor's (agent.model: relative errors or absolute values; else the plant's)
        self.model_params = model_params(cfg, self.params, self.system.module.PARAMS)
        self.lo = self.system.lo
        self.hi = self.system.hi
        self.center = 0.5 * (self.hi + self.lo)
        self.radius = 0.5 * (self.hi - self.lo)
        self.initial_action = np.array(a.initial_action, float)
        self.R = np.array(cfg.cost.R, float)
        self.gamma = float(a.gamma)
        self.max_iter = int(a.max_iter)
        self.tol = float(a.tol)
        c = a.critic
        self.initial_weight = float(c.initial_weight)
        self.critic_settings = C.CriticSettings(
            buffer_size=int(c.buffer_size), period=int(c.period), ridge=float(c.ridge),
            weight_min=float(c.weight_min), weight_max=float(c.weight_max),
            initial_weight=self.initial_weight, psd_projection=bool(c.psd_projection),
            eigenvalue_max=float(c.eigenvalue_max), learning=bool(c.learning),
            optimizer=V.OPT_SLSQP_COMPILED if compiled and c.optimizer == "slsqp"
            else _CODES["optimizer"][c.optimizer], data=_CODES["data"][c.data],
            buffer_rows=int(c.buffer_rows), pair=_CODES["pair"][c.pair],
            slsqp_restart_initial=c.slsqp.restart == "initial", slsqp_tol=float(c.slsqp.tol),
            slsqp_max_iter=int(c.slsqp.max_iter),
            slsqp_numerical=c.slsqp.gradient == "numerical", eigen=_CODES["eigen"][c.eigen])
        self.predictor_start = _CODES["predictor_start"][a.predictor_start]
        self.fallback = bool(a.fallback)
        self.slsqp_ftol = float(a.tol) ** 2 if a.slsqp.ftol is None else float(a.slsqp.ftol)
        self.slsqp_numerical = a.slsqp.gradient == "numerical"
        self.slsqp_physical = a.slsqp.variables == "physical"
        self.uses_critic = self.kind != A.MPC
        self.last_solve: dict = {}
        self.actor_settings = A.ActorSettings(
            kind=self.kind, solver=self.solver, method=self.method, warm_start=self.warm_start,
            init_action=self.initial_action, lo=self.lo, hi=self.hi, R=self.R,
            gamma=self.gamma, max_iter=self.max_iter, tol=self.tol, horizon=self.horizon,
            pred_step=self.pred_step, predictor_start=self.predictor_start,
            fallback=self.fallback, slsqp_ftol=self.slsqp_ftol,
            slsqp_numerical=self.slsqp_numerical, slsqp_physical=self.slsqp_physical,
            hessian=_CODES["hessian"][a.hessian])
        # the actor's workspace (`engine.actor.ActorWork`) for `plan`: its stage matrices are
        # this agent's current ones (`_P`)
        self.work = self._A.actor_work(self.actor_settings, self.model_params)
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget the previous plan and restore the initial critic weights."""
        w0 = self._scale(self.initial_action)
        self._plan = np.tile(w0, (self.horizon, 1))
        self._theta = np.full(self._C.NFEAT, self.initial_weight)
        self._refresh_weights()

    @property
    def weights(self) -> np.ndarray:
        if not self.uses_critic:
            raise AttributeError("MPC has no critic weights")
        return self._theta.copy()

    @weights.setter
    def weights(self, value) -> None:
        if not self.uses_critic:
            raise AttributeError("MPC has no critic weights")
        v = np.asarray(value, float)
        nf = self._C.NFEAT
        if v.shape != (nf,):
            raise ValueError(f"critic weights must have shape ({nf},), got {v.shape}")
        self._theta = v.copy()
        self._refresh_weights()

    def _refresh_weights(self) -> None:
        nz = self.nx + self.nu
        PQ = np.zeros((nz, nz))
        self._C.critic_matrix(self._theta, PQ)
        self._P = self.work.P
        self._O.stage_weights(self.kind, self.R, PQ, self.gamma, self._P)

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
        """The actor objective J(x_k | u_1..u_N) of this agent (paper, eqs. for MPC/RQL/SQL)."""
        x = _state(state, self.system.state_names)
        return float(self._O.objective(x, x, self._actions(actions), self._P, self.pred_step,
                                       self.model_params, self.method, _NOGRAD))

    def gradient(self, state, actions) -> np.ndarray:
        """∂J/∂u (N × NU) by the adjoint of the prediction."""
        x = _state(state, self.system.state_names)
        G = np.empty((self.horizon, self.nu))
        self._O.objective(x, x, self._actions(actions), self._P, self.pred_step,
                          self.model_params, self.method, G)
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
        n_steps = int(round(e.t_final / self.dt))
        interval = float(cfg.log.interval)
        log_every = max(1, int(round(interval / self.dt))) if interval > 0 else 1
        p = cfg.plant
        plant = M.PlantSettings(
            dt=self.dt, params=self.params,
            integrator=_CODES["integrator"][p.integrator], rtol=float(p.rtol),
            atol=float(p.atol), max_step=float(p.max_step) * self.dt,
            first_step=float(p.first_step), clock=_CODES["clock"][p.clock],
            cost=_CODES["cost"][p.cost])
        actor = self.actor_settings
        run = RunSettings(n_steps=n_steps, t_final=float(e.t_final),
                                     log_every=log_every, goal=self.system.goal,
                                     max_state_norm=float(e.max_state_norm))
        samples = n_steps if plant.clock == M.CLOCK_EXACT else int(run.t_final / self.dt) + 2
        noise, disturbance = draws(cfg, run_index, samples, self.nx, self.nu)
        world = Uncertainty(model_params=self.model_params, noise=noise,
                            disturbance=disturbance)
        return plant, actor, self.critic_settings, run, world

    def critic_replay(self, states, actions) -> np.ndarray:
        """The critic updates of a closed loop replayed on its applied pairs (rows of states,
        K × NX, and actions, K × NU) without the actor; returns the final weights (RQL, SQL)."""
        if not self.uses_critic:
            raise AttributeError("MPC has no critic")
        return self._C.critic_replay(
            np.ascontiguousarray(states, dtype=float), np.ascontiguousarray(actions, dtype=float),
            self.R, self.gamma, self.critic_settings)


def make_agent(cfg: DictConfig) -> Agent:
    return Agent(cfg)
