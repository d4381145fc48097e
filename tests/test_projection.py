"""The whole-paper projection: the studies' cells as their sweeps expand them, the arithmetic
from µs per step to CPU and wall minutes, the shared baseline counted once, the measured
runs beside it, and a real (tiny) timing of a cell."""

import json
import math

import pandas as pd
import pytest
import yaml

from predrl.episode import simulate, start_angle, start_state
from predrl.experiment.config import SWEEPS_DIR
from predrl.tools import projection


def _sweep_values(study):
    """The sweep of sweeps/<study>.yaml read as plain YAML (comma lists, range(a,b))."""
    params = yaml.safe_load((SWEEPS_DIR / f"{study}.yaml").read_text())["hydra"]["sweeper"]
    out = {}
    for key, text in params["params"].items():
        text = str(text)
        if text.startswith("range("):
            a, b = (int(v) for v in text[6:-1].split(","))
            out[key] = [str(v) for v in range(a, b)]
        else:
            out[key] = text.split(",")
    return out


@pytest.mark.parametrize("study,n", [("sampling", 15), ("step", 15), ("horizon", 30)])
def test_cells_are_the_sweep(study, n):
    cells = projection.study_cells(study)
    assert len(cells) == n
    doc = yaml.safe_load((SWEEPS_DIR / f"{study}.yaml").read_text())
    sweep = _sweep_values(study)
    names = {"agent": lambda c: c.agent.name, "sampling_time": lambda c: c.sampling_time,
             "step_multiplier": lambda c: c.step_multiplier, "horizon": lambda c: c.horizon}
    got = {tuple(str(names[k](c)) if k == "agent" else float(names[k](c)) for k in sweep)
           for c in cells}
    want = {tuple(v if k == "agent" else float(v) for k, v in zip(sweep, combo, strict=True))
            for combo in pd.MultiIndex.from_product(list(sweep.values()))}
    assert got == want
    for c in cells:  # the study's fixed settings
        assert c.experiment.runs == doc["experiment"]["runs"] == 30
        assert c.experiment.t_final == doc["experiment"]["t_final"] == 600.0
        for key in ("sampling_time", "step_multiplier", "horizon"):
            if key in doc:
                assert float(c[key]) == float(doc[key])


