"""What every claim module uses: the context a claim is decided on, its result, the paired
tests (Hodges–Lehmann + Wilcoxon for costs, exact McNemar for parking) and the number format
of the evidence lines.

The claims are the paper's and are judged on the paper's three agents only (PAPER_AGENTS): a
study that holds other agents is read without them, and each claim's text then says so.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np
import pandas as pd
from scipy import stats

from analysis.design import fixed_levels, fmt_value, on_slice, swept_keys
from analysis.load import agents_in
from analysis.paper.verdicts import NA, robustness_line
from analysis.stats import ALPHA, hodges_lehmann, holm, mcnemar_p, min_p, wilcoxon_p

PAPER_AGENTS = ("mpc", "rql", "sql")  # the agents the paper's claims speak of
RL_AGENTS = ("rql", "sql")
MULTIPLICITY = "Holm"
JUDGED_ON = "judged on MPC, RQL and SQL"


@dataclass
class ClaimResult:
    number: int
    claim: str
    verdict: str
    summary: str  # one line: the numbers that decide it
    rule: str  # the decision rule in one or two sentences
    evidence: list[str] = field(default_factory=list)  # one line per agent / cell / part
    parts: dict = field(default_factory=dict)  # part name -> verdict ("" for a single part)
    sensitivity: list = field(default_factory=list)  # {rule, verdict, numbers}, project's first
    robustness: str = ""

    def to_dict(self) -> dict:
        return asdict(self)


def _paper_rows(df: pd.DataFrame | None, cols: tuple[str, ...]) -> pd.DataFrame | None:
    """The rows of `df` whose agent columns all name a paper agent (df itself when all do)."""
    if df is None or not all(c in df.columns for c in cols):
        return df
    keep = np.logical_and.reduce([df[c].isin(PAPER_AGENTS).to_numpy() for c in cols])
    return df if keep.all() else df[keep].reset_index(drop=True)


@dataclass
class Context:
    """What the claims are decided on: the runs of one config variant, their summary and paired
    comparisons (analysis.stats.summarize / paired_comparisons of those runs), and the missing
    runs (analysis.completeness.missing_runs). Rows of agents other than PAPER_AGENTS are left
    out on construction (their names in `left_out`)."""

    runs: pd.DataFrame
    summary: pd.DataFrame
    paired: pd.DataFrame
    missing: pd.DataFrame | None = None
    # Holm-adjusted p of the cells the claims pool: (comparison, δ, s, N, what) -> (p, family)
    adjusted: dict = field(default_factory=dict)
    left_out: list = field(default_factory=list)

    def __post_init__(self):
        has = "agent" in self.runs.columns and len(self.runs)
        self.left_out = [a for a in agents_in(self.runs) if a not in PAPER_AGENTS] if has else []
        if self.left_out:
            self.runs = _paper_rows(self.runs, ("agent",))
            self.summary = _paper_rows(self.summary, ("agent",))
            self.paired = _paper_rows(self.paired, ("a", "b"))
            self.missing = _paper_rows(self.missing, ("agent",))

    @property
    def agents(self) -> list[str]:
        return agents_in(self.runs)

    @property
    def swept(self) -> list[str]:
        return swept_keys(self.runs)

    def values(self, key: str) -> list:
        return sorted(self.runs[key].unique())

    def text(self, claim_text: str) -> str:
        """The claim's text, saying which agents it is judged on when the study holds others."""
        if not self.left_out:
            return claim_text
        return f"{claim_text} ({JUDGED_ON}; left out: {', '.join(map(agent, self.left_out))})"


# ------------------------------------------------------------------------------- formats

def num(x) -> str:
    if x is None or not np.isfinite(x):
        return "n/a"
    return f"{x:.4g}"


def ci_text(m: float, half_width: float) -> str:
    return f"{num(m)} ± {num(half_width)}" if np.isfinite(half_width) else f"{num(m)} (no CI)"


def p_text(p) -> str:
    if p is None or not np.isfinite(p):
        return "n/a"
    return f"{p:.2g}" if p >= 1e-3 else f"{p:.1e}"


def agent(a: str) -> str:
    return a.upper()


def count_line(results: dict, what: str) -> str:
    dec = {a: r for a, r in results.items() if r is not None}
    yes = [agent(a) for a, r in dec.items() if r]
    und = [agent(a) for a, r in results.items() if r is None]
    s = f"{what} for {len(yes)} of {len(dec)} agents" + (f" ({', '.join(yes)})" if yes else "")
    if und:
        s += f"; undecidable: {', '.join(und)}"
    return s


def points(curve: pd.DataFrame, key: str, col: str = "cost") -> str:
    out = []
    for r in curve.itertuples():
        v = fmt_value(key, getattr(r, key))
        if col == "cost":
            out.append(f"{v}: {ci_text(r.mean_cost, r.ci_half)}")
        else:
            out.append(f"{v}: {getattr(r, col)}/{r.runs}")
    return "; ".join(out)


# ------------------------------------------------------------------------------- the data

def curve(ctx: Context, key: str, a: str) -> pd.DataFrame:
    sl = on_slice(ctx.summary, fixed_levels(ctx.runs, key))
    return sl[sl["agent"] == a].sort_values(key).reset_index(drop=True)


def table(ctx: Context, key: str, a: str, col: str = "total_cost") -> pd.DataFrame:
    """Runs × values of `key` on the key's slice: ok costs (col total_cost, NaN when not ok)
    or a parking column (every run)."""
    sl = on_slice(ctx.runs, fixed_levels(ctx.runs, key))
    sl = sl[sl["agent"] == a]
    if col == "total_cost":
        sl = sl.assign(total_cost=sl["total_cost"].where(
            (sl["status"] == "ok") & np.isfinite(sl["total_cost"])))
    else:
        sl = sl.assign(**{col: sl[col].astype(float)})
    return sl.pivot_table(index="run", columns=key, values=col, aggfunc="first", dropna=False)


