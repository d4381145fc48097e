"""What an agent is to predrl: an `AgentSpec` of built-in parts (`predrl.agents.parts`), the
built-in agents by name, and the spec of the config's agent (a built-in one, or the module
`agent.module` names, checked by `predrl.contracts.agent`).

Built in (docs/agents.md has their equations and sources):

| name | actor objective | critic |
| --- | --- | --- |
| mpc | Σ_{i=1..N} γ^{i-1} ρ(x̂_i, u_i) | none |
| rql | Σ_{i=1..N-1} γ^{i-1} ρ(x̂_i, u_i) + Q̂(x̂_N, u_N) | Q̂, full quadratic |
| sql | Σ_{i=1..N} Q̂(x̂_i, u_i) | Q̂, full quadratic |
| rpv | Σ_{i=1..N-1} γ^{i-1} ρ(x̂_i, u_i) + γ^{N-1} V̂(x̂_N) | V̂(x), diagonal |
| rql_diag | as rql | Q̂, diagonal (quadratic without mixed terms) |
| rql_td | as rql | Q̂, full quadratic, 3-step TD target (its YAML: agent.critic.td_n = 3) |
| calf | as rpv, or the system's nominal policy π₀ | V̂(x), diagonal, under the certificate |
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from predrl.agents.parts import Features, Objective, feature_mask


@dataclass(frozen=True)
class AgentSpec:
    """An agent as parts: its name, its stage table `stages(N, γ)` (N × 2: the weights of ρ
    and of the critic at each predicted stage), its critic's feature map (a built-in
    `Features` or a function (nx, nu) -> mask over the quadratic monomials), whether the
    critic is a state value V̂(x) = Q̂(x, 0), the smallest horizon it is defined for, whether
    it is certified (CALF: its critic is solved under the certificate and the system's
    nominal policy acts where the certificate fails; `predrl.engine.calf`) and (for an agent
    from outside the package) the file of its module."""
    name: str
    stages: Callable[[int, float], np.ndarray]
    features: Features | Callable[[int, int], np.ndarray] = Features.full
    value: bool = False
    min_horizon: int = 1
    module: str | None = None
    certificate: bool = False

    def table(self, N: int, gamma: float) -> np.ndarray:
        """The stage table for horizon N, as the engine takes it (C-ordered floats)."""
        return np.ascontiguousarray(self.stages(N, gamma), dtype=float)

    def mask(self, nx: int, nu: int) -> np.ndarray:
        """The critic's mask over the (nx+nu)(nx+nu+1)/2 quadratic monomials (1.0 or 0.0)."""
        if isinstance(self.features, Features):
            return feature_mask(self.features, self.value, nx, nu)
        m = np.asarray(self.features(nx, nu), dtype=float).copy()
        if self.value:
            m *= feature_mask(Features.full, True, nx, nu)
        return np.ascontiguousarray(m)

    def uses_critic(self, N: int, gamma: float) -> bool:
        """Whether the objective has a critic term at horizon N."""
        return bool(np.any(self.table(N, gamma)[:, 1] != 0.0))


BUILTIN = {
    "mpc": AgentSpec("mpc", Objective.mpc.stages),
    "rql": AgentSpec("rql", Objective.rql.stages),
    "sql": AgentSpec("sql", Objective.sql.stages),
    "rpv": AgentSpec("rpv", Objective.rpv.stages, Features.diagonal, value=True, min_horizon=2),
    "rql_diag": AgentSpec("rql_diag", Objective.rql.stages, Features.diagonal),
    # RQL whose critic learns from the n-step TD target; n is agent.critic.td_n, set to 3 by
    # conf/agent/rql_td.yaml (the actor and the features are rql's)
    "rql_td": AgentSpec("rql_td", Objective.rql.stages),
    "calf": AgentSpec("calf", Objective.rpv.stages, Features.diagonal, value=True,
                      min_horizon=2, certificate=True),
}
NAMES = tuple(BUILTIN)  # the built-in agents, in the order they are listed


