"""Model error, measurement noise and actuator disturbance: what separates the agent's world
from the plant (docs/beyond-the-paper.md), from the config's keys

    agent.model.error           relative error of the predictor's parameters,
                                p̂ = p · (1 + error) with p from system.params: one number for
                                every parameter (e.g. -0.2: all 20 % low), or {name: error, ...}
    agent.model.params          absolute values of the predictor's parameters instead:
                                {name: value, ...}, or null (none)
    noise.std                   std of the Gaussian noise added to the state the agent sees at
                                every sample: one number for every state component, or a list
                                of one per component (in the system's state order)
    disturbance.std             std of the Gaussian disturbance added to the action the plant
                                receives over every sample interval (one number, or one per
                                action)
    disturbance.bias            a constant added to it (one number, or one per action)

The plant always runs with system.params. Noise and disturbance are drawn per run from
generators seeded by (experiment.seed, run) and a stream tag, so run j sees the same draws for
every agent and hyper-parameter, and a run is reproducible bit for bit. With every key at zero
the closed loop is today's, bit for bit, and the config hash is the one without these keys.
"""

from __future__ import annotations

import math

import numpy as np

# the generators' stream tags: default_rng([seed, run, tag]) (the start state's is [seed, run])
NOISE_STREAM, DISTURBANCE_STREAM = 1, 2


def _values(v) -> list | None:
    """The config value as a list of numbers (a number gives one), None if it is neither."""
    if isinstance(v, bool):
        return None
    if isinstance(v, (int, float)):
        return [v]
    try:
        out = list(v)
    except TypeError:
        return None
    if not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in out):
        return None
    return out


def vector(v, n: int) -> np.ndarray:
    """One number per component (a single number is broadcast to n)."""
    vals = _values(v)
    arr = np.array(vals, dtype=float)
    return np.full(n, arr[0]) if arr.size == 1 else arr


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def errors(cfg, names) -> tuple[dict, dict]:
    """(relative errors, absolute values) of the predictor's parameters, by name, from
    agent.model (a number as error applies to every parameter of `names`)."""
    m = cfg.agent.model
    err = m.error
    rel = {n: err for n in names} if _values(err) is not None and not hasattr(err, "keys") \
        else dict(err or {})
    absolute = dict(m.params or {})
    return rel, absolute


def check(cfg, mod, fail) -> None:
    """Validate agent.model, noise and disturbance against the system module `mod`;
    `fail(key, value, rule)` raises the one-line error."""
    names = tuple(mod.PARAMS)
    positive = {n for n in names if f"params.{n}" in getattr(mod, "POSITIVE", ())}
    m = cfg.agent.model
    listing = f"system {cfg.system.name} has the parameters {', '.join(names) or 'none'}"
    if not (_number(m.error) or hasattr(m.error, "keys")):
        fail("agent.model.error", m.error, "must be one number (every parameter) or "
             f"{{name: number, ...}}; {listing}")
    if not (m.params is None or hasattr(m.params, "keys")):
        fail("agent.model.params", m.params, f"must be null or {{name: number, ...}}; {listing}")
    rel, absolute = errors(cfg, names)
    for key, given in (("agent.model.error", rel), ("agent.model.params", absolute)):
        extra = sorted(set(given) - set(names))
        if extra:
            fail(key, given, f"unknown {', '.join(extra)}; {listing}")
    for n, v in rel.items():
        if not (_number(v) and v > -1):
            fail(f"agent.model.error.{n}", v, "must be a finite number > -1 (a relative error: "
                 "the predictor uses system.params × (1 + error))")
    for n, v in absolute.items():
        if not _number(v):
            fail(f"agent.model.params.{n}", v, "must be a finite number")
        if n in positive and not v > 0:
            fail(f"agent.model.params.{n}", v, "must be > 0")
    both = sorted(n for n in set(rel) & set(absolute) if rel[n] != 0)
    if both:
        fail("agent.model.params", absolute, f"{', '.join(both)} also has a non-zero "
             "agent.model.error; give each parameter's error either relative or absolute")
    for key, v, n, what, signed in (
            ("noise.std", cfg.noise.std, mod.NX, mod.STATE_NAMES, False),
            ("disturbance.std", cfg.disturbance.std, mod.NU, mod.ACTION_NAMES, False),
            ("disturbance.bias", cfg.disturbance.bias, mod.NU, mod.ACTION_NAMES, True)):
        vals = None if hasattr(v, "keys") else _values(v)
        ok = vals is not None and len(vals) in (1, n) and all(
            math.isfinite(x) and (signed or x >= 0) for x in vals)
        if not ok:
            rule = "finite" if signed else "finite and >= 0"
            shown = v if vals is None else (vals[0] if _number(v) else vals)
            fail(key, shown, f"must be one number or {n} numbers "
                 f"({', '.join(what)}), {rule}")


def model_params(cfg, params: np.ndarray, names) -> np.ndarray:
    """The predictor's parameters: the plant's `params` (in the order `names`) with
    agent.model's absolute values and relative errors applied. Without any, a copy of params
    (the same numbers, bit for bit)."""
    out = np.array(params, dtype=float)
    rel, absolute = errors(cfg, names)
    for i, n in enumerate(names):
        if n in absolute:
            out[i] = float(absolute[n])
        elif float(rel.get(n, 0.0)) != 0.0:
            out[i] = out[i] * (1.0 + float(rel[n]))
    return out


def draws(cfg, run: int, n_samples: int, nx: int, nu: int) -> tuple[np.ndarray, np.ndarray]:
    """(noise, disturbance) of run `run`: n_samples × nx and n_samples × nu arrays, or 0-row
    arrays when switched off (all std and bias zero)."""
    seed = int(cfg.experiment.seed)
    std = vector(cfg.noise.std, nx)
    noise = np.zeros((0, nx))
    if np.any(std > 0):
        rng = np.random.default_rng([seed, int(run), NOISE_STREAM])
        noise = np.ascontiguousarray(rng.standard_normal((n_samples, nx)) * std)
    dstd = vector(cfg.disturbance.std, nu)
    bias = vector(cfg.disturbance.bias, nu)
    dist = np.zeros((0, nu))
    if np.any(dstd > 0) or np.any(bias != 0):
        dist = np.tile(bias, (n_samples, 1))
        if np.any(dstd > 0):
            rng = np.random.default_rng([seed, int(run), DISTURBANCE_STREAM])
            dist = dist + rng.standard_normal((n_samples, nu)) * dstd
        dist = np.ascontiguousarray(dist)
    return noise, dist


def without_effect(d: dict) -> dict:
    """The plain config d without the sections that change nothing (no model error, no noise,
    no disturbance, no agent module): the config hash of a run without them is the one from
    before they existed."""
    d = dict(d)
    agent = dict(d.get("agent", {}))
    model = agent.get("model")
    if isinstance(model, dict) and not model.get("params"):
        err = model.get("error", 0.0)
        vals = list(err.values()) if isinstance(err, dict) else _values(err)
        if vals is not None and all(float(v) == 0.0 for v in vals):
            agent.pop("model")
    if agent.get("module", 0) is None:
        agent.pop("module")  # a built-in agent: the hash it had before agents were modules
    d["agent"] = agent
    for section, keys in (("noise", ("std",)), ("disturbance", ("std", "bias"))):
        s = d.get(section)
        if isinstance(s, dict) and all(
                all(float(x) == 0.0 for x in (_values(s.get(k, 0.0)) or [1.0])) for k in keys):
            d.pop(section)
    return d
