"""Real-time feasibility per cell (analysis.realtime) on synthetic run tables."""

import pandas as pd
import pytest

from analysis.realtime import realtime_table


def test_median_step_time_load_and_markov_bound_by_hand():
    # δ = 0.01 s, 1000 steps: wall times 2, 5, 20 s -> mean steps 2, 5, 20 ms -> ratios to δ
    # 0.2, 0.5, 2.0; median step 5 ms = 5000 µs, load 0.5, one run in three over δ, the bound
    # min(1, ratio) has median 0.5. A failed run is left out.
    rows = [("mpc", 0.01, w, 1000, "ok") for w in (2.0, 5.0, 20.0)]
    rows += [("mpc", 0.01, 999.0, 1000, "failed"), ("rql", 0.02, 1.0, 500, "diverged")]
    df = pd.DataFrame([{"agent": a, "sampling_time": dt, "step_multiplier": 2.0, "horizon": 5,
                        "wall_time_s": w, "steps": n, "status": st}
                       for a, dt, w, n, st in rows])
    t = realtime_table(df).set_index("agent")
    m = t.loc["mpc"]
    assert m.runs == 3 and m.us_per_step == pytest.approx(5000.0)
    assert m.load == pytest.approx(0.5) and m.runs_over == pytest.approx(1 / 3)
    assert m.steps_over_bound == pytest.approx(0.5)
    r = t.loc["rql"]  # 2 ms per step against δ = 20 ms
    assert r.us_per_step == pytest.approx(2000.0) and r.load == pytest.approx(0.1)
    assert r.runs_over == 0.0 and r.steps_over_bound == pytest.approx(0.1)