def paired_slice(ctx: Context, key: str, a: str, b: str) -> pd.DataFrame:
    p = ctx.paired
    p = p[(p["a"] == a) & (p["b"] == b)]
    return on_slice(p, fixed_levels(ctx.runs, key)).sort_values(key)


def median(values) -> float:
    """The median of the values that are not NaN; NaN when there is none (e.g. no run of a
    cell ended ok), without numpy's All-NaN warning."""
    v = np.asarray(values, dtype=float)
    v = v[~np.isnan(v)]
    return float(np.median(v)) if v.size else math.nan


def trend(tab: pd.DataFrame, decreasing: bool = True) -> tuple[float, float]:
    """Page's trend test over the columns (blocks: runs with a value in every column; ranks of
    the cost within a run). Returns (L, p) for costs falling along the columns."""
    x = tab.dropna().to_numpy(float)
    if x.shape[0] < 2 or x.shape[1] < 3:
        return math.nan, math.nan
    r = stats.page_trend_test(-x if decreasing else x)
    return float(r.statistic), float(r.pvalue)


# ------------------------------------------------------------------------------- paired tests

@dataclass
class Paired:
    """One paired comparison x − y (costs) or x vs y (parking)."""

    n: int
    est: float  # HL estimate of x − y (costs), or x-only − y-only discordant count (parking)
    p: float
    min_p: float
    wins: int  # x better (cheaper / parks when y does not)
    losses: int
    ties: int
    p_adj: float = math.nan
    family: int = 1  # tests pooled with this one (Holm); 1: not pooled

    def decidable(self, m: int = 1) -> bool:
        return self.n > 0 and self.min_p < ALPHA / max(m, 1)

    def text(self, cost: bool = True) -> str:
        adj = (f", {MULTIPLICITY} p = {p_text(self.p_adj)} (of {self.family})"
               if np.isfinite(self.p_adj) and self.family > 1 else "")
        if cost:
            return (f"HL {num(self.est)}, wins {self.wins}:{self.losses} (ties {self.ties}, "
                    f"n = {self.n}), Wilcoxon p = {p_text(self.p)}{adj}")
        return (f"discordant {self.wins}:{self.losses} (n = {self.n}), McNemar p = "
                f"{p_text(self.p)}{adj}")


def paired_cost(x, y) -> Paired:
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    d = x[ok] - y[ok]
    n = int(d.size)
    return Paired(n, hodges_lehmann(d), wilcoxon_p(d), min_p(n), int(np.sum(d < 0)),
                  int(np.sum(d > 0)), int(np.sum(d == 0)))


def paired_park(x, y) -> Paired:
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    xa, ya = x[ok] > 0.5, y[ok] > 0.5
    xo, yo = int(np.sum(xa & ~ya)), int(np.sum(ya & ~xa))
    return Paired(int(ok.sum()), float(xo - yo), mcnemar_p(xo, yo), min_p(int(ok.sum())), xo,
                  yo, int(ok.sum()) - xo - yo)


def row_test(r, kind: str, col: str = "parked") -> Paired:
    """The paired test of one row of `paired_comparisons`: its cost test or a parking test."""
    if kind == "cost":
        return Paired(int(r.n_pairs), float(r.hl_diff), float(r.wilcoxon_p), float(r.min_p),
                      int(r.a_wins), int(r.b_wins), int(r.ties))
    sfx = "" if col == "parked" else "_end"
    ao, bo = int(getattr(r, f"a_only_parked{sfx}")), int(getattr(r, f"b_only_parked{sfx}"))
    n = int(r.n_runs_both)
    return Paired(n, float(ao - bo), float(getattr(r, f"parking{sfx}_p")), min_p(n), ao, bo,
                  n - ao - bo)


def adjust(tests: list[Paired], correct: bool = True) -> None:
    adj = holm([t.p for t in tests]) if correct else [t.p for t in tests]
    for t, a in zip(tests, adj, strict=True):
        t.p_adj = float(a)
        t.family = len(tests) if correct else 1


def better(t: Paired, m: int, smaller_is_better: bool = True) -> str:
    """'a' x significantly better, 'b' y, '=' neither, '?' undecidable (Holm-adjusted p)."""
    if not t.decidable(m) or not np.isfinite(t.p_adj):
        return "?"
    if t.p_adj >= ALPHA or t.est == 0:
        return "="
    return "a" if (t.est < 0) == smaller_is_better else "b"


def record(ctx: Context, a: str, r, what: str, p: float, family: str) -> None:
    """Keep a pooled cell's adjusted p for the report's paired table."""
    ctx.adjusted[(f"{a}-mpc", r.sampling_time, r.step_multiplier, r.horizon, what)] = (p, family)


# ------------------------------------------------------------------------------- results

def alt(rule: str, verdict: str, numbers: str) -> dict:
    """One row of a claim's rule-sensitivity table."""
    return {"rule": rule, "verdict": verdict, "numbers": numbers}


def finish(res: ClaimResult, alts: list[dict], main: str | None = None) -> ClaimResult:
    """The sensitivity table (the project's rule first, then `alts`) and its robustness line."""
    res.sensitivity = [alt("project's rule", main or res.verdict, res.summary), *alts]
    res.robustness = robustness_line(res.sensitivity)
    return res


def not_applicable(ctx: Context, number: int, text: str, reason: str, rule: str) -> ClaimResult:
    return ClaimResult(number, ctx.text(text), NA, reason, rule, [], {"": NA},
                       [alt("project's rule", NA, reason)], "not applicable under every rule")
