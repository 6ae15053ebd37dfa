"""AttnRNN training: a short PPO run learns a trivial task; checkpoints resume; run outputs exist."""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("sb3_contrib")

from lrmpc.learning.attn_rnn import ArchitectureMismatchError, AttnRNNArch, load_weights  # noqa: E402
from lrmpc.learning.rl import TrainConfig, evaluate_policy_sr, train  # noqa: E402
from lrmpc.sim.scenario import CrowdConfig, RobotConfig, ScenarioConfig  # noqa: E402
from lrmpc.sim.simulator import CrowdSim  # noqa: E402

SMALL = AttnRNNArch(max_humans=4, embed_dim=16, heads=2, obstacle_dim=8, lstm_hidden=32, net_arch=(32,))


def empty_arena(tmp_path) -> str:
    """An 8 x 8 m arena without humans or obstacles; start (-2, -2), goal (2, 2) within 0.6 m, 15 s time limit."""
    s = ScenarioConfig(
        name="empty",
        arena_size=(8.0, 8.0),
        time_limit=15.0,
        robot=RobotConfig(start=(-2.0, -2.0), goal=(2.0, 2.0), goal_tolerance=0.6),
        crowd=CrowdConfig(n_humans=(0, 0)),
    )
    path = tmp_path / "empty.json"
    path.write_text(json.dumps(s.to_dict()))
    return str(path)


def random_policy_sr(scenario: str, episodes: int) -> float:
    from lrmpc.sim.scenario import load_scenario

    sc = load_scenario(scenario)
    wins = 0
    for k in range(episodes):
        rng = np.random.default_rng(k)
        sim = CrowdSim(sc, seed=1, episode=k)
        while sim.outcome is None:
            sim.step(rng.uniform(-1.0, 1.0, 2))
        wins += sim.outcome == "success"
    return wins / episodes


@pytest.mark.slow
def test_short_training_reaches_the_goal_in_an_empty_arena(tmp_path):
    scenario = empty_arena(tmp_path)
    config = TrainConfig(
        scenarios=(scenario,),
        n_envs=8,
        n_steps=16,
        batch_size=64,
        n_epochs=4,
        learning_rate=1e-3,
        eval_every=10**9,
        checkpoint_every=10**9,
        log_every=10**9,
    )
    lines: list[str] = []
    train(6144, tmp_path / "w.pt", run_dir=tmp_path / "run", arch=SMALL, config=config, log=lines.append)
    policy, arch, meta = load_weights(tmp_path / "w.pt", expected=SMALL)
    assert meta["timesteps"] >= 6144
    trained = evaluate_policy_sr(policy, [scenario], arch, episodes=8, seed=7)["empty"]["success"]
    random = random_policy_sr(scenario, 8)
    assert random <= 0.25
    assert trained >= 0.75, lines
    for name in ("checkpoint.pt", "history.json", "learning_curve.png"):
        assert (tmp_path / "run" / name).is_file()


def test_resume_continues_the_timestep_count_and_checks_the_architecture(tmp_path):
    scenario = empty_arena(tmp_path)
    config = TrainConfig(
        scenarios=(scenario,),
        n_envs=2,
        n_steps=16,
        batch_size=32,
        n_epochs=1,
        eval_every=64,
        eval_episodes=1,
        checkpoint_every=64,
        log_every=32,
    )
    run = tmp_path / "run"
    train(64, tmp_path / "w.pt", run_dir=run, arch=SMALL, config=config, log=lambda _: None)
    history = train(128, tmp_path / "w.pt", run_dir=run, resume=True, log=lambda _: None)
    assert [s["start_timesteps"] for s in history["segments"]] == [0, 64]
    assert history["segments"][-1]["end_timesteps"] == 128
    assert [p["timesteps"] for p in history["eval"]] == [64, 128]
    _, _, meta = load_weights(tmp_path / "w.pt")
    assert meta["timesteps"] == 128
    with pytest.raises(ArchitectureMismatchError, match="embed_dim"):
        train(256, tmp_path / "w.pt", run_dir=run, arch=AttnRNNArch(), resume=True, log=lambda _: None)
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        train(64, tmp_path / "w2.pt", run_dir=tmp_path / "nothing", resume=True, log=lambda _: None)


@pytest.mark.slow
def test_cli_trains_resumes_and_writes_a_model_card(tmp_path, capsys):
    from lrmpc.cli.main import main

    scenario = empty_arena(tmp_path)
    out, run = tmp_path / "w.pt", tmp_path / "run"
    common = ["--out", str(out), "--run-dir", str(run), "--scenarios", scenario]
    assert (
        main(["train-rl", "--steps", "64", "--n-envs", "2", "--eval-every", "64", "--eval-episodes", "1", *common]) == 0
    )
    assert main(["train-rl", "--steps", "128", "--resume", *common]) == 0
    card = json.loads(out.with_suffix(".json").read_text())
    assert card["timesteps"] == 128 and "--resume" in card["command"]
    assert [s["start_timesteps"] for s in card["segments"]] == [0, 64]
    assert "done: 128 timesteps" in capsys.readouterr().out
    assert main(["train-rl", "--steps", "0", *common]) == 2
