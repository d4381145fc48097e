"""The README and the documentation site (docs/*.md) stay true.

- The configuration reference (docs/configuration.md) is the page the generator writes from
  the schema, and lists every key with its composed default (read back independently).
- Every ```python block runs as written, in the folder of a small study.
- Every ```sh / ```console block is checked against the real command lines, without running
  the long jobs: `python -m predrl ...` is composed and validated as the CLI does before it
  runs (`predrl.experiment.cli.precheck`; a console block's shown error must be the one given),
  `python -m <module> ...` is parsed by that module's own argparse parser, `make <target>` by
  `make -n` (and the python commands it would run are checked in turn).
- The quoted verdicts and the median-cost / parking table agree with the committed results.
- The site builds with `mkdocs build --strict`.
"""

import argparse
import json
import math
import os
import re
import runpy
import shlex
import subprocess
import sys
from dataclasses import fields, is_dataclass
from pathlib import Path

import pandas as pd
import pytest
import yaml

from predrl.experiment.config import Config

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
README = ROOT / "README.md"
PAGES = [README, *sorted(DOCS.glob("*.md"))]
CONFIG_PAGE = DOCS / "configuration.md"
PAPER = ROOT / "results" / "paper"


def blocks(kinds: tuple[str, ...]) -> list[tuple[Path, str, str]]:
    out = []
    for page in PAGES:
        for kind, body in re.findall(r"^```(\w+)\n(.*?)^```", page.read_text(), re.M | re.S):
            if kind in kinds:
                out.append((page, kind, body))
    return out


# ----------------------------------------------------------------------------- configuration

def schema_defaults(cls, prefix=""):
    obj = cls()
    for f in fields(cls):
        v = getattr(obj, f.name)
        if is_dataclass(v):
            yield from schema_defaults(type(v), prefix + f.name + ".")
        else:
            yield prefix + f.name, v


def test_configuration_reference_is_the_generated_page():
    sys.path.insert(0, str(DOCS / "hooks"))
    try:
        import config_reference
    finally:
        sys.path.pop(0)
    assert CONFIG_PAGE.read_text() == config_reference.render(), (
        "docs/configuration.md differs from the schema: run python docs/hooks/config_reference.py")


def test_configuration_reference_matches_the_schema():
    from omegaconf import OmegaConf

    from predrl.experiment.config import load_config

    composed = load_config([])
    rows = dict(re.findall(r"^\| `([A-Za-z_.]+)` \| [^|`]*(?:\\\|[^|`]*)* \| `([^`]*)` \|",
                           CONFIG_PAGE.read_text(), re.M))
    keys = list(schema_defaults(Config))
    assert len(rows) == len(keys)
    for key, default in keys:
        assert key in rows, f"configuration reference lacks {key}"
        shown = rows[key]
        if isinstance(default, dict) or default == [] or default == "???":
            # empty or required (MISSING) in the schema, filled by conf/system/endi.yaml: the
            # page shows the composed default
            value = OmegaConf.select(composed, key)
            value = OmegaConf.to_container(value) if OmegaConf.is_config(value) else value
            assert yaml.safe_load(shown) == value, f"{key}: page {shown}, config {value}"
        elif default is None:
            assert shown == "null", key
        elif isinstance(default, bool):
            assert shown == str(default).lower(), key
        elif isinstance(default, (int, float)):
            assert float(shown) == float(default), f"{key}: page {shown}, schema {default}"
        elif isinstance(default, list):
            assert [float(x) for x in shown.strip("[]").split(",")] == default, key
        else:
            assert shown == default, key


# ----------------------------------------------------------------------------- python blocks

@pytest.fixture(scope="module")
def quick_study(tmp_path_factory):
    """The study the reading snippet names, made small: 2 agents x 2 sampling times x 2 runs."""
    from predrl.experiment.config import load_config
    from predrl.experiment.runner import run_experiment

    cwd = tmp_path_factory.mktemp("docs")
    for agent in ("mpc", "rql"):
        for dt in ("0.01", "0.02"):
            run_experiment(load_config([f"results_dir={cwd / 'results'}", "study=sampling-quick",
                                        f"agent={agent}", f"sampling_time={dt}",
                                        "experiment.runs=2", "experiment.t_final=0.5",
                                        "runner.progress=false"]))
    (cwd / "results" / "paper").symlink_to(ROOT / "results" / "paper")  # blocks that read it
    return cwd


