"""AttnRNN: the CrowdNav++ attention-based interaction-graph policy (Liu et al., ICRA 2023) for our env.

The policy is an sb3-contrib ``RecurrentActorCriticPolicy`` whose features extractor is
:class:`AttnGraphExtractor`; per step (``B`` = batch, ``N`` = ``max_humans``, ``K`` = ``max_obstacles``,
``D`` = ``embed_dim``):

1. robot node: MLP over (unit vector and distance to the goal, velocity, radius, v_max) -> ``B x D``;
2. spatial edges robot->human: MLP over (relative position, relative and absolute velocity, distance,
   constant-velocity predicted relative positions over ``pred_steps`` steps of ``pred_dt``) -> ``B x N x D``;
3. human-human multi-head self-attention over the edges (keys of padded/unsensed humans masked out),
   residual + LayerNorm -> ``B x N x D``;
4. robot-human attention: the robot node queries the humans (masked softmax; no human -> zero vector)
   -> ``B x D``;
5. static obstacles (not in CrowdNav++; our scenarios have them): MLP per obstacle, masked mean -> ``B x O``;
6. features = concat(1, 4, 5) -> the policy's LSTM (the recurrent part; CrowdNav++ uses a GRU, see
   :mod:`lrmpc.learning.rl`) -> actor MLP -> Gaussian over (vx, vy) with a state-independent log-std.
   The critic reads the same features through a linear layer and an MLP (its own LSTM only with
   ``critic_lstm=True``: it doubles the cost of a PPO update, the critic is not used at run time).

Every step is permutation-equivariant (2, 3) or -invariant (4, 5) over the humans, so the action does not
depend on their order, and any number 0..N of sensed humans is handled by the mask.

Weights files (:func:`save_weights` / :func:`load_weights`) are a plain ``torch.save`` of
``{"format", "version", "architecture", "meta", "state_dict"}`` loaded with ``weights_only=True``
(no pickled code); the architecture header rebuilds the policy, and weights that do not fit it raise
:class:`ArchitectureMismatchError`.

This module imports torch and sb3-contrib (the ``learn`` extra); nothing imports it at ``import lrmpc``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

FORMAT = "lrmpc-attn-rnn"
VERSION = 1

GOAL_SCALE = 10.0  # m, input scale of the network (fixed at training)
POSITION_SCALE = 5.0  # m, input scale of the network (fixed at training; other worlds: planning.attn_rnn.TrainingFrame)
VELOCITY_SCALE = 1.0  # m/s


class ArchitectureMismatchError(ValueError):
    """Weights that were saved for another architecture (or a file that is not AttnRNN weights)."""


@dataclass(frozen=True)
class AttnRNNArch:
    """Everything needed to rebuild the policy network (the header of a weights file).

    ``max_humans``/``max_obstacles``: rows of the env observation; ``embed_dim``: width ``D`` of the
    node/edge embeddings; ``heads``: heads of the human-human attention (divides ``embed_dim``);
    ``obstacle_dim``: width of the obstacle embedding; ``pred_steps``/``pred_dt`` (s): the
    constant-velocity predicted positions in the spatial edges; ``lstm_hidden``: LSTM width;
    ``net_arch``: hidden layers of the actor and of the critic heads; ``log_std_init``: initial log-std
    of the Gaussian policy (a learned parameter afterwards); ``critic_lstm``: the critic has its own LSTM
    (else it is an MLP on the features: about half the cost of a PPO update, see :mod:`lrmpc.learning.rl`).
    """

    max_humans: int = 30
    max_obstacles: int = 1
    embed_dim: int = 64
    heads: int = 4
    obstacle_dim: int = 32
    pred_steps: int = 5
    pred_dt: float = 0.25
    lstm_hidden: int = 128
    net_arch: tuple[int, ...] = (128,)
    log_std_init: float = -0.5
    critic_lstm: bool = False

    def __post_init__(self):
        if self.embed_dim % self.heads:
            raise ValueError(f"embed_dim ({self.embed_dim}) must be divisible by heads ({self.heads})")
        object.__setattr__(self, "net_arch", tuple(int(w) for w in self.net_arch))

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["net_arch"] = list(self.net_arch)
        return d

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> AttnRNNArch:
        fields = {f.name for f in dataclasses.fields(cls)}
        unknown = set(data) - fields
        if unknown:
            raise ArchitectureMismatchError(
                f"unknown architecture field(s) {sorted(unknown)} (written by a newer lrmpc?); known: {sorted(fields)}"
            )
        return cls(**data)

    def diff(self, other: AttnRNNArch) -> list[str]:
        """``["field: self_value != other_value", ...]`` for the fields that differ."""
        a, b = self.to_dict(), other.to_dict()
        return [f"{k}: {a[k]!r} != {b[k]!r}" for k in a if a[k] != b[k]]


def _masked_softmax(scores: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Softmax over the last axis where ``mask`` (bool, broadcastable) is True; all-masked rows give zeros."""
    scores = scores.masked_fill(~mask, -1e9)
    return torch.softmax(scores, dim=-1) * mask


