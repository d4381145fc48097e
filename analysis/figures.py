"""Figures of a study: cost vs a swept key (mean, 95 % CI band), parking count vs the key
(grouped bars with the number of runs as ceiling), paired relative cost differences vs the key.

Every figure is written as PNG (200 dpi) and PDF. Each agent has one colour in every figure.
"""

from __future__ import annotations

import os
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import seaborn as sns  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from analysis.design import AXIS_LABELS, NAMES, describe_levels, fmt_value  # noqa: E402
from analysis.load import AGENT_ORDER, agents_in  # noqa: E402

DPI = 200
_PALETTE = sns.color_palette("colorblind", 10)
AGENT_COLORS = {a: _PALETTE[i] for i, a in enumerate(AGENT_ORDER)}
AGENT_MARKERS = {"mpc": "o", "rql": "s", "sql": "^"}


def agent_color(agent: str):
    if agent in AGENT_COLORS:
        return AGENT_COLORS[agent]
    return _PALETTE[(len(AGENT_ORDER) + sum(map(ord, agent))) % len(_PALETTE)]


def agent_label(agent: str) -> str:
    return agent.upper()


def _theme() -> None:
    sns.set_theme(style="whitegrid", context="notebook", font_scale=0.9)


def save(fig, out_dir: Path, stem: str) -> list[Path]:
    """Write <stem>.png (200 dpi) and <stem>.pdf; close the figure; return both paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / f"{stem}.png", out_dir / f"{stem}.pdf"]
    fig.savefig(paths[0], dpi=DPI, bbox_inches="tight")
    fig.savefig(paths[1], bbox_inches="tight", metadata={"CreationDate": None})
    plt.close(fig)
    return paths


def _x_ticks(ax, key: str, values) -> None:
    ax.set_xticks(list(values))
    ax.set_xticklabels([fmt_value(key, v) for v in values])
    if key == "sampling_time" and len(values) > 6:
        plt.setp(ax.get_xticklabels(), rotation=45, ha="right")


def spans_decades(values, decades: float = 2.0) -> bool:
    """True when the positive finite values span more than `decades` orders of magnitude."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v) & (v > 0)]
    return bool(v.size >= 2 and v.max() / v.min() > 10 ** decades)


def _nonok_text(diverged, failed) -> str:
    parts = []
    if diverged:
        parts.append(f"{int(diverged)} div")
    if failed:
        parts.append(f"{int(failed)} fail")
    return ", ".join(parts)