def test_every_python_block_runs(quick_study, monkeypatch, capsys):
    found = blocks(("python",))
    assert len(found) >= 2
    monkeypatch.chdir(quick_study)
    for i, (page, _, code) in enumerate(found):
        namespace = {"__name__": f"docs_block_{i}"}
        exec(compile(code, f"{page.name} python block {i}", "exec"), namespace)
    out = capsys.readouterr()
    assert "skipping" not in out.err
    assert "rql" in out.out and "mpc" in out.out  # the reading block printed its table


def test_example_summary_line_is_current():
    """The example line of docs/sweeps.md has the runner's current format and the default
    config's hash."""
    from predrl.experiment.config import config_hash, load_config
    from predrl.experiment.runner import ExperimentResult, summary_line

    text = (DOCS / "sweeps.md").read_text()
    m = re.search(r"^(agent=mpc sampling_time=0\.01 .*?: parked .*?)\n(mean cost .*?)\n",
                  text, re.M)
    assert m, "docs/sweeps.md lacks the example summary line"
    shown = f"{m.group(1)} {m.group(2)}"
    cfg = load_config()
    assert f"config={config_hash(cfg)}:" in shown
    runs = [{"run": j, "status": "ok", "parked": True, "total_cost": 1.0, "reused": False}
            for j in range(30)]
    made = summary_line(cfg, ExperimentResult(directory=Path("."), config_hash="0" * 10,
                                              runs=runs, wall_time_s=1.0))

    def shape(line):
        return re.sub(r"[0-9a-f]{10}|\d+(\.\d+)?(e[-+]?\d+)?", "#", line)

    assert shape(shown) == shape(made)


# ----------------------------------------------------------------------------- shell blocks

def shell_commands() -> list[tuple[str, list[str], str | None]]:
    """(where, argv, expected stderr line or None) of every command of the shell blocks."""
    out = []
    for page, kind, body in blocks(("sh", "console")):
        text = re.sub(r"\\\n\s*", " ", body).replace("$PWD", str(ROOT))
        lines = text.splitlines()
        for i, line in enumerate(lines):
            if kind == "console":
                if not line.startswith("$ "):
                    continue
                nxt = lines[i + 1] if i + 1 < len(lines) else ""
                expected = None if nxt.startswith("$ ") or not nxt.strip() else nxt.strip()
                line = line[2:]
            else:
                expected = None
            argv = shlex.split(line, comments=True)
            if argv:
                out.append((f"{page.name}: {line.strip()}", argv, expected))
    return out


class Parsed(Exception):
    pass


def check_predrl(args: list[str], expected: str | None, workdir: Path, monkeypatch) -> None:
    """Composed and validated as `python -m predrl` does before it runs anything; of a sweep,
    the first and the last job only (the Cartesian product's corners: each swept key's first
    and last value), to keep this test in seconds."""
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper

    from predrl.experiment.cli import _find_sweeps, precheck
    from predrl.experiment.config import ConfigError

    split = BasicSweeper.split_arguments

    def corners(overrides, max_batch_size):
        jobs = [job for batch in split(overrides, max_batch_size) for job in batch]
        return [[jobs[0], jobs[-1]] if len(jobs) > 1 else jobs]

    monkeypatch.setattr(BasicSweeper, "split_arguments", staticmethod(corners))
    cwd = os.getcwd()
    os.chdir(workdir)
    try:
        if expected is None:
            precheck(_find_sweeps(args))
        else:
            with pytest.raises(ConfigError) as err:
                precheck(_find_sweeps(args))
            assert str(err.value) == expected
    finally:
        os.chdir(cwd)


def check_module(module: str, args: list[str], monkeypatch) -> None:
    """`python -m module args`: parsed by the module's own argparse parser, which stops it
    there (the module's source must use argparse, so nothing else can run)."""
    import importlib.util

    spec = importlib.util.find_spec(module)
    path = spec.origin if not spec.submodule_search_locations else \
        str(Path(spec.submodule_search_locations[0]) / "__main__.py")
    assert "argparse" in Path(path).read_text(), f"{module} does not parse with argparse"
    original = argparse.ArgumentParser.parse_args

    def parse(self, argv=None, namespace=None):
        ns = original(self, argv, namespace)
        raise Parsed(ns)

    def parse_intermixed(self, argv=None, namespace=None):
        raise Parsed(original_intermixed(self, argv, namespace))

    original_intermixed = argparse.ArgumentParser.parse_intermixed_args
    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", parse)
    monkeypatch.setattr(argparse.ArgumentParser, "parse_intermixed_args", parse_intermixed)
    monkeypatch.setattr(sys, "argv", [module, *args])
    with pytest.raises(Parsed):
        runpy.run_module(module, run_name="__main__", alter_sys=True)
    for a in args:
        if a.startswith("results/paper"):
            assert (ROOT / a).exists(), f"{a} is not in the committed results"


