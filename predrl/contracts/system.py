"""The system-module contract (README, "Other systems"; docs/plugin-checks.md), checked before
anything compiles: every name and size a module defines (`check_names`), and every function of
it called once in plain Python on arrays of the sizes the engine passes (`check_functions`):
the two Python functions on the config's values, the compiled ones through their Python source
(numba's `py_func`), where numpy checks every index. Each finding raises SystemModuleError with
one line: the module's file, what is wrong, what is allowed.

Plain numpy only, no engine module: the pre-flight check of every job runs it (within ms), and
so does `python -m predrl.tools.check`.
"""

from __future__ import annotations

import inspect
import math
import re
import traceback
from pathlib import Path
from types import ModuleType

import numpy as np

from predrl.engine.binding import OPTIONAL, REQUIRED, SystemModuleError
from predrl.store.runformat import ID_COLUMNS

# the compiled functions and the arguments the engine calls them with (engine.model,
# engine.actor); euler_curvature only when HAS_CURVATURE, nominal_policy (the CALF agent's
# fallback, engine.calf) only when HAS_NOMINAL
COMPILED = {
    "dynamics": ("x", "u", "p", "out"),
    "jacobian": ("x", "u", "p", "J"),
    "plant_step": ("x", "u", "dt", "p", "out"),
    "goal": ("x", "g"),
    "runaway": ("x", "max_norm"),
    "euler_curvature": ("x", "u", "p", "lam", "pred_step", "S", "col", "radius", "m", "Cout"),
    "nominal_policy": ("x", "p", "out"),
}
PYTHON = {"start_state": ("draw", "start"), "goal_params": ("goal",)}
# trajectory columns of a run file besides the state and action names (predrl.store.runformat)
RESERVED = ("t", "stage_cost", "cost", *ID_COLUMNS)
_NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_SYSTEM_NAME_RE = re.compile(r"^[A-Za-z0-9_-]+$")
SECTIONS = ("params", "start", "goal")
# draws of the start state tried (the runs draw uniformly on [0, 2π))
DRAWS = tuple(2.0 * math.pi * k / 8 for k in range(8))


def where(mod: ModuleType) -> str:
    """The module's file, as the messages name it."""
    f = getattr(mod, "__file__", None)
    return str(Path(f).resolve()) if f else mod.__name__


def _bad(mod, what: str) -> None:
    raise SystemModuleError(f"system module {where(mod)}: {what}")


def _is_int(v) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))


def _names(mod, key: str, *, identifiers: bool) -> tuple[str, ...]:
    v = getattr(mod, key)
    if isinstance(v, str):
        _bad(mod, f"{key} = {v!r} is a string; {key} must be a tuple of names, e.g. ({v!r},)")
    if not isinstance(v, (tuple, list)):
        _bad(mod, f"{key} = {v!r}: must be a tuple of names")
    for n in v:
        if not isinstance(n, str) or not (_NAME_RE.match(n) if identifiers else n):
            _bad(mod, f"{key} = {tuple(v)!r}: {n!r} is not a name (letters, digits and '_', "
                 "not starting with a digit)")
    dup = sorted({n for n in v if list(v).count(n) > 1})
    if dup:
        _bad(mod, f"{key} = {tuple(v)!r} names {', '.join(dup)} twice; names must be distinct")
    return tuple(v)


def _function(mod, key: str, args: tuple[str, ...], compiled: bool):
    import numba

    f = getattr(mod, key)
    if compiled and not numba.config.DISABLE_JIT:
        if not isinstance(f, numba.core.dispatcher.Dispatcher):
            _bad(mod, f"{key} must be compiled with numba (@njit(cache=True) def {key}"
                 f"({', '.join(args)}))")
        py = f.py_func
    else:
        if not callable(f):
            _bad(mod, f"{key} = {f!r} is not a function; it must be def {key}({', '.join(args)})")
        if isinstance(f, numba.core.dispatcher.Dispatcher):
            _bad(mod, f"{key} must be a plain Python function (not @njit): it takes the "
                 "config's values as a dict")
        py = f
    try:
        sig = inspect.signature(py)
        sig.bind(*args)
    except (TypeError, ValueError):
        _bad(mod, f"{key}{_signature(py)} takes the wrong arguments; the engine calls "
             f"{key}({', '.join(args)})")
    return py


def _signature(f) -> str:
    try:
        return str(inspect.signature(f))
    except (TypeError, ValueError):
        return "(...)"