def cost_figure(summary: pd.DataFrame, key: str, levels: dict, out_dir: Path, stem: str,
                title_suffix: str = "") -> list[Path]:
    """Mean accumulated cost vs `key` with the 95 % CI band, one line per agent.
    `summary` holds the rows of the slice (other keys at `levels`)."""
    _theme()
    fig, ax = plt.subplots(figsize=(7.2, 4.4))
    values = sorted(summary[key].unique())
    log = spans_decades(summary["mean_cost"])
    floor = np.nanmin(summary["mean_cost"].where(summary["mean_cost"] > 0)) / 10 if log else None
    any_nonok = clipped_band = any_flat = False
    for k, a in enumerate(agents_in(summary)):
        c = summary[summary["agent"] == a].sort_values(key)
        col = agent_color(a)
        x = c[key].to_numpy(float)
        lo, hi = c["ci_low"].to_numpy(float), c["ci_high"].to_numpy(float)
        if log:
            clipped_band |= bool(np.any(lo <= 0))
            lo = np.maximum(lo, floor)
        ax.fill_between(x, lo, hi, color=col, alpha=0.2, linewidth=0)
        ax.plot(x, c["mean_cost"], color=col, marker=AGENT_MARKERS.get(a, "o"), markersize=5,
                linewidth=1.8, label=f"{agent_label(a)}")
        for r in c.itertuples():
            if getattr(r, "degenerate", False) and np.isfinite(r.mean_cost):
                any_flat = True
                ax.plot(getattr(r, key), r.mean_cost, marker="X", markersize=9, color="black",
                        linestyle="none")
                ax.annotate("flat", (getattr(r, key), r.mean_cost), textcoords="offset points",
                            xytext=(5, -10 - 9 * k), fontsize=7, color=col)
            t = _nonok_text(r.diverged, r.failed)
            if t and np.isfinite(r.mean_cost):
                any_nonok = True
                ax.annotate(t, (getattr(r, key), r.mean_cost), textcoords="offset points",
                            xytext=(4, 5 + 9 * k), fontsize=7, color=col)
            elif t:  # no ok run at all: mark the value at the bottom of the axes
                any_nonok = True
                ax.annotate(f"{agent_label(a)}: {t}, no mean", (getattr(r, key), 0),
                            xycoords=("data", "axes fraction"), textcoords="offset points",
                            xytext=(0, 4 + 11 * k), fontsize=7, color=col, ha="center",
                            bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": col,
                                  "lw": 0.6})
    if log:
        ax.set_yscale("log")
    _x_ticks(ax, key, values)
    ax.set_xlabel(AXIS_LABELS[key])
    ax.set_ylabel("accumulated cost" + (" (log scale)" if log else ""))
    n = int(summary["runs"].max()) if len(summary) else 0
    sub = f"{describe_levels(levels)}; line: mean of the ok runs (of {n}); band: 95 % CI (t)"
    if title_suffix:
        sub += f"\n{title_suffix}"
    ax.set_title(f"Accumulated cost vs {NAMES[key]}\n{sub}", fontsize=9.5)
    handles, labels = ax.get_legend_handles_labels()
    if any_nonok:
        handles.append(plt.Line2D([], [], linestyle="none"))
        labels.append("text: runs not ok\n(not in the mean)")
    if any_flat:
        handles.append(plt.Line2D([], [], marker="X", color="black", linestyle="none"))
        labels.append("degenerate cell: flat\nobjective (left out of\nagent comparisons)")
    if clipped_band:
        handles.append(plt.Line2D([], [], linestyle="none"))
        labels.append("band cut at 1/10 of the\nsmallest mean: its lower\nend is ≤ 0")
    ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    return save(fig, out_dir, stem)


def parking_figure(summary: pd.DataFrame, key: str, levels: dict, out_dir: Path, stem: str,
                   title_suffix: str = "") -> list[Path]:
    """Parking counts vs `key`: grouped bars per agent (runs that parked at some time), a dot for
    the runs parked at the end, and the number of runs drawn as a black ceiling over each bar."""
    _theme()
    values = sorted(summary[key].unique())
    agents = agents_in(summary)
    wide = min(12.0, max(6.0, 0.5 * len(values) * len(agents) + 2.5))
    fig, ax = plt.subplots(figsize=(wide, 4.4))
    width = 0.8 / max(len(agents), 1)
    top = int(summary["runs"].max()) if len(summary) else 1
    ceiling_drawn = end_drawn = False
    for j, a in enumerate(agents):
        c = summary[summary["agent"] == a].set_index(key)
        col = agent_color(a)
        for i, v in enumerate(values):
            if v not in c.index:
                continue
            r = c.loc[v]
            x = i - 0.4 + width * (j + 0.5)
            ax.bar(x, r["parked"], width=width * 0.92, color=col,
                   label=agent_label(a) if i == 0 else None)
            ax.hlines(r["runs"], x - width * 0.46, x + width * 0.46, color="black", linewidth=1.6,
                      label=None if ceiling_drawn else "number of runs")
            ceiling_drawn = True
            ax.plot(x, r["parked_at_end"], marker="o", markersize=4, markerfacecolor="white",
                    markeredgecolor="black", linestyle="none",
                    label=None if end_drawn else "parked at the end")
            end_drawn = True
            t = _nonok_text(r["diverged"], r["failed"])
            if t:
                ax.text(x, r["runs"] + top * 0.02, t, rotation=90, fontsize=6.5, ha="center",
                        va="bottom", color=col)
    ax.set_xticks(range(len(values)))
    ax.set_xticklabels([fmt_value(key, v) for v in values])
    ax.set_xlim(-0.6, len(values) - 0.4)
    ax.set_ylim(0, top * 1.22)
    ax.set_xlabel(AXIS_LABELS[key])
    ax.set_ylabel("successful parking count")
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    sub = f"{describe_levels(levels)}; bars: runs that parked at some time"
    if title_suffix:
        sub += f"\n{title_suffix}"
    ax.set_title(f"Parking count vs {NAMES[key]}\n{sub}", fontsize=9.5)
    ax.grid(axis="x", visible=False)
    handles, labels = ax.get_legend_handles_labels()
    order = sorted(range(len(labels)), key=lambda i: labels[i] in ("number of runs",
                                                                    "parked at the end"))
    ax.legend([handles[i] for i in order], [labels[i] for i in order], loc="upper left",
              bbox_to_anchor=(1.01, 1.0), frameon=False)
    return save(fig, out_dir, stem)


