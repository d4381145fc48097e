"""Pre-flight checks of one experiment, run for every job before anything runs: the config's
values (`predrl.experiment.config.validate`, the schema), the limits (`predrl.experiment.limits`),
the results folder
(exists or can be created, is a folder, is writable) and the experiment's lock. Each raises
ConfigError or LockHeld with one line."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

from omegaconf import DictConfig

from predrl.experiment import limits, lock
from predrl.experiment.config import ConfigError, to_plain, validate
from predrl.store import storage

_PASSED: set[str] = set()  # the configs (resolved, as JSON) that passed check_values here


def check_values(cfg: DictConfig) -> None:
    """Everything that does not look at the file system: the values, the schema, the limits.
    Once per config and process: `python -m predrl` checks every job before Hydra runs it, and
    the job, run in the same process (Hydra's basic launcher), is not checked again when it
    starts; a job in a process of its own (a SLURM launcher) checks itself once."""
    from predrl.experiment.runner import check_schema

    try:
        key = json.dumps(to_plain(cfg), sort_keys=True)
    except Exception:  # a config that does not resolve: validate names what is wrong
        key = None
    if key is not None and key in _PASSED:
        return
    validate(cfg)
    check_schema(cfg)
    limits.check(cfg)
    _PASSED.add(key)


def check_results_dir(cfg: DictConfig, root: Path) -> None:
    """The study folder `<root>/<study>` exists as a writable folder or can be created: the
    first existing folder on its path is a folder and accepts a new entry (probed with a
    temporary folder, removed again)."""
    target = root / str(cfg.study)
    p = target
    while not p.exists():
        if p.parent == p:
            break
        p = p.parent
    if not p.is_dir():
        raise ConfigError(f"invalid config: results_dir={cfg.results_dir!r}: {p} is not a "
                          "folder (results_dir must be a folder or a path that can be created)")
    try:
        probe = tempfile.mkdtemp(prefix=".predrl-probe-", dir=p)
        os.rmdir(probe)
    except OSError as e:
        raise ConfigError(f"invalid config: results_dir={cfg.results_dir!r}: cannot write "
                          f"in {p} ({e.strerror or e}); results_dir must be writable") from None


def check_lock(cfg: DictConfig, root: Path) -> None:
    """Refuse now when another live process holds the experiment's lock (unless waiting)."""
    if cfg.runner.wait_for_lock:
        return
    d = storage.experiment_dir(root, cfg)
    holder = lock.live_holder(d)
    if holder is not None:
        raise lock.LockHeld(f"experiment {d} is being written by {lock.describe(holder)} "
                            f"(lock {d / lock.LOCK_NAME}); wait for it, or set "
                            "runner.wait_for_lock=true")


def check_job(cfg: DictConfig, *, cwd: str | os.PathLike | None = None) -> None:
    check_values(cfg)
    root = Path(str(cfg.results_dir))
    if not root.is_absolute():
        root = Path(cwd or os.getcwd()) / root
    check_results_dir(cfg, root)
    check_lock(cfg, root)
