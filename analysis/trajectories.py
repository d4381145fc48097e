"""Trajectory figures: x–y paths of all runs of one configuration (start circle, start points,
goal disc) next to the time series of one run (position, heading, actions, accumulated cost).

    python -m analysis.trajectories <results_dir>/<study> [--agent mpc] [--sampling-time 0.01]
        [--step-multiplier 2] [--horizon 5] [--config HASH] [--run 0] [--out DIR]

Without a selection: one figure per agent at the baseline configuration (δ = 0.01 s, s = 2,
N = 5), or at the first configuration of the study when the baseline is absent. A key that is not
given is taken at its baseline value if the study has it, else at its smallest value.
Figures go to <study>/figures/ (or --out) as trajectories_<agent>_d<δ>_s<s>_N<N>.png|pdf.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from analysis.figures import agent_color, agent_label, plt, save, sns
from analysis.load import (
    AnalysisError,
    Study,
    agents_in,
    load_study,
    read_trajectory,
)
from predrl.studies.baseline import BASELINE, HP_KEYS

_DEFAULT_RADIUS = 5.0
_DEFAULT_PARK_RADIUS = 0.5


def _pick(values, key: str, wanted=None):
    vals = sorted(set(values))
    if wanted is not None:
        for v in vals:
            if math.isclose(float(v), float(wanted)):
                return v
        raise AnalysisError(f"{key}={wanted} is not in the study (values: "
                            f"{', '.join(f'{v:g}' for v in vals)})")
    for v in vals:
        if math.isclose(float(v), float(BASELINE[key])):
            return v
    return vals[0]


def select(runs: pd.DataFrame, agent: str | None = None, sampling_time=None,
           step_multiplier=None, horizon=None, config: str | None = None) -> list[pd.DataFrame]:
    """The run groups (one per agent) of the selected configuration.
    Keys not given: baseline value if present (for that agent), else the smallest value."""
    wanted = {"sampling_time": sampling_time, "step_multiplier": step_multiplier,
              "horizon": horizon}
    agents = [agent] if agent else agents_in(runs)
    groups = []
    for a in agents:
        g = runs[runs["agent"] == a]
        if g.empty:
            raise AnalysisError(f"agent {a!r} is not in the study (agents: "
                                f"{', '.join(agents_in(runs))})")
        if config:
            g = g[g["config_hash"] == config]
            if g.empty:
                raise AnalysisError(f"config={config} has no runs of agent {a}")
        for k in HP_KEYS:
            v = _pick(g[k], k, wanted[k])
            g = g[g[k] == v]
        if g["config_hash"].nunique() > 1:
            g = g[g["config_hash"] == sorted(g["config_hash"].unique())[0]]
        groups.append(g.sort_values("run"))
    return groups


def _stem(g: pd.DataFrame, with_hash: bool) -> str:
    r = g.iloc[0]
    s = (f"trajectories_{r.agent}_d{r.sampling_time:g}_s{r.step_multiplier:g}_"
         f"N{int(r.horizon)}")
    return s + (f"_{r.config_hash}" if with_hash else "")


def _exp(study: Study, cfg_hash: str, key: str, default: float) -> float:
    """A start or goal setting of config cfg_hash: system.start.radius / system.goal.radius, or
    experiment.radius / experiment.park_radius in configs written before systems were
    plugins."""
    c = study.configs.get(cfg_hash) or {}
    where = {"radius": ("start", "radius"), "park_radius": ("goal", "radius")}[key]
    for get in (lambda: c["system"][where[0]][where[1]], lambda: c["experiment"][key]):
        try:
            return float(get())
        except (KeyError, TypeError, ValueError):
            continue
    return default


def _log_interval(study: Study, cfg_hash: str) -> float:
    try:
        return float(study.configs[cfg_hash]["log"]["interval"])
    except (KeyError, TypeError, ValueError):
        return math.nan


def action_steps(t, u, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The held action as a step curve: row k's action u_k is held on [t_k, t_k + δ) (then,
    between logged rows, until the next row). Returns (t', u') for a `where="post"` step plot
    ending at t_last + δ."""
    t = np.asarray(t, float)
    u = np.asarray(u, float)
    if t.size == 0:
        return t, u
    return np.append(t, t[-1] + dt), np.append(u, u[-1])


def decimation(t, dt: float) -> int:
    """How many control steps lie between logged rows (1: every step logged)."""
    t = np.asarray(t, float)
    if t.size < 2 or not dt > 0:
        return 1
    return max(1, int(round(float(np.median(np.diff(t))) / dt)))


