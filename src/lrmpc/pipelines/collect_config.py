"""What ``lrmpc collect`` records (:class:`CollectConfig`), its defaults, and the training-seed rule
(the benchmark's evaluation seed 0 is never collected on); :mod:`lrmpc.pipelines.collect` runs it."""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from pathlib import Path

from lrmpc.checks import ConfigError, integer_at_least, one_of, positive, require
from lrmpc.learning.features import FEATURE_VERSION, SUPPORTED_VERSIONS, feature_schema
from lrmpc.planning.outcome_labels import COLLISION_LABEL, OutcomeConfig, RolloutScore

#: The benchmark's evaluation seed: never collect training data on it.
EVALUATION_SEED = 0
DEFAULT_TRAINING_SEED = 1
#: episodes per scenario and the sample cap of the paper-sized dataset (about 40k samples, Sec. IV-A)
DEFAULT_EPISODES = 22
DEFAULT_MAX_SAMPLES = 40_000
GROUP_STRIDE = 1_000_000


class CollectError(ValueError):
    """Bad collection options (one line)."""


#: Who can drive the robot while collecting (``CollectConfig.driver``).
DRIVERS = ("hr-mpc", "lr-mpc")


@dataclass(frozen=True)
class CollectConfig:
    """What one episode records. ``labels``: ``"heuristic"``, ``"rollout"`` or ``"hindsight"``;
    ``candidates_per_step`` (0 = all); ``collision_label``: the label of a colliding candidate (and the cap of all labels);
    ``guide``: HR-MPC's guide while collecting; ``rollout_horizon_s``: the look-ahead of rollout and
    hindsight labels; ``rollout``: the rollout label's weights;
    ``max_steps``: stop an episode after this many decisions (None: run it to its end);
    ``driver``: who drives the robot, ``"hr-mpc"`` (the paper) or ``"lr-mpc"`` with the PENN
    ``driver_checkpoint`` (None: the shipped one), so that the data covers the states the learned
    planner itself visits (DAgger, Ross et al. 2011); the labels are the same either way.
    ``paper_setup``: the driver in the paper's set-up (its registry ``paper_options``, e.g. the
    paper's MPC cost), as ``lrmpc reproduce`` collects. ``feature_version``: the feature schema
    version written (one of :data:`~lrmpc.learning.features.SUPPORTED_VERSIONS`)."""

    labels: str = "heuristic"
    candidates_per_step: int = 4
    collision_label: float = COLLISION_LABEL
    guide: str = "multi-rrt"
    rollout_horizon_s: float = 2.0
    rollout: RolloutScore = field(default_factory=RolloutScore)
    max_steps: int | None = None
    driver: str = "hr-mpc"
    driver_checkpoint: str | None = None
    outcome: OutcomeConfig = field(default_factory=OutcomeConfig)
    paper_setup: bool = False
    feature_version: int = FEATURE_VERSION

    def __post_init__(self):
        from lrmpc.learning.dataset import LABEL_KINDS

        one_of(self, "driver", DRIVERS)
        if self.driver_checkpoint is not None:
            require(self, "driver_checkpoint", self.driver == "lr-mpc", "given only with driver 'lr-mpc'")
            object.__setattr__(self, "driver_checkpoint", os.fspath(self.driver_checkpoint))
            require(self, "driver_checkpoint", Path(self.driver_checkpoint).is_file(), "an existing file")
        one_of(self, "feature_version", SUPPORTED_VERSIONS)
        if isinstance(self.rollout, dict):
            object.__setattr__(self, "rollout", RolloutScore(**self.rollout))
        if isinstance(self.outcome, dict):
            object.__setattr__(self, "outcome", OutcomeConfig(**self.outcome))
        one_of(self, "labels", LABEL_KINDS)
        integer_at_least(self, 0, "candidates_per_step")
        positive(self, "collision_label", "rollout_horizon_s")
        integer_at_least(self, 1, "max_steps", optional=True)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @property
    def schema(self) -> dict:
        """The feature schema of the samples (:func:`~lrmpc.learning.features.feature_schema`)."""
        return feature_schema(version=self.feature_version)


def check_training_seed(seed: int) -> None:
    """Refuse the evaluation seed (and negative seeds) with one clear message."""
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError("collect", "seed", "an integer >= 1", seed)
    if seed == EVALUATION_SEED:
        raise CollectError(
            f"seed {EVALUATION_SEED} is the evaluation seed (the benchmark's); collect training data "
            f"on another seed (default {DEFAULT_TRAINING_SEED})"
        )
