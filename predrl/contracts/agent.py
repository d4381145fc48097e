"""The agent-module contract (docs/agents.md, "Your own agent"), checked before anything runs.

An agent module names its agent and composes it from the engine's built-in parts
(`predrl.agents.parts`), so it brings no compiled code and costs no compile:

- `NAME` (str): the agent's name, as `agent.name` gives it (letters, digits, '-', '_'; not a
  built-in agent's name);
- `stages(N, gamma)`: the actor objective's stage table, N × 2 finite non-negative weights
  (a_i of the stage cost ρ, b_i of the critic Q̂ at predicted stage i), for every N >= MIN_HORIZON;
- optional `FEATURES`: "full" (default) | "diagonal" | a function (nx, nu) returning the mask
  (0 or 1) over the (nx+nu)(nx+nu+1)/2 quadratic monomials z_a z_b, a <= b, row by row;
- optional `VALUE` (bool, default False): the critic is a state value V̂(x) = Q̂(x, 0);
- optional `MIN_HORIZON` (int >= 1, default 1);
- optional `CERTIFICATE` (bool, default False): the critic, a state value (VALUE = True), is
  solved under CALF's certificate and the system's nominal policy acts where it fails
  (`predrl.engine.calf`; docs/agents.md, "CALF"); the agent then needs the critic settings
  and the `agent.calf` section the built-in calf's YAML sets, checked with the config.

The critic's TD target (one-step or n-step, `agent.critic.td_n`) and its other settings are
the agent's YAML's (`conf/agent/<name>.yaml`), checked with the rest of the config.

Each finding raises AgentModuleError with one line: the module's file, what is wrong, what is
allowed.
"""

from __future__ import annotations

import importlib
import importlib.util
import re
import sys
from pathlib import Path
from types import ModuleType

import numpy as np

from predrl.agents.parts import Features
from predrl.agents.spec import BUILTIN, AgentSpec

REQUIRED = ("NAME", "stages")
OPTIONAL = {"FEATURES": "full", "VALUE": False, "MIN_HORIZON": 1, "CERTIFICATE": False}
_NAME_RE = re.compile(r"^[A-Za-z0-9_-]+$")


class AgentModuleError(ValueError):
    """An agent module is missing, or breaks its contract (one line)."""


def _bad(where: str, what: str) -> None:
    raise AgentModuleError(f"agent module {where}: {what}")


def import_module(spec: str) -> ModuleType:
    """Import the agent module `spec`: a .py file (relative: to the working directory) or an
    importable module path."""
    from predrl.engine.binding import import_error

    if spec.endswith(".py"):
        path = Path(spec).expanduser().resolve()
        if not path.is_file():
            raise AgentModuleError(f"agent module file {spec!r} does not exist")
        name = f"predrl._agents.{re.sub(r'[^A-Za-z0-9_]', '_', path.stem)}_{abs(hash(path))}"
        if name in sys.modules:
            return sys.modules[name]
        mspec = importlib.util.spec_from_file_location(name, path)
        mod = importlib.util.module_from_spec(mspec)
        try:
            mspec.loader.exec_module(mod)
        except (Exception, SystemExit) as e:
            _bad(str(path), f"importing it failed: {import_error(e, path)}")
        sys.modules[name] = mod
        return mod
    try:
        return importlib.import_module(spec)
    except (Exception, SystemExit) as e:
        raise AgentModuleError(f"agent module {spec!r} cannot be imported: "
                               f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}"
                               ) from None


def where(mod: ModuleType) -> str:
    f = getattr(mod, "__file__", None)
    return str(Path(f).resolve()) if f else mod.__name__


