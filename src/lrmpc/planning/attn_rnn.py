"""``attn-rnn``: the learned AttnRNN baseline (CrowdNav++ policy, Liu et al. ICRA 2023) as a Planner.

Loads the weights shipped in the package (``lrmpc/models/attn_rnn.pt``, produced by ``lrmpc train-rl``;
the exact command is in ``lrmpc/models/attn_rnn.json``) or a file given as ``weights``. Each decision
builds the network input from the :class:`~lrmpc.sim.types.Observation` with the env's own
:func:`~lrmpc.sim.env.observation_arrays` (so it sees exactly what it was trained on), and takes the
mean action of the Gaussian policy (deterministic). The LSTM state is carried across ``act`` calls and
cleared by ``reset``. torch and sb3-contrib are imported only when the planner is made.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lrmpc.planning.base import Action, ConfiguredPlanner
from lrmpc.sim.types import Observation

SHIPPED_WEIGHTS = "attn_rnn.pt"


_CACHE: dict[tuple, tuple] = {}


def _load(path: Path):
    """``load_weights(path)``, cached per file version: the benchmark makes a planner per episode, and the
    policy itself is stateless (the LSTM state lives in each planner), so planners can share it."""
    from lrmpc.learning.attn_rnn import load_weights

    st = path.stat()
    key = (str(path.resolve()), st.st_mtime_ns, st.st_size)
    if key not in _CACHE:
        _CACHE.clear()
        _CACHE[key] = load_weights(path)
    return _CACHE[key]


def shipped_weights_path() -> Path:
    """Path of the weights shipped in the package (``lrmpc/models/attn_rnn.pt``)."""
    from importlib.resources import files

    return Path(str(files("lrmpc") / "models" / SHIPPED_WEIGHTS))


@dataclass(frozen=True)
class AttnRNNPlannerConfig:
    """``weights``: a weights file of ``lrmpc train-rl`` (``None``: the shipped ones);
    ``torch_threads``: threads torch may use in this process (1 is fastest for this small network
    and keeps parallel benchmark workers from oversubscribing the cores; 0 leaves torch's setting)."""

    weights: str | None = None
    torch_threads: int = 1


class AttnRNNPlanner(ConfiguredPlanner):
    """Learned attention + recurrent policy (``attn-rnn``); explanation: the robot-human attention."""

    Config = AttnRNNPlannerConfig
    name = "attn-rnn"

    def __init__(self, config=None):
        super().__init__(config)
        try:
            import torch

            from lrmpc.learning.attn_rnn import initial_state
        except ImportError as exc:
            raise ImportError(f"attn-rnn needs the learn extra (torch, sb3-contrib): {exc}") from exc
        if self.config.torch_threads > 0:
            torch.set_num_threads(self.config.torch_threads)
        path = Path(self.config.weights) if self.config.weights is not None else shipped_weights_path()
        if not path.is_file():
            raise FileNotFoundError(
                f"attn-rnn weights not found at {path}; train them with "
                "`lrmpc train-rl --steps N --out src/lrmpc/models/attn_rnn.pt` or pass weights=PATH"
            )
        self.weights_path = path
        self.policy, self.arch, self.meta = _load(path)
        self._initial_state = initial_state
        self.reset()

    def reset(self, *, seed: int | None = None) -> None:
        """Clear the recurrent state (the policy is deterministic, so ``seed`` is not needed)."""
        self._state = self._initial_state(self.policy, 1)
        self._start = True

    def act(self, obs: Observation, *, explain: bool = False) -> Action:
        from lrmpc.sim.env import observation_arrays

        arrays = observation_arrays(obs, self.arch.max_humans, self.arch.max_obstacles)
        action, self._state = self.policy.predict(
            arrays, state=self._state, episode_start=np.array([self._start]), deterministic=True
        )
        self._start = False
        velocity = np.asarray(action, dtype=float).reshape(2)
        explanation = {}
        if explain:
            weights = self.policy.features_extractor.last_attention
            if weights is not None:
                h = obs.humans
                order = np.argsort(np.linalg.norm(h.positions - obs.robot.position, axis=1), kind="stable")
                order = order[: self.arch.max_humans]
                explanation = {
                    "attention_positions": h.positions[order].copy(),
                    "attention_weights": weights[0, : len(order)].copy(),
                }
        return Action(velocity=velocity, explanation=explanation)