_COMP_STYLE = {"sql-mpc": "-", "rql-mpc": "-", "sql-rql": "--"}


def paired_figure(paired: pd.DataFrame, key: str, levels: dict, out_dir: Path, stem: str,
                  title_suffix: str = "") -> list[Path]:
    """Paired cost difference A − B relative to B's mean cost [%], with its 95 % CI."""
    _theme()
    fig, ax = plt.subplots(figsize=(7.2, 4.4))
    values = sorted(paired[key].unique())
    rel_all = []
    any_flat = False
    for comp, c in paired.groupby("comparison", sort=False):
        c = c.sort_values(key)
        base = c["mean_cost_b"].to_numpy(float)
        with np.errstate(divide="ignore", invalid="ignore"):
            rel = 100 * c["mean_diff"].to_numpy(float) / base
            lo = 100 * c["ci_low"].to_numpy(float) / base
            hi = 100 * c["ci_high"].to_numpy(float) / base
        rel_all.extend([*lo, *hi, *rel])
        a = c["a"].iloc[0]
        col = agent_color(a)
        x = c[key].to_numpy(float)
        ax.fill_between(x, lo, hi, color=col, alpha=0.15, linewidth=0)
        ax.plot(x, rel, color=col, linestyle=_COMP_STYLE.get(comp, ":"), marker="o",
                markersize=4, label=f"{a.upper()} − {c['b'].iloc[0].upper()}")
        if "degenerate_a" in c.columns:
            flat = (c["degenerate_a"] | c["degenerate_b"]).to_numpy(bool)
            if flat.any():
                any_flat = True
                ax.plot(x[flat], rel[flat], marker="X", markersize=8, color="black",
                        linestyle="none")
    ax.axhline(0, color="black", linewidth=0.8)
    r = np.asarray(rel_all, float)
    r = r[np.isfinite(r)]
    if r.size and np.abs(r).max() > 300:
        ax.set_yscale("symlog", linthresh=10)
        top = int(np.ceil(np.log10(np.abs(r).max())))
        step = max(1, int(np.ceil(top / 4)))
        dec = [10.0**k for k in range(1, top + 1, step)]
        ax.set_yticks([-d for d in dec[::-1]] + [0.0] + dec)
        ax.yaxis.set_minor_locator(matplotlib.ticker.NullLocator())
        ax.margins(y=0.06)
    _x_ticks(ax, key, values)
    ax.set_xlabel(AXIS_LABELS[key])
    ax.set_ylabel("paired cost difference [% of the 2nd agent]"
                  + ("\n(symmetric log scale)" if ax.get_yscale() == "symlog" else ""))
    sub = (f"{describe_levels(levels)}; mean over paired ok runs, band: 95 % CI (t); "
           "< 0: 1st cheaper")
    if title_suffix:
        sub += f"\n{title_suffix}"
    ax.set_title(f"Paired cost differences vs {NAMES[key]}\n{sub}", fontsize=9.5)
    handles, labels = ax.get_legend_handles_labels()
    if any_flat:
        handles.append(plt.Line2D([], [], marker="X", color="black", linestyle="none"))
        labels.append("degenerate cell (flat\nobjective): left out of\nagent comparisons")
    ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    return save(fig, out_dir, stem)
