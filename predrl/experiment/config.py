"""Typed configuration schema, composition over conf/, and semantic validation.

The dataclasses below are the schema Hydra merges conf/ into: an unknown key or a value of the
wrong type is rejected by OmegaConf before anything runs. `validate` then checks the ranges
that types cannot express. Every experiment is fully described by its resolved config.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import re
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, OmegaConf

from predrl.agents.choices import CODED as _CODED
from predrl.agents.choices import names as _names
from predrl.studies.baseline import BASELINE, HP_KEYS, SOLVERS


def data_dir(name: str) -> Path:
    """A folder of YAML files shipped with predrl: `predrl/<name>` in an installed package
    (the wheel maps conf/ and sweeps/ there), else `<checkout>/<name>` beside the package."""
    here = Path(__file__).resolve().parents[1]  # predrl/
    for d in (here / name, here.parent / name):
        if d.is_dir():
            return d
    return here.parent / name


CONF_DIR = data_dir("conf")  # the Hydra app's configs
SWEEPS_DIR = data_dir("sweeps")  # the paper's studies (`--config-name sampling` finds them)

PREDICTORS = _names(_CODED["agent.predictor"])
PROFILES = ("paper", "rcognita")
# the reproduction switches (README, "Reproduction choices"): allowed values, ours first
# (the values the engine takes as codes are the names of their enums, predrl.agents.choices)
CHOICES = {
    "agent.predictor_start": _names(_CODED["agent.predictor_start"]),
    "agent.slsqp.gradient": ("analytic", "numerical"),
    "agent.slsqp.variables": ("scaled", "physical"),
    "agent.slsqp_impl": ("scipy", "compiled"),
    "agent.critic.optimizer": _names(_CODED["agent.critic.optimizer"]),
    "agent.critic.slsqp.restart": ("previous", "initial"),
    "agent.critic.slsqp.gradient": ("analytic", "numerical"),
    "agent.critic.data": _names(_CODED["agent.critic.data"]),
    "agent.critic.pair": _names(_CODED["agent.critic.pair"]),
    "plant.integrator": _names(_CODED["plant.integrator"]),
    "plant.clock": _names(_CODED["plant.clock"]),
    "plant.cost": _names(_CODED["plant.cost"]),
    "runner.objective": ("failed", "median_cost"),
    # the speed choices (docs/speed.md): today's computation first, the default
    "agent.hessian": _names(_CODED["agent.hessian"]),
    "agent.critic.eigen": _names(_CODED["agent.critic.eigen"]),
}
# the speed choices at their default leave the config hash as it was before they existed
SPEED_DEFAULTS = {"agent.hessian": "fallback", "agent.critic.eigen": "lapack"}
# so does the TD target at one step (the critic that ran before the key existed)
TD_DEFAULTS = {"agent.critic.td_n": 1}


class ConfigError(ValueError):
    """A configuration value is out of range; the message is one line naming key, value, rule."""


@dataclass
class CriticSlsqpConfig:
    """The critic's SLSQP (agent.critic.optimizer=slsqp), rcognita's settings by default."""
    restart: str = "initial"  # start every update from the initial weights | the previous ones
    tol: float = 1e-7  # SLSQP's tol (scipy minimize's)
    max_iter: int = 200  # SLSQP's iteration limit
    gradient: str = "numerical"  # numerical (scipy's finite differences) | analytic


@dataclass
class ActorSlsqpConfig:
    """The actor's SLSQP (agent.solver=slsqp)."""
    gradient: str = "analytic"  # analytic (adjoint) | numerical (scipy's differences, rcognita)
    variables: str = "scaled"  # scaled to [-1, 1] (ours) | physical F, M (rcognita)
    ftol: float | None = None  # SLSQP's ftol; null: agent.tol squared (rcognita: 1e-7)


