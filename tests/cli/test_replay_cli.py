"""A recorded scene end to end through the CLI: benchmark (with the privileged oracle), report, figure."""

import hashlib
import json

import pytest

from lrmpc.cli.main import main

pytest.importorskip("casadi")


def scene_file(tmp_path):
    """Two walkers crossing a 16 x 10 m scene along x at 1 m/s, written as ``frame ped x y`` rows."""
    rows = []
    for k in range(100):
        rows.append((k * 10, 1, 0.4 * k % 16, 3.0))
        rows.append((k * 10, 2, 16 - 0.4 * k % 16, 7.0))
    rows += [(0, 3, 0.0, 0.0), (10, 3, 0.0, 0.0), (980, 4, 16.0, 10.0), (990, 4, 16.0, 10.0)]
    (tmp_path / "rec.txt").write_text("".join(f"{f}\t{p}\t{x:.3f}\t{y:.3f}\n" for f, p, x, y in sorted(rows)))
    (tmp_path / "scene.yaml").write_text("name: scene\ncrowd: {model: replay, file: rec.txt}\n")
    return tmp_path / "scene.yaml"


def test_benchmark_report_and_figure_of_a_recorded_scene(tmp_path, capsys):
    spec = str(scene_file(tmp_path))
    out = tmp_path / "run"
    args = ["benchmark", "--methods", "orca,oracle", "--scenarios", spec, "--episodes", "2", "--workers", "1"]
    assert main([*args, "--out", str(out)]) == 0
    records = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    assert len(records) == 4 and all(r["outcome"] in ("success", "collision", "timeout") for r in records)
    assert all(r.get("privileged") is True for r in records if r["method"] == "oracle")
    assert not any("privileged" in r for r in records if r["method"] == "orca")
    report = (out / "report.md").read_text()
    assert "oracle (privileged)" in report and "Headroom (oracle SR - method SR" in report
    config = json.loads((out / "config.json").read_text())
    sha = hashlib.sha256((tmp_path / "rec.txt").read_bytes()).hexdigest()
    assert config["scenarios"]["scene"]["crowd"]["file"] == f"rec.txt@sha256:{sha}"  # no machine path
    figs = tmp_path / "figs"
    assert main(["figure", "paths", "--methods", "orca", "--scenario", spec, "--out", str(figs)]) == 0
    assert (figs / "paths_scene_seed0_ep0.png").stat().st_size > 1000