# the trajectory columns of a vehicle in the plane driven by a force F and a torque M: drawn as
# x–y paths beside the time series; any other trajectory gets `series_figure`
PLANAR_COLUMNS = ("x", "y", "alpha", "F", "M")


def _read_group(study: Study, group: pd.DataFrame, run: int | None) -> tuple[dict, list, int]:
    """The trajectories of `group` ({run: (row, trajectory)}), the runs with rows, and the run
    whose time series is shown (default: the first with rows)."""
    trajs = {}
    for r in group.itertuples():
        try:
            trajs[r.run] = (r, read_trajectory(study.path / r.file))
        except Exception as exc:  # a file that became unreadable since loading
            raise AnalysisError(f"cannot read trajectory {study.path / r.file}: {exc}") from None
    nonempty = [j for j, (_, t) in trajs.items() if len(t)]
    if run is None:
        run = nonempty[0] if nonempty else int(group["run"].iloc[0])
    if run not in trajs:
        raise AnalysisError(f"run {run} is not among the runs of this configuration "
                            f"({', '.join(map(str, trajs))})")
    return trajs, nonempty, run


def _planar(trajs: dict) -> bool:
    return any(all(c in t.columns for c in PLANAR_COLUMNS) for _, t in trajs.values())


def trajectory_figure(study: Study, group: pd.DataFrame, out_dir: Path, run: int | None = None,
                      with_hash: bool = False, formats=("png", "pdf"),
                      agents=None) -> list[Path]:
    """One figure for the runs in `group` (one agent, one configuration): x–y paths and time
    series for a vehicle in the plane (trajectory columns PLANAR_COLUMNS), else
    `series_figure`. `agents`: the study's agents (the agent's colour)."""
    sns.set_theme(style="whitegrid", context="notebook", font_scale=0.85)
    trajs, nonempty, run = _read_group(study, group, run)
    if not _planar(trajs):
        return series_figure(study, group, out_dir, run, with_hash, formats, agents)
    first = group.iloc[0]
    col = agent_color(first.agent, agents)
    fig = plt.figure(figsize=(13, 7.4))
    gs = fig.add_gridspec(5, 2, width_ratios=[1.15, 1.0], hspace=0.12, wspace=0.22)
    _paths_panel(fig.add_subplot(gs[:, 0]), study, group, trajs, nonempty, col)
    axes = [fig.add_subplot(gs[i, 1]) for i in range(5)]
    for a in axes[1:]:
        a.sharex(axes[0])
    _series_panels(axes, study, first, *trajs[run], col)
    r = trajs[run][0]
    tp = f"parked at t = {r.t_park:.3g} s" if np.isfinite(r.t_park) else "never parked"
    th0 = (f"θ₀ = {math.degrees(r.start_angle):.0f}°, " if np.isfinite(r.start_angle)
           else "")
    cost = f"{r.total_cost:.4g}" if np.isfinite(r.total_cost) else "n/a"
    axes[0].set_title(f"run {run}: {th0}status {r.status}, {tp}, cost {cost}", fontsize=9)
    return save(fig, out_dir, _stem(group, with_hash), formats)


def _paths_panel(ax, study: Study, group: pd.DataFrame, trajs: dict, nonempty: list,
                 col) -> None:
    """The x–y paths of every run of the group, the start circle, starts, ends and goal disc."""
    first = group.iloc[0]
    radius = _exp(study, first.config_hash, "radius", _DEFAULT_RADIUS)
    park_r = _exp(study, first.config_hash, "park_radius", _DEFAULT_PARK_RADIUS)
    th = np.linspace(0, 2 * np.pi, 361)
    ax.plot(radius * np.cos(th), radius * np.sin(th), color="0.45", linestyle="--", linewidth=1,
            label=f"start circle ({radius:g} m)")
    ax.add_patch(plt.Circle((0, 0), park_r, color="tab:green", alpha=0.35,
                            label=f"goal disc ({park_r:g} m)"))
    far = 0.0
    ends_ok, ends_bad, starts = [], [], []
    for j in nonempty:
        r, t = trajs[j]
        ax.plot(t["x"], t["y"], color=col, linewidth=0.9, alpha=0.65)
        starts.append((t["x"].iloc[0], t["y"].iloc[0]))
        (ends_ok if r.parked_at_end else ends_bad).append((t["x"].iloc[-1], t["y"].iloc[-1]))
        far = max(far, float(np.nanmax(np.hypot(t["x"], t["y"]))))
    for pts, style in ((starts, {"marker": "o", "markersize": 5, "markerfacecolor": "white",
                                 "markeredgecolor": "black", "label": "start"}),
                       (ends_ok, {"marker": "o", "markersize": 4, "color": col,
                                  "markeredgecolor": "black", "label": "end, parked"}),
                       (ends_bad, {"marker": "x", "markersize": 6, "color": "tab:red",
                                   "label": "end, not parked"})):
        if pts:
            e = np.array(pts)
            ax.plot(e[:, 0], e[:, 1], linestyle="none", **style)
    lim = max(radius * 1.25, min(far * 1.05, 3 * radius))
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    empty = len(trajs) - len(nonempty)
    note = f"; {empty} run(s) without trajectory" if empty else ""
    note += f"; view clipped at {lim:g} m" if far > 3 * radius else ""
    ax.set_title(f"{agent_label(first.agent)}, δ = {first.sampling_time:g} s, "
                 f"s = {first.step_multiplier:g}, N = {int(first.horizon)}\n"
                 f"{len(group)} runs, {int(group['parked'].sum())} parked{note}", fontsize=10)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=3, frameon=False,
              fontsize=8)