def load_spec(spec: str) -> AgentSpec:
    """The AgentSpec of the agent module `spec`, its names and types checked."""
    mod = import_module(spec)
    at = where(mod)
    missing = [n for n in REQUIRED if not hasattr(mod, n)]
    if missing:
        _bad(at, f"lacks {', '.join(missing)} (an agent module defines NAME and "
             "stages(N, gamma); optional FEATURES, VALUE, MIN_HORIZON, CERTIFICATE)")
    name = mod.NAME
    if not isinstance(name, str) or not _NAME_RE.match(name):
        _bad(at, f"NAME = {name!r}: must be a name of letters, digits, '-' and '_'")
    if name in BUILTIN:
        _bad(at, f"NAME = {name!r} is a built-in agent's; choose another name")
    if not callable(mod.stages):
        _bad(at, f"stages = {mod.stages!r}: must be a function stages(N, gamma)")
    feats = getattr(mod, "FEATURES", OPTIONAL["FEATURES"])
    if isinstance(feats, str):
        if feats not in Features.__members__:
            _bad(at, f"FEATURES = {feats!r}: allowed: {', '.join(Features.__members__)}, or a "
                 "function (nx, nu) returning the feature mask")
        feats = Features[feats]
    elif not callable(feats):
        _bad(at, f"FEATURES = {feats!r}: allowed: {', '.join(Features.__members__)}, or a "
             "function (nx, nu) returning the feature mask")
    value = getattr(mod, "VALUE", OPTIONAL["VALUE"])
    if not isinstance(value, bool):
        _bad(at, f"VALUE = {value!r}: must be True or False")
    mh = getattr(mod, "MIN_HORIZON", OPTIONAL["MIN_HORIZON"])
    if not isinstance(mh, int) or isinstance(mh, bool) or mh < 1:
        _bad(at, f"MIN_HORIZON = {mh!r}: must be an integer >= 1")
    cert = getattr(mod, "CERTIFICATE", OPTIONAL["CERTIFICATE"])
    if not isinstance(cert, bool):
        _bad(at, f"CERTIFICATE = {cert!r}: must be True or False")
    if cert and not value:
        _bad(at, "CERTIFICATE = True needs VALUE = True (the certificate bounds a state value "
             "V̂(x))")
    return AgentSpec(name, mod.stages, feats, value=value, min_horizon=mh, module=at,
                     certificate=cert)


def _call(at: str, what: str, fn, *args):
    try:
        return np.asarray(fn(*args), dtype=float)
    except Exception as e:  # noqa: BLE001  (the module's own error, reported on one line)
        msg = str(e).splitlines()[0] if str(e) else ""
        _bad(at, f"{what} raised {type(e).__name__}{': ' + msg if msg else ''}")


def check_parts(spec: AgentSpec, nx: int, nu: int, horizon: int, gamma: float) -> None:
    """The spec's stage table at the horizons around `horizon` and its feature mask for a
    system of nx states and nu actions: shapes, finite non-negative weights, a 0/1 mask with a
    feature whenever the objective has a critic term."""
    at = spec.module or f"predrl.agents.spec.BUILTIN[{spec.name!r}]"
    for N in sorted({spec.min_horizon, spec.min_horizon + 1, max(horizon, spec.min_horizon)}):
        T = _call(at, f"stages({N}, {gamma})", spec.stages, N, gamma)
        if T.shape != (N, 2):
            _bad(at, f"stages({N}, {gamma}) has shape {T.shape}; must be ({N}, 2): per stage "
                 "the weight of the stage cost and of the critic")
        if not np.all(np.isfinite(T)) or np.any(T < 0):
            _bad(at, f"stages({N}, {gamma}) = {T.tolist()}: every weight must be a finite "
                 "number >= 0")
        if not np.any(T != 0):
            _bad(at, f"stages({N}, {gamma}) is all zeros: the objective would not depend on "
                 "the actions")
    nf = (nx + nu) * (nx + nu + 1) // 2
    m = (spec.mask(nx, nu) if isinstance(spec.features, Features)
         else _call(at, f"FEATURES({nx}, {nu})", spec.features, nx, nu))
    if m.shape != (nf,):
        _bad(at, f"FEATURES({nx}, {nu}) has shape {m.shape}; the critic of a system of {nx} "
             f"states and {nu} actions has {nf} quadratic features z_a z_b (a <= b)")
    if not np.all((m == 0) | (m == 1)):
        _bad(at, f"FEATURES({nx}, {nu}) = {m.tolist()}: every entry must be 0 or 1")
    if spec.uses_critic(max(horizon, spec.min_horizon), gamma) and not np.any(
            spec.mask(nx, nu)):
        _bad(at, "the feature mask keeps no feature, but the objective has a critic term")
