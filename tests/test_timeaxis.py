"""The time-axis measures (analysis.timeaxis) on synthetic studies with known answers."""

import math

import numpy as np
import pandas as pd
import pytest

from analysis.timeaxis import report_section, time_axis_cells, time_axis_measures


def runs_of(cells, agent="mpc", runs=3):
    """A run table whose cell medians are the given costs: (δ, s, N, cost) per cell."""
    rows = []
    for dt, s, n, cost in cells:
        for j in range(runs):
            # the median of cost·(0.5, 1, 2) is cost
            rows.append({"agent": agent, "sampling_time": dt, "step_multiplier": s,
                         "horizon": n, "run": j, "status": "ok",
                         "total_cost": cost * (0.5, 1.0, 2.0)[j % 3], "parked": j > 0})
    return pd.DataFrame(rows)


def test_cost_a_function_of_T_alone_is_fully_explained():
    f = lambda T: 10 ** (1.0 - 2.0 * math.log10(T) + 0.5 * math.log10(T) ** 2)  # noqa: E731
    sampling = [(dt, 2.0, 5, f(5 * 2.0 * dt)) for dt in (0.001, 0.005, 0.01, 0.015, 0.02)]
    step = [(0.01, s, 5, f(5 * s * 0.01)) for s in (2.0, 3.0, 4.0)]
    horizon = [(0.01, 2.0, n, f(n * 2.0 * 0.01)) for n in (3, 5, 10)]
    cells = time_axis_cells({"sampling": runs_of(sampling), "step": runs_of(step),
                             "horizon": runs_of(horizon)})
    # the baseline (0.01, 2, 5) is in all three studies: counted once
    assert len(cells) == 5 + 2 + 2
    assert cells["parked_share"].tolist() == [pytest.approx(2 / 3)] * 9
    m = time_axis_measures(cells).iloc[0]
    assert m.r2 == pytest.approx(1.0, abs=1e-12) and m.residual_std < 1e-10
    # T = 0.15 (δ 0.015 and s 3) and T = 0.2 (δ 0.02, s 4, N 10) are shared: ratio 1
    assert m.shared_T == 2 and m.shared_T_max_ratio == pytest.approx(1.0)
    # cost falls then rises in T here (minimum at log10 T = 2): ρ over T < 100 is -1
    assert m.spearman == pytest.approx(-1.0)


def test_spearman_and_shared_ratio_by_hand():
    # T = 0.01 .. 0.05 (δ varied, s = 1, N = 1), cost ranks 2, 1, 4, 3, 5:
    # Σd² = 4, ρ = 1 - 6·4 / (5·(25 - 1)) = 0.8
    cells = [(0.01, 1.0, 1, 20.0), (0.02, 1.0, 1, 10.0), (0.03, 1.0, 1, 40.0),
             (0.04, 1.0, 1, 30.0), (0.05, 1.0, 1, 50.0)]
    # and one more cell at T = 0.04 (δ 0.02, s 2) costing 120: the ratio 120 / 30 = 4
    other = [(0.02, 2.0, 1, 120.0)]
    m = time_axis_measures(time_axis_cells({"sampling": runs_of(cells),
                                            "step": runs_of(other)})).iloc[0]
    assert m.cells == 6 and m.shared_T == 1 and m.shared_T_max_ratio == pytest.approx(4.0)
    m5 = time_axis_measures(time_axis_cells({"sampling": runs_of(cells)})).iloc[0]
    assert m5.spearman == pytest.approx(0.8)
    assert math.isnan(m5.shared_T_max_ratio)
    # R² of the quadratic in log T, computed here from the normal equations
    lt = np.log10([0.01, 0.02, 0.03, 0.04, 0.05])
    lc = np.log10([20.0, 10.0, 40.0, 30.0, 50.0])
    X = np.column_stack([np.ones(5), lt, lt ** 2])
    beta = np.linalg.solve(X.T @ X, X.T @ lc)
    r = lc - X @ beta
    assert m5.r2 == pytest.approx(1 - r @ r / np.sum((lc - lc.mean()) ** 2), rel=1e-9)
    assert m5.residual_std == pytest.approx(math.sqrt(r @ r / (5 - 3)), rel=1e-9)


def test_report_section_writes_one_figure_per_agent(tmp_path):
    for study, cells in {"sampling": [(0.01, 2.0, 5, 5.0), (0.02, 2.0, 5, 3.0),
                                      (0.005, 2.0, 5, 9.0)],
                         "horizon": [(0.01, 2.0, 3, 20.0), (0.01, 2.0, 10, 2.0)]}.items():
        d = tmp_path / study
        d.mkdir()
        df = pd.concat([runs_of(cells, "mpc"), runs_of(cells, "rql")])
        _write_study(d, df)
    lines = report_section(tmp_path, formats=("png",))
    assert lines[0] == "## One time axis: T = N·s·δ"
    assert sum(1 for x in lines if x.startswith("| mpc |") or x.startswith("| rql |")) == 2
    for a in ("mpc", "rql"):
        assert (tmp_path / "figures" / f"timeaxis_{a}.png").stat().st_size > 1000
    assert report_section(tmp_path / "sampling") == []


def _write_study(d, df):
    """A study folder holding runs.parquet in the analysis' format."""
    from analysis.load import RUN_COLUMNS

    full = df.copy()
    for c in RUN_COLUMNS:
        if c not in full:
            full[c] = {"config_hash": "h", "seed": 0, "schema_version": 1,
                       "predrl_version": "0.1.0"}.get(c, np.nan)
    full["t_park"] = 1.0
    full["error"] = None
    full["file"] = ""
    full["parked_at_end"] = full["parked"].astype(bool)
    full[list(RUN_COLUMNS)].to_parquet(d / "runs.parquet")
