"""HTML pages of the reports: one self-contained static page per study (REPORT.html beside
REPORT.md, `python -m analysis STUDY --html`) and an index over a folder of studies
(index.html, `python -m analysis --combine DIR --html`, written by `make paper-figures` for
results/paper).

Why plotly, inline: a study page's charts are plotly figures (hover: a cell's numbers; a click
on an agent in the legend hides or shows it), built from the same plotted data as the PNG
figures (figures/<stem>.csv), so the page and the figures never disagree. plotly.js is embedded
once per page (include_plotlyjs=True semantics), so a page opens from file:// with no server
and no network; it costs ~4.8 MB per page, which git's delta compression stores about once.
The trajectory figures (matplotlib, from the raw runs) are embedded as base64 PNG. The index
page has no charts, only tables, verdict badges and links.
"""

from __future__ import annotations

import base64
import html
import json
import math
import re
from pathlib import Path

import pandas as pd

from analysis import paper as C
from analysis.design import NAMES, SYMBOLS, fmt_value
from analysis.load import agent_slots, agents_in

COLORS = {"holds": "#1a7f37", "mixed": "#b26b00", "does not hold": "#c62828",
          "undecidable": "#57606a", "not applicable": "#8c959f"}
# the charts' agent colours by slot (analysis.load.agent_slots), plotly's default sequence; from
# the 11th slot on, colours repeat and the marker symbol tells the agents apart
CHART_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
                "#7f7f7f", "#bcbd22", "#17becf")
CHART_SYMBOLS = ("circle", "square", "diamond", "cross", "x", "triangle-up", "triangle-down",
                 "star", "hexagon", "pentagon", "hourglass", "bowtie")


