"""The ablation's variants (predrl.studies.ablation) and its verdict table (analysis.ablation)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from analysis.paper import ClaimResult
from analysis.paper import ablation as AB
from predrl.experiment.config import load_config, to_plain
from predrl.studies import ablation


def _flat(d, prefix=""):
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, prefix + k + "."))
        else:
            out[prefix + k] = v
    return out


def _cfg(overrides):
    d = _flat(to_plain(load_config(list(overrides))))
    d.pop("profile")
    return d


def test_each_variant_differs_from_its_base_in_its_switch_only():
    table = ablation.variants()
    paper, rc = _cfg(table["paper"]), _cfg(table["rcognita"])
    touched = set()
    for name, ovr in ablation.SWITCHES.items():
        # the keys the switch sets that the profiles disagree on (the critic SLSQP's own
        # settings default to rcognita's values: they act only under optimizer=slsqp)
        keys = {o.split("=", 1)[0] for o in ovr}
        keys = {k for k in keys if paper[k] != rc[k]}
        touched |= keys
        p = _cfg(table[f"paper+{name}"])
        assert {k for k in p if p[k] != paper[k]} == keys, name
        r = _cfg(table[f"rcognita-{name}"])
        diff = {k for k in r if r[k] != rc[k]}
        assert diff == keys, name
        assert all(r[k] == paper[k] for k in keys), name  # switched back to predrl's value
    # together the switches are the whole difference between the profiles
    assert {k for k in paper if paper[k] != rc[k]} == touched
    fp = _cfg(table["paper+frozen_critic"])
    assert {k for k in fp if fp[k] != paper[k]} == {"agent.critic.learning"}


def _claim(n, verdict):
    return ClaimResult(n, f"claim {n}", verdict, "numbers", "rule")


def test_flips_name_the_switches_that_change_a_verdict():
    res = {
        "paper": [_claim(1, "holds"), _claim(2, "does not hold")],
        "paper+clock": [_claim(1, "holds"), _claim(2, "mixed")],
        "paper+plant": [_claim(1, "holds"), _claim(2, "does not hold")],
        "rcognita": [_claim(1, "does not hold"), _claim(2, "mixed")],
        "rcognita-actor": [_claim(1, "holds"), _claim(2, "mixed")],
        "rcognita+frozen_critic": [_claim(1, "does not hold"), _claim(2, "holds")],
    }
    fl = AB.flips(res)
    assert fl == {2: {"paper": ["clock (does not hold → mixed)"],
                      "rcognita": ["frozen_critic (mixed → holds)"]},
                  1: {"rcognita": ["actor (does not hold → holds)"]}}
    md = AB.markdown(res, fl)
    assert "| paper+clock | holds | mixed |" in md
    assert "from `paper`, flipped by: no single switch" in md  # claim 1


def test_cost_bookkeeping_variant_is_derived_from_the_other_sum(tmp_path):
    """The bookkeeping switch changes no trajectory: its variant re-reads the base runs with
    the other stored sum as the total cost, and the claims see those costs."""
    rows = []
    for agent, scale in (("mpc", 1.0), ("rql", 3.0)):
        for n in (1, 5, 10):
            for run in range(6):
                c = scale * (100.0 / n + run)
                rows.append(dict(agent=agent, sampling_time=0.01, step_multiplier=2.0,
                                 horizon=n, config_hash="h", run=run, status="ok",
                                 total_cost=c, cost_control=c, cost_integrator=2 * c + run,
                                 parked=True, parked_at_end=True, t_park=1.0,
                                 solver_iterations_max=3, variant="paper"))
    runs = pd.DataFrame(rows)
    from analysis.load import RUN_COLUMNS
    for c in RUN_COLUMNS:
        if c not in runs.columns:
            runs[c] = {"steps": 6000.0, "t_end": 60.0, "solver_solves": 6000.0,
                       "error": None}.get(c, 0.0)
    res = AB.evaluate(runs)
    assert set(res) == {"paper", "paper+cost_bookkeeping"}
    # same claims, evaluated on different costs: claim 4 (a) reads the cost at the largest N
    # against the smallest, which the derived variant takes from cost_integrator
    assert [c.number for c in res["paper"]] == [c.number for c in res["paper+cost_bookkeeping"]]
    c4 = {v: next(c for c in cl if c.number == 4) for v, cl in res.items()}
    assert c4["paper"].summary != c4["paper+cost_bookkeeping"].summary
    doc = json.dumps({v: [c.to_dict() for c in cl] for v, cl in res.items()})
    assert "paper+cost_bookkeeping" in doc


@pytest.mark.parametrize("bad", [["--variants", "nope"], ["--agents", "ppo"]])
def test_bad_arguments_name_what_is_allowed(bad, capsys):
    with pytest.raises(SystemExit) as e:
        ablation.parse_args(bad)
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "allowed are" in err


def _profile_runs():
    """Two profiles, two agents, two cells, 8 paired runs: rcognita reports twice its control
    sum as total cost (another bookkeeping) and, for rql at N = 3 only, runs 100× dearer."""
    rows = []
    for variant in ("paper", "rcognita"):
        for agent in ("mpc", "rql"):
            for n in (3, 5):
                for run in range(8):
                    c = 10.0 + run + 0.1 * n
                    if variant == "rcognita" and agent == "rql" and n == 3:
                        c *= 100.0
                    total = 2 * c if variant == "rcognita" else c
                    rows.append(dict(agent=agent, sampling_time=0.01, step_multiplier=2.0,
                                     horizon=n, config_hash=variant, run=run, seed=run,
                                     start_angle=0.1 * run, status="ok", total_cost=total,
                                     cost_control=c, cost_integrator=total, parked=run < 6,
                                     variant=variant))
    runs = pd.DataFrame(rows)
    from analysis.equivalence import RESULT_COLUMNS
    for c in RESULT_COLUMNS:
        if c not in runs.columns:
            runs[c] = 0.0
    return runs


def test_profiles_compare_the_same_sum_and_flag_disjoint_cis(tmp_path):
    from scipy import stats

    t = AB.profiles(_profile_runs())
    assert len(t) == 4 and t["paired"].all()
    hit = (t["agent"] == "rql") & (t["horizon"] == 3)
    # on the same sum only the rql N = 3 cell differs: the doubled total cost is bookkeeping
    assert t.loc[hit, "disjoint"].all() and not t.loc[~hit, "disjoint"].any()
    r = t[hit].iloc[0]
    a = 10.0 + np.arange(8) + 0.3
    assert r.median_a == pytest.approx(np.median(a))
    assert r.median_b == pytest.approx(np.median(100 * a))
    assert r.p == pytest.approx(stats.wilcoxon(99 * a).pvalue)  # exact, all 8 positive
    assert r.p_holm == pytest.approx(min(1.0, 2 * r.p))  # Holm over rql's 2 cells
    assert (t.loc[~hit, "p"] == 1.0).all()  # identical costs: no difference
    md = "\n".join(AB.profiles_markdown(t))
    assert "**1 of 4** cells have disjoint CIs" in md
    assert AB.profiles(_profile_runs().query("variant == 'paper'")) is None
    paths = AB.profiles_figure(t, tmp_path)
    assert [p.name for p in paths] == ["profiles.png", "profiles.csv"]
    plotted = pd.read_csv(paths[1])
    assert len(plotted) == 4
    row = plotted[(plotted["agent"] == "rql") & (plotted["horizon"] == 3)].iloc[0]
    assert row["median_rcognita"] == pytest.approx(np.median(100 * a))
