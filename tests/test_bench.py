"""The benchmark's table on a tiny window: both solvers timed, ratios from the times, the
critic's share for the RL agents only."""

import pandas as pd

from predrl.tools import bench


def test_bench_writes_its_table(tmp_path):
    out = tmp_path / "bench"
    assert bench.main(["--window", "0.2", "--long", "0.5", "--horizons", "2",
                       "--agents", "mpc", "rql", "--systems", "--out", str(out)]) == 0
    assert not (out / "systems.csv").exists()  # the other systems' table: tests/test_systems.py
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
    # the fast solver's work per step over the long runs: the iterations of the main table,
    # the start point's evaluation and one per iteration at least, a QP per Hessian at least
    w = pd.read_csv(out / "work.csv")
    assert list(w["agent"]) == ["mpc", "rql"] and list(w["N"]) == [2, 2]
    assert (w["iterations"] == df["fast_long_iters"]).all()
    assert (w["objectives"] >= 1 + w["iterations"] - 0.01).all()  # rounded to 0.01
    assert (w["qp_iterations"] >= w["qps"]).all() and (w["qps"] >= w["hessians"]).all()
    assert "The fast solver's work per control step" in md


def test_bench_times_the_new_agents_and_the_example_agent(tmp_path):
    """Every built-in agent and the agent of docs/example_agent/ are in the default list; the
    RPV, the n-step RQL and the example agent have a critic, so their critic's share is
    timed."""
    assert bench.default_agents() == ["mpc", "rql", "sql", "rpv", "rql_diag", "rql_td", "mpcq"]
    out = tmp_path / "bench"
    assert bench.main(["--window", "0.2", "--long", "0.3", "--horizons", "3",
                       "--agents", "rpv", "rql_td", "mpcq", "--systems", "--out", str(out)]) == 0
    df = pd.read_csv(out / "bench.csv")
    assert list(df["agent"]) == ["rpv", "rql_td", "mpcq"]
    assert list(df["status_long"]) == ["ok", "ok", "ok"]
    assert ((0 < df["critic_us"]) & (df["critic_us"] < df["fast_us"])).all()


def test_bench_anchor_column(tmp_path, monkeypatch):
    """The CasADi anchor's table: with casadi, IPOPT's times and the ratio to the fast loop;
    without it, the column says "not installed" and the rest is empty."""
    from predrl.tools import bench_casadi
    out = tmp_path / "with"
    if bench_casadi.available():
        assert bench.main(["--window", "0.2", "--long", "0.2", "--horizons", "3",
                           "--agents", "mpc", "--systems", "--out", str(out)]) == 0
        a = pd.read_csv(out / "casadi.csv")
        assert list(a["N"]) == [3]
        row = a.iloc[0]
        casadi_us = float(row["casadi_us"])
        # IPOPT's share is inside the whole step, and the evaluations inside IPOPT's share
        assert 0 < row["eval_us"] < row["ipopt_us"] < casadi_us
        assert abs(casadi_us / row["fast_us"] - row["casadi/fast"]) <= 0.05 + 1e-3 * casadi_us
        assert row["ipopt_iters"] >= 1 and row["ipopt_iters_max"] >= row["ipopt_iters"]
        assert row["ipopt_failed"].endswith("/20")
        assert "| 3 |" in (out / "bench.md").read_text().split("The anchor")[1]
    monkeypatch.setattr(bench_casadi, "available", lambda: False)
    out = tmp_path / "without"
    assert bench.main(["--window", "0.2", "--long", "0.2", "--horizons", "3",
                       "--agents", "mpc", "--systems", "--out", str(out)]) == 0
    a = pd.read_csv(out / "casadi.csv")
    assert a.iloc[0]["casadi_us"] == "not installed"
    assert a[["casadi/fast", "ipopt_us", "ipopt_iters", "ipopt_failed"]].isna().all().all()
    assert "| not installed | – |" in (out / "bench.md").read_text()
