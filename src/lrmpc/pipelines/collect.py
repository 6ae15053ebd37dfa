"""Risk data collection for the PENN (``lrmpc collect``; paper Sec. IV-A: "a dataset of 39653 samples
... collected using the HR-MPC algorithm").

HR-MPC (``hr-mpc`` with the Multi-RRT guide by default, the guide LR-MPC runs with, so that the
features see the same guide waypoints) drives the robot through episodes of the four scenarios on
a *training* seed (never seed 0: that is the evaluation seed of the benchmark). At every decision
step, ``candidates_per_step`` of HR-MPC's candidate waypoints are drawn at random (without
replacement; 0 = all 81) and each gets one sample: the feature vector
(:func:`lrmpc.learning.features.candidate_features`, guide frame) and a risk label. Every sample is
tagged with its episode (``groups``: ``scenario_index * 1_000_000 + episode``, the index in the
scenario list) so that training can
split by episode. Both label kinds go through the same code path (:func:`collect_episode`); only
the labelling function differs, and the kind is stored in the metadata.

``driver="lr-mpc"`` (``--driver lr-mpc``, beyond the paper) lets LR-MPC with a given PENN drive
instead, and labels the candidates of the states *it* reaches with the same labels (HR-MPC's
heuristic risk of the same candidate set, computed from the observation): the states a learned
planner visits are not those of its teacher, and a dataset of the teacher's states only says
little about them (DAgger, Ross, Gordon and Bagnell 2011). ``lrmpc train-risk --data A --data B``
trains on both kinds together.

The labels are defined in :mod:`lrmpc.pipelines.risk_labels` (``heuristic``, ``hindsight``, and
``rollout``, ``outcome`` from :mod:`lrmpc.planning.outcome_labels`); one episode is
:func:`lrmpc.pipelines.collect_episode.collect_episode`; finished episodes are kept as shards
(:mod:`lrmpc.pipelines.shards`), so a rerun continues an interrupted collection.
"""

from __future__ import annotations

import functools
import hashlib
import shutil
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lrmpc.checks import ConfigError
from lrmpc.pipelines.collect_config import (  # noqa: F401  (re-exported: the collection's names)
    DEFAULT_EPISODES,
    DEFAULT_MAX_SAMPLES,
    DEFAULT_TRAINING_SEED,
    DRIVERS,
    EVALUATION_SEED,
    GROUP_STRIDE,
    CollectConfig,
    CollectError,
    check_training_seed,
)
from lrmpc.pipelines.collect_episode import collect_episode, make_driver  # noqa: F401
from lrmpc.pipelines.risk_labels import HumanTrack, final_labels, heuristic_labels, hindsight_labels  # noqa: F401
from lrmpc.pipelines.shards import (  # noqa: F401
    OPTIONAL_KEYS,
    SAMPLE_KEYS,
    ShardRows,
    load_shard,
    save_from_shards,
    save_shard,
    shard_dir,
    stored,
    summary,
)


@dataclass
class CollectResult:
    path: Path
    samples: int
    episodes: int
    errors: list
    wall_s: float
    reused: int
    meta: dict

    def failure_summary(self) -> str:
        """One line on the failed episodes: how many, and the first one's scenario, episode and error."""
        first = self.errors[0]
        return f"{len(self.errors)} episode(s) failed (e.g. {first['scenario']}/{first['episode']}: {first['error']})"


def collect(
    out,
    *,
    scenarios: str | Sequence = "all",
    episodes: int = DEFAULT_EPISODES,
    seed: int = DEFAULT_TRAINING_SEED,
    config: CollectConfig | None = None,
    max_samples: int | None = DEFAULT_MAX_SAMPLES,
    backend: str = "local",
    workers: int | None = 1,
    address: str = "auto",
    max_retries: int | None = None,
    on_start: Callable[[int, int], None] | None = None,
    on_episode: Callable[[dict], None] | None = None,
) -> CollectResult:
    """Collect ``episodes`` episodes per scenario on training ``seed`` and write the dataset ``out``
    atomically (module docstring). ``max_samples``: when more were collected, keep a seeded uniform
    random subset of that size (None: keep all). Episodes run through
    :func:`lrmpc.eval.executors.make_executor`; failed episodes are reported in ``errors`` and left out."""
    check_training_seed(seed)
    config = config or CollectConfig()
    _check_counts(episodes, max_samples)
    loaded = _scenarios(scenarios, config)
    out, identity = _output(out, config, seed)
    shards = shard_dir(out, identity)
    shards.mkdir(exist_ok=True)
    streamed = out.suffix != ".npz"  # a dataset directory: written from the shards, never whole in memory
    shard_path = functools.partial(_shard_file, shards, [sc.name for sc in loaded])
    results, tasks = _reused_and_pending(loaded, episodes, seed, config, shard_path, streamed)
    reused = len(results)
    if on_start is not None:
        on_start(len(tasks), reused)
    t0 = time.perf_counter()
    errors = _run_episodes(
        tasks,
        results,
        shard_path,
        streamed,
        on_episode,
        backend=backend,
        workers=workers,
        address=address,
        max_retries=max_retries,
    )
    wall = time.perf_counter() - t0

    order = sorted(results)
    parts = [ShardRows(shard_path(*o)) for o in order] if streamed else None
    cat, groups, sizes, pick, n_collected = _assemble(results, order, parts, config, max_samples, seed)
    meta = _metadata(config, loaded, seed, episodes, max_samples, identity, cat, n_collected, errors, results, order)
    if len(groups) == 0:
        raise CollectError("no samples collected (every episode failed?): " + "; ".join(r["error"] for r in errors))
    if streamed:
        path = save_from_shards(out, parts, sizes, pick, groups, meta, config.schema)
    else:
        path = _save_in_memory(out, cat, groups, meta, config)
    if not errors:
        shutil.rmtree(shards, ignore_errors=True)
    return CollectResult(path, len(groups), len(order), errors, wall, reused, meta)


