"""The benchmark's anchor: predrl's MPC written as a CasADi NLP and solved by IPOPT, warm-started,
in a closed loop on predrl's own compiled plant.

The NLP is built once per configuration (`CasadiMPC`): single shooting over the scaled actions
w ∈ [-1, 1]^{N×2} (u = c + r·w, as predrl's actor), the Euler prediction x̂_1 = x_k,
x̂_{i+1} = x̂_i + s·δ·f(x̂_i, u_i) with ENDI's f, and J = Σ_{i=1..N} γ^{i-1} χ_iᵀ diag(R) χ_i,
the parameter being the current state. Each control step starts IPOPT from the previous solution
shifted by one step (last action repeated) and its bound multipliers shifted the same way. The
plant between samples is `engine.model.plant_step` (the exact sample-and-hold step); CasADi only
optimizes. Needs the optional extra `pip install -e '.[bench]'` (casadi).
"""

from __future__ import annotations

import time

import numpy as np
from omegaconf import DictConfig

from predrl.engine.model import NU, NX, plant_step


def available() -> bool:
    try:
        import casadi  # noqa: F401
    except ImportError:
        return False
    return True


def _supported(cfg: DictConfig) -> None:
    """The anchor models the paper profile's MPC only; anything else is refused by name."""
    checks = [("system", cfg.system.name, "endi"), ("agent", cfg.agent.name, "mpc"),
              ("agent.predictor", cfg.agent.predictor, "euler"),
              ("agent.predictor_start", cfg.agent.predictor_start, "current"),
              ("plant.integrator", cfg.plant.integrator, "exact"),
              ("plant.clock", cfg.plant.clock, "exact")]
    for key, value, allowed in checks:
        if value != allowed:
            raise ValueError(f"the CasADi anchor supports {key}={allowed} only, got {value!r}")


class CasadiMPC:
    """MPC's actor problem of the resolved config `cfg` as one IPOPT solver (built here, once):
    IPOPT's tol (default 1e-8, its own), max_iter, and mu_init (1e-4: a warm start begins near
    the solution, so with a small barrier; IPOPT's default 0.1 took 10–30 % more iterations)."""

    def __init__(self, cfg: DictConfig, tol: float = 1e-8, max_iter: int = 100,
                 mu_init: float = 1e-4):
        import casadi as ca

        _supported(cfg)
        self.N = N = int(cfg.horizon)
        self.dt = float(cfg.sampling_time)
        self.pred_step = h = float(cfg.step_multiplier) * self.dt
        self.params = np.array([float(cfg.system.params.mass), float(cfg.system.params.inertia)])
        m, inertia = self.params
        lo = np.array([b[0] for b in cfg.system.action_bounds], float)
        hi = np.array([b[1] for b in cfg.system.action_bounds], float)
        self.center, self.radius = 0.5 * (hi + lo), 0.5 * (hi - lo)
        self.R = R = np.array(cfg.cost.R, float)
        gamma = float(cfg.agent.gamma)
        self.w_init = (np.array(cfg.agent.initial_action, float) - self.center) / self.radius

        w = ca.SX.sym("w", N * NU)  # (w_1, .., w_N), two entries per stage
        x0 = ca.SX.sym("x0", NX)
        x = x0
        J = 0
        for i in range(N):
            u = self.center + self.radius * w[NU * i:NU * (i + 1)]
            z = ca.vertcat(x, u)
            J += gamma ** i * ca.dot(R * z, z)
            if i < N - 1:
                x = x + h * ca.vertcat(x[3] * ca.cos(x[2]), x[3] * ca.sin(x[2]), x[4],
                                       u[0] / m, u[1] / inertia)
        self.objective = ca.Function("J", [x0, w], [J])  # J(x0, w), for the tests
        opts = {"print_time": False, "record_time": True, "ipopt.print_level": 0, "ipopt.sb": "yes",
                "ipopt.tol": tol, "ipopt.max_iter": max_iter,
                "ipopt.warm_start_init_point": "yes", "ipopt.mu_init": mu_init}
        self.solver = ca.nlpsol("mpc", "ipopt", {"x": w, "p": x0, "f": J}, opts)
        self.reset()

    def reset(self) -> None:
        """Back to the initial plan (the initial action in every stage), no multipliers."""
        self.plan = np.tile(self.w_init, self.N)
        self.lam = np.zeros(self.N * NU)

    def solve(self, x) -> tuple[np.ndarray, dict]:
        """One control step at state x from the shifted previous solution; returns the
        physical plan (N × 2) and IPOPT's statistics (success, return_status, iter_count)."""
        start = np.concatenate([self.plan[NU:], self.plan[-NU:]])
        lam0 = np.concatenate([self.lam[NU:], self.lam[-NU:]])
        r = self.solver(x0=start, p=x, lbx=-1.0, ubx=1.0, lam_x0=lam0)
        self.plan = np.asarray(r["x"], float).ravel()
        self.lam = np.asarray(r["lam_x"], float).ravel()
        st = self.solver.stats()
        stats = {"success": bool(st["success"]), "return_status": st["return_status"],
                 "iter_count": int(st["iter_count"]), "t_wall": float(st["t_wall_total"]),
                 "t_eval": sum(float(st[k]) for k in ("t_wall_nlp_f", "t_wall_nlp_grad_f",
                                                      "t_wall_nlp_hess_l"))}
        return self.center + self.radius * self.plan.reshape(self.N, NU), stats

    def loop(self, x0, n_steps: int) -> dict:
        """The closed loop from x0 over n_steps samples: IPOPT at each sample, u_1 held over δ
        through predrl's exact plant. Returns states (n_steps × 5, at the samples), actions
        (n_steps × 2), the physical plans, IPOPT's per-step iterations and failures (steps whose
        solve did not end in IPOPT's success, by IPOPT's return status), the loop's µs per step
        (wall clock), the part of it inside the solver call (CasADi's t_wall_total) and, of
        that, in CasADi's evaluations of J, its gradient and Hessian."""
        self.reset()
        x = np.ascontiguousarray(x0, dtype=float).copy()
        xn = np.empty(NX)
        u = np.empty(NU)
        states = np.empty((n_steps, NX))
        actions = np.empty((n_steps, NU))
        plans = np.empty((n_steps, self.N, NU))
        iters = np.empty(n_steps, dtype=np.int64)
        ipopt_s = eval_s = 0.0
        failures: dict[str, int] = {}
        t0 = time.perf_counter()
        for k in range(n_steps):
            states[k] = x
            plan, st = self.solve(x)
            plans[k] = plan
            iters[k] = st["iter_count"]
            ipopt_s += st["t_wall"]
            eval_s += st["t_eval"]
            if not st["success"]:
                failures[st["return_status"]] = failures.get(st["return_status"], 0) + 1
            u[:] = plan[0]
            actions[k] = u
            plant_step(x, u, self.dt, self.params, xn)
            x[:] = xn
        elapsed = time.perf_counter() - t0
        return {"states": states, "actions": actions, "plans": plans, "iters": iters,
                "failures": failures, "us_per_step": elapsed / max(n_steps, 1) * 1e6,
                "solver_us_per_step": ipopt_s / max(n_steps, 1) * 1e6,
                "eval_us_per_step": eval_s / max(n_steps, 1) * 1e6}
