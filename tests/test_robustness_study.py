"""The tables of the robustness and wide-δ studies in docs/beyond-the-paper.md are the
committed runs' (median cost and runs parked per agent and setting; the robustness settings
found by their config hash)."""

import re
from pathlib import Path

import pandas as pd

from predrl.experiment.config import config_hash, load_config

ROOT = Path(__file__).resolve().parent.parent
ERRORS = {"−20 %": -0.2, "−10 %": -0.1, "0": 0.0, "+10 %": 0.1, "+20 %": 0.2}


def _rounded(x: float) -> float:
    return float(f"{x:.3g}")


def test_the_documented_table_is_the_committed_runs():
    runs = pd.read_parquet(ROOT / "results/paper/robustness/runs.parquet")
    text = (ROOT / "docs/beyond-the-paper.md").read_text()
    section = text[text.index("## The robustness study"):text.index("## The sampling study")]
    rows = [r for r in section.splitlines() if re.match(r"\| (0|0\.02) \| (MPC|RQL|SQL) \|", r)]
    assert len(rows) == 6
    for row in rows:
        noise, agent, *cells = [c.strip() for c in row.strip("|").split("|")]
        for (label, err), cell in zip(ERRORS.items(), cells, strict=True):
            h = config_hash(load_config([f"agent={agent.lower()}", f"agent.model.error={err}",
                                         f"noise.std={noise}"]))
            g = runs[(runs.agent == agent.lower()) & (runs.config_hash == h)]
            assert len(g) == 20, (agent, label, noise)
            median, parked = cell.split(" / ")
            assert _rounded(float(median)) == _rounded(g.total_cost.median()) or \
                float(median) == float(f"{g.total_cost.median():.2g}"), (agent, label, noise)
            assert int(parked) == int(g.parked.sum()), (agent, label, noise)


def test_the_documented_wide_sampling_table_is_the_committed_runs():
    runs = pd.read_parquet(ROOT / "results/paper/sampling-wide/runs.parquet")
    text = (ROOT / "docs/beyond-the-paper.md").read_text()
    section = text[text.index("## The sampling study on a wide δ range"):
                   text.index("## One time axis")]
    head = next(r for r in section.splitlines() if r.startswith("| agent | δ = "))
    dts = [float(c.strip().removeprefix("δ = ")) for c in head.strip("|").split("|")[1:]]
    rows = [r for r in section.splitlines() if re.match(r"\| (MPC|RQL|SQL) \| ", r)]
    assert len(rows) == 3 and dts == sorted(runs.sampling_time.unique())
    for row in rows:
        agent, *cells = [c.strip() for c in row.strip("|").split("|")]
        for dt, cell in zip(dts, cells, strict=True):
            g = runs[(runs.agent == agent.lower()) & (runs.sampling_time == dt)]
            median, parked = cell.split(" / ")
            assert len(g) == 20
            assert _rounded(float(median)) == _rounded(g.total_cost.median()), (agent, dt)
            assert int(parked) == int(g.parked.sum()), (agent, dt)