def check_names(mod: ModuleType) -> None:
    """Every name of REQUIRED is there, of the right kind and size, and the optional ones
    (binding.OPTIONAL) that are given are well formed."""
    missing = [n for n in REQUIRED if not hasattr(mod, n)]
    if missing:
        _bad(mod, f"lacks {', '.join(missing)} (a system module defines "
             f"{', '.join(REQUIRED)}; docs/plugin-checks.md)")
    name = mod.NAME
    if not isinstance(name, str) or not _SYSTEM_NAME_RE.match(name):
        _bad(mod, f"NAME = {name!r}: must be a non-empty name of letters, digits, '_' and '-'")
    for key in ("NX", "NU"):
        v = getattr(mod, key)
        if not _is_int(v) or v < 1:
            _bad(mod, f"{key} = {v!r}: must be an integer >= 1")
    states = _names(mod, "STATE_NAMES", identifiers=True)
    actions = _names(mod, "ACTION_NAMES", identifiers=True)
    for key, names, size in (("STATE_NAMES", states, "NX"), ("ACTION_NAMES", actions, "NU")):
        n = getattr(mod, size)
        if len(names) != n:
            _bad(mod, f"{key} has {len(names)} names ({', '.join(names)}) but {size} = {n}; "
                 f"{key} must name each of the {size} entries, in order")
    both = sorted(set(states) & set(actions))
    if both:
        _bad(mod, f"{', '.join(both)} is both a state and an action name; the names of "
             "STATE_NAMES and ACTION_NAMES must be distinct (they are a run file's columns)")
    taken = [n for n in (*states, *actions) if n in RESERVED]
    if taken:
        _bad(mod, f"the state or action name {', '.join(taken)} is a run file's own column; "
             f"not allowed: {', '.join(RESERVED)}")
    for key in ("PARAMS", "START", "GOAL"):
        _names(mod, key, identifiers=False)
    hc = getattr(mod, "HAS_CURVATURE", OPTIONAL["HAS_CURVATURE"])
    if not isinstance(hc, (bool, np.bool_)):
        _bad(mod, f"HAS_CURVATURE = {hc!r}: must be True or False")
    if hc and not hasattr(mod, "euler_curvature"):
        _bad(mod, "HAS_CURVATURE = True but euler_curvature is not defined; define it or set "
             "HAS_CURVATURE = False (the fast solver then uses the Gauss-Newton Hessian)")
    hn = getattr(mod, "HAS_NOMINAL", OPTIONAL["HAS_NOMINAL"])
    if not isinstance(hn, (bool, np.bool_)):
        _bad(mod, f"HAS_NOMINAL = {hn!r}: must be True or False")
    if hn and not hasattr(mod, "nominal_policy"):
        _bad(mod, "HAS_NOMINAL = True but nominal_policy is not defined; define "
             "nominal_policy(x, p, out) (the action of a stabilising policy at x) or set "
             "HAS_NOMINAL = False (the CALF agent is then refused on this system)")
    for key, args in COMPILED.items():
        if key not in ("euler_curvature", "nominal_policy") or hasattr(mod, key):
            _function(mod, key, args, compiled=True)
    for key, args in PYTHON.items():
        _function(mod, key, args, compiled=False)
    pos = getattr(mod, "POSITIVE", ())
    if isinstance(pos, str) or not isinstance(pos, (tuple, list)):
        _bad(mod, f"POSITIVE = {pos!r}: must be a tuple of 'params.<name>', 'start.<name>' or "
             "'goal.<name>' entries")
    known = {f"{s}.{n}" for s, key in zip(SECTIONS, ("PARAMS", "START", "GOAL"), strict=True)
             for n in getattr(mod, key)}
    unknown = [p for p in pos if p not in known]
    if unknown:
        _bad(mod, f"POSITIVE names {', '.join(map(str, unknown))}, not among the module's "
             f"settings ({', '.join(sorted(known)) or 'none'})")
    size = getattr(mod, "STUDY_SIZE", OPTIONAL["STUDY_SIZE"])
    if (not isinstance(size, dict) or set(size) != {"runs", "t_final"}
            or not _is_int(size["runs"]) or size["runs"] < 1
            or not isinstance(size["t_final"], (int, float)) or not size["t_final"] > 0):
        _bad(mod, f"STUDY_SIZE = {size!r}: must be {{'runs': <integer >= 1>, 't_final': "
             "<seconds > 0>}")


def _raised(mod, call: str, e: BaseException, hint: str = "") -> None:
    """One line for an exception raised by the module's function: the line of the module's
    file it came from (else the innermost line), the exception, and a hint."""
    frames = traceback.extract_tb(e.__traceback__)
    mine = [f for f in frames if getattr(mod, "__file__", None)
            and Path(f.filename).resolve() == Path(mod.__file__).resolve()]
    fr = (mine or frames)[-1] if frames else None
    at = f" at {fr.filename}:{fr.lineno} ({(fr.line or '').strip()})" if fr else ""
    msg = str(e).splitlines()[0] if str(e) else ""
    _bad(mod, f"{call} raised {type(e).__name__}{': ' + msg if msg else ''}{at}{hint}")


def _array(mod, call: str, v, shape: tuple | None) -> np.ndarray:
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        _bad(mod, f"{call} returned {v!r}, not an array of numbers")
    if shape is None:
        if a.ndim != 1:
            _bad(mod, f"{call} returned shape {a.shape}; it must return a 1-D array")
    elif a.shape != shape:
        _bad(mod, f"{call} returned shape {a.shape}; it must return shape {shape}")
    if not np.all(np.isfinite(a)):
        _bad(mod, f"{call} returned {a.tolist()}: not every entry is finite")
    return a


