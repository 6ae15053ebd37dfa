"""Training the AttnRNN policy with PPO (sb3-contrib ``RecurrentPPO``) in ``lrmpc/CrowdNav-v0``.

Why RecurrentPPO: it expresses the whole CrowdNav++ policy (custom attention features extractor ->
recurrent cell on the robot node -> Gaussian actor / critic heads) and handles the recurrent-state
bookkeeping of PPO (sequence minibatches, state resets at episode starts), which is the error-prone
part of writing recurrent PPO by hand. Its recurrent cell is hard-wired to ``nn.LSTM`` (its rollout
buffer stores ``(h, c)`` pairs); CrowdNav++ uses a GRU. An LSTM is a gated RNN of the same family
with one more gate and a cell state; swapping the cell would mean re-implementing the policy, the
buffer and the algorithm, so we accept the LSTM and say so.

Files of a run (``run_dir``): ``checkpoint.pt`` (resumable: policy + optimizer state, timesteps,
history, configs; ``weights_only``-loadable), ``history.json``, ``learning_curve.png``, ``best.pt``
(the weights with the best periodic-evaluation success rate); ``out`` gets the final weights.

Seeds: training envs use the env's default ``seed_offset`` (far from evaluation seed 0) with seeds
``seed + timesteps_at_start + i``; the periodic evaluation runs fixed episodes of CrowdSim seed
``TRAIN_SEED_OFFSET + eval_seed`` (a training-side seed, never the benchmark's seed 0).
"""

from __future__ import annotations

import dataclasses
import json
import pickle
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
import torch

from lrmpc.learning.attn_rnn import (
    ArchitectureMismatchError,
    AttnRNNArch,
    _atomic_torch_save,
    initial_state,
    load_state,
    policy_kwargs,
    save_weights,
)
from lrmpc.learning.rl_files import plot_curve, write_json, write_model_card  # noqa: F401  (re-exported)
from lrmpc.sim.env import TRAIN_SEED_OFFSET, CrowdNavEnv
from lrmpc.sim.scenario import SCENARIO_NAMES, ScenarioConfig, load_scenario

CHECKPOINT_FORMAT = "lrmpc-attn-rnn-checkpoint"


@dataclass(frozen=True)
class TrainConfig:
    """PPO and run settings (defaults are the ones used for the shipped weights).

    ``scenarios``: names/paths mixed uniformly per episode (default: the paper's four);
    ``n_envs`` envs in a ``vec_env`` (``"dummy"``: one process; ``"subproc"``: one process each);
    PPO: ``n_steps`` per env and rollout, ``batch_size``, ``n_epochs``, ``learning_rate``, ``gamma``,
    ``gae_lambda``, ``clip_range``, ``ent_coef``, ``vf_coef``, ``max_grad_norm``; ``reward_scale``
    multiplies the env reward for PPO only (returns are logged unscaled); ``torch_threads`` per process;
    ``eval_every`` timesteps, ``eval_episodes`` per scenario (deterministic), ``eval_seed``;
    ``checkpoint_every`` timesteps; ``log_every`` timesteps between progress lines.
    """

    scenarios: tuple[str, ...] = SCENARIO_NAMES
    n_envs: int = 32
    vec_env: str = "dummy"
    n_steps: int = 16
    batch_size: int = 256
    n_epochs: int = 5
    learning_rate: float = 3e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    reward_scale: float = 0.1
    seed: int = 0
    torch_threads: int = 1
    eval_every: int = 100_000
    eval_episodes: int = 8
    eval_seed: int = 100_000_000
    checkpoint_every: int = 25_000
    log_every: int = 20_000

    def __post_init__(self):
        object.__setattr__(self, "scenarios", tuple(str(s) for s in self.scenarios))
        if self.vec_env not in ("dummy", "subproc"):
            raise ValueError(f"vec_env must be 'dummy' or 'subproc', got {self.vec_env!r}")
        if self.n_envs < 1:
            raise ValueError(f"n_envs must be >= 1, got {self.n_envs}")

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["scenarios"] = list(self.scenarios)
        return d


