"""Figures of a study: cost vs a swept key (mean, 95 % CI band), parking count vs the key
(grouped bars with the number of runs as ceiling), paired relative cost differences vs the key.

Every figure is written as PNG (200 dpi) and PDF (or the formats of `FigureOptions`), with the
data it draws next to it as <stem>.csv (analysis.curves). Each agent has one colour in every
figure.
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

from analysis.curves import cost_curve, paired_curve, parking_bars  # noqa: E402
from analysis.curves import spans_decades as spans_decades  # noqa: E402
from analysis.design import AXIS_LABELS, NAMES, describe_levels, fmt_value  # noqa: E402
from analysis.load import agent_slots, agent_sort_key, agents_in  # noqa: E402
from analysis.options import FigureOptions  # noqa: E402

DEFAULT = FigureOptions()

DPI = 200
CSV_FLOAT_FORMAT = "%.12g"  # the figure CSVs' floats: 12 significant digits
_PALETTE = sns.color_palette("colorblind", 10)
# agent markers by slot ("X" is left for degenerate cells)
MARKERS = ("o", "s", "^", "D", "v", "P", "*", "h", "<", ">", "p", "d")
# line styles of the paired comparisons A − B, by B's slot
DASHES = ("-", "--", ":", "-.", (0, (5, 1, 1, 1, 1, 1)), (0, (1, 3)), (0, (8, 2)),
          (0, (3, 1, 3, 1, 1, 1)))


def _slot(agent: str, agents=None) -> int:
    agents = list(agents) if agents is not None else []
    return agent_slots(agents if agent in agents else [*agents, agent])[agent]


def agent_style(agent: str, agents=None) -> tuple:
    """(colour, marker) of `agent` among the study's `agents` (`analysis.load.agent_slots`):
    slot i has colour i mod 10 of the colour-blind palette and marker (i + i // 10) mod 12, so
    every agent of a study has its own pair (for up to 120 agents); a built-in agent has the
    same pair in every study."""
    i = _slot(agent, agents)
    return _PALETTE[i % len(_PALETTE)], MARKERS[(i + i // len(_PALETTE)) % len(MARKERS)]


def agent_color(agent: str, agents=None):
    return agent_style(agent, agents)[0]


def agent_marker(agent: str, agents=None) -> str:
    return agent_style(agent, agents)[1]


def pair_dash(b: str, agents=None):
    """The line style of a paired comparison A − B: by B's slot among `agents` (with A's colour,
    every pair of a study has its own line)."""
    return DASHES[_slot(b, agents) % len(DASHES)]


def agent_label(agent: str) -> str:
    return agent.upper()


def _theme(opts: FigureOptions = DEFAULT) -> None:
    sns.set_theme(style="whitegrid", context="notebook", font_scale=opts.font_scale)


_NO_DATE = {"pdf": {"CreationDate": None}, "svg": {"Date": None}}


def save(fig, out_dir: Path, stem: str, formats=("png", "pdf"),
         data: pd.DataFrame | None = None) -> list[Path]:
    """Write <stem>.<fmt> for every format (PNG at 200 dpi) and, if given, the plotted data as
    <stem>.csv; close the figure; return the paths (figures first, in the order given)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for f in formats:
        p = out_dir / f"{stem}.{f}"
        if f == "png":
            fig.savefig(p, dpi=DPI, bbox_inches="tight")
        else:
            fig.savefig(p, bbox_inches="tight", metadata=_NO_DATE.get(f))
        paths.append(p)
    plt.close(fig)
    if data is not None:
        p = out_dir / f"{stem}.csv"
        # 12 significant digits: the last digits of a float sum vary with the summation order
        # (pandas, numpy), which would rewrite a committed CSV on every regeneration
        data.to_csv(p, index=False, float_format=CSV_FLOAT_FORMAT)
        paths.append(p)
    return paths


def _legend(ax, handles, labels, opts: FigureOptions) -> None:
    if opts.column:
        ax.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, -0.22), ncol=3,
                  frameon=False, fontsize="small")
    else:
        ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)


def _title(ax, title: str, sub: str, opts: FigureOptions) -> None:
    if opts.column:  # no room for the subtitle: the caption says it
        ax.set_title(title, fontsize="medium")
    else:
        ax.set_title(f"{title}\n{sub}", fontsize=9.5)


def _x_ticks(ax, key: str, values) -> None:
    ax.set_xticks(list(values))
    ax.set_xticklabels([fmt_value(key, v) for v in values])
    if key == "sampling_time" and len(values) > 6:
        plt.setp(ax.get_xticklabels(), rotation=45, ha="right")


