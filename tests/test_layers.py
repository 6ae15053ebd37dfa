"""The layers of DESIGN.md: imports point down only; one atomic writer; one reader of episodes.jsonl."""

from __future__ import annotations

import ast
from pathlib import Path

import lrmpc

SRC = Path(lrmpc.__file__).parent
#: Each layer and the layers it must not import (the ones above it).
FORBIDDEN = {
    "sim": {"risk", "learning", "planning", "pipelines", "eval", "cli"},
    "risk": {"learning", "planning", "pipelines", "eval", "cli"},
    "learning": {"planning", "pipelines", "eval", "cli"},
    "planning": {"pipelines", "eval", "cli"},
    "eval": {"pipelines", "cli"},
    "pipelines": {"cli"},
    "io": {"sim", "risk", "learning", "planning", "pipelines", "eval", "cli"},
    "checks": {"io", "sim", "risk", "learning", "planning", "pipelines", "eval", "cli"},
}


def _modules():
    for path in sorted(SRC.rglob("*.py")):
        rel = path.relative_to(SRC)
        yield rel.parts[0].removesuffix(".py"), rel, ast.parse(path.read_text(encoding="utf-8"))


def _imported(tree) -> set[str]:
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
            names |= {f"{node.module}.{a.name}" for a in node.names}
    return {n.split(".")[1] for n in names if n.startswith("lrmpc.")}


def test_imports_point_down_only():
    wrong = [
        f"{rel} imports lrmpc.{layer}"
        for top, rel, tree in _modules()
        for layer in sorted(_imported(tree) & FORBIDDEN.get(top, set()))
    ]
    assert not wrong


def _calls(tree, attr: str) -> int:
    return sum(
        isinstance(n, ast.Call) and isinstance(n.func, ast.Attribute) and n.func.attr == attr for n in ast.walk(tree)
    )


def test_two_functions_rename_into_place_and_nothing_uses_mkstemp():
    """Files through ``atomic_path``, directories (a memory-mapped dataset) through ``atomic_directory``."""
    io_tree = ast.parse((SRC / "io.py").read_text())
    renaming = {n.name for n in io_tree.body if isinstance(n, ast.FunctionDef) and _calls(n, "replace")}
    assert renaming == {"atomic_path", "atomic_directory"}
    atomic = next(n for n in io_tree.body if isinstance(n, ast.FunctionDef) and n.name == "atomic_path")
    assert _calls(atomic, "replace") == 1  # os.replace(tmp, path)
    for path in SRC.rglob("*.py"):
        text = path.read_text(encoding="utf-8")
        assert "os.replace(" not in text or path.name == "io.py", path
        assert "os.rename(" not in text and "mkstemp(" not in text, path


def test_one_module_parses_episode_records():
    readers = [
        str(rel)
        for _, rel, tree in _modules()
        if any(isinstance(n, ast.FunctionDef) and n.name in ("read_records", "read_episodes") for n in tree.body)
    ]
    assert sorted(readers) == ["eval/records.py", "eval/report.py"]  # report's wraps records' to warn
    assert "read_records(" in (SRC / "eval" / "report.py").read_text()
