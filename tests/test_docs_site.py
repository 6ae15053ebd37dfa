"""The docs site's hook (``.ci/mkdocs_hooks.py``): links written in the README, the model cards and
docs/ resolve to the site's pages, links to other repository files become their path, and a link to a
missing file is a warning (which ``mkdocs build --strict`` fails on)."""

from __future__ import annotations

import importlib.util
import logging
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _hooks():
    spec = importlib.util.spec_from_file_location("mkdocs_hooks", ROOT / ".ci" / "mkdocs_hooks.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_links_from_the_readme_and_a_model_card(caplog):
    hooks = _hooks()
    readme = ROOT / "README.md"
    text = "[m](docs/methods.md#the-papers-set-up) [s](benchmarks/world_sweep.py) [c](src/lrmpc/models/penn.md)"
    assert hooks._rewrite(text, readme, "index.md") == (
        "[m](methods.md#the-papers-set-up) s (`benchmarks/world_sweep.py`) [c](models/penn.md)"
    )
    card = ROOT / "src" / "lrmpc" / "models" / "penn.md"
    assert hooks._rewrite("[r](../../../docs/results/README.md)", card, "models/penn.md") == "[r](../results/README.md)"
    with caplog.at_level(logging.WARNING, logger="mkdocs.hooks.lrmpc"):
        assert hooks._rewrite("[x](docs/nowhere.md)", readme, "index.md") == "[x](docs/nowhere.md)"
    assert "nowhere.md" in caplog.text and "does not exist" in caplog.text