def check_command(where: str, argv: list[str], expected, workdir: Path, monkeypatch) -> int:
    """Checks one command; returns how many python commands were checked."""
    if argv[0] == "make":
        p = subprocess.run(["make", "-n", *argv[1:]], cwd=ROOT, capture_output=True, text=True,
                           env={k: v for k, v in os.environ.items() if not k.startswith("MAKE")})
        assert p.returncode == 0, f"{where}: make -n failed: {p.stderr.strip()}"
        n = 0
        for line in re.sub(r"\\\n\s*", " ", p.stdout).splitlines():
            if re.match(r"\.venv/bin/python -m (predrl|analysis)\b", line):
                n += check_command(f"{where} -> {line}", shlex.split(line), None, workdir,
                                   monkeypatch)
        assert n or argv[1:2] in (["docs"], ["lint"], ["test"]), f"{where}: runs no python"
        return n
    if argv[0] in ("python", ".venv/bin/python") and argv[1] == "-c":  # run as it is
        p = subprocess.run([sys.executable, "-c", argv[2]], cwd=ROOT, capture_output=True,
                           text=True, timeout=300)
        assert p.returncode == 0, f"{where}: {p.stderr.strip().splitlines()[-1:]}"
        return 1
    assert argv[0] in ("python", ".venv/bin/python") and argv[1] == "-m", \
        f"{where}: not a command this test knows how to check"
    if argv[2] == "predrl":
        with monkeypatch.context() as m:
            check_predrl(argv[3:], expected, workdir, m)
    elif argv[2] == "pytest":  # the test files named exist
        files = [a.split("::")[0] for a in argv[3:] if not a.startswith("-")]
        assert files and all((ROOT / f).is_file() for f in files), f"{where}: no such test file"
    elif argv[2].startswith("tests."):  # a test module's own script (its `__main__` block)
        src = ROOT / (argv[2].replace(".", "/") + ".py")
        assert src.is_file() and 'if __name__ == "__main__":' in src.read_text(), \
            f"{where}: {argv[2]} is not a runnable test module"
        assert not argv[3:] or argv[3:] == ["--compare"], f"{where}: unknown arguments"
    else:
        assert expected is None, f"{where}: an expected output is checked for predrl only"
        with monkeypatch.context() as m:
            check_module(argv[2], argv[3:], m)
    return 1


def test_every_shell_command_is_valid(tmp_path, monkeypatch):
    for name in ("sweeps", "conf", "docs"):
        (tmp_path / name).symlink_to(ROOT / name)
    commands = shell_commands()
    assert len(commands) >= 30
    assert any(e for _, _, e in commands)  # the console example is checked
    for where, argv, expected in commands:
        check_command(where, argv, expected, tmp_path, monkeypatch)


# ----------------------------------------------------------------------------- quoted results

def overall_verdicts(folder: Path) -> dict[int, str]:
    """The overall verdict of each claim over the sampling, step and horizon studies in
    `folder`, as the combined report joins them (claims.overall_verdict)."""
    from analysis.paper import CLAIM_TEXTS, overall_verdict

    found = {i: [] for i in CLAIM_TEXTS}
    for st in ("sampling", "step", "horizon"):
        doc = json.loads((folder / st / "claims.json").read_text())
        for v in doc["variants"]:
            for c in v["claims"]:
                found[c["number"]].append(c)
    return {i: overall_verdict(cs) for i, cs in found.items()}


def verdict_tables() -> list[tuple[str, list[str], dict[int, list[str]]]]:
    """Every markdown table with a column per system (ENDI, kinematic, pendulum)."""
    out = []
    for page in PAGES:
        lines = page.read_text().splitlines()
        for i, line in enumerate(lines):
            cells = [c.strip() for c in line.strip("|").split("|")]
            if line.startswith("| #") and "ENDI" in cells and "kinematic" in cells:
                rows = {}
                for row in lines[i + 2:]:
                    if not row.startswith("|"):
                        break
                    rc = [c.strip() for c in row.strip("|").split("|")]
                    rows[int(rc[0])] = rc
                out.append((page.name, cells, rows))
    return out


