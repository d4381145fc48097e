"""Run one experiment (experiment.runs closed-loop runs of one config) and store its runs.

Parallelism lives here and only here: the runs of an experiment are tasks of a loky process
pool (`runner.n_jobs` workers, capped to the CPUs; always at least one worker process, so the
main process can stop a run at once). Each worker runs an episode, writes the run's Parquet file
itself (atomically) and sends back only a small summary, consumed as tasks finish, so memory
does not grow with the number of runs. A run that raises is stored with status `failed`
and its error text; the other runs go on.

Workers end with the main process: each one asks the kernel (Linux: prctl PR_SET_PDEATHSIG)
to kill it when its parent dies, so a main process killed with SIGKILL leaves no worker behind;
and before it starts a run and again before it writes the run's file, a worker checks that its
parent is alive and still holds the experiment's lock (`predrl.experiment.lock.holds`): an orphaned
worker
exits, and one whose lock was taken away raises `LockLost` and writes nothing.

Resume: before dispatching, every run whose file exists, reads back and matches the config
hash, run index, schema, package version and engine, and whose trajectory agrees with its
summary, is reused; missing, corrupt, stale and failed runs are (re)computed.
`runner.overwrite=true` recomputes all.

Sharing (`runner.share_runs`, default on): a run still to compute is first looked for in every
other study directly under the same results_dir (same folder below `runs/`); a file there that
passes the same checks is hard-linked (or, where the file system refuses, copied) into this
study under a temporary name, checked again there and renamed into place: counted as `linked`.
The other study's lock is not taken: its run files appear only by rename, so they are complete.
"""

from __future__ import annotations

import json
import logging
import math
import os
import signal
import sys
import time
import traceback
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

import predrl
from predrl.experiment import compiling, limits, lock, preflight, progress
from predrl.experiment.config import Config, ConfigError, config_hash, to_plain
from predrl.experiment.lock import ExperimentLock, LockHeld
from predrl.store import storage
from predrl.store.runformat import format_value, system_meta, trajectory_columns
from predrl.systems import module_of

log = logging.getLogger(__name__)


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived; `signum` says which."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def install_signal_handlers() -> dict:
    """Turn the first SIGINT / SIGTERM into an `Interrupted` exception in the main thread, so
    that cleanup code runs (workers stopped, temporary files removed). A second signal gets
    the default behaviour. Returns the previous handlers (for `restore_signal_handlers`)."""

    def handler(signum, frame):
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        raise Interrupted(signum)

    previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    for s in previous:
        signal.signal(s, handler)
    return previous


def restore_signal_handlers(previous: dict) -> None:
    for s, handler in previous.items():
        signal.signal(s, handler)


# ----------------------------------------------------------------------------- one run

@lru_cache(maxsize=8)
def _config_from_json(blob: str) -> DictConfig:
    """The experiment config rebuilt over the typed schema (the same object type for an
    in-process run and for a worker process, so that both compute identical numbers)."""
    cfg = OmegaConf.merge(OmegaConf.structured(Config), json.loads(blob))
    OmegaConf.set_readonly(cfg, True)
    return cfg


def check_schema(cfg: DictConfig) -> None:
    """Raise ConfigError if cfg has a key the schema does not know (e.g. added with `+key=`)."""
    try:
        _config_from_json(json.dumps(to_plain(cfg), sort_keys=True))
    except Exception as e:
        msg = (getattr(e, "msg", None) or str(e)).strip().splitlines()[0]
        raise ConfigError(f"invalid config: {msg} (not in the schema, see "
                          "predrl/experiment/config.py)") from e


def _episode(cfg: DictConfig, run: int):
    return predrl.run_episode(cfg, run)


def _error_text(exc: BaseException) -> str:
    return "".join(traceback.format_exception(exc)).rstrip()


