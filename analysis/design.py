"""Which hyper-parameters a study sweeps, and the slice of the study each sweep is read on.

A key is swept when the study holds more than one distinct value of it. The curve of a swept key
is read with the other two keys held at their most common value (by number of runs; a tie goes to
the baseline value δ = 0.01 s, s = 2, N = 5 if it is among the tied values, else to the smallest).
"""

from __future__ import annotations

import math

import pandas as pd

from predrl.studies.baseline import BASELINE, HP_KEYS

SYMBOLS = {"sampling_time": "δ", "step_multiplier": "s", "horizon": "N"}
AXIS_LABELS = {
    "sampling_time": "sampling time δ [s]",
    "step_multiplier": "prediction step multiplier s",
    "horizon": "horizon N",
}
NAMES = {"sampling_time": "sampling time", "step_multiplier": "step multiplier",
         "horizon": "horizon"}


def swept_keys(runs: pd.DataFrame) -> list[str]:
    return [k for k in HP_KEYS if runs[k].nunique() > 1]


def most_common(runs: pd.DataFrame, key: str):
    counts = runs[key].value_counts()
    top = counts[counts == counts.max()].index.tolist()
    base = BASELINE[key]
    for v in top:
        if math.isclose(float(v), float(base)):
            return v
    return min(top)


def fixed_levels(runs: pd.DataFrame, key: str) -> dict:
    """The values the keys other than `key` are held at on the curve of `key`."""
    return {k: most_common(runs, k) for k in HP_KEYS if k != key}


def on_slice(df: pd.DataFrame, levels: dict) -> pd.DataFrame:
    mask = pd.Series(True, index=df.index)
    for k, v in levels.items():
        mask &= df[k] == v
    return df[mask]


def fmt_value(key: str, v) -> str:
    if key == "horizon":
        return str(int(v))
    return f"{float(v):g}"


def describe_levels(levels: dict) -> str:
    return ", ".join(f"{SYMBOLS[k]} = {fmt_value(k, v)}" for k, v in levels.items())


def split_short_long(values) -> tuple[list, list]:
    """Values strictly below the median of the distinct values ('short') and strictly above it
    ('long'); with two values, the smaller and the larger."""
    vals = sorted(set(values))
    if len(vals) < 2:
        return [], []
    med = float(pd.Series(vals, dtype=float).median())
    return [v for v in vals if v < med], [v for v in vals if v > med]