class ScaleReward(gymnasium.RewardWrapper):
    """Multiply the reward by a constant (PPO's value targets stay O(1))."""

    def __init__(self, env, scale: float):
        super().__init__(env)
        self.scale = float(scale)

    def reward(self, reward):
        return reward * self.scale


class EpisodeStats(gymnasium.Wrapper):
    """At the end of an episode, ``info["train_episode"] = {"r": return, "l": steps, "outcome": ...}``.

    (SB3's ``Monitor`` writes ``info["episode"]``, which the env already uses for CrowdSim's episode index.)
    """

    def __init__(self, env):
        super().__init__(env)
        self._ret, self._len = 0.0, 0

    def reset(self, **kwargs):
        self._ret, self._len = 0.0, 0
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._ret += float(reward)
        self._len += 1
        if terminated or truncated:
            info = {**info, "train_episode": {"r": self._ret, "l": self._len, "outcome": info.get("outcome")}}
        return obs, reward, terminated, truncated, info


def _scenario_specs(specs: Sequence[str | ScenarioConfig]) -> list[ScenarioConfig]:
    return [s if isinstance(s, ScenarioConfig) else load_scenario(s) for s in specs]


def make_env_fn(
    scenarios: Sequence[str | ScenarioConfig], arch: AttnRNNArch, reward_scale: float
) -> Callable[[], gymnasium.Env]:
    """A picklable env factory: :class:`EpisodeStats` (unscaled returns) + reward scaling around ``CrowdNavEnv``."""
    specs = _scenario_specs(scenarios)

    def make():
        env = CrowdNavEnv(scenarios=specs, max_humans=arch.max_humans, max_obstacles=arch.max_obstacles)
        return ScaleReward(EpisodeStats(env), reward_scale)

    return make


