"""`python -m predrl [overrides]`: the Hydra app. One job = one experiment (experiment.runs runs
of one config); `-m` sweeps any key, e.g. `python -m predrl -m agent=mpc,rql,sql horizon=1,2,3`;
`--config-dir sweeps --config-name sampling` runs one of the paper's studies.

Before Hydra runs anything (and creates its output directory), every job of the command line is
composed and validated; a bad value prints one line to stderr and exits with code 2, writing no
file. Exit codes:

    0        every run stored with status ok or diverged
    1        unexpected error outside the runs (traceback printed)
    2        invalid configuration or command line, a limit exceeded, results_dir unusable, or
             the experiment locked by another process; nothing ran, nothing written
    10 + n   n runs failed or are missing (n capped at 100, so 11..110); not under the Optuna
             sweeper (sweeps/search.yaml), where a failed run counts as +inf in its trial
    130/143  interrupted by SIGINT / SIGTERM (finished runs are kept; rerun to resume)
"""

from __future__ import annotations

import os
import sys

import hydra
from omegaconf import DictConfig, OmegaConf

from predrl.experiment import limits, preflight, progress, runner
from predrl.experiment.config import CONF_DIR, ConfigError, check_overrides, one_line
from predrl.experiment.lock import LockHeld

EXIT_CONFIG = 2
EXIT_FAILED_BASE = 10
MAX_FAILED_CODE = 100
_BASIC_SWEEPER = "hydra._internal.core_plugins.basic_sweeper.BasicSweeper"
_OPTUNA_SWEEPER = "hydra_plugins.hydra_optuna_sweeper.optuna_sweeper.OptunaSweeper"
_DEFAULT_CONFIG_PATH = str(CONF_DIR)  # absolute: found in a checkout and when installed
_DEFAULT_CONFIG_NAME = "config"


def _task(cfg: DictConfig) -> int:
    return runner.hydra_task(cfg)


# Hydra resolves a relative config_path against the file of a task function from `__main__`
# and against the package of one from an imported module; the path is absolute, and the task
# is marked as `__main__`'s so that `main()` behaves the same when this module is imported.
_task.__module__ = "__main__"
app = hydra.main(version_base="1.3", config_path=_DEFAULT_CONFIG_PATH,
                 config_name=_DEFAULT_CONFIG_NAME)(_task)


# ----------------------------------------------------------------------------- pre-flight check

_one_line = one_line  # (the name used before it moved to predrl.experiment.config)


def _strip_hydra(cfg: DictConfig) -> DictConfig:
    return OmegaConf.masked_copy(cfg, [k for k in cfg if k != "hydra"])


def precheck(argv: list[str]) -> tuple[list[DictConfig], bool] | None:
    """Compose and validate every job of the command line, as Hydra will compose them.

    Returns (job configs, multirun?) or None when the command does not run jobs (--help, --cfg,
    --info, ...: left to Hydra). Raises ConfigError with a one-line message on a bad config.

    Hydra's private modules (`hydra._internal`), on purpose: Hydra 1.3 has no public API for
    its command-line parser, the app's config search path (with --config-dir) or a sweeper's
    job list, and composing each job through the public `hydra.compose` instead would repeat
    Hydra's own rules (sweeper params, the order of overrides) and could disagree with the jobs
    Hydra then runs. The names are pinned by `hydra-core>=1.3.2,<1.4` (pyproject.toml) and
    tests/test_cli.py runs this check on every kind of command line."""
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra._internal.hydra import Hydra
    from hydra._internal.utils import create_automatic_config_search_path, get_args_parser
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.types import RunMode

    args = get_args_parser().parse_args(argv)
    commands = (args.run + args.multirun + (args.cfg is not None) + args.shell_completion
                + (args.info is not None))
    if commands > 1:
        raise ConfigError("invalid command line: only one of --run, --multirun, --cfg, --info "
                          "and --shell-completion can be given")
    if (args.help or args.hydra_help or args.info or args.shell_completion
            or args.resolve or getattr(args, "experimental_rerun", None)):
        return None
    print_only = args.cfg is not None  # --cfg job|hydra|all: every job checked, nothing runs
    config_name = args.config_name or _DEFAULT_CONFIG_NAME
    search_path = create_automatic_config_search_path(
        __file__, None, args.config_path or _DEFAULT_CONFIG_PATH)
    if args.config_dir is not None:
        from hydra.core.config_search_path import SearchPathQuery

        d = os.path.abspath(args.config_dir)
        if not os.path.isdir(d):
            raise ConfigError(f"invalid command line: config directory {d!r} not found")
        search_path.prepend(provider="command-line", path=f"file://{d}",
                            anchor=SearchPathQuery(provider="schema"))
    overrides = list(args.overrides)
    try:
        check_overrides(overrides)
        h = Hydra.create_main_hydra2(task_name="predrl", config_search_path=search_path)
        mode = RunMode.MULTIRUN if args.multirun else h.get_mode(config_name, overrides)
        mode = mode or RunMode.RUN
        cfg = h.compose_config(config_name=config_name, overrides=overrides, run_mode=mode,
                               with_log_configuration=False)
        if mode == RunMode.RUN:
            jobs = [cfg]
        elif cfg.hydra.sweeper.get("_target_") == _BASIC_SWEEPER:
            params = cfg.hydra.sweeper.get("params") or {}
            lines = [f"{k}={v}" for k, v in params.items()]
            lines += OmegaConf.to_container(cfg.hydra.overrides.task, resolve=False)
            check_overrides(lines)
            parsed = OverridesParser.create(config_loader=h.config_loader).parse_overrides(lines)
            jobs = [h.config_loader.load_sweep_config(cfg, list(ov))
                    for batch in BasicSweeper.split_arguments(parsed, None) for ov in batch]
        elif cfg.hydra.sweeper.get("_target_") == _OPTUNA_SWEEPER:
            for j in _search_candidates(cfg, h):  # the search space's ends, checked
                preflight.check_job(_strip_hydra(j))
            jobs = []  # the sampler decides the jobs as it goes
        else:  # another sweeper decides the jobs: each job validates itself when it starts
            jobs = []
        jobs = [_strip_hydra(j) for j in jobs]
        for j in jobs:  # also for --cfg: the same checks as before a run
            preflight.check_job(j)
    except (ConfigError, LockHeld):
        raise
    except Exception as e:
        raise ConfigError(f"invalid config: {_one_line(e)}") from e
    finally:
        GlobalHydra.instance().clear()
    if print_only:
        return None
    return jobs, mode == RunMode.MULTIRUN


