"""``lrmpc docs render [--check] [--root DIR] [FILE ...]``: the documentation's generated blocks
(``<!-- results: ... -->``) rendered from the committed records (:mod:`lrmpc.eval.docs_render`)."""

from __future__ import annotations

import sys
from pathlib import Path


def add_parser(sub) -> None:
    p = sub.add_parser("docs", help="render the docs' results blocks from committed records (or check them)")
    docs_sub = p.add_subparsers(dest="docs_command", required=True, metavar="ACTION")
    r = docs_sub.add_parser(
        "render",
        help="render every results block in place (--check: change nothing, exit 1 on a difference)",
        description="Replace the body of every '<!-- results: NAME ARGS -->' ... '<!-- /results -->' block of "
        "the README, docs/ and the model cards by its rendering from the committed records.",
    )
    r.add_argument("files", nargs="*", type=Path, help="Markdown files (default: README.md, docs/**/*.md, model cards)")
    r.add_argument("--root", type=Path, default=Path("."), help="repository root the run paths are relative to")
    r.add_argument("--check", action="store_true", help="render in memory; exit 1 naming each block that differs")
    r.set_defaults(run=run)


def run(args) -> int:
    from lrmpc.cli.common import CliError
    from lrmpc.eval.docs_render import check_files, doc_files, render_files

    root = args.root
    if not root.is_dir():
        raise CliError(f"--root {root} is not a directory")
    files = args.files or doc_files(root)
    missing = [str(f) for f in files if not f.is_file()]
    if missing:
        raise CliError(f"no such file: {', '.join(missing)}")
    if args.check:
        problems = check_files(root, files)
        for line in problems:
            print(line, file=sys.stderr)
        if problems:
            return 1
        print(f"{len(files)} file(s): every results block agrees with its records")
        return 0
    for path in render_files(root, files):
        print(path)
    return 0