def build_meta(cfg: DictConfig, run: int, info: dict | None, *, status: str,
               error: str | None, wall_time_s: float, cfg_hash: str) -> dict:
    """The `predrl` metadata of one run file (schema version 1)."""
    info = info or {}
    mod = module_of(cfg.system)
    solver = info.get("solver") or {k: None for k in storage.SOLVER_KEYS}
    critic = info.get("critic") or {k: None for k in storage.CRITIC_KEYS}
    return {
        "schema_version": storage.SCHEMA_VERSION,
        "predrl_version": predrl.__version__,
        "engine": storage.engine_fingerprint(),
        "agent": cfg.agent.name,
        "sampling_time": float(cfg.sampling_time),
        "step_multiplier": float(cfg.step_multiplier),
        "horizon": int(cfg.horizon),
        "run": int(run),
        "seed": int(info.get("seed", cfg.experiment.seed)),
        "config_hash": cfg_hash,
        "start_angle": info.get("start_angle"),
        "total_cost": info.get("total_cost"),
        "cost_integral": info.get("cost_integral"),
        "cost_control": info.get("cost_control"),
        "cost_integrator": info.get("cost_integrator"),
        "parked": info.get("parked"),
        "t_park": info.get("t_park"),
        "parked_at_end": info.get("parked_at_end"),
        "status": status,
        "error": error,
        "steps": info.get("steps"),
        "t_end": info.get("t_end"),
        "wall_time_s": wall_time_s,
        "solver": solver,
        "critic": critic,
        "config": to_plain(cfg),
        "system": system_meta(cfg.system.name, mod.STATE_NAMES, mod.ACTION_NAMES),
    }


def _ignore_sigint_in_worker(main_pid: int) -> None:
    """In a worker process, Ctrl-C (SIGINT to the whole process group) is left to the main
    process, which stops the workers and cleans up; the workers themselves ignore it."""
    if os.getpid() != main_pid and signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
        try:
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        except ValueError:  # not the main thread of the worker
            pass


PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


class LockLost(RuntimeError):
    """A worker found that its main process no longer holds the experiment's lock."""


def _die_with_parent(main_pid: int) -> None:
    """Worker initializer: the kernel kills this process when its parent (the main process,
    which spawned it) dies, also inside a compiled episode that holds the GIL (Linux; elsewhere
    the checks of `_check_owner` between runs and before writing remain). A parent that died
    before the request took effect is caught by the getppid test after it."""
    if os.getpid() == main_pid:
        return
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL),
                                                    0, 0, 0)
        except (OSError, AttributeError):
            pass
    if os.getppid() != main_pid:
        os._exit(1)


def _check_owner(path: str, main_pid: int, lock_token: str | None) -> None:
    """In a worker: exit if the main process is gone; raise LockLost if it no longer holds the
    lock of `path`'s experiment folder. Nothing is checked without a token (a direct call)."""
    if lock_token is None:
        return
    if main_pid != os.getpid() and os.getppid() != main_pid:
        os._exit(1)  # orphaned: the main process died (its lock is stale)
    if not lock.holds(Path(path).parent, main_pid, lock_token):
        raise LockLost(f"{path}: the experiment's lock is no longer held by pid {main_pid}; "
                       "the run file is not written")


def execute_run(cfg_json: str, cfg_hash: str, run: int, path: str, episode=None,
                main_pid: int = 0, lock_token: str | None = None) -> dict:
    """Task body (in a worker or in-process): run the episode, write the file, return a small
    summary. Only an error in writing the file propagates. With `lock_token` (the token of the
    experiment's lock, held by process `main_pid`), nothing runs or is written unless that lock
    is still held (`_check_owner`)."""
    _ignore_sigint_in_worker(main_pid or os.getpid())
    _check_owner(path, main_pid or os.getpid(), lock_token)
    cfg = _config_from_json(cfg_json)
    episode = episode or _episode
    mod = module_of(cfg.system)
    t0 = time.perf_counter()
    try:
        df, info = episode(cfg, run)
        status = info["status"]
        if status not in ("ok", "diverged"):
            raise ValueError(f"episode returned status {status!r}")
        missing = [c for c in trajectory_columns(mod.STATE_NAMES, mod.ACTION_NAMES)
                   if c not in df.columns]
        if missing:
            raise ValueError(f"episode trajectory lacks columns {', '.join(missing)}")
        error = None
    except Exception as exc:
        df = storage.empty_trajectory(
            {"system": system_meta(cfg.system.name, mod.STATE_NAMES, mod.ACTION_NAMES)})
        info, status, error = None, "failed", _error_text(exc)
    wall = time.perf_counter() - t0
    meta = build_meta(cfg, run, info, status=status, error=error, wall_time_s=wall,
                      cfg_hash=cfg_hash)
    _check_owner(path, main_pid or os.getpid(), lock_token)
    storage.write_run(path, df, meta)
    return {"run": run, "status": status, "parked": meta["parked"],
            "total_cost": storage.plain_json(meta["total_cost"]), "wall_time_s": wall,
            "task_time_s": time.perf_counter() - t0, "error": error, "reused": False,
            "linked": False}


