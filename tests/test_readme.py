"""The README's configuration reference lists every key of the schema with its default."""

import re
from dataclasses import fields, is_dataclass
from pathlib import Path

import pytest
import yaml

from predrl.config import Config

README = Path(__file__).resolve().parent.parent / "README.md"


def schema_defaults(cls, prefix=""):
    obj = cls()
    for f in fields(cls):
        v = getattr(obj, f.name)
        if is_dataclass(v):
            yield from schema_defaults(type(v), prefix + f.name + ".")
        else:
            yield prefix + f.name, v


def test_configuration_reference_matches_the_schema():
    from omegaconf import OmegaConf

    from predrl.config import load_config

    composed = load_config([])
    rows = dict(re.findall(r"^\| `([A-Za-z_.]+)` \| `([^`]*)` \|", README.read_text(), re.M))
    for key, default in schema_defaults(Config):
        assert key in rows, f"README configuration reference lacks {key}"
        shown = rows[key]
        if isinstance(default, dict) or default == []:
            # filled by conf/system/endi.yaml: the README shows the composed default
            value = OmegaConf.to_container(OmegaConf.select(composed, key))
            assert yaml.safe_load(shown) == value, f"{key}: README {shown}, config {value}"
        elif default is None:
            assert shown == "null", key
        elif isinstance(default, bool):
            assert shown == str(default).lower(), key
        elif isinstance(default, (int, float)):
            assert float(shown) == float(default), f"{key}: README {shown}, schema {default}"
        elif isinstance(default, list):
            assert [float(x) for x in shown.strip("[]").split(",")] == default, key
        else:
            assert shown == default, key


# ----------------------------------------------------------------------------- snippets

def python_blocks():
    return re.findall(r"^```python\n(.*?)^```", README.read_text(), re.M | re.S)


@pytest.fixture(scope="module")
def quick_study(tmp_path_factory):
    """The study the reading snippet names, made small: 2 agents x 2 sampling times x 2 runs."""
    from predrl.config import load_config
    from predrl.runner import run_experiment

    cwd = tmp_path_factory.mktemp("readme")
    for agent in ("mpc", "rql"):
        for dt in ("0.01", "0.02"):
            run_experiment(load_config([f"results_dir={cwd / 'results'}", "study=sampling-quick",
                                        f"agent={agent}", f"sampling_time={dt}",
                                        "experiment.runs=2", "experiment.t_final=0.5",
                                        "runner.progress=false"]))
    return cwd


def test_every_python_block_of_the_readme_runs(quick_study, monkeypatch, capsys):
    blocks = python_blocks()
    assert len(blocks) >= 2
    monkeypatch.chdir(quick_study)
    for i, code in enumerate(blocks):
        namespace = {"__name__": f"readme_block_{i}"}
        exec(compile(code, f"README.md python block {i}", "exec"), namespace)
    out = capsys.readouterr()
    assert "skipping" not in out.err
    assert "rql" in out.out and "mpc" in out.out  # the reading block printed its table


def test_example_summary_line_is_current():
    """The README's example line has the runner's current format and the default config's
    hash."""
    from predrl.config import config_hash, load_config
    from predrl.runner import ExperimentResult, summary_line

    text = README.read_text()
    m = re.search(r"^    (agent=mpc sampling_time=0\.01 .*?: parked .*?)\n    (mean cost .*?)\n",
                  text, re.M)
    assert m, "README lacks the example summary line"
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
