"""Learning: the risk features and dataset, the PENN ensemble and its training (paper Sec. III.B, IV.A).

Importing this package is cheap: it imports no torch. The modules that need torch
(:mod:`lrmpc.learning.penn`, :mod:`lrmpc.learning.train`) import it themselves, lazily.

- :mod:`lrmpc.learning.features`: the versioned per-candidate feature vector (numpy only).
- :mod:`lrmpc.learning.dataset`: the ``.npz`` risk dataset with JSON metadata (numpy only).
- :mod:`lrmpc.learning.penn`: the probabilistic ensemble network, checkpoints (torch).
- :mod:`lrmpc.learning.train`: training exactly as Sec. IV-A, learning curves (torch).
- :mod:`lrmpc.learning.attn_rnn`, :mod:`lrmpc.learning.rl`: the AttnRNN baseline policy and its
  PPO training (torch, stable-baselines3).

The uncertainty filters that consume PENN predictions live in :mod:`lrmpc.risk.filters`.
"""
