"""Packaging: the installed layout (what `pip install .` puts into site-packages) holds conf/ and
sweeps/ inside the package, the configs are found there from any directory, and the `predrl`
console script is declared. Built without network: setuptools' own build_py (the files a wheel
holds) and egg_info (its entry points) on a copy of the source tree."""

import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SOURCES = ("pyproject.toml", "setup.py", "README.md", "predrl", "analysis", "conf", "sweeps")


def yaml_files(d: Path):
    return sorted(p.relative_to(d).as_posix() for p in d.rglob("*.yaml"))


def build(tmp_path: Path) -> Path:
    src = tmp_path / "src"
    for name in SOURCES:
        s = ROOT / name
        if s.is_dir():
            shutil.copytree(s, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.nb?"))
        else:
            src.mkdir(exist_ok=True)
            shutil.copy(s, src / name)
    out = tmp_path / "site"
    for cmd in (["build_py", "-d", str(out)], ["egg_info", "-e", str(out)]):
        p = subprocess.run([sys.executable, "setup.py", "-q", *cmd], cwd=src, text=True,
                           capture_output=True, timeout=300)
        assert p.returncode == 0, p.stderr[-2000:]
    return out


def run_from(site: Path, cwd: Path, *args):
    env = {"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin", "HOME": str(cwd.parent / "home")}
    return subprocess.run([sys.executable, *args], cwd=cwd, env=env, text=True,
                          capture_output=True, timeout=300)


def test_installed_layout_ships_configs_and_finds_them_anywhere(tmp_path):
    site = build(tmp_path)
    assert yaml_files(site / "predrl" / "conf") == yaml_files(ROOT / "conf")
    assert yaml_files(site / "predrl" / "sweeps") == yaml_files(ROOT / "sweeps")
    assert (site / "analysis" / "__main__.py").is_file()
    entry = next(site.glob("*.egg-info")) / "entry_points.txt"
    assert "[console_scripts]\npredrl = predrl.experiment.cli:cli" in entry.read_text()

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    p = run_from(site, elsewhere, "-c", "import predrl, predrl.experiment.config as c; "
                 "print(predrl.__file__, c.CONF_DIR, c.SWEEPS_DIR, sep='\\n')")
    assert p.returncode == 0, p.stderr
    assert p.stdout.split() == [str(site / "predrl" / "__init__.py"),
                                str(site / "predrl" / "conf"), str(site / "predrl" / "sweeps")]
    # the Hydra app composes from the shipped configs, the paper's studies by name
    p = run_from(site, elsewhere, "-m", "predrl", "--cfg", "job", "agent=sql", "horizon=3")
    assert p.returncode == 0, p.stderr[-2000:]
    assert "name: sql" in p.stdout and "horizon: 3" in p.stdout
    p = run_from(site, elsewhere, "-m", "predrl", "--config-name", "step", "--cfg", "job")
    assert p.returncode == 0, p.stderr[-2000:]
    assert "study: step" in p.stdout
    p = run_from(site, elsewhere, "-m", "predrl", "--cfg", "job", "horizon=0")
    assert p.returncode == 2 and "horizon=0" in p.stderr
    p = run_from(site, elsewhere, "-m", "analysis", str(elsewhere / "nothing"))
    assert p.returncode == 2 and "nothing" in p.stderr
    assert sorted(q.name for q in elsewhere.iterdir()) == []
