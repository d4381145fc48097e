"""The study lists and the quick size are defined once (predrl/studies/__init__.py): the
Makefile's commands and `predrl.studies.paper` / `predrl.studies.ablation` use the same."""

import subprocess
from pathlib import Path

from predrl.studies import paper

ROOT = Path(__file__).resolve().parent.parent


def _make(*args) -> str:
    return subprocess.run(["make", "-n", "-s", "-C", str(ROOT), *args], check=True,
                          capture_output=True, text=True).stdout


def test_the_makefile_and_the_paper_command_share_the_quick_size_and_the_studies():
    sweep = _make("sweep-horizon", "QUICK=1", "-W", ".venv/.installed-stamp")
    assert "--config-name horizon" in sweep and "study=horizon-quick" in sweep
    assert "experiment.runs=3 experiment.t_final=5" in sweep
    figures = _make("paper-figures", "-W", ".venv/.installed-stamp")
    assert "--only sampling,step,horizon" in figures
    assert "results/paper/sensitivity" in figures and "results/paper/pendulum/step" in figures
    args = paper.parse_args(["--quick"])
    assert args.studies == ["sampling", "step", "horizon", "horizon-agents", "sampling-agents"]
    assert paper.parse_args(["--studies", "sensitivity"]).studies == ["sensitivity"]


def test_the_quick_size_reaches_the_ablation_and_the_paper_runs(monkeypatch, tmp_path):
    seen = []
    monkeypatch.setattr(paper, "_study_steps", lambda cmds: {})
    monkeypatch.setattr(paper.subprocess, "call", lambda cmd, env=None: seen.append(cmd) or 0)
    assert paper.main(["--root", str(tmp_path), "--quick", "--studies", "step"]) == 0
    study = next(c for c in seen if "--config-name" in c)
    assert study[study.index("--config-name") + 1] == "step"
    assert "experiment.runs=3" in study and "experiment.t_final=5" in study