def _check_counts(episodes, max_samples) -> None:
    """Raise :class:`~lrmpc.checks.ConfigError` unless ``episodes >= 1`` (an integer) and ``max_samples``
    is None or ``>= 1``."""
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ConfigError("collect", "episodes", "an integer >= 1", episodes)
    if max_samples is not None and max_samples < 1:
        raise ConfigError("collect", "max_samples", ">= 1 or None", max_samples)


def _shard_file(shards: Path, names: list[str], si: int, e: int) -> Path:
    """The shard in the folder ``shards`` of episode ``e`` of scenario ``si`` (of ``names``)."""
    return shards / f"{si}-{names[si]}-{e}.npz"


def _reused_and_pending(loaded: list, episodes: int, seed: int, config: CollectConfig, shard_path, streamed: bool):
    """The episodes already in their shards (``{(scenario index, episode): result}``; a streamed
    output keeps only each one's :func:`~lrmpc.pipelines.shards.summary`) and the tasks of the others,
    as :func:`~lrmpc.pipelines.collect_episode.collect_episode` takes them."""
    results: dict[tuple[int, int], dict] = {}
    tasks = []
    for si, sc in enumerate(loaded):
        for e in range(episodes):
            shard = shard_path(si, e)
            old = load_shard(shard) if shard.is_file() else None
            if old is not None:
                results[(si, e)] = summary(old) if streamed else old
            else:
                tasks.append((sc, si, seed, e, config.to_dict()))
    return results, tasks


def _run_episodes(
    tasks: list, results: dict, shard_path, streamed: bool, on_episode, *, backend, workers, address, max_retries
) -> list:
    """Run ``tasks`` through :func:`lrmpc.eval.executors.make_executor` (``max_retries`` None: its
    default), saving each finished episode's shard and adding it to ``results``; returns the failed
    episodes (scenario, episode, error)."""
    from lrmpc.eval.executors import DEFAULT_MAX_RETRIES, make_executor

    def lost(task, exc):
        return {"scenario": task[0].name, "episode": task[3], "error": f"worker lost: {exc}"}

    errors = []
    retries = DEFAULT_MAX_RETRIES if max_retries is None else max_retries
    with make_executor(backend, workers=workers, address=address, max_retries=retries) as ex:
        for i, res in ex.imap_unordered(collect_episode, tasks, on_lost=lost):
            _, si, _, e, _ = tasks[i]
            if "error" in res:
                errors.append(res)
            else:
                save_shard(shard_path(si, e), res)
                results[(si, e)] = summary(res) if streamed else res
            if on_episode is not None:
                on_episode(res)
    return errors


def _save_in_memory(out: Path, cat: dict, groups, meta: dict, config: CollectConfig) -> Path:
    """Write the ``.npz`` dataset ``out`` from the concatenated columns ``cat``."""
    from lrmpc.learning.dataset import save_dataset

    return save_dataset(
        out,
        cat["features"],
        cat["labels"],
        meta,
        groups=groups,
        schema=config.schema,
        extra={
            "collision": cat["collision"].astype(bool),
            "raw_labels": stored("raw_labels", cat["raw_labels"]),
            **{k: cat[k] for k in OPTIONAL_KEYS if k in cat},
        },
    )


