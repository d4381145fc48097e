"""CLI: `python -m analysis STUDY [STUDY ...]`, `--all ROOT` (every study under ROOT), or
`--combine DIR` (DIR/REPORT.md over the studies in DIR's sub-folders); `--aggregate` adds the
rliable metrics of each study (analysis.aggregate); `--baseline NAME` names the agent every
other is compared with in every cell (analysis.comparison; default mpc). A study is a folder
holding runs/ (the raw run files) or runs.parquet (one row per run). Figure options:
analysis.options.

Exit codes: 0 done; 1 done but some run files were unreadable and --strict was given;
2 nothing could be analysed (missing or empty folder, no readable run, a runs.parquet column of
the wrong type, bad arguments); 3 an OS error (e.g. a full disk) stopped the analysis.
A study's outputs are written as a set (analysis.outputs): after a failure, whatever the code,
the previous outputs are as they were, and the one-line error says what failed.
Every unreadable run file is named on stderr (one line each) and listed in REPORT.md; so are
runs missing compared with the configs and run files newer than the analysis start (warnings).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from analysis.load import AnalysisError
from analysis.outputs import error_text


def study_folders(root: Path) -> list[Path]:
    """Every folder under `root` (itself included) that holds a runs/ folder or a runs.parquet,
    not looking inside runs/ trees."""
    out = []
    if not root.is_dir():
        return out
    stack = [root]
    while stack:
        d = stack.pop()
        if (d / "runs").is_dir() or (d / "runs.parquet").is_file():
            out.append(d)
        stack += [c for c in d.iterdir() if c.is_dir() and c.name != "runs"
                  and not c.name.startswith(".") and c.name != "figures"]
    return sorted(out)


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="python -m analysis",
        description="Summaries, figures and REPORT.md of predrl studies.")
    ap.add_argument("studies", nargs="*", type=Path, metavar="STUDY",
                    help="study folder(s), e.g. results/sampling (holding runs/ or "
                         "runs.parquet)")
    ap.add_argument("--all", type=Path, metavar="ROOT", dest="all_root",
                    help="analyse every study folder (holding runs/ or runs.parquet) under ROOT")
    ap.add_argument("--combine", type=Path, metavar="DIR",
                    help="write DIR/REPORT.md over the studies in DIR's sub-folders")
    ap.add_argument("--only", help="with --combine: comma-separated sub-folders to use")
    ap.add_argument("--reanalyze", action="store_true",
                    help="with --combine: analyse every study again first")
    ap.add_argument("--baseline", metavar="NAME",
                    help="the agent every other agent is compared with, cell by cell "
                         "(analysis.comparison; default: mpc when the study has it; a study "
                         "without a run of NAME is an error)")
    ap.add_argument("--no-trajectories", action="store_true",
                    help="skip the default trajectory figures (they read trajectories)")
    ap.add_argument("--trajectories-compute", action="store_true",
                    help="recompute the raw runs the trajectory figures need when they are "
                         "absent (only those, through predrl's runner, into STUDY/runs/)")
    ap.add_argument("--aggregate", action="store_true",
                    help="also write STUDY/aggregate.csv and figures/aggregate.*: IQM, "
                         "probability of improvement over MPC and performance profiles "
                         "over the study's cells (rliable; docs/aggregate-metrics.md)")
    ap.add_argument("--realtime", action="store_true",
                    help="also write STUDY/realtime.csv and figures/realtime.*: µs per control "
                         "step per cell against δ (analysis.realtime)")
    ap.add_argument("--html", action="store_true",
                    help="also write STUDY/REPORT.html (with --combine: DIR/index.html), one "
                         "self-contained page with interactive charts (needs plotly)")
    ap.add_argument("--strict", action="store_true",
                    help="exit 1 when any run file is unreadable (default: report it, exit 0)")
    g = ap.add_argument_group("figure options (the defaults are the paper's style)")
    g.add_argument("--stat", default="mean", metavar="mean|median",
                   help="cost curves: mean with the Student-t 95 %% CI (default) or median with "
                        "a seeded bootstrap 95 %% CI (scipy.stats.bootstrap, BCa)")
    g.add_argument("--cost-axis", default="auto", metavar="auto|log|linear",
                   help="cost axis scale; auto: log when the curves span > 2 decades")
    g.add_argument("--format", default="png,pdf", metavar="png,pdf,svg",
                   help="comma-separated figure formats (default png,pdf)")
    g.add_argument("--figsize", metavar="W,H",
                   help="size of the cost, parking and paired figures in inches")
    g.add_argument("--column", action="store_true",
                   help="one-column paper figure: 3.4 x 2.6 in, small fonts, legend below")
    return ap


def _checked(ap: argparse.ArgumentParser, args):
    """The figure options of `args`, or an exit code (2) after one error line."""
    from analysis.options import FigureOptions, OptionError, parse_figsize, parse_formats

    try:
        opts = FigureOptions(stat=args.stat, cost_axis=args.cost_axis,
                             formats=parse_formats(args.format),
                             figsize=parse_figsize(args.figsize) if args.figsize else None,
                             column=args.column)
    except OptionError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.html:
        try:
            import markdown  # noqa: F401
            import plotly  # noqa: F401
        except ImportError as exc:
            print(f"error: --html needs {exc.name}: pip install -e '.[html]'", file=sys.stderr)
            return 2
    if not args.studies and not args.combine and not args.all_root:
        ap.print_usage(sys.stderr)
        print("error: give a study folder, --all ROOT or --combine DIR", file=sys.stderr)
        return 2
    if args.all_root:
        found = study_folders(args.all_root)
        if not found:
            print(f"error: no study folder (holding runs/ or runs.parquet) under "
                  f"{args.all_root}", file=sys.stderr)
            return 2
        args.studies = [*args.studies, *found]
    return opts


def _one_study(s: Path, args, opts, started: float) -> int:
    """Analyse one study folder (and its extras); the exit code it asks for."""
    from analysis.load import load_study
    from analysis.report import analyse

    try:
        study = load_study(s)
        for b in study.bad_files:
            print(b.line(), file=sys.stderr)
        if study.note:
            print(study.note, file=sys.stderr)
        o = analyse(study, trajectories=not args.no_trajectories, options=opts,
                    compute_trajectories=args.trajectories_compute,
                    log=lambda line: print(line, file=sys.stderr), started=started,
                    html=args.html, baseline=args.baseline)
        if o.trajectory_note:
            print(o.trajectory_note, file=sys.stderr)
        if args.aggregate:
            from analysis.aggregate import write as write_aggregate

            write_aggregate(study, formats=opts.formats)
            print(f"{s}: wrote {s / 'aggregate.csv'}")
        if args.realtime:
            from analysis.realtime import write as write_realtime

            write_realtime(study, formats=opts.formats)
            print(f"{s}: wrote {s / 'realtime.csv'}")
    except AnalysisError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"error: {s}: {error_text(exc)} (the previous outputs are left as they were)",
              file=sys.stderr)
        return 3
    print(f"{s}: {len(o.study.runs)} runs, {len(o.study.bad_files)} unreadable; "
          f"wrote {s / 'REPORT.md'}")
    for v in o.variants:
        verdicts = ", ".join(f"{c.number}: {c.verdict}" for c in v.claims)
        print(f"  claims{f' [{v.config_hash}]' if v.label else ''}: {verdicts}")
    return 1 if o.study.bad_files and args.strict else 0


def _combined(args, opts) -> int:
    from analysis.report import combine

    try:
        only = [x for x in (args.only or "").split(",") if x] or None
        out = combine(args.combine, only=only, reanalyze=args.reanalyze,
                      trajectories=not args.no_trajectories, options=opts, html=args.html,
                      baseline=args.baseline)
        print(f"wrote {out}")
    except AnalysisError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"error: {args.combine}: {error_text(exc)} (the previous outputs are left as "
              f"they were)", file=sys.stderr)
        return 3
    return 0


def main(argv=None) -> int:
    started = time.time()
    ap = parser()
    args = ap.parse_args(argv)
    opts = _checked(ap, args)
    if isinstance(opts, int):
        return opts
    code = 0
    for s in args.studies:
        code = max(code, _one_study(s, args, opts, started))
    if args.combine:
        code = max(code, _combined(args, opts))
    return code


if __name__ == "__main__":
    sys.exit(main())