def test_projection_arithmetic(tmp_path, monkeypatch):
    """With fixed per-cell timings (µs per step = 1 + N, setup 2 ms): CPU, wall on 2 workers
    and the shared cells, by hand; the measured CPU and wall read beside them."""
    calls = []

    timed = []

    def fake(cfg, window, repeats=3, runs=1):
        calls.append(projection.cell_key(cfg))
        timed.append(runs)
        return {"us_step": 1.0 + cfg.horizon, "setup_ms": 2.0, "iters": 0.5}

    monkeypatch.setattr(projection, "time_cell", fake)
    paper = tmp_path / "paper"
    (paper / "horizon").mkdir(parents=True)
    pd.DataFrame({"agent": ["mpc"] * 3, "sampling_time": [0.01] * 3,
                  "step_multiplier": [2.0] * 3, "horizon": [3, 3, 4],
                  "wall_time_s": [1.0, 2.5, 7.0], "run": [0, 1, 0]}).to_parquet(
        paper / "horizon" / "runs.parquet")
    (paper / "timings.json").write_text(json.dumps({"horizon": {"wall_time_s": 90.0},
                                                    "step": {"wall_time_s": 30.0}}))
    over = ["experiment.runs=5", "experiment.t_final=2"]
    cells, per_study, per_agent, totals = projection.project(
        3.0, 2, paper, over, studies=("step", "horizon"), log=lambda *a, **k: None)
    assert len(cells) == 15 + 30
    assert len(calls) == len(set(calls)) == 15 + 30 - 3  # the baseline of each agent once
    assert cells["shared"].sum() == 3
    assert set(cells.loc[cells["shared"], "study"]) == {"horizon"}
    steps = 200  # 2 s / δ = 0.01
    run_s = steps * (1.0 + cells["horizon"]) * 1e-6 + 2e-3
    assert (cells["cpu_s"] - 5 * run_s).abs().max() < 1e-12
    # 5 runs on 2 workers: three rounds
    assert (cells["wall_s"] - 3 * run_s).abs().max() < 1e-12
    h = per_study.set_index("study").loc["horizon"]
    want = sum(5 * (steps * (1.0 + N) * 1e-6 + 2e-3) for N in range(1, 11)) * 3 / 60
    assert h["cpu_min"] == round(want, 1)
    assert h["measured_cpu_min"] == round(3.5 / 60 + 7.0 / 60, 1)
    assert h["measured_wall_min"] == 1.5
    assert pd.isna(per_study.set_index("study").loc["step", "measured_cpu_min"])  # none stored
    m = cells[(cells["study"] == "horizon") & (cells["agent"] == "mpc")].set_index("horizon")
    assert m.loc[3, "measured_cpu_s"] == 3.5 and m.loc[4, "measured_cpu_s"] == 7.0
    assert math.isnan(m.loc[5, "measured_cpu_s"])
    assert per_agent["cells"].tolist() == [15, 15, 15]
    once = cells[~cells["shared"]]["cpu_s"].sum() / 60
    assert totals["shared_once"]["cpu_min"] == round(once, 1)
    assert totals["measured_wall_min"] == 2.0
    text = projection.report(3.0, cells, per_study, per_agent, totals)
    assert "| horizon | 30 |" in text and "first 3 s of run 0" in text
    assert set(timed) == {1}
    timed.clear()  # --runs 2: every cell times its runs 0 and 1, whatever its runs
    projection.project(3.0, 2, paper, over, studies=("step",), log=lambda *a, **k: None,
                       timed_runs=2)
    assert timed == [2] * 15


def test_time_cell_times_the_run():
    cfg = projection.study_cells("horizon", ["experiment.t_final=0.5"])[2]  # MPC, N = 3
    t = projection.time_cell(cfg, None, repeats=1)
    x0 = start_state(5.0, start_angle(cfg.experiment.seed, 0))
    _, s = simulate(cfg, x0)
    assert t["iters"] == pytest.approx(s["solver"]["iterations_mean"], abs=1e-12)
    assert 0 < t["us_step"] < 1e5 and t["setup_ms"] > 0
    short = projection.time_cell(cfg, 0.2, repeats=1)  # 20 of the 50 steps
    cut = cfg.copy()
    cut.experiment.t_final = 0.2
    assert short["iters"] == pytest.approx(simulate(cut, x0)[1]["solver"]["iterations_mean"],
                                           abs=1e-12)


def test_time_cell_pools_several_runs():
    """--runs 2: iterations per step over runs 0 and 1 together (Σ iterations / Σ steps),
    from each run's own summary."""
    cfg = projection.study_cells("horizon", ["experiment.t_final=0.5"])[2]  # MPC, N = 3
    t = projection.time_cell(cfg, None, repeats=1, runs=2)
    its = steps = 0
    for run in (0, 1):
        _, s = simulate(cfg, start_state(5.0, start_angle(cfg.experiment.seed, run)))
        its += s["solver"]["iterations_mean"] * s["steps"]
        steps += s["steps"]
    assert t["iters"] == pytest.approx(its / steps, abs=1e-12)
    one = projection.time_cell(cfg, None, repeats=1)
    assert t["iters"] != one["iters"]  # run 1 differs from run 0


@pytest.mark.parametrize("argv,msg", [(["--window", "abc"], "--window must be full or"),
                                      (["--runs", "0"], "--runs must be an integer >= 1"),
                                      (["--window", "-1"], "--window must be full or"),
                                      (["--n-jobs", "0"], "--n-jobs must be != 0")])
def test_bad_arguments(argv, msg, capsys, tmp_path):
    with pytest.raises(SystemExit) as e:
        projection.main([*argv, "--out", str(tmp_path / "out")])
    assert e.value.code == 2
    assert msg in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
