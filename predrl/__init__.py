"""predrl: effects of sampling time, prediction step and horizon in predictive RL."""

from predrl.config import ConfigError, load_config

__version__ = "0.1.0"

__all__ = ["ConfigError", "load_config", "make_agent", "run_episode", "__version__"]


def make_agent(cfg):
    from predrl.agents import make_agent as _make

    return _make(cfg)


def run_episode(cfg, run: int):
    from predrl.episode import run_episode as _run

    return _run(cfg, run)
