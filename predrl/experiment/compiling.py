"""Whether a system's engine is compiled already, and the one line said before a cold compile.

numba compiles the closed loop of a system the first time a run of it starts (in each worker
process at once) and stores the machine code in its on-disk cache, one folder per engine
fingerprint (`predrl.engine.fingerprint.cache_dir`, base folder $PREDRL_NUMBA_CACHE). The engine
counts as compiled when numba's index of the closed loop `loop.episode` in that folder holds an
entry for the current source (numba's own test: same numba version, same source file stamp);
then a run loads the cached code in seconds. Otherwise the first run compiles it, which takes
minutes: `announce` says so in one line before the runs start.
"""

from __future__ import annotations

import sys
from pathlib import Path
from types import ModuleType

# the cold compile of one system's engine, as measured on a 2-core machine: about 100 s of CPU
# (docs/benchmark.md, Compile time), longer in wall time beside other work; a round number
COMPILE_MINUTES = "2-3"

_announced: set[str] = set()


def episode_index(mod: ModuleType) -> Path:
    """The file of numba's cache index of the closed loop compiled for the system module
    `mod` (it exists once the loop was compiled for some source; `is_compiled` checks it)."""
    from predrl.engine.binding import engine_for

    return Path(engine_for(mod).loop.episode._cache._cache_file._index_path)


def is_compiled(mod: ModuleType) -> bool:
    """True when the closed loop for system module `mod` is in numba's cache for this source
    (a run loads it instead of compiling). Imports the engine copy, compiles nothing."""
    from predrl.engine.binding import engine_for

    dispatcher = engine_for(mod).loop.episode
    try:
        return bool(dispatcher._cache._cache_file._load_index())
    except Exception:  # an unreadable index: numba recompiles and overwrites it
        return False


def message(system: str) -> str:
    return (f"predrl: compiling the engine for {system} (first use, ~{COMPILE_MINUTES} min; "
            "cached after)")


def announce(cfg, write=None) -> bool:
    """Before the runs of cfg start: if its system's engine is not compiled yet, write one line
    (`message`) with `write` (default: print to stderr), once per system and process. Returns
    whether it wrote."""
    from predrl.systems import module_of

    mod = module_of(cfg.system)
    key = str(getattr(mod, "__file__", mod.__name__))
    if key in _announced or is_compiled(mod):
        return False
    _announced.add(key)
    line = message(str(cfg.system.name))
    if write is None:
        print(line, file=sys.stderr, flush=True)
    else:
        write(line)
    return True