def _series_panels(axes: list, study: Study, first, r, t: pd.DataFrame, col) -> None:
    """The time series of one run: position, heading, the held actions F and M, the cost."""
    tt = t["t"] if len(t) else []
    if len(t):
        axes[0].plot(tt, t["x"], label="x", color=col)
        axes[0].plot(tt, t["y"], label="y", color=col, linestyle="--")
        axes[0].legend(loc="best", fontsize=7, ncol=2, frameon=True, framealpha=0.8)
        axes[1].plot(tt, np.degrees(t["alpha"]), color=col)
        dt = float(first.sampling_time)
        every = decimation(tt, dt)
        for a, name in ((axes[2], "F"), (axes[3], "M")):
            ts, us = action_steps(tt, t[name], dt)
            a.step(ts, us, where="post", color=col, linewidth=0.8)
        li = _log_interval(study, first.config_hash)
        if every > 1:
            step_note = (f"logged every {li if math.isfinite(li) else every * dt:g} s: 1 of "
                         f"{every} actions (δ = {dt:g} s) shown, held to the next row")
        else:
            step_note = f"every applied action, held for δ = {dt:g} s"
        axes[2].text(0.99, 0.95, step_note, transform=axes[2].transAxes, ha="right",
                     va="top", fontsize=6.5, color="0.3",
                     bbox={"fc": "white", "ec": "none", "alpha": 0.8, "pad": 1})
        axes[4].plot(tt, t["cost"], color=col)
        if np.isfinite(r.t_park):
            for a in axes:
                a.axvline(r.t_park, color="tab:green", linewidth=0.8, linestyle=":")
    else:
        axes[2].text(0.5, 0.5, "no trajectory rows (failed run)", transform=axes[2].transAxes,
                     ha="center")
    labels = ["position [m]", "heading α [°]", "force F [N]", "torque M [N m]",
              "accumulated\ncost"]
    for a, lab in zip(axes, labels, strict=True):
        a.set_ylabel(lab, fontsize=8)
        a.tick_params(labelsize=7)
    for a in axes[:-1]:
        a.tick_params(labelbottom=False)
    axes[-1].set_xlabel("time t [s]")


