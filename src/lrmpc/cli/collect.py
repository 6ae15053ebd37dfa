"""``lrmpc collect --episodes E --seed S --out data/risk.npz [--labels heuristic|rollout|hindsight|outcome]``: the PENN's
training data, from HR-MPC episodes on a training seed (:mod:`lrmpc.pipelines.collect`)."""

from __future__ import annotations

import sys
from pathlib import Path

from lrmpc.cli.common import add_backend_arguments, backend_options, stderr_progress
from lrmpc.learning.dataset import LABEL_KINDS
from lrmpc.learning.features import SUPPORTED_VERSIONS
from lrmpc.pipelines.collect import DEFAULT_EPISODES, DEFAULT_MAX_SAMPLES, DEFAULT_TRAINING_SEED, DRIVERS, CollectConfig
from lrmpc.planning.outcome_labels import ROLLOUT_CONTROLLERS, OutcomeConfig, RolloutScore


def add_parser(sub) -> None:
    p = sub.add_parser(
        "collect",
        help="collect the PENN risk dataset from HR-MPC episodes on a training seed",
        description="Run HR-MPC in the scenarios on a training seed (never 0, the evaluation seed) and record, "
        "at every decision, features and risk labels of the candidate waypoints. The dataset is written "
        "atomically at the end; finished episodes are kept as shards, so rerunning an interrupted command "
        "continues it.",
    )
    p.add_argument(
        "--episodes",
        type=int,
        default=DEFAULT_EPISODES,
        help="episodes per scenario (default %(default)s: about 40k samples with 4 candidates per step)",
    )
    p.add_argument(
        "--seed", type=int, default=DEFAULT_TRAINING_SEED, help="training seed (default %(default)s; 0 is refused)"
    )
    p.add_argument(
        "--out",
        type=Path,
        default=Path("data/risk.npz"),
        help="dataset path: an .npz file, or a directory for a memory-mapped dataset larger than the memory "
        "(any path without .npz; lrmpc.learning.dataset) (default data/risk.npz)",
    )
    p.add_argument(
        "--labels",
        choices=list(LABEL_KINDS),
        default=CollectConfig.labels,
        help="label kind: heuristic (HR-MPC's risk, the paper), rollout (drive the MPC towards the candidate "
        "on a copy of the simulator) hindsight (the heuristic risk against where the humans actually went) or outcome (several batched "
        "counterfactual rollouts per candidate with a tracking controller: mean outcome, spread stored too)",
    )
    p.add_argument("--scenarios", default="all", help="'all' (the four paper scenarios) or comma-separated names")
    p.add_argument(
        "--candidates-per-step",
        type=int,
        default=CollectConfig.candidates_per_step,
        help="candidates sampled per decision (0 = all 81; default %(default)s; use <= 4 for rollout labels, "
        "each rollout costs about 8 MPC solves)",
    )
    _label_arguments(p)
    _rollout_robot_arguments(p)
    _driver_arguments(p)
    add_backend_arguments(p, default_workers=2)
    p.set_defaults(
        run=run,
        interrupt_hint="finished episodes are kept: run the same command again to continue",
        config_flags=CONFIG_FLAGS,
    )


#: the flags that set config fields of another name (lrmpc.cli.common.config_error_message)
CONFIG_FLAGS = {
    "rollout_horizon_s": "--rollout-horizon",
    "track_s": "--rollout-horizon",
    "continue_s": "--outcome-continue",
    "n_rollouts": "--rollouts",
    "w_progress": "--progress-weight",
    "controller": "--rollout-controller",
    "approach": "--rollout-approach",
}


def _label_arguments(p) -> None:
    """What the rollout, hindsight and outcome labels score and over how many rollouts."""
    p.add_argument(
        "--collision-label",
        type=float,
        default=CollectConfig.collision_label,
        help="label of a colliding candidate and cap of all labels (default %(default)g, above every non-colliding risk)",
    )
    p.add_argument(
        "--rollout-horizon",
        type=float,
        default=CollectConfig.rollout_horizon_s,
        help="look-ahead in s of rollout and hindsight labels, and how long outcome rollouts track the candidate "
        "(default %(default)g)",
    )
    p.add_argument(
        "--outcome-continue",
        type=float,
        default=OutcomeConfig.continue_s,
        help="outcome labels: s the rollout then heads for the guide waypoint (default %(default)g)",
    )
    p.add_argument(
        "--progress-weight",
        type=float,
        default=None,
        help="rollout and outcome labels: weight of the missing progress towards the guide (default "
        f"{RolloutScore.w_progress:g} for rollout, {OutcomeConfig.w_progress:g} for outcome: see docs/outcome-labels.md)",
    )
    p.add_argument(
        "--rollouts",
        type=int,
        default=OutcomeConfig.n_rollouts,
        help="outcome labels: rollouts per candidate (default %(default)s)",
    )
    p.add_argument(
        "--intent-noise",
        type=float,
        default=OutcomeConfig.intent_noise,
        help="outcome labels: std in rad of each rollout's turn of every human's goal direction (default %(default)g)",
    )
    p.add_argument(
        "--speed-noise",
        type=float,
        default=OutcomeConfig.speed_noise,
        help="outcome labels: relative std of each rollout's human preferred speeds (default %(default)g)",
    )


