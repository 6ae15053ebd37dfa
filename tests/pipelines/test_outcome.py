"""Outcome labels: hand-computed answers in an empty arena, a sure collision, the spread of
stochastic rollouts, the CLI end to end."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lrmpc.cli.main import main
from lrmpc.learning.dataset import load_dataset
from lrmpc.planning.outcome_labels import OutcomeConfig, RolloutScore, outcome_labels
from lrmpc.sim.scenario import ObstacleConfig, builtin_scenario
from lrmpc.sim.simulator import CrowdSim


def _empty_sim(obstacles=()):
    sc = builtin_scenario("free-aware")
    sc = sc.replace(crowd=dataclasses.replace(sc.crowd, n_humans=(0, 0)), obstacles=tuple(obstacles))
    return CrowdSim(sc, seed=1, episode=0)


def test_empty_arena_labels_are_the_progress_term_by_hand():
    sim = _empty_sim()  # robot at (-8, -8), v_max 1 m/s, dt 0.25 s; 2 s tracking + 2 s to the guide
    p = sim.robot_position
    e = np.array([1.0, 0.0])
    guide = p + 4 * e
    cands = np.stack([p + 2 * e, p - 2 * e, p + np.array([0.0, 2.0])])
    cfg = OutcomeConfig(n_rollouts=1, continue_s=2.0, w_progress=5.0, approach="direct")
    y, std, pcol = outcome_labels(sim, cands, guide, cfg, RolloutScore(), 50.0, np.random.default_rng(0))
    # ahead: 2 m to the candidate and 2 m on to the guide = 4 m of the possible 4 m: no cost at all
    # behind: 2 m back, 2 m forward: no progress, w_progress * 1 = 5
    # sideways: 2 m up, then 2 s towards the guide from (-8, -6): |g - p_end| = 2 sqrt(2) - 2... by hand:
    d_end = np.hypot(4, 2) - 2.0  # straight at the guide for 2 m
    side = 5 * (1 - (4 - d_end) / 4)
    np.testing.assert_allclose(y, [0.0, 5.0, side], atol=1e-9)
    assert (std == 0).all() and (pcol == 0).all()


def test_the_robot_closes_in_on_a_candidate_as_the_mpc_does_by_hand():
    """``approach="mpc"``: towards the candidate the robot covers 1 / N of the remaining distance per
    step (horizon N = 10 of 0.25 s), then drives on at full speed; a candidate at the goal is
    approached at full speed (the MPC's final-approach cost)."""
    from lrmpc.planning.mpc.config import MPCConfig

    sim = _empty_sim()
    p = sim.robot_position
    e = np.array([1.0, 0.0])
    cfg = OutcomeConfig(n_rollouts=1, continue_s=2.0, w_progress=5.0)
    mpc = MPCConfig(horizon=10)
    y, _, _ = outcome_labels(sim, np.stack([p + 2 * e, p + 0.5 * e]), p + 4 * e, cfg, RolloutScore(), 50.0,
                             np.random.default_rng(0), mpc=mpc)  # fmt: skip
    # 8 steps towards c: 2 (1 - 0.9^8) m covered; then 2 s at 1 m/s towards the guide 4 m ahead
    far = 5 * (1 - (2 * (1 - 0.9**8) + 2.0) / 4)
    near = 5 * (1 - (0.5 * (1 - 0.9**8) + 2.0) / 4)  # the nearer candidate loses more progress
    np.testing.assert_allclose(y, [far, near], atol=1e-9)
    goal = sim.robot_goal
    at_goal, _, _ = outcome_labels(sim, goal[None], goal, cfg, RolloutScore(), 50.0, np.random.default_rng(0), mpc=mpc)
    direct, _, _ = outcome_labels(sim, goal[None], goal, dataclasses.replace(cfg, approach="direct"), RolloutScore(),
                                  50.0, np.random.default_rng(0), mpc=mpc)  # fmt: skip
    assert at_goal[0] == direct[0]


def test_a_candidate_inside_an_obstacle_is_a_sure_collision():
    sim = _empty_sim([ObstacleConfig(center=(-6.0, -8.0), radius=0.5)])
    p = sim.robot_position
    y, std, pcol = outcome_labels(
        sim, np.array([[-6.0, -8.0], [-8.0, -6.0]]), p + [0, 4], OutcomeConfig(approach="direct"), RolloutScore(), 50.0,
        np.random.default_rng(0),
    )  # fmt: skip
    assert y[0] == 50.0 and pcol[0] == 1.0 and std[0] == 0.0
    # the other goes away from it: clearance >= 1.2 m all the way, no collision
    assert pcol[1] == 0.0 and y[1] < 50.0


def test_avoid_obstacles_turns_the_sure_collision_into_a_detour():
    """With ``avoid_obstacles`` the rollout keeps off the obstacle (the MPC's xi and margin): the
    candidate inside it no longer collides, its clearance stays positive and it costs progress (the
    robot stops at the obstacle's margin), so its label lies between the free move's and the cap."""
    from lrmpc.planning.mpc.config import MPCConfig

    sim = _empty_sim([ObstacleConfig(center=(-6.0, -8.0), radius=0.5)])
    p = sim.robot_position
    cands, guide = np.array([[-6.0, -8.0], [-8.0, -6.0]]), p + [0, 4]
    mpc = MPCConfig()
    args = (RolloutScore(), 50.0, np.random.default_rng(0))
    plain = outcome_labels(sim, cands, guide, OutcomeConfig(approach="direct"), *args, mpc=mpc)
    kept = outcome_labels(sim, cands, guide, OutcomeConfig(approach="direct", avoid_obstacles=True), *args, mpc=mpc)
    assert plain[2][0] == 1.0 and kept[2][0] == 0.0
    assert kept[0][1] < kept[0][0] < 50.0
    assert kept[0][1] == pytest.approx(plain[0][1])  # the move away from the obstacle: the same label


def test_stochastic_intents_give_a_spread_and_the_true_intent_none():
    sim = CrowdSim(builtin_scenario("free-unaware"), seed=5, episode=0)
    for _ in range(8):
        sim.step(np.array([0.7, 0.7]))
    rng = np.random.default_rng(2)
    cands = sim.robot_position + rng.uniform(-3, 3, size=(40, 2))
    guide = sim.robot_position + [2.0, 2.0]
    y, std, _ = outcome_labels(sim, cands, guide, OutcomeConfig(n_rollouts=8), RolloutScore(), 50.0, rng)
    assert (std > 0).any() and (std >= 0).all() and np.isfinite(y).all()
    y1, std1, _ = outcome_labels(sim, cands, guide, OutcomeConfig(n_rollouts=1), RolloutScore(), 50.0, rng)
    assert (std1 == 0).all()
    # without intent noise the K rollouts are the true future K times: the same label, no spread
    quiet = OutcomeConfig(n_rollouts=4, intent_noise=0.0, speed_noise=0.0)
    y4, std4, _ = outcome_labels(sim, cands, guide, quiet, RolloutScore(), 50.0, rng)
    np.testing.assert_allclose(y4, y1, atol=1e-12)
    assert np.allclose(std4, 0.0)


def test_cli_collects_outcome_labels_with_spread(tmp_path):
    out = tmp_path / "o.npz"
    rc = main([
        "collect", "--labels", "outcome", "--episodes", "2", "--seed", "2", "--scenarios", "free-unaware",
        "--candidates-per-step", "0", "--max-samples", "0", "--rollouts", "3", "--workers", "1",
        "--out", str(out),
    ])  # fmt: skip
    assert rc == 0
    d = load_dataset(out)
    assert d.meta["label_kind"] == "outcome" and d.meta["collect_config"]["outcome"]["n_rollouts"] == 3
    assert len(d) % 81 == 0 and len(d) > 81
    s, pc = d.extra["label_std"], d.extra["collision_prob"]
    assert s.shape == pc.shape == d.labels.shape and (pc >= 0).all() and (pc <= 1).all()
    assert np.array_equal(d.extra["collision"].astype(bool), pc == 1.0)
    # and it trains end to end, the spread as a target, thresholds re-derived for the new model
    from lrmpc.learning.penn import load_checkpoint

    ckpt = tmp_path / "p.pt"
    args = ["train-risk", "--data", str(out), "--out", str(ckpt), "--batch-size", "128", "--patience", "2"]
    assert main([*args, "--max-epochs", "3", "--val-fraction", "0.5"]) == 0
    _, header = load_checkpoint(ckpt)
    assert header["training"]["summary"]["target_spread"] is True and header["training"]["config"]["batch_size"] == 128
    assert header["thresholds"]["jrd"] > 0 and header["data"]["label_kind"] == "outcome"


@pytest.mark.parametrize("flag,value", [("--rollouts", "0"), ("--intent-noise", "-1"), ("--outcome-continue", "-1")])
def test_cli_bad_outcome_options_exit_2(tmp_path, capsys, flag, value):
    out = tmp_path / "o.npz"
    args = ["collect", "--labels", "outcome", "--episodes", "1", "--seed", "2", flag, value, "--out", str(out)]
    assert main(args) == 2
    assert flag in capsys.readouterr().err and not out.exists()


def test_shipped_variants_by_name():
    from lrmpc.planning.lr_mpc import SHIPPED_VARIANTS, load_risk_model, shipped_checkpoint

    assert load_risk_model("outcome")[1] == load_risk_model(None)[1]  # None: the flagship's
    for name in SHIPPED_VARIANTS:
        assert shipped_checkpoint(name).is_file()
    outcome = load_risk_model("outcome")[1]
    assert outcome["data"]["label_kind"] == "outcome" and outcome["thresholds"]["jrd"] > 0


def test_outcome_labels_of_a_recorded_crowd_are_its_one_future(replay_sim):
    """A replayed crowd has one future: one rollout per candidate, spread 0, whatever K says;
    heading into a recorded walker is the collision label."""
    sim = replay_sim
    walker = sim.human_positions[np.nanargmin(np.linalg.norm(sim.human_positions - sim.robot_position, axis=1))]
    cands = np.array([walker, sim.robot_position + [0.0, -3.0]])
    cfg = OutcomeConfig(n_rollouts=6)
    mean, std, pcol = outcome_labels(sim, cands, sim.robot_goal, cfg, RolloutScore(), 50.0, np.random.default_rng(0))
    np.testing.assert_array_equal(std, 0.0)
    assert mean[0] == 50.0 and pcol[0] == 1.0
    assert 0.0 < mean[1] < 50.0 and pcol[1] == 0.0


def test_mixed_rollouts_average_the_plain_and_the_filtered_controller(replay_sim):
    """On a recording (one future) the mixed label is the mean of the two controllers' labels and
    its spread half their difference."""
    sim = replay_sim
    rng = np.random.default_rng(1)
    cands = sim.robot_position + rng.uniform(-3.0, 3.0, size=(12, 2))
    dist = np.linalg.norm(sim.human_positions - sim.robot_position, axis=1)
    cands[0] = sim.human_positions[np.nanargmin(dist)]  # into a walker: the plain controller collides
    out = {
        c: outcome_labels(sim, cands, sim.robot_goal, OutcomeConfig(controller=c), RolloutScore(), 50.0, rng)
        for c in ("track", "dcbf", "mixed")
    }
    np.testing.assert_allclose(out["mixed"][0], (out["track"][0] + out["dcbf"][0]) / 2)
    np.testing.assert_allclose(out["mixed"][1], np.abs(out["track"][0] - out["dcbf"][0]) / 2)
    assert out["track"][2][0] == 1.0 and out["dcbf"][2][0] == 0.0 and out["mixed"][2][0] == 0.5


def _scene_file(tmp_path, reactive=False):
    """A 20 x 12 m recording (walkers along and across the scene) and a replay scenario file for it."""
    tracks = {p: [(2.0 + 0.4 * k, 2.0 + 2 * p) for k in range(120)] for p in range(4)}
    tracks[9] = [(10.0, 0.5 + 0.25 * k) for k in range(120)]
    rows = sorted((10 * k, p, x, y) for p, pts in tracks.items() for k, (x, y) in enumerate(pts))
    (tmp_path / "scene.txt").write_text("".join(f"{f}\t{p}\t{x:.3f}\t{y:.3f}\n" for f, p, x, y in rows))
    crowd = (
        "{model: replay, file: scene.txt, reactive: true, aware: true}"
        if reactive
        else "{model: replay, file: scene.txt}"
    )
    path = tmp_path / "scene.yaml"
    path.write_text(f"name: scene\ncrowd: {crowd}\n")
    return path


def test_cli_collects_outcome_labels_among_recorded_people(tmp_path):
    out = tmp_path / "r.npz"
    rc = main([
        "collect", "--labels", "outcome", "--rollout-controller", "dcbf", "--episodes", "2", "--seed", "2",
        "--scenarios", str(_scene_file(tmp_path)), "--candidates-per-step", "0", "--max-samples", "0",
        "--workers", "1", "--out", str(out),
    ])  # fmt: skip
    assert rc == 0
    d = load_dataset(out)
    assert d.meta["scenarios"] == ["scene"] and d.meta["collect_config"]["outcome"]["controller"] == "dcbf"
    assert len(d) > 81 and len(np.unique(d.groups)) == 2
    np.testing.assert_array_equal(d.extra["label_std"], 0.0)  # one future: one rollout per candidate
    assert set(np.unique(d.extra["collision_prob"])) <= {0.0, 1.0}


def test_cli_refuses_outcome_labels_it_cannot_roll_out(tmp_path, capsys):
    out = tmp_path / "r.npz"
    args = ["collect", "--labels", "outcome", "--episodes", "1", "--seed", "2", "--out", str(out)]
    assert main([*args, "--scenarios", str(_scene_file(tmp_path, reactive=True))]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "scene" in err[0] and "reactive" in err[0]
    assert not out.exists()
