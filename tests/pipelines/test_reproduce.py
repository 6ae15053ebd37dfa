"""``lrmpc reproduce``: a miniature run end to end (interrupted after training, then resumed), every
table and figure file present, stages skipped or redone by their manifests' config hashes."""

from __future__ import annotations

import hashlib
import json

import pytest

from lrmpc.cli.main import main
from lrmpc.eval.paper_values import PAPER_TABLE_NUMBER
from lrmpc.pipelines import engine
from lrmpc.pipelines import reproduce as rp
from lrmpc.pipelines import reproduce_report as rr
from lrmpc.sim.scenario import SCENARIO_NAMES

MINI = [
    "--episodes",
    "2",
    "--workers",
    "2",
    "--collect-episodes",
    "1",
    "--collect-max-steps",
    "4",
    "--candidates-per-step",
    "2",
    "--max-epochs",
    "2",
    "--scenario-time-limit",
    "4",
    "--gif-max-frames",
    "5",
]


def _manifest(out, stage):
    return json.loads((out / stage / engine.MANIFEST).read_text())


def _refuse(name):
    def boom(*args, **kwargs):
        raise AssertionError(f"{name} must not run again")

    return boom


def _interrupt(*args, **kwargs):
    raise KeyboardInterrupt


@pytest.mark.slow
def test_miniature_reproduce_end_to_end_and_resume(tmp_path, monkeypatch, capsys):
    import lrmpc.eval.runner as runner_mod
    import lrmpc.learning.train as train_mod
    import lrmpc.pipelines.collect as collect_mod

    out = tmp_path / "paper"
    # 1. interrupted in the benchmark stage: collection and training are done and recorded
    with monkeypatch.context() as m:
        m.setattr(runner_mod, "run_benchmark", _interrupt)
        assert main(["reproduce", "--out", str(out), *MINI]) == 130
    assert "--resume" in capsys.readouterr().err
    assert _manifest(out, "collect")["status"] == "done" and _manifest(out, "train")["status"] == "done"
    assert _manifest(out, "benchmark")["status"] == "running"
    collect_mtime = (out / "collect" / rp.DATASET).stat().st_mtime_ns

    # 2. without --resume an existing reproduction is refused (one line, exit 2)
    assert main(["reproduce", "--out", str(out), *MINI]) == 2
    assert "--resume" in capsys.readouterr().err

    # 3. --resume: collection and training are not redone; the benchmark and the report run
    with monkeypatch.context() as m:
        m.setattr(collect_mod, "collect", _refuse("collect"))
        m.setattr(train_mod, "train_penn", _refuse("train_penn"))
        assert main(["reproduce", "--out", str(out), "--resume", *MINI]) == 0
    assert (out / "collect" / rp.DATASET).stat().st_mtime_ns == collect_mtime
    state = json.loads((out / rp.STATE_FILE).read_text())
    last = state["invocations"][-1]["stages"]
    assert last["collect"]["status"] == "skipped" and last["train"]["status"] == "skipped"
    assert last["benchmark"]["status"] == "continued" and last["report"]["status"] == "ran"

    # every table and figure file
    bench = out / "benchmark"
    assert (bench / "summary.csv").is_file() and (bench / "config.json").is_file()
    for s in SCENARIO_NAMES:
        assert (bench / f"zones_{s}.png").stat().st_size > 1000
    figures = json.loads((out / "report" / "figures.json").read_text())
    assert set(figures["outcomes"]) == {"orca", "sf", "attn-rnn", "hr-mpc", "lr-mpc-paper", "lr-mpc"}
    assert (out / "report" / figures["fig9"]).read_bytes()[:4] == b"\x89PNG"
    assert (out / "report" / figures["gif"]).read_bytes()[:3] == b"GIF"
    assert (out / "train" / "penn.curve.png").is_file() and (out / "train" / "penn.pt").is_file()
    report = (out / "report.md").read_text()
    # both LR-MPC rows: the paper's PENN (trained here) and the outcome-learned one beside it
    assert "| lr-mpc-paper |" in report and "| lr-mpc |" in report
    for number in PAPER_TABLE_NUMBER.values():
        assert f"(paper Table {number})" in report
    for section in ("Decision latency", "Fallbacks", "PENN learning curve", "Fig. 9", "Stages: wall time"):
        assert section in report
    files = rr.report_files(out)
    for link in ("benchmark/zones_obstacle-unaware.png", "train/penn.curve.png", f"report/{figures['gif']}"):
        assert out / link in files
    config = json.loads((bench / "config.json").read_text())
    penn_sha = hashlib.sha256((out / "train" / "penn.pt").read_bytes()).hexdigest()
    assert config["methods"]["lr-mpc-paper"]["checkpoint"] == f"penn.pt@sha256:{penn_sha}"  # no machine path
    records = [json.loads(line) for line in (bench / "episodes.jsonl").read_text().splitlines()]
    assert len(records) == 6 * 4 * 2 and {r["seed"] for r in records} == {0}

    # 4. everything valid: all skipped
    with monkeypatch.context() as m:
        m.setattr(collect_mod, "collect", _refuse("collect"))
        m.setattr(runner_mod, "run_benchmark", _refuse("run_benchmark"))
        assert main(["reproduce", "--out", str(out), "--resume", *MINI]) == 0
    stages = json.loads((out / rp.STATE_FILE).read_text())["invocations"][-1]["stages"]
    assert {v["status"] for v in stages.values()} == {"skipped"}

    # 5. a changed training option redoes training and everything after it, not the collection
    bench_hash = _manifest(out, "benchmark")["config_hash"]
    changed = [a if a != "2" or MINI[i - 1] != "--max-epochs" else "3" for i, a in enumerate(MINI)]
    with monkeypatch.context() as m:
        m.setattr(collect_mod, "collect", _refuse("collect"))
        m.setattr(runner_mod, "run_benchmark", _interrupt)
        assert main(["reproduce", "--out", str(out), "--resume", *changed]) == 130
    assert _manifest(out, "train")["config"]["max_epochs"] == 3
    assert _manifest(out, "benchmark")["config_hash"] != bench_hash
    assert not (bench / "episodes.jsonl").exists()  # the old run of the other checkpoint was removed
    assert (out / "collect" / rp.DATASET).stat().st_mtime_ns == collect_mtime