def runs_on(spec: AgentSpec, sysm) -> bool:
    """Whether the agent runs on the system module `sysm`: a certified agent (CALF) needs the
    system's nominal policy (HAS_NOMINAL)."""
    return not spec.certificate or bool(getattr(sysm, "HAS_NOMINAL", False))


def names_on(sysm) -> tuple[str, ...]:
    """The built-in agents that run on the system module `sysm` (`runs_on`)."""
    return tuple(n for n in NAMES if runs_on(BUILTIN[n], sysm))


def spec_of(cfg_agent) -> AgentSpec:
    """The spec of the config's agent node: the module `agent.module` names (checked), else
    the built-in agent `agent.name` (KeyError if there is none: `check` refuses it first)."""
    if cfg_agent.get("module"):
        from predrl.contracts.agent import load_spec

        return load_spec(str(cfg_agent.module))
    return BUILTIN[str(cfg_agent.name)]


def check(cfg, fail) -> None:
    """Validate the config's agent against its spec before anything compiles: a built-in name
    or a module that passes its contract (`predrl.contracts.agent`), the module's NAME equal
    to agent.name, a horizon the agent is defined for, and a weight box that holds the masked
    critic weights at 0. `fail(key, value, rule)` raises the one-line error."""
    a = cfg.agent
    if a.get("module"):
        try:
            spec = spec_of(a)
        except ValueError as e:
            fail("agent.module", a.module, str(e))
        if spec.name != a.name:
            fail("agent.name", a.name, f"must be the agent module's NAME ({spec.name!r})")
    elif a.name not in BUILTIN:
        fail("agent.name", a.name, f"allowed: {', '.join(NAMES)}, or an agent module of your "
             "own (agent.module)")
    else:
        spec = BUILTIN[a.name]
    if cfg.horizon < spec.min_horizon:
        fail("horizon", cfg.horizon, f"must be >= {spec.min_horizon} for agent {a.name}")
    from predrl.contracts.agent import check_parts
    from predrl.systems import module_of

    sysm = module_of(cfg.system)
    try:
        check_parts(spec, int(sysm.NX), int(sysm.NU), int(cfg.horizon), float(a.gamma))
    except ValueError as e:
        fail("agent.module" if a.get("module") else "agent.name",
             a.get("module") or a.name, str(e))
    if spec.certificate:
        check_certificate(cfg, sysm, fail)
    c = a.critic
    masked = spec.value or spec.features is not Features.full
    if masked and not c.weight_min <= 0.0 <= c.weight_max:
        fail("agent.critic.weight_min", c.weight_min, "must be <= 0 <= agent.critic."
             f"weight_max for agent {a.name}, whose critic holds the weights of the features "
             "it does not have at 0")


# the critic settings the certified critic solve is built on (`engine.calf`), key: allowed
_CALF_CRITIC = {"period": 1, "optimizer": "lsq", "data": "latest", "pair": "applied",
                "learning": True, "weight_min": 0.0}


def check_certificate(cfg, sysm, fail) -> None:
    """The CALF agent needs the system's nominal policy (HAS_NOMINAL, `nominal_policy`), the
    critic it is built on (_CALF_CRITIC: solved every sample by the box least squares over the
    latest applied transitions; weights >= 0, so that V̂ >= 0 everywhere) and a certificate
    with finite settings, decay and lower bound >= 0."""
    name = cfg.agent.name
    if not getattr(sysm, "HAS_NOMINAL", False):
        fail("agent.name", name, f"agent {name} needs a nominal policy; system "
             f"{sysm.NAME} has none (allowed systems: those whose module defines "
             "nominal_policy, e.g. pendulum, kinematic)")
    c = cfg.agent.critic
    for key, want in _CALF_CRITIC.items():
        if c[key] != want:
            fail(f"agent.critic.{key}", c[key], f"must be {want!r} for agent {name} (its "
                 "certified critic solve, predrl.engine.calf)")
    for key, v in cfg.agent.calf.items():
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            fail(f"agent.calf.{key}", v, "must be a finite number >= 0")
