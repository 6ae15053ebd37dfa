"""``lrmpc/CrowdNav-v0`` as Gymnasium and Stable-Baselines3 users use it: registration by
``import lrmpc``, ``gym.make_vec`` (async) replaying ``CrowdSim`` episodes, and the Gymnasium page's PPO
quick start."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from lrmpc.sim import CrowdSim, load_scenario
from lrmpc.sim.env import TRAIN_SEED_OFFSET, observation_arrays

ROOT = Path(__file__).resolve().parents[2]
WIDE_ARENA = """name: wide-30x12
arena_size: [30, 12]
robot: {start: [-13, 0], goal: [13, 0]}
crowd: {n_humans: [10, 30], model: sf, aware: false}
"""


@pytest.fixture
def wide_file(tmp_path):
    """A 30 m x 12 m arena as a scenario file."""
    path = tmp_path / "wide.yaml"
    path.write_text(WIDE_ARENA)
    return path


@pytest.mark.parametrize(
    "imports",
    ["import gymnasium as gym, lrmpc", "import lrmpc, gymnasium as gym", "import lrmpc; import gymnasium as gym"],
)
def test_import_lrmpc_registers_the_id_in_either_order_and_check_env_passes(imports):
    code = (  # a user's snippet, literally
        f"{imports}\n"
        "env = gym.make('lrmpc/CrowdNav-v0')\n"
        "gym.utils.env_checker.check_env(env.unwrapped)\n"
        "import sys; assert 'lrmpc.sim.env' in sys.modules\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_import_lrmpc_alone_imports_neither_gymnasium_nor_numpy():
    code = (
        "import sys, lrmpc; assert not {'gymnasium', 'numpy', 'torch', 'casadi'} & set(sys.modules), sys.modules.keys()"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def _expected(scenario, sim_seed: int, episode: int, actions, max_humans: int, max_obstacles: int):
    """The observations of ``CrowdSim(scenario, sim_seed, episode)`` under ``actions``, as the env builds them."""
    sim = CrowdSim(scenario, seed=sim_seed, episode=episode)
    out = [observation_arrays(sim.observe(), max_humans, max_obstacles)]
    for a in actions:
        sim.step(np.asarray(a, np.float64))
        out.append(observation_arrays(sim.observe(), max_humans, max_obstacles))
    return out


@pytest.mark.parametrize("from_file", [False, True])
def test_async_make_vec_with_4_envs_replays_crowdsim_episodes(from_file, wide_file):
    scenario = str(wide_file) if from_file else "obstacle-unaware"
    n, seed, steps = 4, 3, 6
    envs = gym.make_vec("lrmpc/CrowdNav-v0", num_envs=n, vectorization_mode="async", scenario=scenario)
    try:
        assert isinstance(envs, gym.vector.AsyncVectorEnv)
        obs, info = envs.reset(seed=seed)
        np.testing.assert_array_equal(info["sim_seed"], TRAIN_SEED_OFFSET + seed + np.arange(n))
        np.testing.assert_array_equal(info["sim_episode"], np.zeros(n))
        actions = np.random.default_rng(0).uniform(-1, 1, (steps, n, 2)).astype(np.float32)
        seen, ends = [obs], np.full(n, steps)
        for t, a in enumerate(actions):
            obs, _, terminated, truncated, _ = envs.step(a)
            seen.append(obs)
            ends = np.where((terminated | truncated) & (ends == steps), t + 1, ends)  # compare up to the end
    finally:
        envs.close()
    config = load_scenario(scenario)
    max_humans = 30
    max_obstacles = max(1, len(config.obstacles))
    for i in range(n):
        ref = _expected(config, TRAIN_SEED_OFFSET + seed + i, 0, actions[: ends[i], i], max_humans, max_obstacles)
        for t, expected in enumerate(ref):
            for key, value in expected.items():
                np.testing.assert_array_equal(seen[t][key][i], value, err_msg=f"env {i}, step {t}, {key}")


def test_render_rgb_array_keeps_the_arena_aspect(wide_file):
    """30 x 12 m arena: frames wider than high, the same shape in every sub-env."""
    envs = gym.make_vec(
        "lrmpc/CrowdNav-v0", num_envs=2, vectorization_mode="sync", scenario=str(wide_file), render_mode="rgb_array"
    )
    envs.reset(seed=0)
    frames = envs.render()
    envs.close()
    w, h = load_scenario(wide_file).arena_size
    assert len(frames) == 2
    height, width, channels = frames[0].shape
    assert channels == 3 and frames[0].dtype == np.uint8
    assert width / height == pytest.approx((w + 2) / (h + 2), rel=0.25)


def _readme_block(marker: str) -> str:
    text = (ROOT / "docs" / "gymnasium.md").read_text()
    after = text[text.index(marker) :]
    match = re.search(r"```python\n(.*?)```", after, re.S)
    assert match is not None, f"no python block after {marker}"
    return match.group(1)


def test_readme_ppo_quick_start_runs_a_few_hundred_steps(tmp_path, monkeypatch):
    pytest.importorskip("stable_baselines3")
    code = _readme_block("<!-- quick start: PPO -->")
    assert "total_timesteps=200_000" in code
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(
        compile(code.replace("total_timesteps=200_000", "total_timesteps=256"), "docs/gymnasium.md", "exec"), namespace
    )
    model = namespace["model"]
    assert model.num_timesteps >= 256
    assert (tmp_path / "ppo_crowdnav.zip").is_file()
    action, _ = model.predict(namespace["envs"].reset(), deterministic=True)
    assert action.shape == (4, 2)