def _summary_from_meta(meta: dict, *, linked: bool = False) -> dict:
    return {"run": meta["run"], "status": meta["status"], "parked": meta["parked"],
            "total_cost": meta["total_cost"], "wall_time_s": meta["wall_time_s"],
            "task_time_s": None, "error": meta["error"], "reused": not linked,
            "linked": linked}


# ----------------------------------------------------------------------------- one experiment

@dataclass
class ExperimentResult:
    directory: Path
    config_hash: str
    runs: list[dict] = field(default_factory=list)  # one summary per run, sorted by run
    wall_time_s: float = 0.0
    stale: int = 0  # stored runs that were stale or corrupt (recomputed)

    def count(self, status: str) -> int:
        return sum(r["status"] == status for r in self.runs)

    @property
    def failed(self) -> int:
        return self.count("failed")

    @property
    def parked(self) -> int:
        return sum(bool(r["parked"]) for r in self.runs)

    @property
    def reused(self) -> int:
        """Runs found in this study's own folder."""
        return sum(bool(r["reused"]) for r in self.runs)

    @property
    def linked(self) -> int:
        """Runs taken from another study under the same results_dir (`runner.share_runs`)."""
        return sum(bool(r.get("linked")) for r in self.runs)

    @property
    def computed(self) -> int:
        return len(self.runs) - self.reused - self.linked

    @property
    def mean_cost(self) -> float:
        """The mean total cost of the runs that ended ok (as in the analysis: a diverged run's
        cost is that of a cut-short run); NaN when none did."""
        costs = [r["total_cost"] for r in self.runs
                 if r["status"] == "ok" and r["total_cost"] is not None]
        return sum(costs) / len(costs) if costs else math.nan

    @property
    def median_cost(self) -> float:
        """The median total cost over all runs, a run that did not end ok (diverged, failed,
        or without a cost) counting as +inf: finite exactly when fewer than half the runs did
        not end ok. What a search minimises (`runner.objective=median_cost`): a diverged run's
        cost is that of a cut-short run, and is not rewarded."""
        costs = sorted(r["total_cost"] if r["status"] == "ok" and r["total_cost"] is not None
                       else math.inf for r in self.runs)
        if not costs:
            return math.inf
        mid = len(costs) // 2
        return costs[mid] if len(costs) % 2 else (costs[mid - 1] + costs[mid]) / 2


def describe(cfg: DictConfig) -> str:
    return (f"agent={cfg.agent.name} sampling_time={format_value(cfg.sampling_time)} "
            f"step_multiplier={format_value(cfg.step_multiplier)} "
            f"horizon={format_value(cfg.horizon)}")


def summary_line(cfg: DictConfig, res: ExperimentResult) -> str:
    n = len(res.runs)
    cost = (f"mean cost {res.mean_cost:.6g}" if math.isfinite(res.mean_cost)
            else "mean cost n/a (no run ended ok)")
    line = (f"{describe(cfg)} config={res.config_hash}: parked {res.parked}/{n}, "
            f"{cost}, diverged {res.count('diverged')}, "
            f"failed {res.failed}, computed {res.computed}, reused {res.reused}, "
            f"linked {res.linked}, stale {res.stale}, wall {res.wall_time_s:.2f} s")
    if res.failed:
        first = next(r for r in res.runs if r["status"] == "failed")
        last_line = (first["error"] or "").strip().splitlines()[-1:] or [""]
        line += f"; run {first['run']} failed: {last_line[0]}"
    return line


def results_root(cfg: DictConfig) -> Path:
    """results_dir as an absolute path: relative paths are taken from the directory the
    command was started in (Hydra's original cwd when running under Hydra)."""
    from hydra.core.hydra_config import HydraConfig

    p = Path(str(cfg.results_dir))
    if not p.is_absolute() and HydraConfig.initialized():
        p = Path(HydraConfig.get().runtime.cwd) / p
    return p.absolute()


