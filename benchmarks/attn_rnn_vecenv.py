"""Rollout throughput of the AttnRNN policy in vectorised CrowdNav envs: DummyVecEnv vs SubprocVecEnv.

Measures what PPO's data collection does (policy forward with LSTM state + vectorised env step), without
the PPO update, for a few layouts; prints env steps per second. Usage::

    .venv/bin/python benchmarks/attn_rnn_vecenv.py [--steps 2000]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from lrmpc.learning.attn_rnn import AttnRNNArch, build_policy, initial_state
from lrmpc.learning.rl import make_env_fn
from lrmpc.sim.scenario import SCENARIO_NAMES


def rollout_rate(kind: str, n_envs: int, steps: int) -> float:
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    arch = AttnRNNArch()
    fn = make_env_fn(SCENARIO_NAMES, arch, 0.1)
    venv = SubprocVecEnv([fn] * n_envs, start_method="spawn") if kind == "subproc" else DummyVecEnv([fn] * n_envs)
    policy = build_policy(arch, venv.observation_space, venv.action_space)
    policy.set_training_mode(False)
    venv.seed(0)
    obs = venv.reset()
    state = initial_state(policy, n_envs)
    starts = np.ones(n_envs, bool)
    done_steps = 0
    t0 = time.perf_counter()
    while done_steps < steps:
        actions, state = policy.predict(obs, state=state, episode_start=starts, deterministic=False)
        obs, _, starts, _ = venv.step(actions)
        done_steps += n_envs
    rate = done_steps / (time.perf_counter() - t0)
    venv.close()
    return rate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="env steps per layout")
    args = parser.parse_args()
    torch.set_num_threads(1)
    for kind, n in (("dummy", 2), ("subproc", 2), ("dummy", 8), ("dummy", 32)):
        print(
            f"{kind:8s} n_envs={n:3d}: {rollout_rate(kind, n, args.steps):7.0f} env steps/s (rollout only)", flush=True
        )


if __name__ == "__main__":
    main()