def _rollout_robot_arguments(p) -> None:
    """How the outcome labels' rollouts drive the robot (controller, approach, obstacles)."""
    p.add_argument(
        "--rollout-controller",
        choices=list(ROLLOUT_CONTROLLERS),
        default=OutcomeConfig.controller,
        help="outcome labels: the rollouts' controller, the plain tracking one, the same with a one-step DCBF "
        "filter that dodges people, or mixed (every second rollout filtered) (default %(default)s)",
    )
    p.add_argument(
        "--rollout-approach",
        choices=["mpc", "direct"],
        default=OutcomeConfig.approach,
        help="outcome labels: how the rollouts' robot closes in on the candidate, as the driver's MPC does "
        "(reaching it at the end of its horizon) or at full speed (default %(default)s)",
    )
    p.add_argument(
        "--rollout-avoid-obstacles",
        action="store_true",
        help="outcome labels: every rollout keeps off the static obstacles with the one-step DCBF filter, as the "
        "driver's DCBF-MPC does (a candidate behind an obstacle costs the detour, not a collision)",
    )


def _driver_arguments(p) -> None:
    """Who drives while collecting, the features written and the sample cap."""
    p.add_argument(
        "--guide",
        choices=["goal", "multi-rrt"],
        default=CollectConfig.guide,
        help="the driver's guide (default %(default)s)",
    )
    p.add_argument(
        "--feature-version",
        type=int,
        choices=SUPPORTED_VERSIONS,
        default=CollectConfig.feature_version,
        help="feature schema version of the samples (default %(default)s; 4: the shipped penn.pt's)",
    )
    p.add_argument(
        "--driver",
        choices=DRIVERS,
        default=CollectConfig.driver,
        help="who drives the robot: hr-mpc (the paper) or lr-mpc, so that the data covers the states the "
        "learned planner visits (DAgger); the labels are the same",
    )
    p.add_argument(
        "--driver-checkpoint",
        default=None,
        help="PENN checkpoint of the lr-mpc driver (default: the flagship's shipped one)",
    )
    p.add_argument(
        "--max-samples",
        type=int,
        default=DEFAULT_MAX_SAMPLES,
        help="keep a random subset of at most this many (default %(default)s; 0 = keep all)",
    )


def run(args) -> int:
    from lrmpc.pipelines.collect import check_training_seed, collect

    check_training_seed(args.seed)  # before anything else
    weight = {} if args.progress_weight is None else {"w_progress": args.progress_weight}
    outcome = OutcomeConfig(
        **weight,
        controller=args.rollout_controller,
        approach=args.rollout_approach,
        avoid_obstacles=args.rollout_avoid_obstacles,
        track_s=args.rollout_horizon,
        continue_s=args.outcome_continue,
        n_rollouts=args.rollouts,
        intent_noise=args.intent_noise,
        speed_noise=args.speed_noise,
    )
    config = CollectConfig(
        outcome=outcome,
        rollout=RolloutScore(**weight),
        labels=args.labels,
        candidates_per_step=args.candidates_per_step,
        collision_label=args.collision_label,
        guide=args.guide,
        rollout_horizon_s=args.rollout_horizon,
        driver=args.driver,
        driver_checkpoint=args.driver_checkpoint,
        feature_version=args.feature_version,
    )
    progress = _Progress()
    with progress:
        result = collect(
            args.out,
            scenarios=args.scenarios,
            episodes=args.episodes,
            seed=args.seed,
            config=config,
            max_samples=args.max_samples or None,
            on_start=progress.start,
            on_episode=progress.advance,
            **backend_options(args),
        )
    stats = result.meta["label_stats"]
    print(
        f"collected {result.samples} samples ({args.labels} labels; {result.meta['collected_samples']} before the "
        f"--max-samples cap) from {result.episodes} episode(s) in {result.wall_s:.1f} s"
        + (f" ({result.reused} reused)" if result.reused else "")
        + f"; collisions {100 * stats['collision_fraction']:.1f}%, max non-colliding raw risk "
        f"{stats['max_non_collision_raw']}"
    )
    for err in result.errors:
        print(f"lrmpc collect: episode {err['scenario']}/{err['episode']} failed: {err['error']}", file=sys.stderr)
    print(result.path)
    return 1 if result.errors else 0


class _Progress:
    """A rich bar over episodes (stderr); log lines every 10% when stderr is not a terminal."""

    def __init__(self):
        self.console, self.progress = stderr_progress("collect", clock="remaining")
        self.task = None
        self.total = self.done = self.samples = 0

    def __enter__(self):
        self.progress.__enter__()
        return self

    def __exit__(self, *exc):
        return self.progress.__exit__(*exc)

    def start(self, todo: int, reused: int) -> None:
        self.total = todo
        self.task = self.progress.add_task("collect", total=max(todo, 1), status="")
        print(f"collect: {todo} episode(s) to run, {reused} reused from an earlier run", file=sys.stderr)

    def advance(self, result: dict) -> None:
        self.done += 1
        self.samples += len(result.get("labels", ()))
        self.progress.update(self.task, advance=1, status=f"{self.samples} samples")
        if not self.console.is_terminal and (self.done % max(1, self.total // 10) == 0 or self.done == self.total):
            print(f"collect: {self.done}/{self.total} episodes, {self.samples} samples", file=sys.stderr)
