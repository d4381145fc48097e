"""Systems as plugins: the plant a run controls, chosen by the config group `system`
(conf/system/<name>.yaml) whose `system.module` names the module holding the system's compiled
model (`engine.binding.REQUIRED`). Built in: `endi` (the paper's), `kinematic` (the
three-wheel kinematic robot), `pendulum` (the inverted pendulum); your own: README, "Other
systems".
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import ModuleType

import numpy as np

import predrl.engine  # noqa: F401  (sets numba's cache folder before a system compiles)
from predrl.engine.binding import Engine, engine_for, load_module, option

BUILTIN = ("endi", "kinematic", "pendulum")


@dataclass(frozen=True)
class System:
    """A system as a run uses it: its module, the engine compiled for it, and the values of
    the config's `system` node as arrays."""
    name: str
    module: ModuleType
    engine: Engine
    params: np.ndarray  # in the order of module.PARAMS
    lo: np.ndarray  # action bounds
    hi: np.ndarray
    goal: np.ndarray  # the goal test's parameters (module.goal_params)
    start: dict

    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(self.module.STATE_NAMES)

    @property
    def action_names(self) -> tuple[str, ...]:
        return tuple(self.module.ACTION_NAMES)

    def start_state(self, draw: float) -> np.ndarray:
        """The start state of the run whose seeded draw is `draw` (uniform on [0, 2π))."""
        x = np.ascontiguousarray(self.module.start_state(float(draw), self.start), dtype=float)
        if x.shape != (self.module.NX,):
            raise ValueError(f"system {self.name}: start_state gave shape {x.shape}, "
                             f"expected ({self.module.NX},)")
        return x


def module_of(cfg_system) -> ModuleType:
    """The system module the config's `system.module` names, its names and sizes checked
    (`contract.check_names`; SystemModuleError otherwise)."""
    from predrl.contracts.system import check_names

    mod = load_module(str(cfg_system.module))
    check_names(mod)
    return mod


def from_config(cfg) -> System:
    """The system of the resolved config cfg (validated by `check`)."""
    s = cfg.system
    mod = module_of(s)
    params = np.array([float(s.params[k]) for k in mod.PARAMS], dtype=float)
    bounds = np.array([[float(b) for b in pair] for pair in s.action_bounds], dtype=float)
    start = {k: float(s.start[k]) for k in mod.START}
    goal = np.ascontiguousarray(mod.goal_params({k: float(s.goal[k]) for k in mod.GOAL}),
                                dtype=float)
    return System(name=str(s.name), module=mod, engine=engine_for(mod), params=params,
                  lo=np.ascontiguousarray(bounds[:, 0]), hi=np.ascontiguousarray(bounds[:, 1]),
                  goal=goal, start=start)


def check(cfg, fail) -> None:
    """Validate the config's `system` node, cost.R and agent.initial_action against the
    system module, and the module itself before anything compiles (`predrl.contracts.system`:
    its names and sizes, then each of its functions called once in plain Python on the
    config's values); `fail(key, value, rule)` raises the one-line error."""
    try:
        mod = module_of(cfg.system)
    except ValueError as e:
        fail("system.module", cfg.system.module, str(e))
    check_settings(cfg, mod, fail)
    check_functions(cfg, mod, fail)


def check_settings(cfg, mod: ModuleType, fail) -> None:
    """The config's system.name, params, start, goal, action_bounds, agent.initial_action and
    cost.R against the module's names and sizes."""
    from predrl.contracts.system import check_config_name

    s = cfg.system
    check_config_name(mod, s.name, fail)
    for section, names in (("params", mod.PARAMS), ("start", mod.START), ("goal", mod.GOAL)):
        given = dict(s[section])
        extra = sorted(set(given) - set(names))
        missing = [n for n in names if n not in given]
        if extra or missing:
            what = f"unknown {', '.join(extra)}" if extra else f"missing {', '.join(missing)}"
            fail(f"system.{section}", given, f"{what}; system {s.name} takes exactly "
                 f"{', '.join(names) or 'nothing'}")
        for n in names:
            v = given[n]
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                fail(f"system.{section}.{n}", v, "must be a finite number")
            if f"{section}.{n}" in option(mod, "POSITIVE") and not v > 0:
                fail(f"system.{section}.{n}", v, "must be > 0")
    nu, nz = mod.NU, mod.NX + mod.NU
    b = [list(p) for p in s.action_bounds]
    if (len(b) != nu or not all(len(p) == 2 and all(math.isfinite(x) for x in p)
                                and p[0] < p[1] for p in b)):
        fail("system.action_bounds", b, f"must be {nu} pairs [lo, hi] with finite lo < hi "
             f"({', '.join(mod.ACTION_NAMES)})")
    ia = list(cfg.agent.initial_action)
    if len(ia) != nu or not all(b[i][0] <= ia[i] <= b[i][1] for i in range(nu)):
        fail("agent.initial_action", ia, f"must be {nu} numbers ({', '.join(mod.ACTION_NAMES)}) "
             f"within system.action_bounds {b}")
    R = list(cfg.cost.R)
    if len(R) != nz or not all(math.isfinite(r) and r >= 0 for r in R):
        names = ", ".join((*mod.STATE_NAMES, *mod.ACTION_NAMES))
        fail("cost.R", R, f"must be {nz} finite non-negative entries ({names})")


def check_functions(cfg, mod: ModuleType, fail) -> None:
    """Each function of the module called once in plain Python on the config's values
    (`predrl.contracts.system.check_functions`); after `check_settings`."""
    from predrl.contracts import system as contract

    s = cfg.system
    b = np.array([[float(x) for x in p] for p in s.action_bounds], dtype=float)
    try:
        contract.check_functions(
            mod, np.array([float(s.params[k]) for k in mod.PARAMS], dtype=float),
            {k: float(s.start[k]) for k in mod.START}, {k: float(s.goal[k]) for k in mod.GOAL},
            b[:, 0].copy(), b[:, 1].copy(), float(cfg.sampling_time),
            float(cfg.step_multiplier * cfg.sampling_time), float(cfg.experiment.max_state_norm))
    except contract.SystemModuleError as e:
        fail("system.module", s.module, str(e))
