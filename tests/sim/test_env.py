"""The Gymnasium shell ``lrmpc/CrowdNav-v0``: API conformance, seeding, masks and rewards."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from lrmpc.sim import SCENARIO_NAMES, CrowdSim, builtin_scenario
from lrmpc.sim.env import ENV_ID, TRAIN_SEED_OFFSET, CrowdNavEnv, RewardConfig, compute_reward, register_envs


def with_crowd(scenario, **changes):
    return scenario.replace(crowd=dataclasses.replace(scenario.crowd, **changes))


def test_check_env_passes_without_warnings():
    env = gymnasium.make(ENV_ID)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)  # unwrapped keeps the spec, so the render modes are checked too
    env.close()


def test_registration_is_idempotent_and_module_syntax_works():
    register_envs()
    register_envs()
    assert gymnasium.spec(ENV_ID).entry_point == "lrmpc.sim.env:CrowdNavEnv"
    env = gymnasium.make("lrmpc.sim.env:" + ENV_ID, scenario="free-aware")
    assert env.unwrapped.scenario.name == "free-aware"
    env.close()


def test_importing_lrmpc_and_sim_does_not_import_gymnasium():
    code = "import sys, lrmpc, lrmpc.sim; assert 'gymnasium' not in sys.modules, 'gymnasium imported eagerly'"
    subprocess.run([sys.executable, "-c", code], check=True)


def _rollout(seed: int, actions: np.ndarray):
    env = gymnasium.make(ENV_ID, scenario="obstacle-aware")
    obs, _ = env.reset(seed=seed)
    observations, rewards = [obs], []
    for a in actions:
        obs, reward, terminated, truncated, _ = env.step(a)
        observations.append(obs)
        rewards.append(reward)
        if terminated or truncated:
            obs, _ = env.reset()
            observations.append(obs)
    env.close()
    return observations, rewards


def test_same_seed_gives_bit_identical_sequences():
    actions = np.random.default_rng(3).uniform(-1, 1, (50, 2)).astype(np.float32)
    obs_a, rew_a = _rollout(11, actions)
    obs_b, rew_b = _rollout(11, actions)
    assert rew_a == rew_b
    assert len(obs_a) == len(obs_b)
    for oa, ob in zip(obs_a, obs_b):
        for key in oa:
            assert oa[key].tobytes() == ob[key].tobytes(), key
    obs_c, _ = _rollout(12, actions)
    assert any(oa["humans"].tobytes() != oc["humans"].tobytes() for oa, oc in zip(obs_a, obs_c))


def test_seed_mapping_avoids_evaluation_seed_and_replays_it_when_asked():
    env = CrowdNavEnv()
    _, info = env.reset(seed=0)
    assert (info["sim_seed"], info["sim_episode"]) == (TRAIN_SEED_OFFSET, 0)
    _, info = env.reset()
    assert (info["sim_seed"], info["sim_episode"]) == (TRAIN_SEED_OFFSET, 1)
    _, info = CrowdNavEnv().reset()  # unseeded: a random seed, still above the offset
    assert info["sim_seed"] >= TRAIN_SEED_OFFSET

    scenario = builtin_scenario("obstacle-unaware")
    replay = CrowdNavEnv(scenario, seed_offset=0)
    replay.reset(seed=0)
    replay.reset()
    reference = CrowdSim(scenario, seed=0, episode=1)
    np.testing.assert_array_equal(replay.sim.human_positions, reference.human_positions)


def test_zero_humans_gives_all_zero_masks_and_rows():
    env = CrowdNavEnv(with_crowd(builtin_scenario("free-unaware"), n_humans=(0, 0)), max_humans=5)
    obs, info = env.reset(seed=1)
    for _ in range(3):
        assert obs in env.observation_space
        assert not obs["humans_mask"].any() and not obs["humans"].any()
        assert not obs["obstacles_mask"].any() and not obs["obstacles"].any()  # free scenario: padding only
        assert info["min_human_surface_distance"] == np.inf and info["reward_terms"]["discomfort"] == 0.0
        obs, _, _, _, info = env.step(np.array([1.0, 1.0], np.float32))


def test_only_the_nearest_sensed_humans_are_kept():
    scenario = with_crowd(builtin_scenario("obstacle-aware"), n_humans=(30, 30))
    env = CrowdNavEnv(scenario, max_humans=3)
    env.reset(seed=2)
    for _ in range(60):  # walk into the crowd until more than 3 humans are sensed
        obs, _, terminated, truncated, info = env.step(np.array([0.7, 0.7], np.float32))
        assert not (terminated or truncated)
        if info["n_sensed"] > 3:
            break
    assert info["n_sensed"] > 3
    sensed = env.sim.observe()
    rel = sensed.humans.positions - sensed.robot.position
    nearest = rel[np.argsort(np.linalg.norm(rel, axis=1))[:3]]
    np.testing.assert_array_equal(obs["humans_mask"], np.ones(3, np.float32))
    np.testing.assert_allclose(obs["humans"][:, :2], nearest, atol=1e-5)
    dist = np.linalg.norm(obs["humans"][:, :2], axis=1)
    assert np.all(np.diff(dist) >= 0)
    assert obs["obstacles_mask"][0] == 1.0 and obs["obstacles"][0, 2] == pytest.approx(1.0)


def test_success_step_reward_by_hand():
    base = with_crowd(builtin_scenario("free-unaware"), n_humans=(0, 0))
    scenario = base.replace(robot=dataclasses.replace(base.robot, start=(0.0, 0.0), goal=(0.5, 0.0)))
    env = CrowdNavEnv(scenario)
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(obs["robot"][:2], [0.5, 0.0])
    _, reward, terminated, truncated, info = env.step(np.array([1.0, 0.0], np.float32))  # 0.25 m in dt=0.25 s
    assert terminated and not truncated
    assert info["outcome"] == "success" and info["is_success"] and info["time"] == pytest.approx(0.25)
    assert reward == pytest.approx(10.0 + 2.0 * (0.5 - 0.25))


def test_reward_terms_by_hand():
    cfg = RewardConfig()
    r, terms = compute_reward(
        cfg, outcome=None, prev_goal_distance=3.0, goal_distance=2.8, human_surface_distance=0.1, dt=0.25
    )
    assert terms["discomfort"] == pytest.approx((0.1 - 0.25) * 10 * 0.25)
    assert r == pytest.approx(-0.375 + 2 * 0.2)
    r, terms = compute_reward(
        cfg, outcome="collision", prev_goal_distance=3.0, goal_distance=3.0, human_surface_distance=-0.05, dt=0.25
    )
    assert r == -20.0 and terms["discomfort"] == 0.0
    r, _ = compute_reward(
        cfg, outcome="timeout", prev_goal_distance=3.0, goal_distance=3.0, human_surface_distance=1.0, dt=0.25
    )
    assert r == 0.0


@pytest.mark.parametrize("bad", [[np.nan, 0.0], [0.0, np.inf]])
def test_non_finite_action_raises_value_error(bad):
    env = gymnasium.make(ENV_ID)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array(bad, np.float32))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3, np.float32))


def test_scenario_mixture_draws_all_four_and_stays_in_space():
    env = CrowdNavEnv(scenarios=SCENARIO_NAMES)
    obs, info = env.reset(seed=5)
    names = {info["scenario"]}
    for _ in range(15):
        assert obs in env.observation_space
        obs, info = env.reset()
        names.add(info["scenario"])
    assert names == set(SCENARIO_NAMES)
    with pytest.raises(ValueError):
        CrowdNavEnv("free-aware", scenarios=SCENARIO_NAMES)


def test_flatten_wrapper_and_render():
    env = gymnasium.wrappers.FlattenObservation(gymnasium.make(ENV_ID, render_mode="rgb_array", max_humans=4))
    obs, _ = env.reset(seed=0)
    assert obs.shape == (8 + 4 * 4 + 4 + 3 + 1,) and obs.dtype == np.float32
    frame = env.render()
    assert frame.shape == (400, 400, 3) and frame.dtype == np.uint8 and frame.std() > 0
    env.close()
