"""MkDocs hook of the documentation site (``mkdocs.yml``): pages whose text lives outside ``docs/``
(the README as the home page, the model cards next to their models in ``src/lrmpc/models/``) and
links to files of the repository that are not pages.

Every relative link is resolved against the file it was written in. A link to a page (or to a file
shown as a page here) becomes a link between the site's pages; a link to another file of the
repository (a script, a scenario file, a source module) becomes its path in code, since the site does
not hold it; a link to a file that does not exist is a warning, which ``mkdocs build --strict`` fails on.
"""

from __future__ import annotations

import logging
import os
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
#: site page -> the repository file that holds its text
SOURCES = {
    "index.md": "README.md",
    "models/penn.md": "src/lrmpc/models/penn.md",
    "models/penn_outcome.md": "src/lrmpc/models/penn_outcome.md",
    "models/attn_rnn.md": "src/lrmpc/models/attn_rnn.md",
    "benchmarks.md": "benchmarks/README.md",
}
_PAGE_OF = {(ROOT / src).resolve(): page for page, src in SOURCES.items()}
LINK = re.compile(r"(?<!!)\[(?P<text>[^\]\n]+)\]\((?P<target>[^)\s]+)\)")
IMAGE = re.compile(r"!\[(?P<text>[^\]\n]*)\]\((?P<target>[^)\s]+)\)")
log = logging.getLogger("mkdocs.hooks.lrmpc")


def _rewrite(markdown: str, written_in: Path, page_uri: str) -> str:
    page_dir = (DOCS / page_uri).parent

    def link(m: re.Match) -> str:
        target = m.group("target")
        if re.match(r"^[a-z]+:", target) or target.startswith("#"):
            return m.group(0)
        path, _, anchor = target.partition("#")
        resolved = (written_in.parent / path).resolve()
        if not resolved.exists():
            log.warning(f"{written_in.relative_to(ROOT)}: link to {target!r}, which does not exist")
            return m.group(0)
        page = _PAGE_OF.get(resolved)
        if page is None and resolved.is_relative_to(DOCS) and resolved.suffix == ".md":
            page = resolved.relative_to(DOCS).as_posix()
        if page is None and resolved.is_relative_to(DOCS) and resolved.is_dir() and (resolved / "index.md").exists():
            page = (resolved / "index.md").relative_to(DOCS).as_posix()
        if page is None and resolved.is_relative_to(DOCS) and resolved.is_file():
            page = resolved.relative_to(DOCS).as_posix()  # an image or a results file the site copies
        if page is None:
            return f"{m.group('text')} (`{resolved.relative_to(ROOT).as_posix()}`)"
        rel = os.path.relpath(DOCS / page, page_dir).replace(os.sep, "/")
        return f"[{m.group('text')}]({rel}{'#' + anchor if anchor else ''})"

    return LINK.sub(link, markdown)


def on_page_markdown(markdown, page, config, files):
    uri = page.file.src_uri
    source = SOURCES.get(uri)
    written_in = ROOT / source if source else DOCS / uri
    if source:
        markdown = written_in.read_text(encoding="utf-8")
    if uri.startswith("results/"):
        markdown = _uncommitted_figures(markdown, written_in)
    return _rewrite(markdown, written_in, uri)


def _uncommitted_figures(markdown: str, written_in: Path) -> str:
    """A report under ``docs/results/`` written by ``lrmpc report`` names its zone figures; runs whose
    figures were not committed (``lrmpc report DIR`` redraws them from the records) show a note instead."""

    def image(m: re.Match) -> str:
        if (written_in.parent / m.group("target")).exists():
            return m.group(0)
        return f"*({m.group('text')}: figure not committed; `lrmpc report` redraws it from the records)*"

    return IMAGE.sub(image, markdown)