def _nonok_text(diverged, failed) -> str:
    parts = []
    if diverged:
        parts.append(f"{int(diverged)} div")
    if failed:
        parts.append(f"{int(failed)} fail")
    return ", ".join(parts)


def cost_figure(summary: pd.DataFrame, key: str, levels: dict, out_dir: Path, stem: str,
                title_suffix: str = "", *, runs: pd.DataFrame,
                opts: FigureOptions = DEFAULT, agents=None) -> list[Path]:
    """Accumulated cost vs `key` with its 95 % band, one line per agent: the mean with the
    Student-t interval, or (opts.stat == "median") the median with a bootstrap interval.
    `summary` holds the rows of the slice (other keys at `levels`), `runs` the runs of the same
    slice (needed for the median and for the band cut at 0); `agents`: the study's agents (their
    colours and markers; default: those of `summary`)."""
    _theme(opts)
    agents = agents_in(summary) if agents is None else agents
    curve, log = cost_curve(summary, runs, key, opts)
    fig, ax = plt.subplots(figsize=opts.size((7.2, 4.4)))
    values = sorted(summary[key].unique())
    any_nonok = clipped_log = clipped_zero = any_flat = False
    for k, a in enumerate(agents_in(summary)):
        c = curve[curve["agent"] == a]
        col, marker = agent_style(a, agents)
        x = c[key].to_numpy(float)
        lo = c["ci_low"].to_numpy(float)
        if log:
            clipped_log |= bool(np.any(lo <= 0))
        else:
            clipped_zero |= bool(np.any(c["band_low"].to_numpy(float) > lo))
        ax.fill_between(x, c["band_low"], c["band_high"], color=col, alpha=0.2, linewidth=0)
        ax.plot(x, c["center"], color=col, marker=marker, markersize=5,
                linewidth=1.8, label=f"{agent_label(a)}")
        for r in c.itertuples():
            if r.degenerate and np.isfinite(r.center):
                any_flat = True
                ax.plot(getattr(r, key), r.center, marker="X", markersize=9, color="black",
                        linestyle="none")
                ax.annotate("flat", (getattr(r, key), r.center), textcoords="offset points",
                            xytext=(5, -10 - 9 * k), fontsize=7, color=col)
            t = _nonok_text(r.diverged, r.failed)
            if t and np.isfinite(r.center):
                any_nonok = True
                ax.annotate(t, (getattr(r, key), r.center), textcoords="offset points",
                            xytext=(4, 5 + 9 * k), fontsize=7, color=col)
            elif t:  # no ok run at all: mark the value at the bottom of the axes
                any_nonok = True
                ax.annotate(f"{agent_label(a)}: {t}, no {opts.stat}", (getattr(r, key), 0),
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
    if opts.stat == "mean":
        what = f"line: mean of the ok runs (of {n}); band: 95 % CI (t)"
    else:
        what = f"line: median of the ok runs (of {n}); band: 95 % bootstrap CI (BCa)"
    sub = f"{describe_levels(levels)}; {what}"
    if title_suffix:
        sub += f"\n{title_suffix}"
    _title(ax, f"Accumulated cost vs {NAMES[key]}", sub, opts)
    handles, labels = ax.get_legend_handles_labels()
    if any_nonok:
        handles.append(plt.Line2D([], [], linestyle="none"))
        labels.append("text: runs not ok\n(not in the mean)" if opts.stat == "mean"
                      else "text: runs not ok\n(not in the median)")
    if any_flat:
        handles.append(plt.Line2D([], [], marker="X", color="black", linestyle="none"))
        labels.append("degenerate cell: flat\nobjective (left out of\nagent comparisons)")
    if clipped_log:
        handles.append(plt.Line2D([], [], linestyle="none"))
        labels.append("band cut at 1/10 of the\nsmallest mean: its lower\nend is ≤ 0"
                      if opts.stat == "mean" else
                      "band cut at 1/10 of the\nsmallest median: its lower\nend is ≤ 0")
    if clipped_zero:
        handles.append(plt.Line2D([], [], linestyle="none"))
        labels.append("band cut at 0 (costs ≥ 0):\nits lower end is < 0")
    _legend(ax, handles, labels, opts)
    return save(fig, out_dir, stem, opts.formats, curve)


def parking_figure(summary: pd.DataFrame, key: str, levels: dict, out_dir: Path, stem: str,
                   title_suffix: str = "", opts: FigureOptions = DEFAULT,
                   agents=None) -> list[Path]:
    """Parking counts vs `key`: grouped bars per agent (runs that parked at some time), a dot for
    the runs parked at the end, and the number of runs drawn as a black ceiling over each bar;
    `agents`: the study's agents (their colours; default: those of `summary`)."""
    _theme(opts)
    bars = parking_bars(summary, key)
    values = sorted(summary[key].unique())
    study_agents = agents_in(summary) if agents is None else agents
    agents = agents_in(summary)
    wide = min(12.0, max(6.0, 0.5 * len(values) * len(agents) + 2.5))
    fig, ax = plt.subplots(figsize=opts.size((wide, 4.4)))
    width = 0.8 / max(len(agents), 1)
    top = int(summary["runs"].max()) if len(summary) else 1
    ceiling_drawn = end_drawn = False
    for j, a in enumerate(agents):
        c = bars[bars["agent"] == a].set_index(key)
        col = agent_color(a, study_agents)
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
    _title(ax, f"Parking count vs {NAMES[key]}", sub, opts)
    ax.grid(axis="x", visible=False)
    handles, labels = ax.get_legend_handles_labels()
    order = sorted(range(len(labels)), key=lambda i: labels[i] in ("number of runs",
                                                                    "parked at the end"))
    _legend(ax, [handles[i] for i in order], [labels[i] for i in order], opts)
    return save(fig, out_dir, stem, opts.formats, bars)


def symlog_if_wide(ax, values) -> None:
    """A symmetric log y axis (linear within ±10, ticks at decades) when the finite `values`
    (relative differences in %) reach beyond ±300 %."""
    r = np.asarray(values, float)
    r = r[np.isfinite(r)]
    if r.size and np.abs(r).max() > 300:
        ax.set_yscale("symlog", linthresh=10)
        top = int(np.ceil(np.log10(np.abs(r).max())))
        step = max(1, int(np.ceil(top / 4)))
        dec = [10.0**k for k in range(1, top + 1, step)]
        ax.set_yticks([-d for d in dec[::-1]] + [0.0] + dec)
        ax.yaxis.set_minor_locator(matplotlib.ticker.NullLocator())
        ax.margins(y=0.06)


def paired_figure(paired: pd.DataFrame, key: str, levels: dict, out_dir: Path, stem: str,
                  title_suffix: str = "", opts: FigureOptions = DEFAULT,
                  agents=None) -> list[Path]:
    """Paired cost difference A − B relative to B's mean cost [%], with its 95 % CI: A's colour,
    B's line style (`pair_dash`); `agents`: the study's agents (default: those compared)."""
    _theme(opts)
    if agents is None:
        agents = sorted({*paired["a"], *paired["b"]}, key=agent_sort_key)
    curve = paired_curve(paired, key)
    fig, ax = plt.subplots(figsize=opts.size((7.2, 4.4)))
    values = sorted(paired[key].unique())
    rel_all = []
    any_flat = False
    for _comp, c in curve.groupby("comparison", sort=False):
        rel, lo, hi = (c[k].to_numpy(float) for k in ("rel", "rel_low", "rel_high"))
        rel_all.extend([*lo, *hi, *rel])
        a = c["a"].iloc[0]
        col = agent_color(a, agents)
        x = c[key].to_numpy(float)
        ax.fill_between(x, lo, hi, color=col, alpha=0.15, linewidth=0)
        ax.plot(x, rel, color=col, linestyle=pair_dash(c["b"].iloc[0], agents), marker="o",
                markersize=4, label=f"{a.upper()} − {c['b'].iloc[0].upper()}")
        flat = c["degenerate"].to_numpy(bool)
        if flat.any():
            any_flat = True
            ax.plot(x[flat], rel[flat], marker="X", markersize=8, color="black",
                    linestyle="none")
    ax.axhline(0, color="black", linewidth=0.8)
    symlog_if_wide(ax, rel_all)
    _x_ticks(ax, key, values)
    ax.set_xlabel(AXIS_LABELS[key])
    ax.set_ylabel("paired cost difference [% of the 2nd agent]"
                  + ("\n(symmetric log scale)" if ax.get_yscale() == "symlog" else ""))
    sub = (f"{describe_levels(levels)}; mean over paired ok runs, band: 95 % CI (t); "
           "< 0: 1st cheaper")
    if title_suffix:
        sub += f"\n{title_suffix}"
    _title(ax, f"Paired cost differences vs {NAMES[key]}", sub, opts)
    handles, labels = ax.get_legend_handles_labels()
    if any_flat:
        handles.append(plt.Line2D([], [], marker="X", color="black", linestyle="none"))
        labels.append("degenerate cell (flat\nobjective): left out of\nagent comparisons")
    _legend(ax, handles, labels, opts)
    return save(fig, out_dir, stem, opts.formats, curve)