@dataclass(frozen=True)
class Experiment:
    """One experiment resolved once from its config: its config hash, the results root, its
    folder, and the config as the JSON a worker rebuilds it from. The runner passes it on
    (pending runs, sharing, the workers, the count of failed runs) instead of computing these
    again."""

    cfg: DictConfig
    config_hash: str
    root: Path  # results_dir, absolute
    directory: Path  # <root>/<study>/runs/agent-<a>/.../config-<hash>
    cfg_json: str

    @classmethod
    def resolve(cls, cfg: DictConfig) -> Experiment:
        h, root = config_hash(cfg), results_root(cfg)
        return cls(cfg, h, root, storage.experiment_dir(root, cfg, h),
                   json.dumps(to_plain(cfg), sort_keys=True))

    def run_path(self, run: int) -> Path:
        return self.directory / storage.run_filename(run)


def pending_runs(exp: Experiment) -> tuple[list[int], list[dict], int]:
    """(runs still to compute, summaries of reusable runs, number of stored runs found stale or
    corrupt)."""
    cfg = exp.cfg
    todo, reused, stale = [], [], 0
    for j in range(cfg.experiment.runs):
        path = exp.run_path(j)
        if cfg.runner.overwrite:
            todo.append(j)
            continue
        meta, reason = storage.reusable(path, config_hash=exp.config_hash, run=j,
                                        version=predrl.__version__,
                                        engine=storage.engine_fingerprint())
        if meta is None:
            if reason.startswith(("stale", "corrupt")):
                stale += 1
                log.warning("run %d: %s; recomputing", j, reason)
            elif reason != "missing":
                log.info("run %d: %s; recomputing", j, reason)
            todo.append(j)
        else:
            reused.append(_summary_from_meta(meta))
    return todo, reused, stale


def share(exp: Experiment, todo: list[int]) -> tuple[list[int], list[dict]]:
    """Take the runs of `todo` that another study under the same results_dir holds (see the
    module docstring): (runs still to compute, summaries of the runs taken). Call with this
    experiment's lock held."""
    cfg, cfg_hash = exp.cfg, exp.config_hash
    if not cfg.runner.share_runs or cfg.runner.overwrite or not todo:
        return todo, []
    version, engine = predrl.__version__, storage.engine_fingerprint()
    left, taken = [], []
    for j in todo:
        final = exp.run_path(j)
        for src in storage.shared_candidates(exp.root, cfg, j):
            meta, reason = storage.reusable(src, config_hash=cfg_hash, run=j, version=version,
                                            engine=engine)
            if meta is None:
                log.info("run %d: not taken from %s: %s", j, src, reason)
                continue
            tmp = storage.temp_name(final)
            try:
                how = storage.link_or_copy(src, tmp)
                # the bytes now at tmp, checked as the file they become (src may have been
                # replaced since the first check)
                meta, reason = storage.reusable(tmp, config_hash=cfg_hash, run=j, version=version,
                                                engine=engine, where=final)
                if meta is None:
                    tmp.unlink()
                    log.info("run %d: not taken from %s: %s", j, src, reason)
                    continue
                os.replace(tmp, final)
            except BaseException:
                tmp.unlink(missing_ok=True)
                raise
            log.info("run %d: %s from %s", j, how, src)
            taken.append(_summary_from_meta(meta, linked=True))
            break
        else:
            left.append(j)
    return left, taken


def _kill_workers(executor) -> None:
    """Stop the worker processes now (also inside a long compiled episode) and wait for them."""
    procs = list((getattr(executor, "_processes", None) or {}).values())
    for p in procs:
        try:
            p.kill()
        except Exception:  # already gone
            pass
    try:
        executor.shutdown(wait=True, kill_workers=True)
    except Exception:
        pass
    for p in procs:
        try:
            p.join(timeout=2)
        except Exception:
            pass