def test_stage_state_and_export(tmp_path):
    out = tmp_path
    assert engine.stage_state(out, "train", "h") == "new"
    (out / "train").mkdir()
    (out / "train" / "a.txt").write_text("x")
    manifest = {
        "config_hash": "h",
        "status": "done",
        "outputs": {"train/a.txt": engine.file_digest(out / "train" / "a.txt")},
    }
    (out / "train" / engine.MANIFEST).write_text(json.dumps(manifest))
    assert engine.stage_state(out, "train", "h") == "done"
    assert engine.stage_state(out, "train", "other") == "stale"
    (out / "train" / "a.txt").write_text("y")  # damaged output
    assert engine.stage_state(out, "train", "h") == "stale"
    manifest["status"] = "running"
    (out / "train" / engine.MANIFEST).write_text(json.dumps(manifest))
    assert engine.stage_state(out, "train", "h") == "partial"
    assert engine.config_hash({"a": 1, "b": [2]}) == engine.config_hash({"b": [2], "a": 1})


def test_bad_options_are_one_line_errors(tmp_path, capsys):
    assert main(["reproduce", "--out", str(tmp_path / "x"), "--episodes", "0"]) == 2
    assert "--episodes" in capsys.readouterr().err
    assert main(["reproduce", "--out", str(tmp_path / "x"), "--methods", "orca,nope"]) == 2
    assert "nope" in capsys.readouterr().err
    assert main(["reproduce", "--out", str(tmp_path / "x"), "--resume", "--fresh"]) == 2
    assert not (tmp_path / "x").exists()


def test_figure_times_follow_the_median_episode():
    assert rp.figure_times([96, 48, 400, 10, 200], 0.25) == [8.0, 16.0, 24.0]


def test_figure_episode_rule():
    recs = [
        {"method": "lr-mpc", "scenario": "obstacle-unaware", "episode": 3, "outcome": "success"},
        {"method": "lr-mpc", "scenario": "obstacle-unaware", "episode": 1, "outcome": "collision"},
        {"method": "lr-mpc", "scenario": "obstacle-unaware", "episode": 2, "outcome": "success"},
        {"method": "orca", "scenario": "obstacle-unaware", "episode": 0, "outcome": "success"},
    ]
    assert rp.figure_episode(recs, "obstacle-unaware") == 2
    assert rp.figure_episode([], "obstacle-unaware") == 0


def test_train_rl_gives_attn_rnn_this_runs_weights(tmp_path):
    import shutil

    from lrmpc.planning.attn_rnn import shipped_weights_path

    cfg = rp.ReproduceConfig(episodes=1, methods=("orca", "attn-rnn"), train_rl=True)
    ctx = rp.Context(out=tmp_path, config=cfg)
    assert [s.name for s in rp.active_stages(cfg)] == ["collect", "train", "rl", "benchmark", "report"]
    assert "rl" not in [s.name for s in rp.active_stages(rp.ReproduceConfig())]
    (tmp_path / "rl").mkdir()
    shutil.copy(shipped_weights_path(), tmp_path / "rl" / rp.RL_WEIGHTS)
    plan = rp._benchmark_plan(ctx)
    weights = str((tmp_path / "rl" / rp.RL_WEIGHTS).resolve())
    # the paper's set-up: AttnRNN is given the goal, without the library's guide and safety filter
    assert plan.method_overrides == {"attn-rnn": {"guide": "none", "safety_filter": False, "weights": weights}}
    shipped = rp._benchmark_config(rp.Context(out=tmp_path, config=rp.ReproduceConfig(methods=("orca", "attn-rnn"))))
    assert shipped["weights"]["attn-rnn"]["weights"] == engine.file_digest(shipped_weights_path())


def test_export_mirrors_the_stage_folders_and_keeps_other_files(tmp_path):
    run, dest = tmp_path / "run", tmp_path / "docs"
    (run / "report").mkdir(parents=True)
    (run / "report" / "fig_ep1.png").write_bytes(b"1")
    (run / rp.REPORT_FILE).write_text("![](report/fig_ep1.png)\n")
    rr.export_report(run, dest)
    assert (dest / "report" / "fig_ep1.png").read_bytes() == b"1"
    (dest / "README.md").write_text("hand-written")
    (run / "report" / "fig_ep1.png").unlink()
    (run / "report" / "fig_ep0.png").write_bytes(b"0")
    (run / rp.REPORT_FILE).write_text("![](report/fig_ep0.png)\n")
    written = rr.export_report(run, dest)
    assert sorted(p.relative_to(dest).as_posix() for p in written) == ["report.md", "report/fig_ep0.png"]
    assert not (dest / "report" / "fig_ep1.png").exists()  # the earlier export's figure is gone
    assert (dest / "README.md").read_text() == "hand-written"