def test_quoted_verdicts_are_the_committed_ones():
    tables = verdict_tables()
    assert {t[0] for t in tables} >= {"README.md", "index.md", "results.md"}
    expected = {"ENDI": overall_verdicts(PAPER), "kinematic": overall_verdicts(PAPER / "kinematic"),
                "pendulum": overall_verdicts(PAPER / "pendulum")}
    for page, header, rows in tables:
        assert sorted(rows) == list(range(1, 8)), page
        for system, verdicts in expected.items():
            col = header.index(system)
            for i, v in verdicts.items():
                assert rows[i][col] == v, f"{page}: claim {i} on {system}: {rows[i][col]} != {v}"


def close(shown: str, value: float) -> bool:
    """`shown` is `value` rounded to the digits shown."""
    mant = shown.lower().split("e")[0].lstrip("-")
    digits = len(mant.replace(".", "").lstrip("0")) or 1
    exp = math.floor(math.log10(abs(float(shown)))) if float(shown) else 0
    return abs(float(shown) - value) <= 0.5 * 10 ** (exp - digits + 1) * (1 + 1e-9)


def test_median_cost_table_is_the_committed_one():
    text = (DOCS / "results.md").read_text()
    header = next(line for line in text.splitlines() if line.startswith("| system | MPC N = 3"))
    cols = [c.strip() for c in header.strip("|").split("|")][1:]
    folders = {"ENDI": PAPER / "horizon", "kinematic": PAPER / "kinematic" / "horizon",
               "pendulum": PAPER / "pendulum" / "horizon"}
    seen = 0
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        name = cells[0].split(" (")[0]
        if line.startswith("|") and name in folders:
            s = pd.read_csv(folders[name] / "summary.csv")
            for col, cell in zip(cols, cells[1:], strict=True):
                agent, n = re.fullmatch(r"(\w+) N = (\d+)", col).groups()
                r = s[(s.agent == agent.lower()) & (s.horizon == int(n))
                      & (s.sampling_time == 0.01) & (s.step_multiplier == 2)].iloc[0]
                cost, parked = (x.strip() for x in cell.split("/"))
                assert close(cost, r.median_cost), f"{name} {col}: {cost} vs {r.median_cost}"
                assert int(parked) == r.parked, f"{name} {col}: parked {parked} vs {r.parked}"
                seen += 1
    assert seen == 27


# ----------------------------------------------------------------------------- the site

def test_the_site_builds_strict(tmp_path):
    site = tmp_path / "site"
    p = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--quiet",
                        "-d", str(site)], cwd=ROOT, capture_output=True, text=True,
                       env={**os.environ, "NO_MKDOCS_2_WARNING": "1"})
    assert p.returncode == 0, p.stderr[-3000:]
    results = (site / "results.html").read_text()
    assert 'src="results/paper/horizon/figures/cost_vs_horizon.png"' in results
    assert (site / "results" / "paper" / "horizon" / "figures" / "cost_vs_horizon.png").is_file()
    assert (site / "configuration.html").is_file() and not (site / "example_system").exists()


def test_rcognita_setting_table_is_the_committed_ablation():
    """README's "In rcognita's setting": each claim's verdict in both settings is the one of
    the committed ablation (variants paper and rcognita), each switch it names flips that
    claim there (from either side's study) and no other switch does; and the count of cells
    that disagree beyond their CIs is the committed one."""
    text = (ROOT / "README.md").read_text()
    part = text.split("### In rcognita's setting", 1)[1].split("\n## ", 1)[0]
    rc = json.loads((PAPER / "ablation-rcognita" / "ablation.json").read_text())
    side = json.loads((PAPER / "ablation" / "ablation.json").read_text())
    verdict = {v: {c["number"]: c["verdict"] for c in cl} for v, cl in rc["variants"].items()}
    flips: dict[int, set[str]] = {}
    for doc in (rc, side):
        for n, by_base in doc["flips"].items():
            for names in by_base.values():
                flips.setdefault(int(n), set()).update(x.split(" ", 1)[0] for x in names)
    rows = [r for r in part.splitlines() if re.match(r"\| \d+ \|", r)]
    assert [int(r.split("|")[1]) for r in rows] == list(range(1, 8))
    for r in rows:
        n, predrl, rcog, flipped = (c.strip() for c in r.strip("|").split("|"))
        assert predrl == verdict["paper"][int(n)], f"claim {n}: {predrl}"
        assert rcog == verdict["rcognita"][int(n)], f"claim {n}: {rcog}"
        assert set(re.findall(r"`(\w+)`", flipped)) == flips.get(int(n), set()), f"claim {n}"
    cells = rc["profiles"]
    shown = re.search(r"CIs in (\d+) of the (\d+)", part.replace("\n", " "))
    assert shown and (int(shown[1]), int(shown[2])) == (sum(c["disjoint"] for c in cells),
                                                        len(cells))