def run_experiment(cfg: DictConfig, *, episode=None) -> ExperimentResult:
    """Compute (or reuse) every run of one experiment; returns the per-run summaries.

    The runs always execute in worker processes (loky, `runner.n_jobs` of them, capped to the
    CPUs), also for n_jobs=1, so that an interrupt stops them at once: the main process kills
    the workers, removes their temporaries and releases the experiment's lock. The lock
    (`predrl.experiment.lock`) is held from listing the pending runs to the last write.

    `episode(cfg, run) -> (DataFrame, dict)` replaces predrl.run_episode (for tests; it must
    be importable by the worker processes)."""
    from concurrent.futures import as_completed

    from joblib.externals.loky import get_reusable_executor
    from tqdm.auto import tqdm

    preflight.check_values(cfg)  # (nothing again for a job the pre-flight check passed)
    t0 = time.perf_counter()
    exp = Experiment.resolve(cfg)
    exp_dir = exp.directory
    with ExperimentLock(exp_dir, wait=bool(cfg.runner.wait_for_lock)) as held:
        moved = storage.migrate_legacy(exp.root, cfg)
        if moved:
            log.info("moved %d run file(s) of the earlier layout into %s", moved, exp_dir)
        todo, reused, stale = pending_runs(exp)
        removed = storage.clean_temp_files(exp_dir)
        if removed:
            log.info("removed %d leftover temporary file(s) in %s", len(removed), exp_dir)
        result = ExperimentResult(directory=exp_dir, config_hash=exp.config_hash,
                                  runs=list(reused), stale=stale)
        episode = episode or _episode
        bar = tqdm(total=cfg.experiment.runs, initial=len(reused), desc=describe(cfg),
                   unit="run", disable=not cfg.runner.progress, file=sys.stderr,
                   dynamic_ncols=True)
        executor = None
        try:
            todo, linked = share(exp, todo)
            result.runs += linked
            bar.update(len(linked))
            if todo:
                n = min(limits.effective_n_jobs(cfg.runner.n_jobs), len(todo))
                executor = get_reusable_executor(max_workers=n, timeout=300,
                                                 initializer=_die_with_parent,
                                                 initargs=(os.getpid(),))
                futures = [executor.submit(execute_run, exp.cfg_json, exp.config_hash, j,
                                           str(exp.run_path(j)), episode, os.getpid(),
                                           held.token) for j in todo]
                # while the workers start (they import for seconds before they compile): the
                # check imports the engine's modules here (~1 s), which would delay them
                compiling.announce(cfg, write=lambda line: bar.write(line, file=sys.stderr))
                for fut in as_completed(futures):
                    result.runs.append(fut.result())
                    bar.update(1)
        except BaseException:
            # stop the workers first, then remove what a killed worker may have left behind
            if executor is not None:
                _kill_workers(executor)
            storage.clean_temp_files(exp_dir)
            raise
        finally:
            bar.close()
    result.runs.sort(key=lambda r: r["run"])
    result.wall_time_s = time.perf_counter() - t0
    log.info("%s", summary_line(cfg, result))
    return result


# ----------------------------------------------------------------------------- Hydra task

def hydra_task(cfg: DictConfig) -> int | float:
    """Body of the Hydra app: one job = one experiment. Returns `runner.objective`: the number
    of failed runs (`failed`) or the median total cost (`median_cost`, see
    ExperimentResult.median_cost), the value a searching sweeper (Optuna) minimises."""
    try:
        res = run_experiment(cfg)  # checks the config first (once: `preflight.check_values`)
        progress.experiment_done(cfg)
        if cfg.runner.objective == "median_cost":
            log.info("%s: objective median cost %.12g over %d runs (a run that did not end ok "
                     "counts as +inf)", describe(cfg), res.median_cost, len(res.runs))
            return res.median_cost
        return res.failed
    except (ConfigError, LockHeld, LockLost) as e:
        print(str(e).replace("\n", " "), file=sys.stderr)
        sys.exit(2)


def count_failed(cfgs: list[DictConfig]) -> tuple[int, int]:
    """(runs stored as failed or not stored at all, total runs) over experiments, from disk."""
    bad = total = 0
    for cfg in cfgs:
        exp = Experiment.resolve(cfg)
        for j in range(cfg.experiment.runs):
            total += 1
            path = exp.run_path(j)
            try:
                meta = storage.read_meta(path)
            except storage.StorageError:
                bad += 1
                continue
            if meta["status"] == "failed" or meta["config_hash"] != exp.config_hash:
                bad += 1
    return bad, total
