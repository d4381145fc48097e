"""The benchmark's table on a tiny window: both solvers timed, ratios from the times, the
critic's share for the RL agents only."""

import pandas as pd

from predrl import bench


def test_bench_writes_its_table(tmp_path):
    out = tmp_path / "bench"
    assert bench.main(["--window", "0.2", "--long", "0.5", "--horizons", "2",
                       "--agents", "mpc", "rql", "--out", str(out)]) == 0
    df = pd.read_csv(out / "bench.csv")
    assert list(df["agent"]) == ["mpc", "rql"]
    assert (df["fast_us"] > 0).all() and (df["slsqp_us"] > 0).all()
    ratio = df["slsqp_us"] / df["fast_us"]  # of the rounded times: allow their rounding
    slack = 0.05 + ratio * (0.005 / df["fast_us"] + 0.05 / df["slsqp_us"])
    assert ((ratio - df["slsqp/fast"]).abs() <= slack * 1.001).all()
    mpc, rql = df.iloc[0], df.iloc[1]
    assert pd.isna(mpc["critic_us"]) and mpc["actor slsqp/fast"] == mpc["slsqp/fast"]
    assert 0 < rql["critic_us"] < rql["fast_us"]
    assert rql["actor slsqp/fast"] > rql["slsqp/fast"]  # without the shared critic
    assert list(df["status_long"]) == ["ok", "ok"]
    md = (out / "bench.md").read_text()
    assert "| mpc | 2 |" in md and "| rql | 2 |" in md and "| – |" in md