def series_figure(study: Study, group: pd.DataFrame, out_dir: Path, run: int | None = None,
                  with_hash: bool = False, formats=("png", "pdf"), agents=None) -> list[Path]:
    """Any system: one panel per trajectory column (state, action, accumulated cost) over
    time, every run of `group` drawn thin and run `run` (default: the first) thick; the
    actions as held steps."""
    first = group.iloc[0]
    col = agent_color(first.agent, agents)
    trajs, nonempty, run = _read_group(study, group, run)
    cfg = study.configs.get(first.config_hash) or {}
    sysname = str((cfg.get("system") or {}).get("name", "?"))
    cols = [c for c in (trajs[nonempty[0]][1].columns if nonempty else [])
            if c not in ("t", "stage_cost")]
    n = max(1, len(cols))
    fig, axes = plt.subplots(n, 1, figsize=(9, 1.6 * n + 1.2), sharex=True, squeeze=False)
    axes = axes[:, 0]
    dt = float(first.sampling_time)
    nx_cols = len(cols) - 1  # the cost is last
    action_cols = set(cols[nx_cols - len(_actions(cfg)):nx_cols]) if _actions(cfg) else set()
    for j in nonempty:
        r, t = trajs[j]
        lw, alpha = (1.4, 1.0) if j == run else (0.6, 0.35)
        for a, c in zip(axes, cols, strict=False):
            if c in action_cols:
                ts, us = action_steps(t["t"], t[c], dt)
                a.step(ts, us, where="post", color=col, linewidth=lw, alpha=alpha)
            else:
                a.plot(t["t"], t[c], color=col, linewidth=lw, alpha=alpha)
        if j == run and np.isfinite(r.t_park):
            for a in axes:
                a.axvline(r.t_park, color="tab:green", linewidth=0.8, linestyle=":")
    for a, c in zip(axes, cols, strict=False):
        a.set_ylabel(c, fontsize=8)
        a.tick_params(labelsize=7)
    axes[-1].set_xlabel("time t [s]")
    parked = int(group["parked"].sum())
    axes[0].set_title(f"{sysname}: {agent_label(first.agent)}, δ = {first.sampling_time:g} s, "
                      f"s = {first.step_multiplier:g}, N = {int(first.horizon)}; "
                      f"{len(group)} runs, {parked} at the goal; run {run} thick",
                      fontsize=9)
    return save(fig, out_dir, _stem(group, with_hash), formats)


def _actions(cfg: dict) -> list:
    """The action bounds of a stored config (one pair per action), [] if absent."""
    return list((cfg.get("system") or {}).get("action_bounds") or [])


def default_groups(runs: pd.DataFrame) -> list[pd.DataFrame]:
    """The run groups of the default trajectory figures: per config hash, one per agent at the
    baseline configuration (see `select`)."""
    return [g for cfg_hash in sorted(runs["config_hash"].unique())
            for g in select(runs[runs["config_hash"] == cfg_hash])]


def missing_files(study: Study, groups: list[pd.DataFrame]) -> pd.DataFrame:
    """The runs of `groups` whose raw run file is not in the study folder."""
    rows = pd.concat(groups) if groups else study.runs.iloc[0:0]
    return rows[[not (study.path / f).is_file() for f in rows["file"]]]


def existing_figures(study: Study, out_dir: Path, formats=("png", "pdf")) -> list[Path]:
    """The default trajectory figures already in `out_dir` (drawn earlier from the raw runs)."""
    with_hash = study.runs["config_hash"].nunique() > 1
    paths = [out_dir / f"{_stem(g, with_hash)}.{f}" for g in default_groups(study.runs)
             for f in formats]
    return [p for p in paths if p.is_file()]


def default_figures(study: Study, out_dir: Path, formats=("png", "pdf")) -> list[Path]:
    """One trajectory figure per agent (and config variant) at the baseline configuration."""
    paths = []
    with_hash = study.runs["config_hash"].nunique() > 1
    agents = agents_in(study.runs)
    for g in default_groups(study.runs):
        paths += trajectory_figure(study, g, out_dir, with_hash=with_hash, formats=formats,
                                   agents=agents)
    return paths


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m analysis.trajectories",
                                 description="Trajectory figures of one configuration.")
    ap.add_argument("study", help="study folder, e.g. results/sampling")
    ap.add_argument("--agent")
    ap.add_argument("--sampling-time", type=float)
    ap.add_argument("--step-multiplier", type=float)
    ap.add_argument("--horizon", type=int)
    ap.add_argument("--config", help="config hash (when the study holds several)")
    ap.add_argument("--run", type=int, help="run shown in the time series (default: first)")
    ap.add_argument("--out", type=Path, help="output folder (default: <study>/figures)")
    args = ap.parse_args(argv)
    try:
        study = load_study(args.study)
        for b in study.bad_files:
            print(b.line(), file=sys.stderr)
        if study.runs.empty:
            raise AnalysisError(f"no readable run in {args.study}")
        out = args.out or (Path(args.study) / "figures")
        groups = select(study.runs, args.agent, args.sampling_time, args.step_multiplier,
                        args.horizon, args.config)
        gone = missing_files(study, groups)
        if len(gone):
            raise AnalysisError(f"the raw run files of {len(gone)} selected run(s) are absent "
                                f"(e.g. {gone['file'].iloc[0]}); `python -m analysis "
                                f"{args.study} --trajectories-compute` recomputes those of "
                                f"the default figures, `make paper` all")
        for g in groups:
            paths = trajectory_figure(study, g, out, run=args.run,
                                      with_hash=study.runs["config_hash"].nunique() > 1,
                                      agents=agents_in(study.runs))
            print(paths[0])
    except AnalysisError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
