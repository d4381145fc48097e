"""The engine compiled for a system: one copy of the engine's modules per system, in which
`engine.system` is that system's module.

numba inlines a system's functions into the engine's (`dynamics`, `jacobian`, `plant_step`, …
are compile-time globals), so every system runs the same engine code at full speed. A
system's copy is the package `predrl._engines.<key>` (key = the system's name and a hash of its
source), loaded from the files of predrl/engine/ with its own numba cache folder
(`fingerprint.cache_dir()/systems/<key>`): numba's cache is per source file, so copies of one
file compiled against different systems must not share a folder. `predrl.engine.*` itself is
the copy for ENDI (`engine.system`).
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import re
import sys
import types
from collections import namedtuple
from pathlib import Path

import numba
from numba import njit

from predrl.engine.fingerprint import cache_dir

ENGINE_DIR = Path(__file__).resolve().parent
# what a system module must define (README, "Other systems"): its name, state and action
# names and sizes, the names of its parameters, start and goal settings, the compiled
# dynamics f(x, u, p, out), its Jacobian ∂f/∂[x|u] (NX × NX+NU), the sample-and-hold plant
# step, the goal test and the runaway test, and the two Python functions that build the start
# state and the goal test's parameters from the config
REQUIRED = ("NAME", "STATE_NAMES", "ACTION_NAMES", "NX", "NU", "PARAMS", "START", "GOAL",
            "dynamics", "jacobian", "plant_step", "goal", "runaway", "start_state",
            "goal_params")


@njit(cache=True)
def _no_curvature(x, u, p, lam, pred_step, S, col, radius, m, Cout):
    """A system without `euler_curvature`: the fast solver uses the Gauss–Newton Hessian."""
    return


@njit(cache=True)
def no_nominal(x, p, out):
    """A system without a nominal policy (HAS_NOMINAL False): zero action. The CALF agent,
    the only one that calls it, is refused on such a system before anything runs."""
    for a in range(out.shape[0]):
        out[a] = 0.0


# optional names and their defaults: the Euler predictor's curvature for the exact Hessian
# of the fast solver (HAS_CURVATURE, euler_curvature), parameters that must be > 0 (POSITIVE),
# the size of the committed studies (STUDY_SIZE), a nominal stabilising policy
# `nominal_policy(x, p, out)` for the CALF agent (HAS_NOMINAL, nominal_policy)
OPTIONAL = {"HAS_CURVATURE": False, "euler_curvature": _no_curvature, "POSITIVE": (),
            "STUDY_SIZE": {"runs": 10, "t_final": 30.0}, "HAS_NOMINAL": False,
            "nominal_policy": no_nominal}

Engine = namedtuple("Engine", ["model", "objective", "linalg", "critic", "critic_variants",
                               "actor", "rk45", "loop"])


class SystemModuleError(ValueError):
    """A system module is missing or lacks a required name (one line)."""


def source_file(spec: str) -> Path:
    """The file of the system module `spec`: a path ending in .py, or an importable module."""
    if spec.endswith(".py"):
        p = Path(spec).expanduser().resolve()
        if not p.is_file():
            raise SystemModuleError(f"system module file {spec!r} does not exist")
        return p
    try:
        found = importlib.util.find_spec(spec)
    except (ImportError, ValueError) as e:
        raise SystemModuleError(f"system module {spec!r} cannot be imported: {e}") from None
    if found is None or not found.origin or not found.origin.endswith(".py"):
        raise SystemModuleError(f"system module {spec!r} is not an importable Python module "
                           "(give a module path such as mypkg.mysystem or a .py file)")
    return Path(found.origin)


def _key(name: str, path: Path) -> str:
    digest = hashlib.sha256(path.read_bytes()).hexdigest()[:10]
    return re.sub(r"[^A-Za-z0-9_]", "_", f"{name}_{digest}")


def load_module(spec: str) -> types.ModuleType:
    """Import the system module `spec` (module path or .py file), its compiled functions
    cached in its own folder; checks that it defines every name of REQUIRED."""
    path = source_file(spec)
    key = _key(path.stem, path)
    name = spec if not spec.endswith(".py") else f"predrl._systems.{key}"
    if name in sys.modules:
        return sys.modules[name]
    old = numba.config.CACHE_DIR
    numba.config.CACHE_DIR = str(cache_dir() / "systems" / key)
    try:
        if spec.endswith(".py"):
            mspec = importlib.util.spec_from_file_location(name, path)
            mod = importlib.util.module_from_spec(mspec)
            sys.modules[name] = mod
            try:
                mspec.loader.exec_module(mod)
            except BaseException:
                del sys.modules[name]
                raise
        else:
            mod = importlib.import_module(spec)
    except (Exception, SystemExit) as e:
        raise SystemModuleError(f"system module {path}: importing it failed: "
                                f"{import_error(e, path)}") from None
    finally:
        numba.config.CACHE_DIR = old
    missing = [n for n in REQUIRED if not hasattr(mod, n)]
    if missing:
        raise SystemModuleError(f"system module {spec!r} lacks {', '.join(missing)} (a system "
                           f"module defines {', '.join(REQUIRED)}; README, 'Other systems')")
    return mod


def import_error(e: BaseException, path: Path) -> str:
    """`<file>:<line>: <exception>: <message>` of an exception raised while importing the
    module file `path`: a syntax error's own place, else the innermost line of that file in
    the traceback (else the innermost line)."""
    import traceback

    if isinstance(e, SyntaxError) and e.filename:
        return f"{e.filename}:{e.lineno}: {type(e).__name__}: {e.msg}"
    frames = traceback.extract_tb(e.__traceback__)
    mine = [f for f in frames if Path(f.filename).resolve() == path]
    fr = (mine or frames)[-1] if frames else None
    msg = str(e).splitlines()[0] if str(e) else ""
    at = f"{fr.filename}:{fr.lineno}: " if fr else ""
    return f"{at}{type(e).__name__}{': ' + msg if msg else ''}"


def option(mod: types.ModuleType, name: str):
    """The system's value of an OPTIONAL name, or its default."""
    return getattr(mod, name, OPTIONAL[name])