def _scenarios(scenarios, config: CollectConfig) -> list:
    """The scenarios to collect in (``"all"``, a comma-separated string or a list), loaded; outcome
    labels need crowds the batched rollouts can step."""
    from lrmpc.sim.scenario import SCENARIO_NAMES, load_scenario

    names = (
        list(SCENARIO_NAMES)
        if scenarios == "all"
        else ([s.strip() for s in scenarios.split(",") if s.strip()] if isinstance(scenarios, str) else list(scenarios))
    )
    if not names:
        raise ConfigError("collect", "scenarios", "at least one scenario", scenarios)
    loaded = [load_scenario(n) for n in names]
    if config.labels == "outcome":
        from lrmpc.sim.batch import unsupported_crowd

        for sc in loaded:
            why = unsupported_crowd(sc)
            if why is not None:
                raise CollectError(f"outcome labels: scenario {sc.name!r}: the rollouts {why}")
    return loaded


def _output(out, config: CollectConfig, seed: int) -> tuple[Path, dict]:
    """The dataset path (its folder created) and the identity of its shards: the config, the seed, the
    package version and, with an LR-MPC driver, the digest of its weights."""
    from lrmpc import __version__
    from lrmpc.learning.dataset import META_FILE

    out = Path(out)
    if out.is_dir() and not (out / META_FILE).is_file():
        raise CollectError(f"output {out} is a directory but not a dataset; give a path such as {out / 'risk.npz'}")
    out.parent.mkdir(parents=True, exist_ok=True)
    identity = {"config": config.to_dict(), "seed": seed, "package_version": __version__}
    if config.driver == "lr-mpc":  # the shards depend on the driver's weights, not only on its path
        from lrmpc.planning.lr_mpc import shipped_checkpoint

        ckpt = Path(config.driver_checkpoint) if config.driver_checkpoint else shipped_checkpoint()
        identity["driver_sha256"] = hashlib.sha256(ckpt.read_bytes()).hexdigest()
    return out, identity


def _assemble(results: dict, order: list, parts, config: CollectConfig, max_samples, seed: int):
    """The episodes' columns concatenated in ``order`` (``parts``: the shards of a directory output,
    whose rows stay there; only ``collision`` and ``raw_labels`` are read) and the seeded subset of
    ``max_samples`` rows: ``(columns, groups, sizes, pick or None, rows collected)``."""
    streamed = parts is not None
    sizes = [results[o]["n"] if streamed else len(results[o]["labels"]) for o in order]
    if streamed:  # every episode's rows stay in its shard; the metadata needs two small arrays of them
        for o, part in zip(order, parts):
            results[o].update(collision=part.column("collision"), raw_labels=part.column("raw_labels"))
        keys = ("collision", "raw_labels")
    else:
        keys = SAMPLE_KEYS + tuple(k for k in OPTIONAL_KEYS if order and all(k in results[o] for o in order))
    d = config.schema["dim"]
    cat = {
        k: (np.concatenate([results[o][k] for o in order]) if order else np.zeros((0, d) if k == "features" else 0))
        for k in keys
    }
    groups = np.repeat(np.asarray([results[o]["group"] for o in order], np.int64), sizes)
    n_collected = len(groups)
    pick = None
    if max_samples is not None and n_collected > max_samples:
        pick = np.sort(np.random.default_rng([seed, 11]).choice(n_collected, size=max_samples, replace=False))
        cat = {k: v[pick] for k, v in cat.items()}
        groups = groups[pick]
    return cat, groups, sizes, pick, n_collected


def _metadata(config, loaded, seed, episodes, max_samples, identity, cat, n_collected, errors, results, order) -> dict:
    """The dataset's metadata: what was collected, how, the label statistics and the failed episodes."""
    col = cat["collision"].astype(bool)
    raw_safe = cat["raw_labels"][~col]
    meta = {
        "label_kind": config.labels,
        "scenarios": [s.name for s in loaded],
        "view_range_m": max(s.robot.sensing_range for s in loaded),
        "seeds": [seed],
        "episodes_per_scenario": episodes,
        "episodes": [[s.name, list(range(episodes))] for s in loaded],
        "collect_config": config.to_dict(),
        "collected_samples": int(n_collected),
        "max_samples": max_samples,
        "label_stats": {
            "collision_fraction": float(col.mean()) if len(col) else 0.0,
            "max_non_collision_raw": float(raw_safe.max()) if len(raw_safe) else None,
            "non_collision_raw_p50_p99": (
                [float(np.percentile(raw_safe, 50)), float(np.percentile(raw_safe, 99))] if len(raw_safe) else None
            ),
        },
        "failed_episodes": [[r["scenario"], r["episode"], r["error"]] for r in errors],
        "episode_outcomes": {f"{loaded[o[0]].name}/{o[1]}": results[o]["outcome"] for o in order},
        "generator": f"lrmpc collect ({config.driver} driving)",
    }
    if "driver_sha256" in identity:
        meta["driver_sha256"] = identity["driver_sha256"]
    return meta