def evaluate_policy_sr(
    policy,
    scenarios: Sequence[str | ScenarioConfig],
    arch: AttnRNNArch,
    *,
    episodes: int,
    seed: int,
    seed_offset: int = TRAIN_SEED_OFFSET,
) -> dict[str, dict[str, float]]:
    """Deterministic episodes of each scenario: ``{scenario: {"success", "collision", "timeout", "steps"}}``.

    Episode ``k`` of scenario ``s`` is ``CrowdSim(s, seed=seed_offset + seed, episode=k)``; all episodes
    of all scenarios run in lock-step as one batch through the policy.
    """
    from lrmpc.sim.env import observation_arrays
    from lrmpc.sim.simulator import CrowdSim

    specs = _scenario_specs(scenarios)
    sims = [CrowdSim(s, seed=seed_offset + seed, episode=k) for s in specs for k in range(episodes)]
    n = len(sims)
    state = initial_state(policy, n)
    starts = np.ones(n, bool)
    steps = np.zeros(n, int)
    while any(sim.outcome is None for sim in sims):
        obs = [observation_arrays(sim.observe(), arch.max_humans, arch.max_obstacles) for sim in sims]
        batch = {k: np.stack([o[k] for o in obs]) for k in obs[0]}
        actions, state = policy.predict(batch, state=state, episode_start=starts, deterministic=True)
        starts[:] = False
        for i, sim in enumerate(sims):
            if sim.outcome is None:
                sim.step(np.asarray(actions[i], dtype=float))
                steps[i] += 1
    outcome = [sim.outcome for sim in sims]
    result = {}
    for j, s in enumerate(specs):
        sl = slice(j * episodes, (j + 1) * episodes)
        outs = outcome[sl]
        result[s.name] = {
            "success": outs.count("success") / episodes,
            "collision": outs.count("collision") / episodes,
            "timeout": outs.count("timeout") / episodes,
            "steps": float(np.mean(steps[sl])),
        }
    return result


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """A training checkpoint (``weights_only=True``: a file holding anything but tensors and plain data is
    refused); a corrupt, truncated or foreign file raises :class:`ArchitectureMismatchError` (a ``ValueError``)."""
    try:
        data = torch.load(Path(path), map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise
    except pickle.UnpicklingError as exc:  # refused objects (weights_only), or garbage that is no pickle at all
        raise ArchitectureMismatchError(
            f"{path}: refused: not an AttnRNN training checkpoint (it holds objects other than tensors and "
            f"plain data, or is corrupt)"
        ) from exc
    except Exception as exc:  # corrupt zip archives, truncated files
        first = (str(exc).strip().splitlines() or [""])[0][:200]
        raise ArchitectureMismatchError(
            f"{path}: corrupt or truncated AttnRNN training checkpoint ({type(exc).__name__}: {first})"
        ) from exc
    if not isinstance(data, dict) or data.get("format") != CHECKPOINT_FORMAT:
        raise ArchitectureMismatchError(f"{path}: not an AttnRNN training checkpoint")
    return data


def train(
    steps: int,
    out: str | Path,
    *,
    run_dir: str | Path,
    arch: AttnRNNArch | None = None,
    config: TrainConfig | None = None,
    resume: bool = False,
    max_minutes: float | None = None,
    log: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Train for ``steps`` timesteps in total (counting those of a resumed checkpoint); returns the history.

    ``resume``: continue from ``run_dir/checkpoint.pt`` (its architecture and config are used; a
    different ``arch`` given here raises :class:`ArchitectureMismatchError`). ``max_minutes``: wall-clock
    budget of this call; training stops cleanly at the first rollout past it (and writes all outputs).
    """
    run_dir, out = Path(run_dir), Path(out)
    run_dir.mkdir(parents=True, exist_ok=True)
    ckpt_path = run_dir / "checkpoint.pt"
    ckpt, arch, config, history = _resumed(ckpt_path, arch, config) if resume else (None, arch, config, None)
    if history is None:
        history = {"train": [], "eval": [], "wall_s": 0.0, "segments": []}
    arch = arch or AttnRNNArch()
    config = config or TrainConfig()
    start_steps = int(ckpt["num_timesteps"]) if ckpt else 0
    if steps <= start_steps:
        log(f"already at {start_steps} >= {steps} timesteps; nothing to do")
        return history

    torch.set_num_threads(config.torch_threads)
    venv, model = _ppo(config, arch, start_steps)
    if ckpt is not None:
        load_state(model.policy, ckpt["policy"], arch, str(ckpt_path))
        model.policy.optimizer.load_state_dict(ckpt["optimizer"])
        model.num_timesteps = start_steps
    run = _Run(model, arch, config, history, run_dir, ckpt_path, start_steps, steps, log)
    log(
        f"training AttnRNN for {steps} timesteps (from {start_steps}); {config.n_envs} envs ({config.vec_env}); "
        f"scenarios {', '.join(run.eval_names)}; run dir {run_dir}"
    )
    try:
        model.learn(
            total_timesteps=steps - start_steps,
            callback=_progress_callback(run, max_minutes),
            reset_num_timesteps=ckpt is None,
            log_interval=None,
        )
    finally:
        venv.close()
    n = int(model.num_timesteps)
    run.save_checkpoint(n)
    save_weights(out, model.policy, arch, run.meta(n))
    log(f"done: {n} timesteps in {(time.perf_counter() - run.t0) / 60:.1f} min; weights {out}; run dir {run_dir}")
    return history


def _resumed(ckpt_path: Path, arch: AttnRNNArch | None, config: TrainConfig | None):
    """``(checkpoint, architecture, config, history)`` of the run to continue (its own architecture,
    which a different ``arch`` may not replace, and its config unless one is given)."""
    if not ckpt_path.is_file():
        raise FileNotFoundError(f"--resume: no checkpoint at {ckpt_path}")
    ckpt = read_checkpoint(ckpt_path)
    saved_arch = AttnRNNArch.from_dict(dict(ckpt["architecture"]))
    if arch is not None and arch != saved_arch:
        raise ArchitectureMismatchError(
            f"{ckpt_path}: checkpoint is for another architecture ({'; '.join(saved_arch.diff(arch))})"
        )
    saved_cfg = dict(ckpt["config"])
    config = TrainConfig(**saved_cfg) if config is None else config
    return ckpt, saved_arch, config, json.loads(ckpt["history_json"])


def _ppo(config: TrainConfig, arch: AttnRNNArch, start_steps: int):
    """``(vectorised envs, RecurrentPPO)`` of the config (seeded by ``seed + start_steps``)."""
    from sb3_contrib import RecurrentPPO
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    env_fn = make_env_fn(config.scenarios, arch, config.reward_scale)
    vec_cls = SubprocVecEnv if config.vec_env == "subproc" else DummyVecEnv
    vec_kwargs = {"start_method": "spawn"} if config.vec_env == "subproc" else {}
    venv = vec_cls([env_fn] * config.n_envs, **vec_kwargs)
    model = RecurrentPPO(
        "MultiInputLstmPolicy",
        venv,
        learning_rate=config.learning_rate,
        n_steps=config.n_steps,
        batch_size=config.batch_size,
        n_epochs=config.n_epochs,
        gamma=config.gamma,
        gae_lambda=config.gae_lambda,
        clip_range=config.clip_range,
        ent_coef=config.ent_coef,
        vf_coef=config.vf_coef,
        max_grad_norm=config.max_grad_norm,
        policy_kwargs=policy_kwargs(arch),
        seed=config.seed + start_steps,
        device="cpu",
        verbose=0,
    )
    return venv, model


class _Run:
    """One training call's state: the model, its history (with this call's segment), the best
    evaluation so far and the clock; writes checkpoints, logs training points and evaluates."""

    def __init__(self, model, arch, config, history, run_dir: Path, ckpt_path: Path, start_steps, steps, log):
        self.model, self.arch, self.config, self.history = model, arch, config, history
        self.run_dir, self.ckpt_path, self.start_steps, self.steps, self.log = (
            run_dir,
            ckpt_path,
            start_steps,
            steps,
            log,
        )
        self.best_sr = max((p["mean_success"] for p in history["eval"]), default=-1.0)
        self.eval_names = [load_scenario(s).name for s in config.scenarios]
        self.wall0 = float(history.get("wall_s", 0.0))
        self.t0 = time.perf_counter()
        self.segment = {"start_timesteps": start_steps, "started": time.strftime("%Y-%m-%dT%H:%M:%S")}
        history["segments"].append(self.segment)

    def meta(self, timesteps: int) -> dict[str, Any]:
        return {
            "timesteps": int(timesteps),
            "wall_s": round(self.wall0 + time.perf_counter() - self.t0, 1),
            "train_config": self.config.to_dict(),
            "library": "sb3-contrib RecurrentPPO",
        }

    def save_checkpoint(self, timesteps: int) -> None:
        history, model = self.history, self.model
        history["wall_s"] = self.wall0 + time.perf_counter() - self.t0
        self.segment["end_timesteps"] = int(timesteps)
        _atomic_torch_save(
            {
                "format": CHECKPOINT_FORMAT,
                "architecture": self.arch.to_dict(),
                "config": self.config.to_dict(),
                "num_timesteps": int(timesteps),
                "policy": {k: v.detach().cpu().clone() for k, v in model.policy.state_dict().items()},
                "optimizer": model.policy.optimizer.state_dict(),
                "history_json": json.dumps(history),
            },
            self.ckpt_path,
        )
        write_json(history, self.run_dir / "history.json")
        plot_curve(history, self.run_dir / "learning_curve.png")

    def log_training(self, n: int, w: list[dict]) -> None:
        """A training point of the episodes ``w`` finished since the last one, at ``n`` timesteps."""
        point = {
            "timesteps": n,
            "episodes": len(w),
            "return": float(np.mean([e["r"] for e in w])),
            "length": float(np.mean([e["l"] for e in w])),
            "success": sum(e["outcome"] == "success" for e in w) / len(w),
            "collision": sum(e["outcome"] == "collision" for e in w) / len(w),
            "wall_s": self.wall0 + time.perf_counter() - self.t0,
        }
        self.history["train"].append(point)
        elapsed = time.perf_counter() - self.t0
        fps = (n - self.start_steps) / max(elapsed, 1e-9)
        eta = (self.steps - n) / max(fps, 1e-9)
        self.log(
            f"steps {n}/{self.steps} ({100 * n / self.steps:.1f}%)  {fps:.0f} steps/s  eta {eta / 60:.1f} min  "
            f"train: {len(w)} eps, SR {point['success']:.2f}, coll {point['collision']:.2f}, "
            f"return {point['return']:.1f}, len {point['length']:.0f}"
        )

    def evaluate(self, n: int) -> None:
        """The evaluation at ``n`` timesteps; the best policy so far is kept as ``best.pt``."""
        config, names = self.config, self.eval_names
        te = time.perf_counter()
        res = evaluate_policy_sr(
            self.model.policy, config.scenarios, self.arch, episodes=config.eval_episodes, seed=config.eval_seed
        )
        mean_sr = float(np.mean([res[s]["success"] for s in names]))
        self.history["eval"].append({"timesteps": n, "mean_success": mean_sr, "scenarios": res})
        self.log(
            f"eval @ {n}: mean SR {mean_sr:.2f}  "
            + "  ".join(f"{s} {res[s]['success']:.2f}/{res[s]['collision']:.2f}c" for s in names)
            + f"  ({time.perf_counter() - te:.0f} s)"
        )
        if mean_sr >= self.best_sr:
            self.best_sr = mean_sr
            meta = {**self.meta(n), "eval_mean_success": mean_sr}
            save_weights(self.run_dir / "best.pt", self.model.policy, self.arch, meta)


def _progress_callback(run: _Run, max_minutes: float | None):
    """The SB3 callback of a training call: collects finished episodes, stops at the wall-clock
    budget, and at the end of each rollout logs, evaluates and checkpoints on their schedules."""
    from stable_baselines3.common.callbacks import BaseCallback

    config, start = run.config, run.start_steps

    class Progress(BaseCallback):
        def __init__(self):
            super().__init__()
            self.window: list[dict] = []
            self.next_log = (start // config.log_every + 1) * config.log_every
            self.next_eval = (start // config.eval_every + 1) * config.eval_every
            self.next_ckpt = (start // config.checkpoint_every + 1) * config.checkpoint_every

        def _on_step(self) -> bool:
            for info in self.locals["infos"]:
                ep = info.get("train_episode")
                if ep is not None:
                    self.window.append(ep)
            if max_minutes is not None and time.perf_counter() - run.t0 > 60.0 * max_minutes:
                run.log(f"wall-clock budget of {max_minutes} min reached at {self.num_timesteps} timesteps; stopping")
                return False
            return True

        def _on_rollout_end(self) -> None:
            n = self.num_timesteps
            if n >= self.next_log and self.window:
                run.log_training(n, self.window)
                self.window = []
                while self.next_log <= n:
                    self.next_log += config.log_every
            if n >= self.next_eval:
                run.evaluate(n)
                while self.next_eval <= n:
                    self.next_eval += config.eval_every
            if n >= self.next_ckpt:
                run.save_checkpoint(n)
                while self.next_ckpt <= n:
                    self.next_ckpt += config.checkpoint_every

    return Progress()