def engine_for(mod: types.ModuleType) -> Engine:
    """The engine compiled for the system module `mod` (loaded once per process)."""
    from predrl.engine import system as default

    if mod.__name__ == default.__name__ or getattr(mod, "__file__", None) == _endi_file():
        from predrl.engine import (
            actor,
            critic,
            critic_variants,
            linalg,
            loop,
            model,
            objective,
            rk45,
        )
        return Engine(model, objective, linalg, critic, critic_variants, actor, rk45, loop)
    path = Path(mod.__file__).resolve()
    key = _key(str(mod.NAME), path)
    pkg_name = f"predrl._engines.{key}"
    if pkg_name + ".loop" not in sys.modules:
        _ensure_package("predrl._engines")
        pkg = types.ModuleType(pkg_name)
        pkg.__path__ = [str(ENGINE_DIR)]
        pkg.__package__ = pkg_name
        sysmod = types.ModuleType(pkg_name + ".system")
        for n in REQUIRED:
            setattr(sysmod, n, getattr(mod, n))
        for n in OPTIONAL:
            setattr(sysmod, n, option(mod, n))
        sys.modules[pkg_name] = pkg
        sys.modules[pkg_name + ".system"] = sysmod
        old = numba.config.CACHE_DIR
        numba.config.CACHE_DIR = str(cache_dir() / "systems" / key)
        try:
            importlib.import_module(pkg_name + ".loop")
        except BaseException:
            for m in [m for m in sys.modules if m == pkg_name or m.startswith(pkg_name + ".")]:
                del sys.modules[m]
            raise
        finally:
            numba.config.CACHE_DIR = old
    m = {n: sys.modules[f"{pkg_name}.{n}"] for n in Engine._fields}
    return Engine(**m)


def _endi_file() -> str:
    from predrl.systems import endi
    return endi.__file__


def _ensure_package(name: str) -> None:
    if name not in sys.modules:
        pkg = types.ModuleType(name)
        pkg.__path__ = []
        sys.modules[name] = pkg
