"""mkdocs hook: the committed results of results/paper/ become part of the site, so the docs
link to the reports, tables and figures they quote.

Pages under docs/ link to them as `../results/paper/...` (right when read on disk or on a
forge, from docs/); in the site those files sit at `results/paper/...` beside the pages, so the
links of the top-level pages are rewritten to that. Raw run folders (runs/) and hidden files are
left out.
"""

from __future__ import annotations

import re
from pathlib import Path

from mkdocs.structure.files import File

ROOT = Path(__file__).resolve().parents[2]
RESULTS = "results/paper"
_LINK = re.compile(r"\]\(\.\./(results/paper/[^)]*)\)")


def on_files(files, config):
    base = ROOT / RESULTS
    for p in sorted(base.rglob("*")):
        rel = p.relative_to(ROOT)
        if not p.is_file() or "runs" in rel.parts or any(s.startswith(".") for s in rel.parts):
            continue
        files.append(File(rel.as_posix(), src_dir=str(ROOT), dest_dir=config["site_dir"],
                          use_directory_urls=config["use_directory_urls"]))
    return files


def on_page_markdown(markdown, page, config, files):
    if "/" not in page.file.src_uri:  # a page at the top of docs/
        markdown = _LINK.sub(r"](\1)", markdown)
    return markdown
