"""predrl: effects of sampling time, prediction step and horizon in predictive RL."""

__version__ = "0.1.0"

__all__ = ["ConfigError", "load_config", "make_agent", "read_runs", "read_trajectories",
           "run_episode", "__version__"]


def __getattr__(name):
    # predrl.ConfigError and predrl.load_config load Hydra on first use, so that importing a
    # standard-library module of the package (predrl.store.runformat, predrl.studies.baseline)
    # does not
    if name in ("ConfigError", "load_config"):
        from predrl.experiment import config
        return getattr(config, name)
    raise AttributeError(f"module 'predrl' has no attribute {name!r}")


def make_agent(cfg):
    from predrl.agents import make_agent as _make

    return _make(cfg)


def run_episode(cfg, run: int):
    from predrl.episode import run_episode as _run

    return _run(cfg, run)


def read_runs(study_dir, **filters):
    """One typed row per run of a study (see `predrl.store.results.read_runs`)."""
    from predrl.store.results import read_runs as _read

    return _read(study_dir, **filters)


def read_trajectories(study_dir, columns=None, **filters):
    """The trajectory rows of a study's runs, typed (see
    `predrl.store.results.read_trajectories`)."""
    from predrl.store.results import read_trajectories as _read

    return _read(study_dir, columns, **filters)
