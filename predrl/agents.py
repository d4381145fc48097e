"""Agents: MPC, roll-out Q-learning (RQL) and stacked Q-learning (SQL) built from a config.

An agent turns the resolved config into the arrays the compiled kernels take, and exposes
the actor objective, its gradient and one actor solve for a given state. The closed loop
itself (critic updates included) runs compiled in `predrl.kernels.episode`.
"""

from __future__ import annotations

import numpy as np
from omegaconf import DictConfig

from predrl import kernels as K

_KINDS = {"mpc": K.MPC, "rql": K.RQL, "sql": K.SQL}
_SOLVERS = {"fast": K.FAST, "slsqp": K.SLSQP}
_METHODS = {"euler": K.EULER, "rk4": K.RK4}
_NOGRAD = np.empty((0, 0))


def _state(state) -> np.ndarray:
    """The state as a contiguous float array of shape (5,); ValueError naming it otherwise."""
    x = np.ascontiguousarray(state, dtype=float)
    if x.shape != (K.NX,) or not np.all(np.isfinite(x)):
        raise ValueError(f"state must be {K.NX} finite numbers (x, y, alpha, v, omega), got "
                         f"{np.asarray(state).tolist()!r}")
    return x


class Agent:
    """A predictive agent. `plan(state)` optimizes the N × 2 action sequence of the actor
    objective with the current critic weights; `weights` are those critic weights (RQL, SQL)."""

    def __init__(self, cfg: DictConfig):
        a = cfg.agent
        self.name = a.name
        self.kind = _KINDS[a.name]
        self.solver = _SOLVERS[a.solver]
        self.method = _METHODS[a.predictor]
        self.warm_start = bool(a.warm_start)
        self.horizon = int(cfg.horizon)
        self.dt = float(cfg.sampling_time)
        self.h = float(cfg.step_multiplier) * self.dt  # predictor step s·δ
        self.mass = float(cfg.system.mass)
        self.inertia = float(cfg.system.inertia)
        self.lo = np.array([cfg.system.force_bounds[0], cfg.system.torque_bounds[0]], float)
        self.hi = np.array([cfg.system.force_bounds[1], cfg.system.torque_bounds[1]], float)
        self.center = 0.5 * (self.hi + self.lo)
        self.radius = 0.5 * (self.hi - self.lo)
        self.initial_action = np.array(a.initial_action, float)
        self.R = np.array(cfg.cost.R, float)
        self.gamma = float(a.gamma)
        self.max_iter = int(a.max_iter)
        self.tol = float(a.tol)
        c = a.critic
        self.initial_weight = float(c.initial_weight)
        # the critic's settings as plain values, in the order the kernels take them
        self._critic_args = (int(c.buffer_size), int(c.period), float(c.ridge),
                             float(c.weight_min), float(c.weight_max), self.initial_weight,
                             bool(c.psd_projection), float(c.eigenvalue_max))
        self.uses_critic = self.kind != K.MPC
        self.last_solve: dict = {}
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget the previous plan and restore the initial critic weights."""
        w0 = self._scale(self.initial_action)
        self._plan = np.tile(w0, (self.horizon, 1))
        self._theta = np.full(K.NFEAT, self.initial_weight)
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
        if v.shape != (K.NFEAT,):
            raise ValueError(f"critic weights must have shape ({K.NFEAT},), got {v.shape}")
        self._theta = v.copy()
        self._refresh_weights()

    def _refresh_weights(self) -> None:
        PQ = np.zeros((K.NZ, K.NZ))
        K.critic_matrix(self._theta, PQ)
        self._P = np.empty((self.horizon, K.NZ, K.NZ))
        K.stage_weights(self.kind, self.R, PQ, self.gamma, self._P)

    # ------------------------------------------------------------------ math
    def _scale(self, actions):
        return (np.asarray(actions, float) - self.center) / self.radius

    def _actions(self, actions) -> np.ndarray:
        U = np.ascontiguousarray(actions, dtype=float)
        if U.shape != (self.horizon, K.NU):
            raise ValueError(f"actions must have shape ({self.horizon}, {K.NU}), got {U.shape}")
        return U

    def objective(self, state, actions) -> float:
        """The actor objective J(x_k | u_1..u_N) of this agent (paper, eqs. for MPC/RQL/SQL)."""
        x = _state(state)
        return float(K.objective(x, self._actions(actions), self._P, self.h, self.mass,
                                 self.inertia, self.method, _NOGRAD))

    def gradient(self, state, actions) -> np.ndarray:
        """∂J/∂u (N × 2) by the adjoint of the prediction."""
        x = _state(state)
        G = np.empty((self.horizon, K.NU))
        K.objective(x, self._actions(actions), self._P, self.h, self.mass, self.inertia,
                    self.method, G)
        return G

    def plan(self, state) -> np.ndarray:
        """Solve the actor problem at `state`; returns the optimized actions (N × 2).
        Statistics of the solve are in `last_solve`. A state that is not 5 finite numbers
        raises ValueError."""
        x = _state(state)
        it, conv, failed, J = K.actor_step(
            x, self._plan, self._P, self.h, self.mass, self.inertia, self.method,
            self.center, self.radius, self._scale(self.initial_action), self.warm_start,
            self.solver, self.max_iter, self.tol)
        self.last_solve = {"iterations": int(it), "converged": bool(conv),
                           "failed": bool(failed), "objective": float(J)}
        return self.center + self.radius * self._plan

    # ------------------------------------------------------------------ closed loop
    def episode_arguments(self, cfg: DictConfig, x0: np.ndarray) -> tuple:
        """Arguments of `kernels.episode` for one run of cfg from x0."""
        e = cfg.experiment
        n_steps = int(round(e.t_final / self.dt))
        interval = float(cfg.log.interval)
        log_every = max(1, int(round(interval / self.dt))) if interval > 0 else 1
        return (np.ascontiguousarray(x0, dtype=float), n_steps, self.dt, self.h, self.kind,
                self.solver, self.method, self.warm_start, self.initial_action, self.lo,
                self.hi, self.mass, self.inertia, self.R, self.gamma, self.max_iter, self.tol,
                *self._critic_args, self.horizon, log_every,
                float(e.park_radius), float(np.deg2rad(e.park_angle_deg)),
                float(e.max_state_norm))

    def critic_replay(self, states, actions) -> np.ndarray:
        """The critic updates of a closed loop replayed on its applied pairs (rows of states,
        N × 5, and actions, N × 2) without the actor; returns the final weights (RQL, SQL)."""
        if not self.uses_critic:
            raise AttributeError("MPC has no critic")
        buf_size, period, ridge, wmin, wmax, theta0, psd, emax = self._critic_args
        return K.critic_replay(
            np.ascontiguousarray(states, dtype=float), np.ascontiguousarray(actions, dtype=float),
            self.R, theta0, self.gamma, buf_size, period, ridge, wmin, wmax, psd, emax)


def make_agent(cfg: DictConfig) -> Agent:
    return Agent(cfg)
