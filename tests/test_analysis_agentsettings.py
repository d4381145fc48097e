"""An agent whose own YAML sets hashed keys (rql_td: agent.critic.td_n = 3) is compared with the
other agents of its study (analysis.agentsettings): configs that differ only in agent settings,
with disjoint agents, are pooled; a sweep over agent settings, or configs that differ elsewhere,
are not."""

from __future__ import annotations

import copy
import html
import itertools

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from test_analysis_synth import summary_dict, write_run

from analysis.agentsettings import OWN_HASH
from analysis.comparison import baseline_comparison
from analysis.load import load_study, read_summary_table
from analysis.report import analyse
from predrl.experiment.config import digest, hashed_settings

RUNS = 8


def _cost(agent, j):
    base = {"mpc": 100.0, "rql": 140.0, "sql": 120.0, "rql_td": 90.0}[agent]
    return base * (1.0 + 0.05 * np.random.default_rng([7, j]).standard_normal()) + 3.0 * (
        agent == "rql_td") * np.sin(j)


def _write(study, agent, change=None, horizons=(5,)):
    """RUNS runs of `agent` at δ = 0.01, s = 2 and each N; change(cfg) edits the resolved
    config; the config hash is the one predrl computes from it. Returns the hash."""
    h = None
    for n, j in itertools.product(horizons, range(RUNS)):
        meta = summary_dict(agent, 0.01, 2, n, j, float(_cost(agent, j)), runs=RUNS)
        if change:
            change(meta["config"])
        h = meta["config_hash"] = digest(hashed_settings(meta["config"]))
        write_run(study, meta, rows=5)
    return h


def _td3(cfg):
    cfg["agent"]["critic"]["td_n"] = 3


def test_an_agent_with_its_own_settings_is_paired_with_the_others(tmp_path):
    study = tmp_path / "agents"
    shared = {a: _write(study, a) for a in ("mpc", "rql", "sql")}
    own = _write(study, "rql_td", _td3)
    assert len(set(shared.values())) == 1 and own != shared["mpc"]
    s = load_study(study)
    assert s.pooled == {own: shared["mpc"]}
    assert set(s.runs["config_hash"]) == {shared["mpc"]}
    assert set(s.runs.loc[s.runs["agent"] == "rql_td", OWN_HASH]) == {own}
    comp = baseline_comparison(s.runs, "mpc")
    row = comp[comp["agent"] == "rql_td"].iloc[0]
    assert row["n_pairs"] == RUNS
    # the Hodges–Lehmann estimate by hand: median of the Walsh averages of the paired differences
    d = np.array([_cost("rql_td", j) - _cost("mpc", j) for j in range(RUNS)])
    walsh = [(d[i] + d[k]) / 2 for i in range(RUNS) for k in range(i, RUNS)]
    assert row["hl"] == pytest.approx(np.median(walsh), rel=1e-12)
    assert row["wins"] == int((d < 0).sum())

    out = analyse(study, trajectories=False, html=True)
    line = f"RQL_TD: own agent settings (config `{own}`: agent.critic.td_n = 3 (theirs: 1))"
    assert line in (study / "REPORT.md").read_text()
    assert line in html.unescape((study / "REPORT.html").read_text())
    assert len(out.variants) == 1
    # runs.parquet keeps each run's own config hash and config, and pools the same way on read
    table, configs = read_summary_table(study / "runs.parquet")
    assert set(table.loc[table["agent"] == "rql_td", "config_hash"]) == {own}
    assert OWN_HASH not in pq.read_schema(study / "runs.parquet").names
    assert own in configs and shared["mpc"] in configs
    for p in sorted((study / "runs").rglob("*.parquet")):
        p.unlink()
    again = load_study(study)
    assert again.source == "runs.parquet" and again.pooled == {own: shared["mpc"]}
    pd.testing.assert_frame_equal(again.runs[s.runs.columns].drop(columns=["file"]),
                                  s.runs.drop(columns=["file"]), check_like=True)


def test_a_sweep_over_agent_settings_stays_apart(tmp_path):
    """RQL under two TD targets: one agent in both configs, so each is its own variant."""
    study = tmp_path / "td-sweep"
    one = {a: _write(study, a) for a in ("mpc", "rql")}
    three = _write(study, "rql", _td3)
    s = load_study(study)
    assert s.pooled == {} and OWN_HASH not in s.runs.columns
    assert set(s.runs["config_hash"]) == {one["mpc"], three}


@pytest.mark.parametrize("where", ["experiment", "model error"])
def test_configs_that_differ_outside_the_agent_stay_apart(tmp_path, where):
    def change(cfg):
        _td3(cfg)
        if where == "experiment":
            cfg["experiment"]["t_final"] = 300.0
        else:  # the predictor's model error is the study's setting (agent.model is kept)
            cfg["agent"]["model"]["error"] = 0.1
    study = tmp_path / "apart"
    base = _write(study, "mpc")
    other = _write(study, "rql_td", change)
    s = load_study(study)
    assert s.pooled == {}
    assert set(s.runs["config_hash"]) == {base, other}


def test_hashed_settings_give_the_config_hash():
    """The hash the analysis pools by is predrl's config hash (hashed_settings + digest)."""
    import predrl
    from predrl.experiment.config import config_hash, to_plain

    for overrides in ([], ["agent=rql_td"], ["agent=rql", "agent.critic.td_n=2"],
                      ["system=pendulum", "agent=calf"], ["agent.hessian=modified"]):
        cfg = predrl.load_config(overrides)
        plain = to_plain(cfg)
        before = copy.deepcopy(plain)
        assert digest(hashed_settings(plain)) == config_hash(cfg)
        assert plain == before  # not changed
