import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import predrl

# The engines are compiled in the background (`predrl.tools.warmup`), in two processes, one per
# core: ENDI's, then the pendulum's; the example system's (docs/example_system), then the
# kinematic robot's. Each takes minutes to compile cold (a fresh clone, a changed engine). The
# suite runs first the modules that need no engine (ENGINE_FREE), then the ENDI ones, then
# those that need another system's engine (OTHER_ENGINES); before a module's first test it
# waits until the warm-up has compiled the engines the module needs, so that no engine is
# compiled twice at once (by the warm-up and by a test, its subprocess or its workers). An
# engine in numba's cache already is not waited for.
# `make test` runs the suite in pytest-xdist workers, one per core (`-n auto --dist loadfile
# --no-loadscope-reorder`: a module's tests in one worker, the modules handed out in the order
# above). The warm-up is started once, by the process that runs the session: the xdist
# controller, or pytest itself without xdist (`pytest tests/test_x.py`), never by a worker.
# It tells the processes that run tests through marker files: a temporary folder (_READY), one
# empty file per system, written when its warm-up process prints "warmed <system>", and for
# all of that process's systems when it ends (finished, failed or stopped); the folder's path
# reaches the workers in their workerinput (pytest_configure_node). A test waits for the
# marker file of each engine its module needs, polling (POLL_S, at most WAIT_S), unless it is in
# numba's cache already (`predrl.tools.warmup.is_warm`). `PREDRL_NO_WARMUP=1`: no warm-up, no
# folder, no wait.
WARMUPS = (("endi", "pendulum"), ("example", "kinematic"))
ENGINE_FREE = frozenset({
    "test_ablation", "test_aggregate", "test_analysis_agentsettings", "test_analysis_atomic",
    "test_analysis_claims",
    "test_analysis_comparison", "test_analysis_load", "test_analysis_report",
    "test_analysis_stats", "test_analysis_synth", "test_analysis_verdicts",
    "test_bounds_check",  # the engine as plain Python (NUMBA_DISABLE_JIT)
    "test_compile_time",  # a small function compiled, no engine
    "test_config_hash", "test_html_report", "test_packaging",  # packaging: `--cfg job` only
    "test_paper_figures", "test_progress", "test_realtime", "test_robustness_study",
    "test_studies", "test_timeaxis"})
OTHER_ENGINES = {  # every other module needs ENDI's engine (or is not known not to)
    "test_own_system": ("endi", "example"), "test_faults_run": ("endi", "kinematic"),
    "test_agents": ("endi", "kinematic", "pendulum"), "test_calf": ("pendulum", "kinematic"),
    "test_systems": ("endi", "kinematic", "pendulum"),
    "test_docs": ("endi", "pendulum")}  # getting-started.md's Python block plans on the pendulum
WAIT_S = 1200  # at most, for one system (then the test compiles it itself)
POLL_S = 0.5
READY_KEY = "predrl_warmup_ready"  # the workerinput key of the marker folder
_WARMUP: list[subprocess.Popen] = []
_LISTENERS: list[threading.Thread] = []
_READY: list[Path] = []  # the marker folder of this session (none: no warm-up to wait for)
_WARM: set[str] = set()  # the systems this process need not wait for any more


def engines_needed(module: str) -> tuple[str, ...]:
    return () if module in ENGINE_FREE else OTHER_ENGINES.get(module, ("endi",))


def _rank(module: str) -> int:
    order = [s for sequence in zip(*WARMUPS, strict=True) for s in sequence]
    return max((order.index(s) + 1 for s in engines_needed(module)), default=0)


def _listen(proc: subprocess.Popen, systems: tuple[str, ...], ready: Path) -> None:
    """Writes each system's marker file when the warm-up says it is done ("warmed <system>
    ..."), and those of all its systems when it ends (finished, failed or stopped)."""
    for line in proc.stdout:
        words = line.split()
        if len(words) > 1 and words[0] == "warmed" and words[1] in systems:
            (ready / words[1]).touch()
    for s in systems:
        (ready / s).touch()


def pytest_sessionstart(session):
    """Start the warm-up processes, in the process that runs the session and not in an xdist
    worker (`PREDRL_NO_WARMUP=1` turns them off)."""
    if hasattr(session.config, "workerinput"):  # an xdist worker: the controller's folder
        ready = session.config.workerinput.get(READY_KEY)
        _READY.extend([Path(ready)] if ready else [])
        return
    if os.environ.get("PREDRL_NO_WARMUP"):
        return
    ready = Path(tempfile.mkdtemp(prefix="predrl-warmup-"))
    _READY.append(ready)
    root = Path(__file__).resolve().parent.parent
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(root), *filter(None, [env.get("PYTHONPATH")])])
    for systems in WARMUPS:
        p = subprocess.Popen([sys.executable, "-m", "predrl.tools.warmup", *systems], cwd=root,
                             env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                             text=True)
        _WARMUP.append(p)
        _LISTENERS.append(threading.Thread(target=_listen, args=(p, systems, ready),
                                           daemon=True))
        _LISTENERS[-1].start()


@pytest.hookimpl(optionalhook=True)
def pytest_configure_node(node):
    """(pytest-xdist, in the controller) The marker folder to each worker."""
    if _READY:
        node.workerinput[READY_KEY] = str(_READY[0])


def pytest_collection_modifyitems(session, config, items):
    """The engine-free modules first, then in the order the warm-up compiles the engines the
    modules need (a stable sort by module: a module's tests stay together, in their order)."""
    items.sort(key=lambda item: _rank(item.module.__name__.rpartition(".")[2]))


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item):
    """Before a test (and its fixtures): wait until the engines its module needs are
    compiled."""
    from predrl.tools.warmup import is_warm

    for s in engines_needed(item.module.__name__.rpartition(".")[2]):
        if s in _WARM or not _READY or is_warm(s):  # cached already: no need to wait
            _WARM.add(s)
            continue
        deadline = time.monotonic() + WAIT_S
        while not (_READY[0] / s).exists() and time.monotonic() < deadline:
            time.sleep(POLL_S)
        _WARM.add(s)


def pytest_sessionfinish(session, exitstatus):
    for p in _WARMUP:
        if p.poll() is None:
            p.terminate()
            p.wait(timeout=30)
    for t in _LISTENERS:
        t.join(timeout=30)
    if _WARMUP:  # the folder's owner
        shutil.rmtree(_READY[0], ignore_errors=True)


@pytest.fixture(scope="session")
def base_cfg():
    return predrl.load_config()


def make_cfg(*overrides):
    return predrl.load_config(list(overrides))


def random_state(rng, spread=1.0):
    """A state in the region the robot visits: within the 5 m circle, moderate speeds."""
    pos = rng.uniform(-5.0, 5.0, 2) * spread
    return np.array([pos[0], pos[1], rng.uniform(-np.pi, np.pi),
                     rng.uniform(-3.0, 3.0) * spread, rng.uniform(-3.0, 3.0) * spread])


def random_actions(rng, n):
    return np.column_stack([rng.uniform(-300.0, 300.0, n), rng.uniform(-100.0, 100.0, n)])
