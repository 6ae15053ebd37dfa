"""``attn-rnn`` planner: lazy torch import, same input as the env, determinism, recurrent state, registry."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import numpy as np
import pytest

from lrmpc.sim.scenario import builtin_scenario
from lrmpc.sim.simulator import CrowdSim
from lrmpc.sim.types import HumanArrays, Observation


def test_registry_and_module_import_do_not_import_torch():
    code = (
        "import sys, lrmpc, lrmpc.planning.registry as r, lrmpc.planning.attn_rnn;"
        "assert 'attn-rnn' in r.PLANNERS; assert 'torch' not in sys.modules, 'torch imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


torch = pytest.importorskip("torch")
pytest.importorskip("sb3_contrib")

from lrmpc.learning.attn_rnn import AttnRNNArch, build_policy, save_weights  # noqa: E402
from lrmpc.planning.attn_rnn import AttnRNNPlanner, AttnRNNPlannerConfig, shipped_weights_path  # noqa: E402

SMALL = AttnRNNArch(max_humans=8, embed_dim=16, heads=2, obstacle_dim=8, lstm_hidden=16, net_arch=(16,))


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    torch.manual_seed(1)
    path = tmp_path_factory.mktemp("w") / "small.pt"
    save_weights(path, build_policy(SMALL), SMALL)
    return str(path)


def _obs(n_humans: int, seed: int = 0) -> Observation:
    sim = CrowdSim(builtin_scenario("obstacle-unaware"), seed=seed, episode=0)
    obs = sim.observe()
    rng = np.random.default_rng(seed)
    p = obs.robot.position + rng.uniform(-3, 3, (n_humans, 2))
    v = rng.uniform(-1, 1, (n_humans, 2))
    humans = HumanArrays(p, v, np.full(n_humans, 0.3), np.arange(n_humans))
    return dataclasses.replace(obs, humans=humans)


@pytest.mark.parametrize("n_humans", [0, 1, 8, 12])
def test_act_with_any_number_of_humans(weights, n_humans):
    planner = AttnRNNPlanner(AttnRNNPlannerConfig(weights=weights))
    action = planner.act(_obs(n_humans), explain=True)
    assert action.velocity.shape == (2,) and np.all(np.isfinite(action.velocity))
    assert np.all(np.abs(action.velocity) <= 1.0)
    assert len(action.explanation["attention_weights"]) == min(n_humans, SMALL.max_humans)
    if n_humans:
        assert action.explanation["attention_weights"].sum() == pytest.approx(1.0, abs=1e-5)


def test_deterministic_recurrent_and_reset(weights):
    obs = _obs(5)
    a, b = AttnRNNPlanner(AttnRNNPlannerConfig(weights=weights)), AttnRNNPlanner(AttnRNNPlannerConfig(weights=weights))
    a.reset(seed=3)  # the seed of the Multi-RRT guide (the scene has an obstacle)
    b.reset(seed=3)
    first = a.act(obs).velocity
    np.testing.assert_array_equal(b.act(obs).velocity, first)  # deterministic
    second = a.act(obs).velocity
    assert not np.allclose(second, first)  # the LSTM state carried over changes the decision
    a.reset(seed=3)
    np.testing.assert_array_equal(a.act(obs).velocity, first)  # reset clears it


def test_permuting_the_humans_does_not_change_the_action(weights):
    obs = _obs(6, seed=4)
    perm = np.random.default_rng(0).permutation(6)
    h = obs.humans
    permuted = dataclasses.replace(
        obs, humans=HumanArrays(h.positions[perm], h.velocities[perm], h.radii[perm], h.ids[perm])
    )
    planner = AttnRNNPlanner(AttnRNNPlannerConfig(weights=weights))
    planner.reset(seed=1)
    first = planner.act(obs).velocity
    planner.reset(seed=1)
    np.testing.assert_allclose(planner.act(permuted).velocity, first, atol=1e-6)


def test_planner_input_is_the_env_observation():
    """The planner's network input from ``sim.observe()`` equals the env's observation of the same episode."""
    from lrmpc.sim.env import CrowdNavEnv, observation_arrays

    env = CrowdNavEnv(scenarios=["obstacle-aware", "free-unaware"], seed_offset=0)
    obs, info = env.reset(seed=0)
    sim = CrowdSim(env.scenario, seed=0, episode=0)
    for _ in range(5):
        mine = observation_arrays(sim.observe(), env.max_humans, env.max_obstacles)
        for key in obs:
            np.testing.assert_array_equal(mine[key], obs[key], err_msg=key)
        obs, *_ = env.step(np.array([0.5, 0.5]))
        sim.step(np.array([0.5, 0.5]))


def test_runs_an_episode(weights):
    from lrmpc.eval.episode import run_episode

    scenario = builtin_scenario("free-aware").replace(time_limit=5.0)
    trace = run_episode(AttnRNNPlanner(AttnRNNPlannerConfig(weights=weights)), scenario, seed=0, episode=0)
    assert trace.outcome in ("success", "collision", "timeout") and trace.n_steps >= 1


def test_missing_weights_say_how_to_train(tmp_path):
    with pytest.raises(FileNotFoundError, match="lrmpc train-rl"):
        AttnRNNPlanner(AttnRNNPlannerConfig(weights=str(tmp_path / "none.pt")))


@pytest.mark.skipif(not shipped_weights_path().is_file(), reason="no shipped attn_rnn.pt yet")
def test_shipped_weights_load_through_the_registry():
    from lrmpc.planning.registry import make_planner

    planner = make_planner("attn-rnn")
    assert planner.name == "attn-rnn" and planner.meta.get("timesteps", 0) > 0
    assert planner.act(_obs(3)).velocity.shape == (2,)


def test_auto_guide_only_where_there_are_static_obstacles(weights):
    from lrmpc.planning.risk_mpc import MultiRRTGuide
    from lrmpc.sim.types import StaticObstacles

    with_obstacle = _obs(3)
    free = dataclasses.replace(with_obstacle, obstacles=StaticObstacles())
    planner = AttnRNNPlanner(AttnRNNPlannerConfig(weights=weights))
    planner.reset(seed=2)
    planner.act(free)
    assert planner._guide is None  # the policy is given the goal, as in the paper
    planner.reset(seed=2)
    planner.act(with_obstacle)
    assert isinstance(planner._guide, MultiRRTGuide)
    paper = AttnRNNPlanner(AttnRNNPlannerConfig(weights=weights, guide="none", safety_filter=False))
    paper.reset(seed=2)
    free_plain = AttnRNNPlanner(AttnRNNPlannerConfig(weights=weights))
    free_plain.reset(seed=2)
    # without obstacles the defaults give the paper baseline's command exactly
    np.testing.assert_array_equal(free_plain.act(free).velocity, paper.act(free).velocity)
