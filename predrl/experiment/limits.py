"""Resource limits, checked before anything runs: the documented maxima (`runner.max_horizon`,
`runner.max_steps`), the memory an experiment needs against the memory the machine has, and the
number of worker processes against its CPUs.

The memory estimate is an upper bound per worker process: the interpreter with numpy, numba,
pandas and pyarrow loaded, the trajectory of one run (`steps / log_every` rows of 10 float64,
held about four times over: the compiled loop's log, its copy, the DataFrame and the Arrow
table), the horizon-sized arrays of the actor (prediction sensitivities, model Hessian, BFGS and
QP matrices: ~40 (2N)² float64) and the critic's buffers; times the workers that run at once.
"""

from __future__ import annotations

import os

from omegaconf import DictConfig

from predrl.experiment.config import ConfigError
from predrl.store.runformat import TRAJECTORY_COLUMNS

WORKER_BASE_BYTES = 400 * 2**20  # one worker process with the engine loaded
TRAJECTORY_COPIES = 4
NFEAT = 28  # critic features
GB = 2**30


def cpu_count() -> int:
    """CPUs this process may use (affinity and cgroup quotas honoured, as loky does)."""
    from joblib import cpu_count as joblib_cpus

    return max(1, int(joblib_cpus()))


def effective_n_jobs(n_jobs: int, cpus: int | None = None) -> int:
    """Worker processes for `runner.n_jobs`: -1 = every CPU, -k = CPUs + 1 - k (joblib's rule),
    more than the CPUs is capped to the CPUs."""
    cpus = cpu_count() if cpus is None else cpus
    n = cpus + 1 + n_jobs if n_jobs < 0 else n_jobs
    return max(1, min(n, cpus))


def n_jobs_warning(cfg: DictConfig, cpus: int | None = None) -> str | None:
    cpus = cpu_count() if cpus is None else cpus
    if cfg.runner.n_jobs > cpus:
        return (f"predrl: runner.n_jobs={cfg.runner.n_jobs} is more than the {cpus} CPUs of "
                f"this machine; using {cpus}")
    return None


def available_memory() -> int:
    """Bytes of memory available to new processes: MemAvailable of /proc/meminfo, else the
    physical memory (os.sysconf)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return 2**62  # unknown: do not refuse


def steps_per_run(cfg: DictConfig) -> int:
    return int(round(cfg.experiment.t_final / cfg.sampling_time))


def log_every(cfg: DictConfig) -> int:
    interval = float(cfg.log.interval)
    return max(1, int(round(interval / cfg.sampling_time))) if interval > 0 else 1


def trajectory_rows(cfg: DictConfig) -> int:
    """Rows of a full run's trajectory: every log_every-th step, the first and the last."""
    return steps_per_run(cfg) // log_every(cfg) + 2


def run_bytes(cfg: DictConfig) -> int:
    """Upper bound of the memory one run needs in its worker (the interpreter excluded)."""
    traj = trajectory_rows(cfg) * len(TRAJECTORY_COLUMNS) * 8 * TRAJECTORY_COPIES
    n = 2 * int(cfg.horizon)
    actor = 40 * n * n * 8 + 200 * n * 8
    critic = 0
    if cfg.agent.name != "mpc":
        m = int(cfg.agent.critic.buffer_size)
        critic = m * (NFEAT + 1) * 8 * 2 + 4 * NFEAT * NFEAT * 8
    return traj + actor + critic


def experiment_bytes(cfg: DictConfig, cpus: int | None = None) -> tuple[int, int]:
    """(bytes, workers): the memory of one experiment with its workers running at once."""
    workers = min(effective_n_jobs(cfg.runner.n_jobs, cpus), int(cfg.experiment.runs))
    return workers * (WORKER_BASE_BYTES + run_bytes(cfg)), workers


def _gb(b: float) -> str:
    return f"{b / GB:.3g} GB"


def check(cfg: DictConfig, *, available: int | None = None, cpus: int | None = None) -> None:
    """Raise ConfigError (one line) if cfg exceeds a documented maximum or would not fit in
    memory."""
    r = cfg.runner
    if r.max_horizon < 1 or r.max_steps < 1:
        raise ConfigError("invalid config: runner.max_horizon and runner.max_steps must be "
                          "integers >= 1")
    if cfg.horizon > r.max_horizon:
        raise ConfigError(f"invalid config: horizon={cfg.horizon}: exceeds runner.max_horizon="
                          f"{r.max_horizon} (raise it with runner.max_horizon=<N>)")
    steps = steps_per_run(cfg)
    if steps > r.max_steps:
        raise ConfigError(
            f"invalid config: experiment.t_final / sampling_time = {steps} control steps per "
            f"run: exceeds runner.max_steps={r.max_steps} (raise it with "
            f"runner.max_steps=<n>)")
    need, workers = experiment_bytes(cfg, cpus)
    have = available_memory() if available is None else available
    if need > have:
        per_run = run_bytes(cfg)
        raise ConfigError(
            f"invalid config: the experiment needs about {_gb(need)} of memory ({workers} "
            f"worker(s) x ({_gb(WORKER_BASE_BYTES)} + {_gb(per_run)} per run: "
            f"{trajectory_rows(cfg)} trajectory rows, horizon={cfg.horizon}), but "
            f"{_gb(have)} is available: lower runner.n_jobs, raise log.interval or shorten "
            f"experiment.t_final")