class MaskedSelfAttention(nn.Module):
    """Multi-head self-attention over ``B x N x D`` with a key/query mask ``B x N`` (bool)."""

    def __init__(self, dim: int, heads: int):
        super().__init__()
        self.heads, self.head_dim = heads, dim // heads
        self.qkv = nn.Linear(dim, 3 * dim)
        self.out = nn.Linear(dim, dim)

    def forward(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        b, n, d = x.shape
        q, k, v = self.qkv(x).view(b, n, 3, self.heads, self.head_dim).permute(2, 0, 3, 1, 4)  # 3 x B x h x N x d
        scores = q @ k.transpose(-1, -2) / math.sqrt(self.head_dim)  # B x h x N x N
        w = _masked_softmax(scores, mask[:, None, None, :])
        y = (w @ v).transpose(1, 2).reshape(b, n, d)
        return self.out(y) * mask[..., None]


def _mlp(sizes: list[int]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for a, b in zip(sizes[:-1], sizes[1:]):
        layers += [nn.Linear(a, b), nn.ReLU()]
    return nn.Sequential(*layers)


ROBOT_FEATURES = 7
OBSTACLE_FEATURES = 4


def edge_features(pred_steps: int) -> int:
    return 7 + 2 * pred_steps


class AttnGraphExtractor(BaseFeaturesExtractor):
    """Robot node + attention over the humans' spatial edges + obstacles (module docstring, steps 1-5).

    Input: the env's ``Dict`` observation as tensors (``robot`` ``B x 8``, ``humans`` ``B x N x 4``,
    ``humans_mask`` ``B x N``, ``obstacles`` ``B x K x 3``, ``obstacles_mask`` ``B x K``).
    Output: ``B x (2 D + O)``. The absolute robot position (``robot[:, 4:6]``) is not used.
    """

    def __init__(
        self,
        observation_space,
        embed_dim: int = 64,
        heads: int = 4,
        obstacle_dim: int = 32,
        pred_steps: int = 5,
        pred_dt: float = 0.25,
    ):
        super().__init__(observation_space, features_dim=2 * embed_dim + obstacle_dim)
        self.pred_steps, self.pred_dt = int(pred_steps), float(pred_dt)
        self.robot_mlp = _mlp([ROBOT_FEATURES, embed_dim, embed_dim])
        self.edge_mlp = _mlp([edge_features(self.pred_steps), embed_dim, embed_dim])
        self.hh_attention = MaskedSelfAttention(embed_dim, heads)
        self.hh_norm = nn.LayerNorm(embed_dim)
        self.rh_query = nn.Linear(embed_dim, embed_dim)
        self.rh_key = nn.Linear(embed_dim, embed_dim)
        self.rh_value = nn.Linear(embed_dim, embed_dim)
        self.obstacle_mlp = _mlp([OBSTACLE_FEATURES, obstacle_dim, obstacle_dim])
        self.register_buffer("_steps", torch.arange(1, self.pred_steps + 1, dtype=torch.float32) * self.pred_dt)
        self.last_attention: np.ndarray | None = None  # B x N robot-human weights of the last eval-mode call

    def robot_features(self, robot: torch.Tensor) -> torch.Tensor:
        goal = robot[:, 0:2]
        dist = goal.norm(dim=-1, keepdim=True)
        direction = goal / dist.clamp_min(1e-6)
        return torch.cat([direction, dist / GOAL_SCALE, robot[:, 2:4] / VELOCITY_SCALE, robot[:, 6:8]], dim=-1)

    def human_features(self, humans: torch.Tensor, robot_velocity: torch.Tensor) -> torch.Tensor:
        rel_p, rel_v = humans[..., 0:2], humans[..., 2:4]
        v_h = rel_v + robot_velocity[:, None, :]  # the human's own velocity
        pred = rel_p[..., None, :] + self._steps[:, None] * v_h[..., None, :]  # B x N x S x 2
        b, n = humans.shape[:2]
        return torch.cat(
            [
                rel_p / POSITION_SCALE,
                rel_v / VELOCITY_SCALE,
                v_h / VELOCITY_SCALE,
                rel_p.norm(dim=-1, keepdim=True) / POSITION_SCALE,
                pred.reshape(b, n, -1) / POSITION_SCALE,
            ],
            dim=-1,
        )

    def forward(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        robot = obs["robot"]
        h_mask = obs["humans_mask"] > 0.5
        robot_emb = self.robot_mlp(self.robot_features(robot))  # B x D

        edges = self.edge_mlp(self.human_features(obs["humans"], robot[:, 2:4])) * h_mask[..., None]  # B x N x D
        edges = self.hh_norm(edges + self.hh_attention(edges, h_mask)) * h_mask[..., None]
        q = self.rh_query(robot_emb)  # B x D
        scores = (self.rh_key(edges) @ q[..., None]).squeeze(-1) / math.sqrt(q.shape[-1])  # B x N
        w = _masked_softmax(scores, h_mask)
        humans_emb = (w[..., None] * self.rh_value(edges)).sum(dim=1)  # B x D
        if not self.training:
            self.last_attention = w.detach().cpu().numpy()

        o, o_mask = obs["obstacles"], (obs["obstacles_mask"] > 0.5).float()
        centre_dist = o[..., 0:2].norm(dim=-1, keepdim=True)
        o_feat = torch.cat(
            [o[..., 0:2] / POSITION_SCALE, o[..., 2:3], (centre_dist - o[..., 2:3]) / POSITION_SCALE], -1
        )
        o_emb = self.obstacle_mlp(o_feat) * o_mask[..., None]
        obstacles_emb = o_emb.sum(dim=1) / o_mask.sum(dim=1, keepdim=True).clamp_min(1.0)  # B x O
        return torch.cat([robot_emb, humans_emb, obstacles_emb], dim=-1)


# ---------------------------------------------------------------------------------------------- policy
def spaces_for(arch: AttnRNNArch):
    """Observation and action spaces of the env the policy is trained in (the paper's four scenarios)."""
    from lrmpc.sim.env import CrowdNavEnv
    from lrmpc.sim.scenario import SCENARIO_NAMES

    env = CrowdNavEnv(scenarios=list(SCENARIO_NAMES), max_humans=arch.max_humans, max_obstacles=arch.max_obstacles)
    return env.observation_space, env.action_space


def policy_kwargs(arch: AttnRNNArch) -> dict[str, Any]:
    """Keyword arguments of ``RecurrentActorCriticPolicy`` (also ``RecurrentPPO(policy_kwargs=...)``)."""
    return {
        "features_extractor_class": AttnGraphExtractor,
        "features_extractor_kwargs": {
            "embed_dim": arch.embed_dim,
            "heads": arch.heads,
            "obstacle_dim": arch.obstacle_dim,
            "pred_steps": arch.pred_steps,
            "pred_dt": arch.pred_dt,
        },
        "lstm_hidden_size": arch.lstm_hidden,
        "n_lstm_layers": 1,
        "shared_lstm": False,
        "enable_critic_lstm": arch.critic_lstm,
        "net_arch": {"pi": list(arch.net_arch), "vf": list(arch.net_arch)},
        "log_std_init": arch.log_std_init,
    }


def build_policy(arch: AttnRNNArch, observation_space=None, action_space=None):
    """A fresh (randomly initialised) policy of architecture ``arch`` on the CPU."""
    from sb3_contrib.common.recurrent.policies import RecurrentActorCriticPolicy

    if observation_space is None or action_space is None:
        observation_space, action_space = spaces_for(arch)
    return RecurrentActorCriticPolicy(observation_space, action_space, lambda _: 0.0, **policy_kwargs(arch))


def _atomic_torch_save(obj, path: Path) -> None:
    from lrmpc.io import write_atomic

    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, lambda f: torch.save(obj, f))


def save_weights(path: str | Path, policy, arch: AttnRNNArch, meta: dict[str, Any] | None = None) -> Path:
    """Write the policy's ``state_dict`` with its architecture header (atomically). ``meta``: plain data."""
    path = Path(path)
    state = {k: v.detach().cpu().clone() for k, v in policy.state_dict().items()}
    _atomic_torch_save(
        {"format": FORMAT, "version": VERSION, "architecture": arch.to_dict(), "meta": meta or {}, "state_dict": state},
        path,
    )
    return path


def read_weights_file(path: str | Path) -> dict[str, Any]:
    """The raw content of a weights file (``weights_only=True``), with its format checked."""
    try:
        data = torch.load(Path(path), map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise
    except Exception as exc:  # unpickling errors of a file that is not ours
        raise ArchitectureMismatchError(
            f"{path}: not an AttnRNN weights file ({exc.__class__.__name__}: {exc})"
        ) from exc
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ArchitectureMismatchError(f"{path}: not an AttnRNN weights file (format {FORMAT!r} expected)")
    if data.get("version") != VERSION:
        raise ArchitectureMismatchError(f"{path}: weights format version {data.get('version')!r}, expected {VERSION}")
    return data


def load_state(policy, state_dict: dict[str, torch.Tensor], arch: AttnRNNArch, source: str) -> None:
    """``policy.load_state_dict(state_dict)`` with a clear error when the tensors do not fit."""
    own = policy.state_dict()
    missing = sorted(set(own) - set(state_dict))
    extra = sorted(set(state_dict) - set(own))
    shapes = [
        f"{k}: {tuple(state_dict[k].shape)} in the file, {tuple(own[k].shape)} in the policy"
        for k in own
        if k in state_dict and tuple(state_dict[k].shape) != tuple(own[k].shape)
    ]
    if missing or extra or shapes:
        parts = []
        if shapes:
            parts.append(f"{len(shapes)} tensor shape(s) differ, e.g. {shapes[0]}")
        if missing:
            parts.append(f"missing tensors {missing[:3]}{'...' if len(missing) > 3 else ''}")
        if extra:
            parts.append(f"unexpected tensors {extra[:3]}{'...' if len(extra) > 3 else ''}")
        raise ArchitectureMismatchError(
            f"{source}: the weights do not fit the AttnRNN architecture {arch.to_dict()}: {'; '.join(parts)}"
        )
    policy.load_state_dict(state_dict)


def load_weights(path: str | Path, expected: AttnRNNArch | None = None):
    """``(policy, arch, meta)`` from a weights file; the policy is in eval mode on the CPU.

    ``expected``: the architecture the caller needs; a file with another one raises
    :class:`ArchitectureMismatchError` naming the differing fields (as do weights that do not fit their header).
    """
    data = read_weights_file(path)
    arch = AttnRNNArch.from_dict(dict(data["architecture"]))
    if expected is not None and expected != arch:
        raise ArchitectureMismatchError(
            f"{path}: weights are for another AttnRNN architecture ({'; '.join(arch.diff(expected))} expected)"
        )
    policy = build_policy(arch)
    load_state(policy, data["state_dict"], arch, str(path))
    policy.set_training_mode(False)
    return policy, arch, dict(data.get("meta") or {})


def initial_state(policy, n: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Zero LSTM state ``(h, c)`` of shape ``(layers, n, hidden)`` for ``policy.predict``."""
    shape = policy.lstm_hidden_state_shape
    return np.zeros((shape[0], n, shape[2]), np.float32), np.zeros((shape[0], n, shape[2]), np.float32)
