"""The recipe of the flagship's PENN (``lr-mpc``'s ``penn_outcome.pt``): two outcome-label collections
(three with ``obstacle_worlds``) and one training, the three commands of
``src/lrmpc/models/penn_outcome.md`` as one function.

1. the paper's four scenarios: HR-MPC driving on training seed ``seed``, every candidate of every
   decision, ``rollouts`` tracking-controller rollouts each (``lrmpc collect --labels outcome``),
   which keep off the static obstacles as the driver's DCBF-MPC does (``avoid_obstacles``,
   ``--rollout-avoid-obstacles``; ``docs/studies/obstacle-dawdling.md``);
2. optionally, training obstacle worlds (``obstacle_worlds``; none in the shipped recipe), collected
   as step 1;
3. recorded crowds (``recorded_scenes``: scenario files of ``crowd.model: replay``): one
   DCBF-filtered rollout per candidate (a recording has one future);
4. ``lrmpc train-risk`` on all of them together (Adam ``lr``, ``batch_size``, early stopping after
   ``patience`` epochs without a validation gain, at most ``max_epochs``), the aleatoric filter's
   tail level ``cvar_eps`` in the checkpoint's thresholds (the others by the validation rule of
   :mod:`lrmpc.learning.thresholds`).

``lrmpc reproduce --train-flagship`` runs it as the stage ``flagship`` (the artefact's ``produced_by``),
so that the benchmark's ``lr-mpc`` row uses the PENN trained in that run.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

#: the recorded scenes of the shipped model, relative to the repository root
RECORDED_SCENES = tuple(
    f"docs/scenarios/eth-ucy-{name}.yaml"
    for name in ("biwi_eth", "biwi_hotel", "crowds_zara01", "crowds_zara02", "students001")
)


#: training worlds with several obstacles of several sizes (never evaluated on), relative to the
#: repository root: for ``FlagshipRecipe.obstacle_worlds``, which the shipped recipe leaves empty
OBSTACLE_WORLDS = tuple(f"docs/scenarios/train-obstacles-{name}.yaml" for name in ("diagonal", "antidiagonal"))


class FlagshipError(ValueError):
    """The recipe cannot run (a recorded scene is missing, a collection failed): one line."""


@dataclass(frozen=True)
class FlagshipRecipe:
    """The flagship PENN's data and training (module docstring). ``paper_episodes`` and
    ``recorded_episodes`` per scenario on training ``seed`` (never the evaluation seed 0);
    ``avoid_obstacles``: the rollouts keep off the static obstacles (False: the earlier labels);
    ``recorded_scenes`` and ``obstacle_worlds``: scenario files, relative to the working directory
    (empty: none, a different model); ``paper_scenarios``: the simulated scenarios (``"all"``: the
    paper's four); ``max_steps``: decisions per episode (None: whole episodes; for quick checks);
    ``train_seed`` seeds the split, initialisation and noise; ``feature_version``: the feature schema
    (:data:`lrmpc.learning.features.SUPPORTED_VERSIONS`); ``cvar_eps``: the aleatoric filter's tail
    level (the paper's 0.1 rejects most moves near an obstacle, where this model's spread is wide).
    ``obstacle_worlds`` (e.g. :data:`OBSTACLE_WORLDS`) and ``feature_version=6`` made a model that
    moves better around obstacles but collides more among crossing crowds
    (``docs/studies/obstacle-dawdling.md``), so the shipped recipe keeps neither."""

    seed: int = 1
    paper_scenarios: str = "all"
    paper_episodes: int = 12
    rollouts: int = 4
    obstacle_worlds: tuple[str, ...] = ()
    recorded_scenes: tuple[str, ...] = RECORDED_SCENES
    recorded_episodes: int = 24
    lr: float = 1e-3
    batch_size: int = 1024
    max_epochs: int = 40
    patience: int = 4
    avoid_obstacles: bool = True
    feature_version: int = 5
    cvar_eps: float = 0.3
    max_steps: int | None = None
    train_seed: int = 0

    def __post_init__(self):
        from lrmpc.checks import in_interval, integer_at_least, one_of, positive, require
        from lrmpc.learning.features import SUPPORTED_VERSIONS

        object.__setattr__(self, "recorded_scenes", tuple(self.recorded_scenes))
        object.__setattr__(self, "obstacle_worlds", tuple(self.obstacle_worlds))
        require(self, "seed", self.seed != 0, "a training seed, not the evaluation seed 0")
        integer_at_least(self, 1, "paper_episodes", "rollouts", "recorded_episodes", "batch_size", "max_epochs")
        integer_at_least(self, 1, "patience")
        integer_at_least(self, 1, "max_steps", optional=True)
        positive(self, "lr")
        in_interval(self, "cvar_eps", 0.0, 1.0, open_low=True, open_high=True)
        one_of(self, "feature_version", SUPPORTED_VERSIONS)

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["recorded_scenes"] = list(self.recorded_scenes)
        d["obstacle_worlds"] = list(self.obstacle_worlds)
        return d

    def check_scenes(self) -> None:
        """A missing scenario file (recorded scene or obstacle world) is a :class:`FlagshipError` naming it."""
        for kind, files in (("recorded scene", self.recorded_scenes), ("obstacle world", self.obstacle_worlds)):
            for scene in files:
                if not Path(scene).is_file():
                    raise FlagshipError(
                        f"{kind} {scene} not found (run from the repository root, or give other scenario files)"
                    )


def _collect_config(controller: str, rollouts: int, max_steps: int | None, avoid_obstacles: bool, version: int):
    from lrmpc.pipelines.collect import CollectConfig
    from lrmpc.planning.outcome_labels import OutcomeConfig

    return CollectConfig(
        labels="outcome",
        candidates_per_step=0,
        max_steps=max_steps,
        feature_version=version,
        outcome=OutcomeConfig(controller=controller, n_rollouts=rollouts, avoid_obstacles=avoid_obstacles),
    )


def build_flagship(
    out: Path,
    recipe: FlagshipRecipe | None = None,
    *,
    workers: int = 1,
    backend: str = "local",
    log: Callable[[str], None] = lambda _: None,
    on_epoch: Callable[[dict], None] | None = None,
):
    """Collect both datasets into ``out.parent`` and train the PENN ``out`` (its curves beside it);
    returns the :class:`~lrmpc.pipelines.train_risk.TrainedRisk`. Finished collection episodes are
    reused when it is run again (``lrmpc collect``'s shards)."""
    from lrmpc.learning.dataset import load_dataset, merge_datasets
    from lrmpc.learning.train import TrainConfig
    from lrmpc.pipelines.collect import collect
    from lrmpc.pipelines.train_risk import train_risk

    recipe = recipe or FlagshipRecipe()
    recipe.check_scenes()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    r = recipe
    paper = _collect_config("track", r.rollouts, r.max_steps, r.avoid_obstacles, r.feature_version)
    parts = [("paper", r.paper_scenarios, r.paper_episodes, paper)]
    if r.obstacle_worlds:
        parts.append(("obstacles", ",".join(r.obstacle_worlds), r.paper_episodes, paper))
    if r.recorded_scenes:
        recorded = _collect_config("dcbf", 1, r.max_steps, r.avoid_obstacles, r.feature_version)
        parts.append(("recorded", ",".join(r.recorded_scenes), r.recorded_episodes, recorded))
    paths = []
    for name, scenarios, episodes, config in parts:
        res = collect(
            out.parent / f"outcome-{name}.npz",
            scenarios=scenarios,
            episodes=episodes,
            seed=recipe.seed,
            config=config,
            max_samples=None,
            backend=backend,
            workers=workers,
        )
        if res.errors:
            raise FlagshipError(f"collect ({name}): {res.failure_summary()}")
        log(f"flagship: {res.samples} {name} candidates from {res.episodes} episode(s) in {res.wall_s:.0f} s")
        paths.append(res.path)
    sources = [load_dataset(p) for p in paths]
    data = merge_datasets(sources, [p.name for p in paths]) if len(sources) > 1 else sources[0]
    config = TrainConfig(
        lr=recipe.lr,
        batch_size=recipe.batch_size,
        max_epochs=recipe.max_epochs,
        patience=recipe.patience,
        seed=recipe.train_seed,
    )
    return train_risk(
        data, out, config=config, threads=1, cvar_eps=r.cvar_eps, data_path=[p.name for p in paths], on_epoch=on_epoch
    )