@dataclass
class CriticConfig:
    buffer_size: int = 50  # number of TD terms in the critic cost (paper: critic stack M = 50)
    period: int = 1  # update the critic every `period` control steps
    ridge: float = 1e-6  # λ of the pull ½λ Σ (AᵀA)_ii (ϑ_i − ϑ⁻_i)² towards the previous weights
    weight_min: float = -1e9  # lower bound on each weight in the least squares (rcognita: 0)
    weight_max: float = 1e9  # upper bound on each weight (rcognita: 1e3)
    initial_weight: float = 1.0  # all weights start at this value (rcognita: ones; paper: ϑ₀)
    psd_projection: bool = True  # after each fit, clip the critic matrix's eigenvalues to
    #                              [0, eigenvalue_max], so Q̂ >= 0 (ours; rcognita: the box only)
    eigenvalue_max: float = 1e3  # upper clip of the critic matrix's eigenvalues
    learning: bool = True  # false: the critic stays at its initial weights (frozen control)
    optimizer: str = "lsq"  # lsq: exact box least squares (ours) | slsqp: scipy SLSQP (rcognita)
    slsqp: CriticSlsqpConfig = field(default_factory=CriticSlsqpConfig)
    data: str = "latest"  # latest: the last buffer_size transitions (ours) | oldest: rows
    #                       0..buffer_size-1 of a zero-initialised buffer of buffer_rows (rcognita)
    buffer_rows: int = 200  # B of data=oldest (paper: buffer 200)
    pair: str = "applied"  # applied: (x_k, u_k) (ours) | previous_action: (x_k, u_{k-1}) (rcognita)
    eigen: str = "lapack"  # the projection's eigen-decomposition: lapack (numpy's eigh) | jacobi
    #                        (cyclic Jacobi of our own: cheaper, other rounding; docs/speed.md)
    td_n: int = 1  # steps n of the TD target, 1 <= n < buffer_size: the error of term j is
    #                ϑ·φ_{j-n} − γ^n ϑ⁻·φ_j − Σ_{m<n} γ^m ρ_{j-n+m} (1: the paper's one-step TD;
    #                docs/agents.md, "The TD target")


@dataclass
class CalfConfig:
    """The CALF agent's certificate (agent=calf; docs/agents.md, "CALF"): the critic's value
    at x_k must lie in [lb Σ_{j=k-M+1..k-1} |x_j|², V̂†(x†) − δ ν], else the nominal policy acts."""
    decay: float = 1e-3  # ν [1/s]: the certified decrease of V̂ per sample is δ ν (regelum's
    #                     default)
    lower_bound: float = 1e-3  # lb (regelum's default 0; its pendulum script 1e-3)
    norm_threshold: float = 0.0  # |x_k| at or below it: the nominal policy acts (regelum: 0)


@dataclass
class ModelConfig:
    """The predictor's model when it differs from the plant (predrl.experiment.uncertainty): per
    parameter of system.params, a relative error (p̂ = p (1 + error)) or an absolute value."""
    # relative errors: one number for every parameter, or {name: error, ...} (e.g.
    # {mass: -0.2}: the predictor's mass 20 % low); the predictor uses p (1 + error)
    error: Any = 0.0
    # absolute values instead: {name: value, ...} (e.g. {mass: 8.0}); null: none
    params: Any = None


@dataclass
class AgentConfig:
    name: str = "mpc"  # mpc | rql | sql | rpv | rql_diag | rql_td | calf | your own (agent.module's
    #                    NAME)
    module: str | None = None  # your own agent: a module path or a .py file (docs/agents.md,
    #                            "Your own agent"); null: the built-in agent of that name
    solver: str = "fast"  # fast (compiled) | slsqp (scipy reference)
    warm_start: bool = True  # start from the previous plan shifted by one step
    initial_action: list[float] = field(default_factory=list)  # the action of the first /
    #                                   cold-started plan, one number per action (set by the
    #                                   system's YAML, conf/system/<name>.yaml)
    predictor: str = "euler"  # euler (paper: Φ, Euler) | rk4
    gamma: float = 1.0  # discount factor, 0 < γ <= 1 (paper: γ)
    max_iter: int = 100  # actor iterations per control step
    tol: float = 1e-4  # actor tolerance: converged when no action moves by more than tol of
    #                    its half-range (SLSQP: ftol = tol^2)
    fallback: bool = True  # a failed solve applies the shifted previous plan (rcognita: no)
    predictor_start: str = "current"  # the prediction steps from the current state | stale:
    #                                   the plant state one integrator step older (rcognita)
    hessian: str = "fallback"  # fast solver, exact Hessian indefinite on the free set:
    #                 fallback (Gauss–Newton) | modified (Newton, eigenvalues made positive;
    #                 docs/speed.md)
    slsqp: ActorSlsqpConfig = field(default_factory=ActorSlsqpConfig)
    slsqp_impl: str = "compiled"  # the actor's and the critic's SLSQP: compiled
    #                 (predrl.engine.slsqp: scipy 1.15's iterates, compiled) | scipy (minimize,
    #                 objmode)
    critic: CriticConfig = field(default_factory=CriticConfig)
    calf: CalfConfig = field(default_factory=CalfConfig)  # acts on agent=calf only
    model: ModelConfig = field(default_factory=ModelConfig)  # the predictor's parameters


