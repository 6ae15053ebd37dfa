"""The one reader of ``episodes.jsonl``: its duplicate and truncation rules, shared by every command."""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import pytest

from lrmpc.eval.records import RecordFileError, read_records, record_line
from lrmpc.eval.report import ReportWarning, read_episodes


def rec(method, episode, outcome="success", **extra):
    return {"method": method, "scenario": "s", "episode": episode, "outcome": outcome, **extra}


def test_one_record_per_key_the_first_that_is_not_an_error(tmp_path):
    lines = [
        rec("orca", 0, "error"),
        rec("orca", 1, time_s=1.0),
        rec("orca", 0, time_s=2.0),  # replaces the error record, in its place
        rec("orca", 1, time_s=9.0),  # a second real record: the first is kept
        rec("sf", 0, "error"),
        rec("sf", 0, "error", error="again"),  # all errors: the first
    ]
    path = tmp_path / "episodes.jsonl"
    path.write_text("".join(record_line(r) for r in lines))
    notes: list[str] = []
    records, truncated = read_records(path, notes)
    assert not truncated
    assert [(r["method"], r["episode"], r["outcome"], r.get("time_s")) for r in records] == [
        ("orca", 0, "success", 2.0),
        ("orca", 1, "success", 1.0),
        ("sf", 0, "error", None),
    ]
    assert records[2].get("error") is None
    assert notes == [f"{path}: 3 duplicate record(s) of the same (method, scenario, episode) ignored"]
    with pytest.warns(ReportWarning, match="3 duplicate"):
        assert read_episodes(path) == records  # lrmpc report reads the same records

    gz = tmp_path / "episodes.jsonl.gz"
    gz.write_bytes(gzip.compress(path.read_bytes()))
    assert read_records(gz)[0] == records


def test_only_the_last_line_may_be_damaged(tmp_path):
    path = tmp_path / "episodes.jsonl"
    good = record_line(rec("orca", 0))
    path.write_text(good + good[:-1])  # a complete record without its newline: kept, flagged
    assert read_records(path) == ([rec("orca", 0)], True)
    path.write_text(good + json.dumps(rec("sf", 0))[:10])
    notes: list[str] = []
    assert read_records(path, notes) == ([rec("orca", 0)], True) and "truncated last line 2" in notes[0]
    path.write_text(good + '{"method": "orca"}\n' + good)
    with pytest.raises(RecordFileError, match=r":2: not an episode record \(needs method, scenario, episode\)"):
        read_records(path)
    assert read_records(tmp_path / "missing.jsonl") == ([], False)


def test_portable_paths_name_no_machine_path(tmp_path):
    import hashlib

    import lrmpc
    from lrmpc.eval.records import portable_paths

    shipped = Path(lrmpc.__file__).parent / "models" / "penn.pt"
    repo = tmp_path / "repo"
    (repo / ".git").mkdir(parents=True)
    (repo / "data").mkdir()
    inside = repo / "data" / "scene.txt"
    inside.write_text("1 2 3 4\n")
    outside = tmp_path / "penn.pt"
    outside.write_bytes(b"weights")
    digest = hashlib.sha256(b"weights").hexdigest()
    config = {"a": {"checkpoint": str(outside), "name": "outcome", "n": 3}, "files": [str(inside), None]}
    assert portable_paths(config) == {
        "a": {"checkpoint": f"penn.pt@sha256:{digest}", "name": "outcome", "n": 3},
        "files": [f"data/scene.txt@sha256:{hashlib.sha256(inside.read_bytes()).hexdigest()}", None],
    }
    assert portable_paths(str(shipped)).startswith("lrmpc/models/penn.pt@sha256:")
    assert portable_paths(str(tmp_path / "gone.pt")) == "gone.pt"  # not a file: the name alone