def agent_trace_style(agent: str, agents) -> dict:
    """Plotly trace properties of `agent` among the study's `agents`: its colour and, when
    colours repeat (slot 10 on), a marker symbol of its own."""
    i = agent_slots(agents)[agent]
    style = {"color": CHART_COLORS[i % len(CHART_COLORS)]}
    if i >= len(CHART_COLORS):
        style["symbol"] = CHART_SYMBOLS[(i // len(CHART_COLORS)) % len(CHART_SYMBOLS)]
    return style

STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1200px; color: #1f2328;
       padding: 0 1em; }
h1 { font-size: 1.6em; } h2 { margin-top: 1.6em; border-bottom: 1px solid #d0d7de; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.9em; }
th, td { border: 1px solid #d0d7de; padding: 0.25em 0.6em; text-align: right; }
th:first-child, td:first-child, td.l { text-align: left; }
thead th { background: #f6f8fa; }
.badge { display: inline-block; color: #fff; border-radius: 0.8em; padding: 0.1em 0.7em;
         font-size: 0.85em; white-space: nowrap; }
.note { color: #57606a; font-size: 0.9em; }
img { max-width: 100%; border: 1px solid #d0d7de; }
.chart { width: 100%; height: 440px; }
"""

# a broken image is a console error (the browser test reads the console)
CHECK = """
window.addEventListener("load", function () {
  document.querySelectorAll("img").forEach(function (im) {
    if (!im.complete || im.naturalWidth === 0) { console.error("image failed: " + im.alt); }
  });
});
"""


def esc(x) -> str:
    return html.escape(str(x))


def badge(verdict: str) -> str:
    return (f'<span class="badge" style="background:{COLORS.get(verdict, "#57606a")}">'
            f"{esc(verdict)}</span>")


def table(header: list[str], rows: list[list], left: int = 1, raw: bool = False) -> str:
    """An HTML table; the first `left` columns left-aligned; `raw`: cells are HTML already."""
    cell = (lambda x: str(x)) if raw else esc
    head = "".join(f"<th>{esc(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f'<td{" class=l" if i < left else ""}>{cell(c)}</td>'
                                    for i, c in enumerate(r)) + "</tr>" for r in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def page(title: str, body: str, plotly: bool = False) -> str:
    js = ""
    if plotly:
        from plotly.offline import get_plotlyjs

        js = f"<script>{get_plotlyjs()}</script>"
    return (f'<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">'
            f"<title>{esc(title)}</title><style>{STYLE}</style>{js}<script>{CHECK}</script>"
            f"</head><body>{body}</body></html>\n")


def _png(path: Path, alt: str) -> str:
    data = base64.b64encode(path.read_bytes()).decode()
    return f'<p><img alt="{esc(alt)}" src="data:image/png;base64,{data}"></p>'


def _chart(fig, div_id: str) -> str:
    return fig.to_html(full_html=False, include_plotlyjs=False, div_id=div_id,
                       default_height="440px", config={"displaylogo": False})


def cost_chart(df: pd.DataFrame, key: str, title: str, div_id: str) -> str:
    """The cost figure's data (figures/cost_vs_<key>.csv): center and CI per agent, a click on
    the legend toggles an agent, hover gives n and the interval."""
    import plotly.graph_objects as go

    fig = go.Figure()
    agents = agents_in(df)
    for a, g in df.groupby("agent", sort=False):
        g = g.sort_values(key)
        up = (g["ci_high"] - g["center"]).fillna(0).clip(lower=0)
        down = (g["center"] - g["ci_low"]).fillna(0).clip(lower=0)
        style = agent_trace_style(a, agents)
        fig.add_trace(go.Scatter(
            x=g[key], y=g["center"], name=a.upper(), mode="lines+markers",
            line={"color": style["color"]},
            **({"marker": {"symbol": style["symbol"]}} if "symbol" in style else {}),
            error_y={"type": "data", "array": up, "arrayminus": down, "visible": True},
            customdata=list(zip(g["n"], g["ci_low"], g["ci_high"], strict=True)),
            hovertemplate=(f"{a.upper()} {SYMBOLS[key]} = %{{x}}<br>cost %{{y:.4g}}<br>"
                           "95 % CI [%{customdata[1]:.4g}, %{customdata[2]:.4g}]<br>"
                           "n = %{customdata[0]}<extra></extra>")))
    pos = df["center"][df["center"] > 0]
    log = len(pos) and pos.max() / pos.min() > 100
    fig.update_layout(title=title, xaxis_title=f"{NAMES[key]} {SYMBOLS[key]}",
                      yaxis_title="cost" + (" (log)" if log else ""),
                      yaxis_type="log" if log else "linear", template="plotly_white",
                      legend_title_text="agent (click to toggle)")
    return _chart(fig, div_id)


def parking_chart(df: pd.DataFrame, key: str, title: str, div_id: str) -> str:
    import plotly.graph_objects as go

    fig = go.Figure()
    agents = agents_in(df)
    for a, g in df.groupby("agent", sort=False):
        g = g.sort_values(key)
        fig.add_trace(go.Bar(x=[fmt_value(key, x) for x in g[key]], y=g["parked"],
                             name=a.upper(), marker_color=agent_trace_style(a, agents)["color"],
                             customdata=g["runs"],
                             hovertemplate=(f"{a.upper()} {SYMBOLS[key]} = %{{x}}: parked "
                                            "%{y} of %{customdata} runs<extra></extra>")))
    fig.update_layout(title=title, barmode="group", template="plotly_white",
                      xaxis_title=f"{NAMES[key]} {SYMBOLS[key]}", yaxis_title="runs parked",
                      xaxis_type="category", legend_title_text="agent (click to toggle)")
    return _chart(fig, div_id)


def claims_html(claims: list, link: str) -> str:
    judged = [c for c in claims if c.verdict != C.NA]
    na = [str(c.number) for c in claims if c.verdict == C.NA]
    out = ""
    if judged:
        from analysis.report import _short

        out += table(["#", "claim (paper)", "verdict", "in short"],
                     [[c.number, esc(c.claim), badge(c.verdict), esc(_short(c.summary))]
                      for c in judged], left=4, raw=True)
    if na:
        out += f'<p class="note">Not applicable to this study: claims {", ".join(na)}.</p>'
    return out + (f'<p class="note">Deciding numbers and rule sensitivity: '
                  f'<a href="{link}">CLAIMS.md</a>.</p>')


def study_page(o) -> str:
    """REPORT.html of one analysed study (an analysis.report.Outcome)."""
    from analysis.agentsettings import pooled_lines
    from analysis.report import _variant_title, answer_caption, answer_rows, named_system

    study, runs = o.study, o.study.runs
    system = named_system(runs)
    name = f"Study {study.name}" + (f" on the {system} system" if system else "")
    st = runs["status"].value_counts()
    body = [f"<h1>{esc(name)}</h1>",
            f'<p class="note">{len(runs)} runs ({int(st.get("ok", 0))} ok, '
            f'{int(st.get("diverged", 0))} diverged, {int(st.get("failed", 0))} failed); '
            f'agents {esc(", ".join(a.upper() for a in agents_in(runs)))}. '
            f'The same study as <a href="REPORT.md">REPORT.md</a>; the claims\' numbers: '
            f'<a href="CLAIMS.md">CLAIMS.md</a>.</p>']
    body += [f'<p class="note">{esc(line)}</p>' for line in pooled_lines(study)]
    charts = 0
    for v in o.variants:
        title = _variant_title(v)
        if title:
            body.append(f"<h2>{esc(title)}</h2>")
        body.append("<h2>Summary</h2>")
        for key, levels, header, rows in answer_rows(v):
            body += [f'<p class="note">{esc(answer_caption(key, levels))}</p>',
                     table(header, rows)]
        if v.figures:
            body.append("<h2>Figures</h2>")
        for key, paths in v.figures.items():
            data = {p.stem: p for p in paths if p.suffix == ".csv"}
            for stem, maker, what in ((f"cost_vs_{key}{v.suffix}", cost_chart, "cost"),
                                      (f"parking_vs_{key}{v.suffix}", parking_chart,
                                       "parking")):
                if stem in data:
                    df = pd.read_csv(data[stem])
                    ttl = (f"{what} vs {NAMES[key]} {SYMBOLS[key]}"
                           + (" (mean, 95 % t-CI)" if what == "cost" else ""))
                    body.append(f'<div class="chart">{maker(df, key, ttl, f"chart{charts}")}'
                                "</div>")
                    charts += 1
        body.append("<h2>The paper's claims</h2>")
        body.append(claims_html(v.claims, "CLAIMS.md"))
    if not o.paired.empty:
        body.append("<h2>Paired comparisons</h2>")
        p = o.paired
        rows = [[f"{r.a.upper()} − {r.b.upper()}", fmt_value("sampling_time", r.sampling_time),
                 fmt_value("step_multiplier", r.step_multiplier), fmt_value("horizon", r.horizon),
                 r.n_pairs, _g(r.hl_diff), _g(r.wilcoxon_p, 2), r.a_wins, r.b_wins,
                 r.a_parked, r.b_parked, _g(r.parking_p, 2)] for r in p.itertuples()]
        body.append(table(["A − B", "δ [s]", "s", "N", "pairs", "HL", "Wilcoxon p", "A wins",
                           "B wins", "parked A", "parked B", "McNemar p"], rows))
    body += comparison_html(o)
    pngs = [p for p in o.trajectory_figures if p.suffix == ".png" and p.is_file()]
    if pngs:
        body.append("<h2>Trajectories</h2>")
        body += [_png(p, p.stem) for p in pngs]
    return page(name, "\n".join(body), plotly=charts > 0)


def comparison_html(o) -> list[str]:
    """The section 'Each agent against <baseline>' (analysis.comparison): the tally per agent
    and the table of every cell, per variant, and the figure (PNG) of each."""
    from analysis.comparison import EXPLAINED, HEADER, table_rows, tally
    from analysis.report import _variant_title

    if o.baseline is None or o.comparison.empty:
        return []
    out = [f"<h2>Each agent against {esc(o.baseline.upper())}</h2>",
           f'<p class="note">{esc(EXPLAINED.replace("*", ""))}</p>']
    for v in o.variants:
        if v.comparison.empty:
            continue
        if v.label:
            out.append(f"<h3>{esc(_variant_title(v))}</h3>")
        out.append("<ul>" + "".join(f"<li>{esc(x)}</li>" for x in tally(v.comparison))
                   + "</ul>")
        out.append(table(HEADER, table_rows(v.comparison), left=2))
        out += [_png(p, p.stem) for p in v.comparison_figures
                if p.suffix == ".png" and p.is_file()]
    return out


def _g(x, digits: int = 4) -> str:
    try:
        x = float(x)
    except (TypeError, ValueError):
        return "–"
    return "–" if not math.isfinite(x) else f"{x:.{digits}g}"


def _claims_of(folder: Path) -> dict[int, str] | None:
    from analysis.report import PAPER_STUDIES, _overall_verdicts

    docs = [json.loads((folder / s / "claims.json").read_text()) for s in PAPER_STUDIES
            if (folder / s / "claims.json").is_file()]
    if not docs:
        return None
    return _overall_verdicts([(d["study"], v) for d in docs for v in d["variants"]])


def _link(folder: Path, target: Path, text: str) -> str:
    """A link to the HTML page of a study when there is one, else to its REPORT.md."""
    html_page = target / "REPORT.html"
    dest = html_page if html_page.is_file() else target / "REPORT.md"
    return f'<a href="{esc(dest.relative_to(folder).as_posix())}">{esc(text)}</a>'


def index_page(folder: Path, docs: list, overall: dict[int, str]) -> str:
    """index.html of a folder of studies (results/paper): the verdicts per system as badges,
    every study, the ablation and the other systems, linked (relative links: file:// works)."""
    import markdown

    from analysis.report import _docs_system

    folder = Path(folder)
    systems = {_docs_system(docs): overall}
    for d in sorted(p for p in folder.iterdir() if p.is_dir()):
        got = _claims_of(d)
        if got:
            systems[d.name] = got
    body = [f"<h1>predrl results: {esc(folder.name)}</h1>",
            '<p class="note">The paper\'s claims judged on the committed runs (the combined '
            'report: <a href="REPORT.md">REPORT.md</a>, its numbers: '
            '<a href="CLAIMS.md">CLAIMS.md</a>). Each verdict comes from a paired decision rule '
            "(analysis/claims.py).</p>", "<h2>Claims</h2>"]
    rows = [[i, esc(text), *[badge(v[i]) for v in systems.values()]]
            for i, text in C.CLAIM_TEXTS.items()]
    body.append(table(["#", "claim (paper)", *systems], rows, left=2, raw=True))
    body.append("<h2>Studies</h2>")
    rows = []
    for s, d in docs:
        st = d.get("status_counts", {})
        rows.append([_link(folder, s, s.name), esc(", ".join(SYMBOLS.get(k, k)
                                                             for k in d.get("swept", [])) or "–"),
                     d.get("runs", 0), st.get("ok", 0), st.get("diverged", 0),
                     st.get("failed", 0)])
    extra = [p for p in sorted(folder.iterdir()) if p.is_dir() and (p / "REPORT.md").is_file()
             and p not in [s for s, _ in docs] and not (p / "ABLATION.md").is_file()
             and p.name not in systems]
    for p in extra:
        d = json.loads((p / "claims.json").read_text()) if (p / "claims.json").is_file() else {}
        st = d.get("status_counts", {})
        rows.append([_link(folder, p, p.name), esc(", ".join(SYMBOLS.get(k, k)
                                                            for k in d.get("swept", [])) or "–"),
                     d.get("runs", 0), st.get("ok", 0), st.get("diverged", 0),
                     st.get("failed", 0)])
    body.append(table(["study", "swept", "runs", "ok", "diverged", "failed"], rows, raw=True))
    others = list(systems)[1:]
    if others:
        body.append("<h2>Other systems</h2>")
        rows = []
        for n in others:
            links = [_link(folder, folder / n / s, s) for s in ("sampling", "step", "horizon")
                     if (folder / n / s).is_dir()]
            comb = folder / n / "REPORT.md"
            rows.append([esc(n), " · ".join(links)
                         + (f' · <a href="{n}/REPORT.md">combined</a>' if comb.is_file() else "")])
        body.append(table(["system", "studies"], rows, left=2, raw=True))
    ablations = [p for p in sorted(folder.iterdir()) if (p / "ABLATION.md").is_file()]
    if ablations:
        body.append("<h2>Ablation</h2>")
        for p in ablations:
            text = (p / "ABLATION.md").read_text()
            study = (f' (the study: {_link(folder, p, "report")})'
                     if (p / "REPORT.md").is_file() else "")
            body.append(f'<h3><a href="{p.name}/ABLATION.md">{esc(p.name)}</a>{study}</h3>')
            rendered = markdown.markdown(text, extensions=["tables"])
            # its relative links and images are relative to its own folder
            body.append(re.sub(r'(src|href)="(?![a-z]+:|#|/)', rf'\1="{p.name}/', rendered))
    return page(f"predrl results: {folder.name}", "\n".join(body))