@dataclass
class SystemConfig:
    """The controlled system (conf/system/<name>.yaml; README, "Other systems")."""
    name: str = MISSING  # endi | kinematic | pendulum | your own (conf/system/<name>.yaml)
    module: str = MISSING  # the compiled model: a module path or a .py file
    params: dict[str, float] = field(default_factory=dict)  # the module's PARAMS (ENDI: mass
    #                                                           m [kg], inertia I [kg m²])
    action_bounds: list[Any] = field(default_factory=list)  # [lo, hi] per action (ENDI: F [N],
    #                                                           M [N m]); integers accepted
    start: dict[str, float] = field(default_factory=dict)  # the module's START settings
    #                                                          (ENDI: radius [m] of the circle)
    goal: dict[str, float] = field(default_factory=dict)  # the module's GOAL settings (ENDI:
    #                                                         within radius [m], heading within
    #                                                         angle_deg)


@dataclass
class CostConfig:
    R: list[float] = field(default_factory=list)  # the diagonal of R over χ = [state |
    #   action] (ENDI: x, y, α, v, ω, F, M), ρ = χᵀRχ; set by the system's YAML


@dataclass
class PlantConfig:
    """How the plant is integrated between samples, when samples are taken, how cost is kept."""
    integrator: str = "exact"  # exact sample-and-hold (ours) | rk45: scipy's RK45 rule (rcognita)
    rtol: float = 1e-3  # RK45's relative tolerance (rcognita's value)
    atol: float = 1e-5  # RK45's absolute tolerance (rcognita's value)
    max_step: float = 0.5  # rk45 and clock=rcognita: largest integrator step, in units of delta
    first_step: float = 1e-6  # [s] first integrator step (rk45, clock=rcognita)
    clock: str = "exact"  # exact: samples at k delta | rcognita: a sample when t - clock >= delta
    #                       on the integrator's grid (gaps of 1 or 1.5 delta)
    cost: str = "control"  # control: sum of rho(x_k, u_k) delta per sample (ours) |
    #                        integrator: rho delta after every integrator step (rcognita)


@dataclass
class NoiseConfig:
    """Measurement noise on the state the agent sees (predrl.experiment.uncertainty)."""
    std: Any = 0.0  # Gaussian std: one number for every state component, or one per component


@dataclass
class DisturbanceConfig:
    """Additive actuator disturbance on the action the plant receives
    (predrl.experiment.uncertainty)."""
    std: Any = 0.0  # Gaussian std, drawn per sample and held: one number or one per action
    bias: Any = 0.0  # constant offset: one number or one per action


@dataclass
class ExperimentConfig:
    runs: int = 30  # runs per experiment; run j starts at the seeded draw j (paper: 30 runs)
    t_final: float = 600.0  # [s] length of each run (paper: 600 s)
    seed: int = 0  # seed of the start draws (run j: from (seed, j))
    max_state_norm: float = 1e4  # runaway threshold (the system's: ENDI |(x, y, v, omega)|)


@dataclass
class LogConfig:
    interval: float = 0.1  # [s] between logged rows; 0 logs every control step


@dataclass
class RunnerConfig:
    n_jobs: int = 2  # workers; -1 = all cores, -k = all but k - 1 (joblib's rule)
    overwrite: bool = False  # recompute runs whose results already exist
    progress: bool = True  # tqdm progress bar
    wait_for_lock: bool = False  # another process holds the experiment's lock: wait (or exit 2)
    share_runs: bool = True  # take a run another study under results_dir already holds
    max_horizon: int = 200  # refuse larger horizons (solver memory and time grow as N^2 .. N^3)
    max_steps: int = 10_000_000  # refuse runs of more control steps (t_final / sampling_time)
    objective: str = "failed"  # what the Hydra task returns, which a search minimises
    #                            (docs/search.md): failed (the number of failed runs) |
    #                            median_cost (the median total cost, a run not ended ok = +inf)