def start_states(mod: ModuleType, start: dict) -> list[np.ndarray]:
    """start_state at the draws DRAWS: each of shape (NX,), finite."""
    out = []
    for d in DRAWS:
        call = f"start_state({d:.4g}, {start})"
        try:
            v = mod.start_state(float(d), dict(start))
        except Exception as e:  # noqa: BLE001  (the module's own code)
            _raised(mod, call, e)
        out.append(_array(mod, call, v, (mod.NX,)))
    return out


def goal_parameters(mod: ModuleType, goal: dict) -> np.ndarray:
    call = f"goal_params({goal})"
    try:
        v = mod.goal_params(dict(goal))
    except Exception as e:  # noqa: BLE001
        _raised(mod, call, e)
    return _array(mod, call, v, None)


def _probe(mod, key: str, args: tuple, fill: dict[int, str], what: str):
    """Call the Python source of the compiled function `key` on args; the arrays of args at
    the positions in `fill` (start NaN) must then be finite: the function wrote every entry."""
    f = getattr(mod, key)
    py = getattr(f, "py_func", f)
    names = COMPILED[key]
    call = f"{key}({', '.join(names)}) at {what}"
    sizes = ", ".join(f"{names[i]} {np.shape(a)}" for i, a in enumerate(args)
                      if isinstance(a, np.ndarray))
    try:
        r = py(*args)
    except IndexError as e:
        _raised(mod, call, e, f"; the engine passes {sizes}")
    except Exception as e:  # noqa: BLE001
        _raised(mod, call, e)
    for i, label in fill.items():
        a = args[i]
        bad = np.argwhere(~np.isfinite(a))
        if bad.size:
            idx = ", ".join(map(str, bad[0]))
            _bad(mod, f"{call} left {names[i]}[{idx}] = {a[tuple(bad[0])]} ({label}); it must "
                 f"write a finite value into every entry of {names[i]} {a.shape}")
    return r


def check_functions(mod: ModuleType, params: np.ndarray, start: dict, goal: dict,
                    lo: np.ndarray, hi: np.ndarray, dt: float, pred_step: float,
                    max_norm: float) -> None:
    """Call each function of the module once in plain Python on the config's values: the
    start state (shape (NX,), finite) at the draws DRAWS, the goal test's parameters (a finite
    1-D array); the compiled functions, through their Python source, at the first two start
    states and the actions lo, (lo + hi)/2, hi, on arrays of the engine's sizes: every index
    in range, every output entry written and finite, goal and runaway giving a truth value."""
    nx, nu = mod.NX, mod.NU
    xs = start_states(mod, start)
    g = goal_parameters(mod, goal)
    p = np.ascontiguousarray(params, dtype=float)
    center = 0.5 * (lo + hi)
    radius = 0.5 * (hi - lo)
    curvature = bool(getattr(mod, "HAS_CURVATURE", False)) and hasattr(mod, "euler_curvature")
    n = 2 * nu  # a horizon of 2
    rng = np.random.default_rng(0)
    for x0 in xs[:2]:
        for u0 in (lo, center, hi):
            x = x0.copy()
            u = np.array(u0, dtype=float)
            what = f"x = {np.round(x, 6).tolist()}, u = {u.tolist()}"
            _probe(mod, "dynamics", (x, u, p, np.full(nx, np.nan)), {3: "f(x, u)"}, what)
            _probe(mod, "jacobian", (x, u, p, np.full((nx, nx + nu), np.nan)),
                   {3: "∂f/∂[x|u]"}, what)
            _probe(mod, "plant_step", (x, u, float(dt), p, np.full(nx, np.nan)),
                   {4: "the state after dt"}, f"{what}, dt = {dt}")
            for key, args in (("goal", (x, g)), ("runaway", (x, float(max_norm)))):
                r = _probe(mod, key, args, {}, what)
                if not isinstance(r, (bool, np.bool_)):
                    _bad(mod, f"{key}({', '.join(COMPILED[key])}) at {what} returned {r!r}; it "
                         "must return True or False")
            if getattr(mod, "HAS_NOMINAL", False):
                _probe(mod, "nominal_policy", (x, p, np.full(nu, np.nan)), {2: "π₀(x)"}, what)
            if curvature:
                S = rng.standard_normal((nx, n))
                _probe(mod, "euler_curvature",
                       (x, u, p, np.ones(nx), float(pred_step), S, nu, radius, n,
                        np.zeros((n, n))), {9: "the curvature added"}, f"{what}, horizon 2")


def check_config_name(mod: ModuleType, name: str, fail) -> None:
    """system.name must be the module's NAME (the name results and reports give the system)."""
    if str(name) != mod.NAME:
        fail("system.name", name, f"system module {where(mod)} is named {mod.NAME!r} (its "
             f"NAME); system.name must equal it")
