"""The HTML report in a real browser: `python -m analysis STUDY --html` writes one
self-contained page, `--combine DIR --html` an index; headless Chromium (Debian's `chromium`,
installed by .ci/run) loads each from file:// with the network off, and must log no console
error (a broken image logs one, see analysis.html.CHECK), draw every plotly chart (an SVG per
chart in the DOM it leaves) and paint a screenshot that is not blank. Without Chromium the test
fails: it is the only check of the pages."""

from __future__ import annotations

import re
import shutil
import subprocess

import numpy as np
import pytest

from analysis.__main__ import main

try:
    from test_analysis_synth import make_study, noisy
except ImportError:  # tests/ collected as a package
    from tests.test_analysis_synth import make_study, noisy


def chromium() -> str:
    path = shutil.which("chromium") or shutil.which("chromium-browser")
    assert path, "headless Chromium is needed: apt-get install -y chromium (.ci/run does this)"
    return path


def browse(page, tmp_path, *extra) -> subprocess.CompletedProcess:
    profile = tmp_path / f"profile-{len(list(tmp_path.iterdir()))}"
    cmd = [chromium(), "--headless", "--no-sandbox", "--disable-gpu",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           "--no-first-run", f"--user-data-dir={profile}", "--enable-logging=stderr", "--v=0",
           "--host-resolver-rules=MAP * ~NOTFOUND",  # offline: any fetch would fail
           "--virtual-time-budget=10000", "--window-size=1280,2400", *extra,
           page.resolve().as_uri()]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=180)


def console_errors(stderr: str) -> list[str]:
    """The page's console messages (Chromium logs every level as an INFO:CONSOLE line): the
    pages write none, so any is a fault (an error, an uncaught exception, a broken image)."""
    return [ln for ln in stderr.splitlines() if ":CONSOLE" in ln or "Uncaught" in ln]


def test_a_broken_page_is_caught(tmp_path):
    """The checks can fail: a broken image and a console error are seen."""
    from analysis.html import page

    p = tmp_path / "broken.html"
    p.write_text(page("broken", '<img alt="bad" src="data:image/png;base64,AAAA">'
                                "<script>console.error('boom')</script>"))
    errors = console_errors(browse(p, tmp_path, "--dump-dom").stderr)
    assert any("image failed: bad" in e for e in errors) and any("boom" in e for e in errors)


def check_page(page, tmp_path, charts: int, images: int) -> str:
    dom = browse(page, tmp_path, "--dump-dom")
    assert dom.returncode == 0, dom.stderr[-2000:]
    assert not console_errors(dom.stderr), console_errors(dom.stderr)
    # plotly draws each chart as an <svg class="main-svg"> (two per chart: plot and overlay)
    drawn = len(re.findall(r'<div[^>]*class="[^"]*plot-container', dom.stdout))
    assert drawn == charts, f"{drawn} of {charts} charts drawn"
    assert dom.stdout.count("<img") == images
    shot = tmp_path / f"{page.stem}.png"
    p = browse(page, tmp_path, f"--screenshot={shot}")
    assert p.returncode == 0 and shot.is_file(), p.stderr[-2000:]
    assert not console_errors(p.stderr), console_errors(p.stderr)
    from PIL import Image

    px = np.asarray(Image.open(shot).convert("L"), dtype=float)
    assert px.std() > 10, "blank screenshot"
    assert (px < 200).mean() > 0.01, "almost nothing painted"
    return dom.stdout


@pytest.fixture(scope="module")
def paper(tmp_path_factory):
    root = tmp_path_factory.mktemp("html") / "paper"
    make_study(root, "sampling", {"sampling_time": [0.001, 0.01, 0.02]}, 8,
               noisy(lambda a, dt, s, n: {"mpc": 100.0, "rql": 90.0, "sql": 80.0}[a]
                     * (1 + ((dt - 0.01) / 0.005) ** 2), 0.05), rows=30)
    make_study(root, "horizon", {"horizon": [1, 3, 5, 7, 9]}, 4,
               lambda a, dt, s, n, j: 100.0 / n + j, rows=3)
    assert main([str(root / "sampling"), "--html"]) == 0  # with the trajectory figures
    assert main(["--combine", str(root), "--html", "--no-trajectories"]) == 0  # horizon too
    return root


def test_study_page_renders(paper, tmp_path):
    page = paper / "sampling" / "REPORT.html"
    text = page.read_text()
    # self-contained: nothing fetched (besides, the browser runs with every host unresolvable)
    ours = re.sub(r"<script>.*?</script>", "", text, flags=re.S)
    assert not re.search(r'(src|href)="(https?:)?//', ours) and "<script src" not in ours
    # charts: cost, parking; images: each agent against MPC, 3 trajectories
    dom = check_page(page, tmp_path, charts=2, images=4)
    assert "δ = 0.001" in dom and "MPC" in dom and "badge" in dom
    assert "Each agent against MPC" in dom and 'alt="comparison"' in dom


def test_index_page_links_every_study(paper, tmp_path):
    page = paper / "index.html"
    dom = check_page(page, tmp_path, charts=0, images=0)
    links = re.findall(r'href="([^"#]+)"', page.read_text())
    assert {"sampling/REPORT.html", "horizon/REPORT.html"} <= set(links)
    for link in links:
        assert (paper / link).is_file(), link
    assert dom.count('class="badge"') == 7


def test_committed_index_renders(tmp_path):
    from pathlib import Path

    paper = Path(__file__).resolve().parent.parent / "results" / "paper"
    page = paper / "index.html"
    assert page.is_file(), "results/paper/index.html: make paper-figures writes it"
    # images: the figure of each ablation that compares the two profiles, from its own folder
    shown = [p.parent.name for p in sorted(paper.glob("*/ABLATION.md"))
             if "(figures/profiles.png)" in p.read_text()]
    check_page(page, tmp_path, charts=0, images=len(shown))
    text = page.read_text()
    for link in re.findall(r'href="([^"#]+)"', text):
        assert (paper / link).is_file(), link
    srcs = re.findall(r'<img[^>]*src="([^"]+)"', text)
    assert srcs == [f"{n}/figures/profiles.png" for n in shown]
    assert all((paper / s).is_file() for s in srcs)