def _search_candidates(cfg: DictConfig, h) -> list[DictConfig]:
    """Under the Optuna sweeper (sweeps/search.yaml): configs that put each searched key in
    turn at each of its choices or at both ends of its interval or range (Optuna includes a
    range's stop), the other keys at their first, so that a search space reaching outside the
    validated values is refused before any trial runs. The task must return a cost
    (runner.objective=median_cost), or the search would minimise the number of failed runs."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    if OmegaConf.select(cfg, "runner.objective") == "failed":
        raise ConfigError(
            "invalid config: runner.objective=failed under the Optuna sweeper, which minimises "
            "the task's return value: set runner.objective=median_cost (docs/search.md)")
    params = cfg.hydra.sweeper.get("params") or {}
    lines = [f"{k}={v}" for k, v in params.items()]
    lines += OmegaConf.to_container(cfg.hydra.overrides.task, resolve=False)
    check_overrides(lines)
    parsed = OverridesParser.create(config_loader=h.config_loader).parse_overrides(lines)
    values = {}  # per key (the last override of a key wins, as in the sweeper): candidates
    for o in parsed:
        key = o.get_key_element()
        if not o.is_sweep_override():
            values[key] = [o.get_value_element_as_str()]
        elif o.is_choice_sweep():
            values[key] = list(o.sweep_string_iterator())
        elif o.is_interval_sweep():
            values[key] = [str(o.value().start), str(o.value().end)]
        elif o.is_range_sweep():
            values[key] = [str(o.value().start), str(o.value().stop)]
        else:
            raise ConfigError(f"invalid command line: {key}: a sweep the Optuna sweeper does "
                              "not take (choice, interval or range)")
    first = [f"{k}={v[0]}" for k, v in values.items()]
    variants = [first] + [first[:i] + [f"{k}={x}"] + first[i + 1:]
                          for i, (k, v) in enumerate(values.items()) for x in v[1:]]
    return [h.config_loader.load_sweep_config(cfg, ov) for ov in variants]


# ----------------------------------------------------------------------------- entry point

def _find_sweeps(argv: list[str]) -> list[str]:
    """`--config-name <study>` of a file in sweeps/ (and not in conf/) without --config-dir:
    look in the shipped sweeps/ folder, so the paper's studies run from any directory."""
    from predrl.experiment.config import SWEEPS_DIR

    if any(a in ("--config-dir", "-cd") or a.startswith("--config-dir=") for a in argv):
        return argv
    for i, a in enumerate(argv):
        name = (argv[i + 1] if a in ("--config-name", "-cn") and i + 1 < len(argv)
                else a.split("=", 1)[1] if a.startswith("--config-name=") else None)
        if name and not (CONF_DIR / f"{name}.yaml").exists() \
                and (SWEEPS_DIR / f"{name}.yaml").exists():
            return ["--config-dir", str(SWEEPS_DIR), *argv]
    return argv


def main(argv: list[str] | None = None) -> int:
    argv = _find_sweeps(list(sys.argv[1:] if argv is None else argv))
    try:
        checked = precheck(argv)
    except (ConfigError, LockHeld) as e:
        print(str(e).replace("\n", " "), file=sys.stderr)
        return EXIT_CONFIG
    if checked:
        for w in dict.fromkeys(filter(None, map(limits.n_jobs_warning, checked[0]))):
            print(w, file=sys.stderr)
    previous = runner.install_signal_handlers()
    saved_argv = sys.argv
    sys.argv = [saved_argv[0], *argv]
    if checked:
        progress.start_sweep(checked[0])
    try:
        app()
    except runner.Interrupted as e:
        print(f"predrl: interrupted ({e}); finished runs are stored, rerun the same command "
              "to resume", file=sys.stderr)
        return 128 + e.signum
    finally:
        progress.end_sweep()
        sys.argv = saved_argv
        runner.restore_signal_handlers(previous)
    if not checked or not checked[0]:
        return 0
    jobs, multirun = checked
    bad, total = runner.count_failed(jobs)
    if multirun:
        print(f"predrl: {len(jobs)} experiments, {total} runs, {bad} failed or missing",
              file=sys.stderr)
    return EXIT_FAILED_BASE + min(bad, MAX_FAILED_CODE) if bad else 0


def cli() -> None:
    """The `predrl` console script."""
    sys.exit(main())


if __name__ == "__main__":
    cli()
