"""Aggregate metrics (analysis.aggregate, through rliable) against hand computations."""

import sys

import numpy as np
import pandas as pd
import pytest

from analysis import aggregate as ag


def test_scores_are_log_costs_normalised_per_cell():
    # one cell, runs 0 and 1: costs 10, 1000 (mpc) and 100, 10 (rql); log10: 1, 3, 2, 1;
    # best 1, worst 3: score = (3 - log10 c) / 2 -> mpc 1, 0; rql 0.5, 1. A second cell where
    # every cost is equal scores 1 everywhere; a failed run drops its run index from its cell.
    rows = [("mpc", 0.01, 0, 10.0), ("mpc", 0.01, 1, 1000.0), ("rql", 0.01, 0, 100.0),
            ("rql", 0.01, 1, 10.0), ("mpc", 0.02, 0, 5.0), ("mpc", 0.02, 1, 5.0),
            ("rql", 0.02, 0, 5.0), ("rql", 0.02, 1, 5.0), ("rql", 0.01, 2, 1.0)]
    df = pd.DataFrame([{"agent": a, "sampling_time": d, "step_multiplier": 2.0, "horizon": 5,
                        "run": r, "status": "ok", "total_cost": c} for a, d, r, c in rows])
    sd, cells = ag.scores(df)
    assert cells == [(0.01, 2.0, 5), (0.02, 2.0, 5)]
    assert np.allclose(sd["mpc"], [[1.0, 1.0], [0.0, 1.0]])
    assert np.allclose(sd["rql"], [[0.5, 1.0], [1.0, 1.0]])


def test_iqm_and_probability_of_improvement_by_hand():
    # IQM: the mean of the middle half of all scores. 4 runs x 2 cells holding 1..8: the
    # middle half is 3, 4, 5, 6, mean 4.5. For x = 0.1 .. 0.8 shuffled over the cells the same:
    # 0.45.
    x = np.array([[1.0, 5.0], [2.0, 6.0], [3.0, 7.0], [4.0, 8.0]])
    y = np.array([[0.2, 0.6], [0.8, 0.3], [0.1, 0.7], [0.5, 0.4]])
    # P(X > Y) per cell over all pairs, ties counting 1/2, averaged over cells: cell 1 has
    # x (1,2,3,4) vs y (0.2,0.8,0.1,0.5): every x beats every y -> 1; cell 2 the same -> 1.
    t = ag.aggregates({"mpc": y, "rql": x}, reps=200)
    r = t.set_index("agent")
    assert r.loc["rql", "iqm"] == pytest.approx(4.5)
    assert r.loc["mpc", "iqm"] == pytest.approx(0.45)
    assert r.loc["rql", "p_improve"] == pytest.approx(1.0)
    assert r.loc["mpc", "p_improve_over"] == "" and np.isnan(r.loc["mpc", "p_improve"])
    # the intervals bracket the estimates and the bootstrap is seeded
    assert r.loc["rql", "iqm_lo"] <= 4.5 <= r.loc["rql", "iqm_hi"]
    assert t.equals(ag.aggregates({"mpc": y, "rql": x}, reps=200))
    # one cell, x = (1, 2, 3), y = (2, 2.5): pairs won 0,0,½,0,1,1 of 6 -> 2.5 / 6
    small = ag.aggregates({"mpc": np.array([[2.0], [2.5], [2.5]]),
                           "sql": np.array([[1.0], [2.0], [3.0]])}, reps=100)
    # (y padded to 3 runs with its second value: pairs 0,0,0,½,0,0,1,1,1 of 9 -> 3.5 / 9)
    assert small.set_index("agent").loc["sql", "p_improve"] == pytest.approx(3.5 / 9)


def test_performance_profile_is_the_share_of_scores_above_tau():
    sd = {"mpc": np.array([[0.1, 0.9], [0.4, 0.6]]), "rql": np.array([[1.0, 0.0], [0.5, 0.5]])}
    prof, ci = ag.profiles(sd, reps=50)
    i = int(np.argmin(np.abs(ag.TAUS - 0.55)))  # τ = 0.55: mpc 0.9, 0.6 above; rql 1.0
    assert prof["mpc"][i] == pytest.approx(0.5) and prof["rql"][i] == pytest.approx(0.25)
    j = int(np.argmin(np.abs(ag.TAUS - 0.05)))  # τ = 0.05: all of mpc, 3 of 4 of rql
    assert prof["mpc"][j] == pytest.approx(1.0) and prof["rql"][j] == pytest.approx(0.75)


def test_rliable_leaves_a_redirected_stderr_open(monkeypatch):
    """absl's handler (imported with rliable) holding a redirected stderr closed it when
    logging's handlers were closed, as Hydra's logging set-up closes them."""
    import io
    import logging.config

    import absl.logging

    from analysis import aggregate

    buf = io.StringIO()  # the stderr redirected when rliable was imported
    handler = absl.logging.get_absl_handler().python_handler
    monkeypatch.setattr(handler, "stream", buf)
    aggregate._rliable()
    monkeypatch.setattr(sys, "stderr", io.StringIO())  # redirected elsewhere later on
    logging.config.dictConfig({"version": 1, "disable_existing_loggers": False})
    assert not buf.closed
