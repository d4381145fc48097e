"""The engine fingerprint and the folder of numba's on-disk cache keyed on it (pure Python: no
engine module is imported here)."""

from __future__ import annotations

import functools
import hashlib
import os
import tempfile
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent  # predrl/
# besides every file of predrl/engine/, predrl/systems/ and predrl/agents/, the modules whose
# code makes a run's numbers
OTHER_FILES = ("episode.py",)
CACHE_ENV = "PREDRL_NUMBA_CACHE"


def engine_files(package: Path = PACKAGE) -> list[Path]:
    """The files hashed: every Python file of package/engine/, of the built-in systems
    (package/systems/) and of the agents (package/agents/), and OTHER_FILES, in a fixed
    order."""
    return [*(f for d in ("engine", "systems", "agents")
              for f in sorted((package / d).glob("*.py"))),
            *(package / n for n in OTHER_FILES)]


def fingerprint(package: Path = PACKAGE) -> str:
    """Short hash (12 hex digits) of the names and bytes of `engine_files(package)`."""
    digest = hashlib.sha256()
    for f in engine_files(package):
        digest.update(f.relative_to(package).as_posix().encode() + b"\0")
        digest.update(f.read_bytes())
        digest.update(b"\0")
    return digest.hexdigest()[:12]


@functools.lru_cache(maxsize=1)
def engine_fingerprint() -> str:
    """The fingerprint of this installation's engine (computed once per process)."""
    return fingerprint()


def _writable(d: Path) -> bool:
    try:
        d.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=d):
            pass
        return True
    except OSError:
        return False


def cache_dir(fp: str | None = None) -> Path:
    """numba's cache folder for the engine of fingerprint fp (default: this one):
    $PREDRL_NUMBA_CACHE/<fp> if that variable is set, else ~/.cache/predrl/numba/<fp>; a
    folder under the system's temporary directory if that one is not writable."""
    fp = fp or engine_fingerprint()
    base = os.environ.get(CACHE_ENV) or str(Path.home() / ".cache" / "predrl" / "numba")
    d = Path(base).expanduser() / fp
    if not _writable(d):
        d = Path(tempfile.gettempdir()) / "predrl-numba" / fp
        d.mkdir(parents=True, exist_ok=True)
    return d
