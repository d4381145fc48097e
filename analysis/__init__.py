"""predrl analysis: study summaries, figures, paired comparisons and the paper's claims.

    python -m analysis <results_dir>/<study>      # summary, figures, REPORT.md of one study
    python -m analysis --combine results/paper    # REPORT.md over the studies in sub-folders
    python -m analysis.trajectories <study> ...   # trajectory figures of one configuration
    python -m analysis.equivalence A B            # are two result sets of one design the same?
"""

from analysis.load import SCHEMA_VERSION, AnalysisError, load_study
from analysis.stats import mean_ci, paired_comparisons, summarize

__all__ = ["SCHEMA_VERSION", "AnalysisError", "analyse", "combine", "load_study", "mean_ci",
           "paired_comparisons", "summarize"]


def __getattr__(name):
    # analyse/combine pull in matplotlib and the figure modules: import them on first use
    if name in ("analyse", "combine"):
        from analysis import report

        return getattr(report, name)
    raise AttributeError(f"module 'analysis' has no attribute {name!r}")
