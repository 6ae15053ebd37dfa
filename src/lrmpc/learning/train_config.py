"""The PENN training recipe's settings (:class:`TrainConfig`), apart from :mod:`lrmpc.learning.train`
so that reading its defaults (the ``lrmpc train-risk`` options) does not import torch."""

from __future__ import annotations

from dataclasses import dataclass

from lrmpc.checks import in_interval, integer_at_least, non_negative, positive


@dataclass(frozen=True)
class TrainConfig:
    """Training recipe (:mod:`lrmpc.learning.train`); ``val_fraction`` of the samples (or groups) validate."""

    lr: float = 1e-4
    batch_size: int = 256
    max_epochs: int = 1000
    patience: int = 10
    lr_factor: float = 0.5
    lr_patience: int = 5
    input_noise: float = 0.05
    val_fraction: float = 0.1
    bootstrap: bool = False
    beta_nll: float = 0.0
    rank_weight: float = 0.0
    rank_temperature: float = 5.0
    stream_rows: int | None = None
    seed: int = 0

    def __post_init__(self):
        in_interval(self, "val_fraction", 0.0, 1.0, open_low=True, open_high=True)
        integer_at_least(self, 1, "batch_size", "max_epochs", "patience", "lr_patience")
        positive(self, "lr", "rank_temperature")
        in_interval(self, "lr_factor", 0.0, 1.0, open_low=True, open_high=True)
        non_negative(self, "input_noise", "rank_weight")
        in_interval(self, "beta_nll", 0.0, 1.0)
        if self.rank_weight > 0 and self.bootstrap:
            raise ValueError("rank_weight > 0 needs whole decisions in a batch: it cannot be combined with bootstrap")
        if self.stream_rows is not None and (self.stream_rows < self.batch_size or self.bootstrap or self.rank_weight):
            raise ValueError(
                f"stream_rows must be >= batch_size ({self.batch_size}) and cannot be combined with bootstrap "
                f"or the ranking term, got {self.stream_rows}"
            )
