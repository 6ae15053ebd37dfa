"""``lrmpc collect``: tiny episodes of every label kind, the evaluation seed refused, rollout and
hindsight labels."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lrmpc.checks import ConfigError
from lrmpc.cli.main import main
from lrmpc.learning.dataset import load_dataset
from lrmpc.learning.features import FEATURE_SCHEMA
from lrmpc.pipelines.collect import (
    GROUP_STRIDE,
    CollectConfig,
    CollectError,
    HumanTrack,
    collect,
    final_labels,
    hindsight_labels,
)
from lrmpc.planning.outcome_labels import RolloutScore, rollout_labels
from lrmpc.sim.scenario import builtin_scenario
from lrmpc.sim.simulator import CrowdSim, SimulationError


@pytest.mark.parametrize("labels", ["heuristic", "rollout", "hindsight", "outcome"])
def test_collect_tiny_dataset_of_each_label_kind(tmp_path, labels):
    cfg = CollectConfig(labels=labels, candidates_per_step=2, max_steps=3, rollout_horizon_s=0.5)
    out = tmp_path / "data" / "risk.npz"
    res = collect(out, scenarios="free-aware,obstacle-unaware", episodes=1, seed=3, config=cfg, workers=1)
    assert res.errors == [] and res.samples == 2 * 3 * 2
    d = load_dataset(out)
    assert d.features.shape == (12, FEATURE_SCHEMA["dim"]) and d.labels.dtype == np.float32
    assert d.meta["label_kind"] == labels
    assert d.meta["scenarios"] == ["free-aware", "obstacle-unaware"] and d.meta["seeds"] == [3]
    assert d.meta["feature_schema"]["version"] == FEATURE_SCHEMA["version"]
    assert d.meta["package_version"] and d.meta["collect_config"]["labels"] == labels
    assert sorted(set(d.groups.tolist())) == [0, GROUP_STRIDE]  # one group per episode
    assert d.extra["collision"].dtype == bool and d.extra["collision"].shape == (12,)
    assert np.all(d.labels <= cfg.collision_label) and np.all(d.labels[d.extra["collision"]] == cfg.collision_label)
    assert not any(p.name.startswith(".risk.npz.parts") for p in out.parent.iterdir())  # shards removed


@pytest.mark.parametrize("max_samples", [None, 9])
def test_collect_into_a_directory_writes_the_same_dataset_from_its_shards(tmp_path, max_samples):
    """A directory output (memory-mapped, assembled shard by shard) holds exactly the .npz's dataset:
    the same rows (also when --max-samples keeps a subset), extra arrays and metadata."""
    cfg = CollectConfig(labels="outcome", candidates_per_step=2, max_steps=4)
    kw = {
        "scenarios": "free-unaware,obstacle-aware",
        "episodes": 2,
        "seed": 3,
        "config": cfg,
        "max_samples": max_samples,
    }
    a = load_dataset(collect(tmp_path / "risk.npz", **kw).path)
    b = load_dataset(collect(tmp_path / "risk", **kw).path)
    assert b.mapped and not a.mapped and len(a) == (max_samples or len(a)) and len(a) > 0
    for name in ("features", "labels", "groups"):
        np.testing.assert_array_equal(getattr(b, name), getattr(a, name))
    assert b.extra.keys() == a.extra.keys() and all(np.array_equal(b.extra[k], a.extra[k]) for k in a.extra)
    assert b.meta == a.meta
    assert sorted(p.name for p in tmp_path.iterdir()) == ["risk", "risk.npz"]  # shards removed


def test_collect_reuses_finished_episode_shards(tmp_path, monkeypatch):
    import lrmpc.pipelines.collect as mod

    cfg = CollectConfig(candidates_per_step=1, max_steps=2)
    out = tmp_path / "risk.npz"
    calls = []
    real = mod.collect_episode

    def flaky(scenario, si, seed, episode, config):
        calls.append((scenario.name, episode))
        if episode == 1 and len(calls) <= 2:
            return {"scenario": scenario.name, "episode": episode, "error": "boom"}
        return real(scenario, si, seed, episode, config)

    monkeypatch.setattr(mod, "collect_episode", flaky)
    first = collect(out, scenarios="free-aware", episodes=2, seed=1, config=cfg)
    assert len(first.errors) == 1 and first.samples == 2
    second = collect(out, scenarios="free-aware", episodes=2, seed=1, config=cfg)
    assert second.errors == [] and second.reused == 1 and second.samples == 4
    assert calls == [("free-aware", 0), ("free-aware", 1), ("free-aware", 1)]


def test_lr_mpc_driver_labels_its_own_states_with_the_heuristic(tmp_path):
    from lrmpc.pipelines.collect import collect_episode
    from lrmpc.risk.heuristic import heuristic_risk

    sc = builtin_scenario("free-unaware")
    base = {"candidates_per_step": 0, "max_steps": 25}
    hr = collect_episode(sc, 0, 3, 0, base)
    lr = collect_episode(sc, 0, 3, 0, {**base, "driver": "lr-mpc"})
    assert "error" not in hr and "error" not in lr
    n = len(hr["features"]) // 25  # all candidates of one decision
    # the first decision sees the same observation whoever drives: identical samples
    np.testing.assert_array_equal(lr["features"][:n], hr["features"][:n])
    np.testing.assert_array_equal(lr["labels"][:n], hr["labels"][:n])
    # later the robot is elsewhere (the drivers chose differently), and the labels are still the
    # heuristic's: recompute them from the simulator state the lr-mpc driver reached
    assert not np.array_equal(lr["features"][n:], hr["features"][n:])
    sim = CrowdSim(sc, seed=3, episode=0)
    from lrmpc.planning.lr_mpc import LRMPCPlanner

    planner = LRMPCPlanner()
    planner.reset(seed=int(np.random.SeedSequence([3, 0, 1]).generate_state(1)[0]))
    for step in range(25):
        obs = sim.observe()
        a = planner.act(obs, explain=True)
        ex = a.explanation
        t = heuristic_risk(
            planner.config.risk, obs.robot.position, obs.robot.radius, ex["candidates"], ex["guide_waypoint"],
            obs.humans, obs.obstacles,
        )  # fmt: skip
        want = final_labels(t.total, t.collision, 50.0)
        np.testing.assert_allclose(lr["labels"][step * n : (step + 1) * n], want, rtol=1e-6)
        sim.step(np.asarray(a.velocity, float))


def test_driver_options_are_checked(tmp_path):
    with pytest.raises(ConfigError, match="CollectConfig.driver must be one of hr-mpc, lr-mpc, got 'orca'"):
        CollectConfig(driver="orca")
    with pytest.raises(ConfigError, match="driver_checkpoint must be given only with driver 'lr-mpc'"):
        CollectConfig(driver_checkpoint=tmp_path / "penn.pt")
    with pytest.raises(ConfigError, match="driver_checkpoint must be an existing file"):
        CollectConfig(driver="lr-mpc", driver_checkpoint=tmp_path / "missing.pt")


def test_evaluation_seed_is_refused(tmp_path, capsys):
    with pytest.raises(CollectError, match="evaluation seed"):
        collect(tmp_path / "r.npz", seed=0)
    assert main(["collect", "--seed", "0", "--episodes", "1", "--out", str(tmp_path / "r.npz")]) == 2
    err = capsys.readouterr().err
    assert "seed 0 is the evaluation seed" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "r.npz").exists()


def test_collision_labels_are_capped():
    raw = np.array([3.0, 1e3, 60.0, 12.0])
    col = np.array([False, True, False, False])
    np.testing.assert_array_equal(final_labels(raw, col, 50.0), [3.0, 50.0, 50.0, 12.0])


def _one_human_scene():
    sc = builtin_scenario("free-aware")
    sim = CrowdSim(sc, seed=1, episode=0)
    p = sim.robot_position.copy()
    sim.human_positions = (p + [1.2, 0.0])[None]
    sim.human_goals = sim.human_positions.copy()  # stands still
    sim.human_velocities = np.zeros((1, 2))
    sim.human_radii = np.array([sc.crowd.radius])
    sim.human_v_pref = np.array([0.0])
    return sim, p


def test_rollout_label_ranks_a_candidate_through_a_human_worse(tmp_path):
    from lrmpc.planning.hr_mpc import HRMPCPlanner
    from lrmpc.planning.mpc.controller import DCBFController

    sim, p = _one_human_scene()
    ctrl = DCBFController(dataclasses.replace(HRMPCPlanner().config.mpc, dt=0.25))
    guide = p + [0.0, 3.0]  # both candidates make the same progress towards it
    cands = np.array([p + [1.2, 0.0], p + [-1.2, 0.0]])  # on the human / away from it
    before = sim.robot_position.copy(), sim.human_positions.copy(), sim.steps
    raw, col = rollout_labels(sim, cands, guide, ctrl, steps=8, score=RolloutScore())
    assert raw[0] > raw[1] + 2.0, raw
    assert not col[1]
    np.testing.assert_array_equal(sim.robot_position, before[0])  # the real simulator is untouched
    np.testing.assert_array_equal(sim.human_positions, before[1])
    assert sim.steps == before[2]


def test_clone_is_independent_and_identical():
    a = CrowdSim(builtin_scenario("free-unaware"), seed=2, episode=1)
    for _ in range(3):
        a.step(np.array([0.4, 0.1]))
    b = a.clone()
    for _ in range(5):
        a.step(np.array([0.4, 0.1]))
        b.step(np.array([0.4, 0.1]))
    np.testing.assert_array_equal(a.human_positions, b.human_positions)
    b.step(np.zeros(2))
    assert a.steps == 8 and b.steps == 9


def test_clone_refuses_an_orca_crowd():
    pytest.importorskip("pyrvo")
    sc = builtin_scenario("free-aware")
    sc = sc.replace(crowd=type(sc.crowd)(**{**sc.crowd.__dict__, "model": "orca"}))
    with pytest.raises(SimulationError, match="ORCA"):
        CrowdSim(sc, seed=0).clone()


def test_hindsight_labels_are_the_heuristic_for_still_humans_and_see_a_crossing():
    from lrmpc.risk import HeuristicRiskConfig, heuristic_risk

    cfg = HeuristicRiskConfig()
    sim, p = _one_human_scene()
    sim.human_positions = (p + [1.0, -1.5])[None]  # 1.5 m beside the midpoint of the first segment
    cands = np.array([p + [2.0, 0.0], p + [-2.0, 0.0]])  # across the human's way / away from it
    guide = p + [0.0, 4.0]
    obs = sim.observe()
    ref = heuristic_risk(cfg, p, obs.robot.radius, cands, guide, obs.humans, obs.obstacles)
    still = HumanTrack(sim)
    for _ in range(12):
        still.record(sim)
    ids, col = obs.humans.ids, ref.collision  # the heuristic's collision flag, as collect passes it
    raw = hindsight_labels(cfg, sim, still, 0, p, cands, guide, ids, col, horizon=8)
    np.testing.assert_allclose(raw, ref.total, rtol=1e-12)

    walking = HumanTrack(sim)  # the human walks at 1 m/s (0.25 m a step) onto the first segment
    start = sim.human_positions.copy()
    for k in range(1, 13):
        sim.human_positions = start + [0.0, 0.25 * k]
        sim.human_velocities = np.array([[0.0, 1.0]])
        walking.record(sim)
    raw = hindsight_labels(cfg, sim, walking, 0, p, cands, guide, ids, col, horizon=8)
    assert not col.any() and raw[0] < cfg.collision_risk  # not a collision now: no collision label
    assert raw[0] >= ref.total[0] - ref.path[0] - ref.orientation[0] + cfg.lambda_dist / cfg.eps - 1e-9
    assert raw[0] > ref.total[0] + 5.0  # the crossing costs the path risk's maximum
    assert abs(raw[1] - ref.total[1]) < 1.0  # the candidate away from the human barely changes
    # beyond the horizon the future is not looked at
    raw2 = hindsight_labels(cfg, sim, walking, 0, p, cands, guide, ids, col, horizon=2)
    assert raw2[0] < raw[0]


def test_the_paper_set_up_drives_with_the_papers_mpc():
    from lrmpc.pipelines.collect import make_driver

    for driver in ("hr-mpc", "lr-mpc"):
        paper = make_driver(CollectConfig(driver=driver, paper_setup=True)).config
        assert paper.mpc.q_goal_stage == 0.0 and paper.guide == "multi-rrt"
        assert make_driver(CollectConfig(driver=driver)).config.mpc.q_goal_stage > 0


def test_a_directory_is_written_from_the_shards_without_holding_them(tmp_path):
    """20 episode shards of 10,000 candidates (75 MB of features) become one dataset directory while
    numpy's traced memory stays below a quarter of that (one shard's column at a time)."""
    import tracemalloc

    from lrmpc.pipelines.collect import ShardRows, save_from_shards, save_shard

    rng, d, n = np.random.default_rng(0), FEATURE_SCHEMA["dim"], 10_000
    parts = []
    for i in range(20):
        episode = {"features": rng.normal(size=(n, d)).astype(np.float32), "labels": rng.random(n).astype(np.float32)}
        episode.update(raw_labels=episode["labels"], collision=episode["labels"] > 0.9, group=i)
        save_shard(tmp_path / f"{i}.npz", {**episode, "steps": 1, "outcome": "success", "wall_s": 0.0})
        parts.append(ShardRows(tmp_path / f"{i}.npz"))
    tracemalloc.start()
    out = save_from_shards(
        tmp_path / "out", parts, [n] * 20, None, np.repeat(np.arange(20), n), {"label_kind": "outcome"}, FEATURE_SCHEMA
    )
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    ds = load_dataset(out)
    assert ds.mapped and len(ds) == 20 * n and peak < 20 * n * d * 4 / 4
    np.testing.assert_array_equal(ds.features[-n:], np.load(tmp_path / "19.npz")["features"])