@dataclass
class Config:
    agent: AgentConfig = field(default_factory=AgentConfig)
    # the baseline's defaults: predrl.studies.baseline.BASELINE
    sampling_time: float = BASELINE["sampling_time"]  # [s] the action is held on [kδ, (k+1)δ)
    #                                                   (paper: δ)
    step_multiplier: float = BASELINE["step_multiplier"]  # the predictor steps by s·δ, s >= 1
    #                                                       (paper: s)
    horizon: int = BASELINE["horizon"]  # actions optimized per control step (paper: N)
    profile: str = "paper"  # the reproduction profile the switches were set from (conf/profile/)
    variant: str = ""  # a name for this configuration (the ablation's variants); the analysis
    #                    names config variants by it
    system: SystemConfig = field(default_factory=SystemConfig)
    plant: PlantConfig = field(default_factory=PlantConfig)
    cost: CostConfig = field(default_factory=CostConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    disturbance: DisturbanceConfig = field(default_factory=DisturbanceConfig)
    experiment: ExperimentConfig = field(default_factory=ExperimentConfig)
    log: LogConfig = field(default_factory=LogConfig)
    runner: RunnerConfig = field(default_factory=RunnerConfig)
    study: str = "default"  # results go to <results_dir>/<study>/; letters, digits, - and _
    results_dir: str = "results"  # root of all results (relative: to the working directory)


def register_configs() -> None:
    cs = ConfigStore.instance()
    cs.store(name="predrl_schema", node=Config)


register_configs()

_STUDY_RE = re.compile(r"^[A-Za-z0-9_-]+$")


def _fail(key: str, value, rule: str) -> None:
    raise ConfigError(f"invalid config: {key}={value!r}: {rule}")


def _finite(key: str, value) -> None:
    if not math.isfinite(value):
        _fail(key, value, "must be a finite number")


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _check_bounds(bounds) -> None:
    """system.action_bounds is a list of [lo, hi] pairs of numbers (integers allowed)."""
    from omegaconf import ListConfig

    pairs = list(bounds) if isinstance(bounds, (list, ListConfig)) else None
    if pairs is None or not all(isinstance(p, (list, ListConfig)) and len(p) == 2
                                and all(_number(x) for x in p) for p in pairs):
        shown = OmegaConf.to_container(bounds) if isinstance(bounds, ListConfig) else bounds
        _fail("system.action_bounds", shown, "must be a list of [lo, hi] pairs of numbers, "
              "one per action")


def validate(cfg: DictConfig) -> None:
    """Raise ConfigError (one line: key, value, what is allowed) on the first bad value."""
    _check_choices(cfg)
    _check_sizes(cfg)
    _check_critic(cfg)
    _check_plant(cfg)
    _check_system(cfg)
    _check_outputs(cfg)


def _check_choices(cfg: DictConfig) -> None:
    """The keys of a fixed set of values."""
    a = cfg.agent
    if a.solver not in SOLVERS:
        _fail("agent.solver", a.solver, f"allowed: {', '.join(SOLVERS)}")
    if a.predictor not in PREDICTORS:
        _fail("agent.predictor", a.predictor, f"allowed: {', '.join(PREDICTORS)}")
    if cfg.profile not in PROFILES:
        _fail("profile", cfg.profile, f"allowed: {', '.join(PROFILES)}")
    for key, allowed in CHOICES.items():
        v = OmegaConf.select(cfg, key)
        if v not in allowed:
            _fail(key, v, f"allowed: {', '.join(allowed)}")


def _check_sizes(cfg: DictConfig) -> None:
    """Time, step, horizon, runs, seed and the actor's settings."""
    a = cfg.agent
    e = cfg.experiment
    for key, v in [("sampling_time", cfg.sampling_time), ("step_multiplier", cfg.step_multiplier),
                   ("experiment.t_final", e.t_final), ("agent.gamma", a.gamma)]:
        _finite(key, v)
    if not 0 < cfg.sampling_time < e.t_final:
        _fail("sampling_time", cfg.sampling_time,
              f"must satisfy 0 < sampling_time < experiment.t_final ({e.t_final})")
    if cfg.step_multiplier < 1:
        _fail("step_multiplier", cfg.step_multiplier, "must be >= 1")
    if cfg.horizon < 1:
        _fail("horizon", cfg.horizon, "must be an integer >= 1")
    if e.runs < 1:
        _fail("experiment.runs", e.runs, "must be an integer >= 1")
    if e.seed < 0:
        _fail("experiment.seed", e.seed, "must be an integer >= 0 (numpy's default_rng)")
    if not 0 < a.gamma <= 1:
        _fail("agent.gamma", a.gamma, "must satisfy 0 < gamma <= 1")
    if a.max_iter < 1:
        _fail("agent.max_iter", a.max_iter, "must be an integer >= 1")
    if not a.tol > 0:
        _fail("agent.tol", a.tol, "must be > 0")


def _check_critic(cfg: DictConfig) -> None:
    """The critic's settings and the SLSQP tolerances."""
    a = cfg.agent
    c = a.critic
    if c.buffer_size < 1:
        _fail("agent.critic.buffer_size", c.buffer_size, "must be an integer >= 1")
    if c.period < 1:
        _fail("agent.critic.period", c.period, "must be an integer >= 1")
    if not (math.isfinite(c.ridge) and c.ridge >= 0):
        _fail("agent.critic.ridge", c.ridge, "must be a finite number >= 0")
    if not c.weight_min < c.weight_max:
        _fail("agent.critic.weight_min", c.weight_min,
              f"must be < agent.critic.weight_max ({c.weight_max})")
    if not (math.isfinite(c.eigenvalue_max) and c.eigenvalue_max > 0):
        _fail("agent.critic.eigenvalue_max", c.eigenvalue_max, "must be a finite number > 0")
    if not c.weight_min <= c.initial_weight <= c.weight_max:
        _fail("agent.critic.initial_weight", c.initial_weight,
              f"must lie in [{c.weight_min}, {c.weight_max}]")
    if c.buffer_rows < 2:
        _fail("agent.critic.buffer_rows", c.buffer_rows, "must be an integer >= 2")
    if c.data == "oldest" and not 2 <= c.buffer_size <= c.buffer_rows:
        _fail("agent.critic.buffer_size", c.buffer_size,
              f"must lie in [2, agent.critic.buffer_rows ({c.buffer_rows})] with data=oldest")
    _check_td(c)
    cs = c.slsqp
    if not (math.isfinite(cs.tol) and cs.tol > 0):
        _fail("agent.critic.slsqp.tol", cs.tol, "must be a finite number > 0")
    if cs.max_iter < 1:
        _fail("agent.critic.slsqp.max_iter", cs.max_iter, "must be an integer >= 1")
    ftol = a.slsqp.ftol
    if ftol is not None and not (math.isfinite(ftol) and ftol > 0):
        _fail("agent.slsqp.ftol", ftol, "must be null (agent.tol squared) or a finite number > 0")


def _check_td(c: DictConfig) -> None:
    """The TD target's steps: 1 <= td_n < buffer_size (the window keeps buffer_size TD terms,
    so the ring holds buffer_size + td_n + 1 pairs), and n > 1 only for the default critic
    (the sliding sums of `engine.critic.critic_update`; the reproduction switches refit
    one-step rows)."""
    if c.td_n < 1:
        _fail("agent.critic.td_n", c.td_n, "must be an integer >= 1 (1: one-step TD)")
    if c.td_n == 1:
        return
    if c.td_n >= c.buffer_size:
        _fail("agent.critic.td_n", c.td_n, f"must be < agent.critic.buffer_size "
              f"({c.buffer_size})")
    for key, default in (("optimizer", "lsq"), ("data", "latest"), ("pair", "applied")):
        if c[key] != default:
            _fail("agent.critic.td_n", c.td_n, f"must be 1 with agent.critic.{key}={c[key]} "
                  f"(the n-step TD target needs optimizer=lsq, data=latest, pair=applied)")


def _check_plant(cfg: DictConfig) -> None:
    """The plant's integrator settings."""
    p = cfg.plant
    for key, v in [("plant.rtol", p.rtol), ("plant.atol", p.atol),
                   ("plant.max_step", p.max_step), ("plant.first_step", p.first_step)]:
        if not (math.isfinite(v) and v > 0):
            _fail(key, v, "must be a finite number > 0")
    if p.max_step > 1:
        _fail("plant.max_step", p.max_step, "must be <= 1 (a fraction of sampling_time)")
    if p.first_step > p.max_step * cfg.sampling_time:
        _fail("plant.first_step", p.first_step,
              f"must be <= plant.max_step * sampling_time ({p.max_step * cfg.sampling_time})")


def _check_system(cfg: DictConfig) -> None:
    """The system node (against its module) and the model error, noise and disturbance."""
    _check_bounds(cfg.system.action_bounds)
    for key, v in dict(cfg.system.goal).items():
        if key.endswith("angle_deg") and _number(v) and not v <= 180:
            _fail(f"system.goal.{key}", v, "must be <= 180 (a wrapped angle's magnitude never "
                  "exceeds 180 degrees)")
    from predrl.experiment import uncertainty
    from predrl.systems import check as check_system
    from predrl.systems import module_of

    check_system(cfg, _fail)
    from predrl.agents.spec import check as check_agent

    check_agent(cfg, _fail)
    uncertainty.check(cfg, module_of(cfg.system), _fail)


def _check_outputs(cfg: DictConfig) -> None:
    """The limits, the log interval, the workers and where results go."""
    e = cfg.experiment
    if not (math.isfinite(e.max_state_norm) and e.max_state_norm > 0):
        _fail("experiment.max_state_norm", e.max_state_norm, "must be a finite number > 0")
    if not (math.isfinite(cfg.log.interval) and cfg.log.interval >= 0):
        _fail("log.interval", cfg.log.interval, "must be a finite number >= 0 (0: every step)")
    if cfg.runner.n_jobs == 0:
        _fail("runner.n_jobs", cfg.runner.n_jobs, "must be != 0 (-1 = all cores)")
    if not _STUDY_RE.match(str(cfg.study)) or cfg.study in (".", ".."):
        _fail("study", cfg.study, "must be a plain name of letters, digits, '-' and '_'")
    if not str(cfg.results_dir).strip():
        _fail("results_dir", cfg.results_dir, "must be a non-empty path")


def _bool_keys(cls=None, prefix: str = "") -> frozenset[str]:
    """The dotted keys of the schema typed bool."""
    import dataclasses
    import typing

    cls = cls or Config
    out = set()
    for f in dataclasses.fields(cls):
        t = typing.get_type_hints(cls)[f.name]
        if t is bool:
            out.add(prefix + f.name)
        elif dataclasses.is_dataclass(t):
            out |= _bool_keys(t, f"{prefix}{f.name}.")
    return frozenset(out)


BOOL_KEYS = _bool_keys()


def check_overrides(overrides) -> None:
    """Refuse a non-boolean value for a boolean key on the command line (`runner.progress=2`):
    OmegaConf would take any integer and yes/no/on/off strings as a boolean. Each value of a
    sweep (`a=true,2`) is checked; other keys are left to the schema."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    for o in OverridesParser.create().parse_overrides(list(overrides)):
        if o.key_or_group not in BOOL_KEYS or o.is_delete():
            continue
        values = list(o.sweep_iterator()) if o.is_sweep_override() else [o.value()]
        for v in values:
            if not isinstance(v, bool):
                _fail(o.key_or_group, v, "must be true or false")


def one_line(exc: BaseException) -> str:
    """Hydra's and OmegaConf's composition errors on a single line (they span several)."""
    from hydra.errors import MissingConfigException

    def lines(e: BaseException) -> list[str]:
        text = getattr(e, "msg", None) or str(e)
        return [ln.strip() for ln in text.strip().splitlines()
                if ln.strip() and not ln.strip().startswith(
                    ("full_key:", "object_type=", "reference_type=", "Config search path"))]

    if isinstance(exc, MissingConfigException) and exc.options:
        return f"{lines(exc)[0]} (available: {', '.join(exc.options)})"
    parts = lines(exc)
    if exc.__cause__ is not None:
        parts += [ln for ln in lines(exc.__cause__)[:1] if ln not in parts]
    return ": ".join(p.rstrip(".:") for p in parts) or type(exc).__name__


def compose_config(overrides: list[str] | tuple[str, ...] = ()) -> DictConfig:
    """Compose conf/config.yaml with Hydra-style overrides (schema types checked, values not
    validated). A bad override raises ConfigError (one line), as on the command line."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    if GlobalHydra.instance().is_initialized():
        GlobalHydra.instance().clear()
    try:
        check_overrides(overrides)
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
            cfg = compose(config_name="config", overrides=list(overrides))
    except ConfigError:
        raise
    except Exception as e:  # Hydra's and OmegaConf's errors (unknown option, key, type)
        raise ConfigError(f"invalid config: {one_line(e)}") from e
    return cfg


def load_config(overrides: list[str] | tuple[str, ...] = ()) -> DictConfig:
    """Compose conf/config.yaml with Hydra-style overrides and validate the result. A bad
    override or value raises ConfigError (one line), as on the command line."""
    cfg = compose_config(overrides)
    validate(cfg)
    return cfg


def to_plain(cfg: DictConfig) -> dict:
    """The resolved config as a plain dict (without Hydra's own node)."""
    d = OmegaConf.to_container(cfg, resolve=True)
    d.pop("hydra", None)
    system = d.get("system")
    # action_bounds is typed list[Any] (OmegaConf's merge refuses an integer in a nested list
    # of floats): its numbers become floats here, so that 300 and 300.0 give one config hash
    if isinstance(system, dict) and isinstance(system.get("action_bounds"), list):
        system["action_bounds"] = [
            [float(x) if _number(x) else x for x in p] if isinstance(p, list) else p
            for p in system["action_bounds"]]
    return d


# Every key of the schema is exactly one of three kinds (docs/config-hash.md; a test enumerates
# the schema and checks each): in the run's path below runs/ (PATH_KEYS, the swept ones, as
# `agent-<a>/sampling_time-<δ>/...`), listed here as not changing a run's numbers (a key, or a
# whole section), or hashed: every other key is in the config hash, the path's `config-<hash>`.
PATH_KEYS = ("agent.name", *HP_KEYS)
NOT_AFFECTING_RESULTS = {
    "experiment.runs": "how many runs: run j is the same in an experiment of 5 or 30 runs (its "
                       "start is seeded by experiment.seed and j; j is in the file name)",
    "runner": "how the runs are scheduled and stored: workers, progress bar, lock waiting, "
              "recompute/reuse/share, the limits that refuse a config before it runs, and "
              "what the Hydra task returns to a searching sweeper (runner.objective: a number "
              "computed from the stored runs)",
    "study": "the study folder the runs go to (runner.share_runs takes a run from another "
             "study when its path below runs/ is the same)",
    "results_dir": "the folder the studies are in",
    "agent.slsqp_impl": "which implementation runs SLSQP: scipy's (driven through minimize) or "
                        "the compiled one (predrl.engine.slsqp), which takes the same iterates "
                        "(bit for bit on the tested problems and closed loops; "
                        "docs/rcognita-speed.md)",
}


def _drop(d: dict, dotted: str) -> None:
    head, _, rest = dotted.partition(".")
    if rest:
        if isinstance(d.get(head), dict):
            _drop(d[head], rest)
    else:
        d.pop(head, None)


def _select(d: dict, dotted: str):
    for k in dotted.split("."):
        if not isinstance(d, dict) or k not in d:
            return None
        d = d[k]
    return d


def hashed_settings(plain: dict) -> dict:
    """The settings of a plain resolved config (`to_plain`) that `config_hash` digests: all keys
    but the PATH_KEYS (in the run's path) and NOT_AFFECTING_RESULTS. Model error, noise and
    disturbance enter only when they change something, so a run without them keeps the hash it
    had before they existed (`uncertainty.without_effect`); so do the speed choices at their
    defaults (SPEED_DEFAULTS) and the one-step TD target (TD_DEFAULTS). `plain` is not
    changed."""
    from predrl.experiment.uncertainty import without_effect

    d = without_effect(copy.deepcopy(plain))
    for k in (*NOT_AFFECTING_RESULTS, *PATH_KEYS):
        _drop(d, k)
    for k, default in {**SPEED_DEFAULTS, **TD_DEFAULTS}.items():
        if _select(d, k) == default:
            _drop(d, k)
    if d.get("agent", {}).get("calf") == asdict(CalfConfig()):
        _drop(d, "agent.calf")  # hashes from before the CALF agent's settings existed
    return d


def digest(settings: dict) -> str:
    """Short hash (10 hex digits) of a dict of settings (keys sorted, compact JSON)."""
    blob = json.dumps(settings, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:10]


def config_hash(cfg: DictConfig) -> str:
    """Short hash of every setting that changes a run's numbers (`hashed_settings`)."""
    return digest(hashed_settings(to_plain(cfg)))
