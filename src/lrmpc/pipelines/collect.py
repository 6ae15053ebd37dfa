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

Labels (lower = better; ``raw_labels`` and a ``collision`` flag are stored too)
------------------------------------------------------------------------------
``heuristic`` (the paper): HR-MPC's risk of the candidate
(:func:`lrmpc.risk.heuristic.heuristic_risk`). The heuristic gives a colliding candidate
the constant ``collision_risk`` = 1e3, while non-colliding candidates score about 3-40 (path risk
at most ``lambda_dist / eps`` = 20, orientation at most 0.3 x 22, goal distance at most 10,
direction at most 4). Regressing 1e3 next to that would make the target standard deviation (and
the NLL) be about the collision flag only, and the PENN would not rank safe candidates. So the
label is ``min(raw, collision_label)`` with colliding candidates set to ``collision_label`` (50 by
default: above the largest non-colliding risk of the shipped dataset, ``docs/studies/tuning.md``). A candidate is then "as bad as a collision" at 50, and the CVaR
filter's ``mu_bar`` can sit between the two populations.

``rollout`` (beyond the paper): from a copy of the simulator (:meth:`CrowdSim.clone`), an MPC of
the same configuration (its own instance, cold start) drives towards the candidate for
``rollout_horizon_s`` (2 s = 8 steps), the crowd reacting as in the episode; then (one formula,
:class:`~lrmpc.planning.outcome_labels.RolloutScore`, all distances surface to surface)::

    label = lambda_dist / (max(c_min, 0) + eps)          # closest approach to a human or obstacle
          + w_intimate * f_intimate + w_personal * f_personal   # fraction of steps with the nearest
                                                               # human in the intimate / personal zone
          + w_progress * (1 - clip(progress / (v_max * T), -1, 1))  # progress towards the guide waypoint

with ``lambda_dist = 1``, ``eps = 0.05``, ``w_intimate = 5``, ``w_personal = 2``, ``w_progress = 5``
(at most 20 + 5 + 2 + 10 = 37), and ``collision_label`` (50) when the rollout collided. A rollout
that reaches the goal stops there. Rollouts cost an MPC solve per step: about 8 x 10 ms per
candidate, so ``candidates_per_step`` of 4 or fewer keeps them affordable (see the CLI help).

``hindsight`` (beyond the paper): the heuristic risk again, checked also against where the humans
sensed at the decision *actually went*. Each of the ``S`` points sampled on the segment robot ->
candidate that a robot driving straight at ``v_max`` reaches within ``rollout_horizon_s`` (2 s, i.e.
the first 2 m) is checked against every such human both now and at the step the robot would get
there; later points only against now (:func:`hindsight_labels`,
:func:`lrmpc.risk.heuristic.space_time_risk`; the crowd's future is the recorded episode,
extrapolated at constant velocity past its end). The path and orientation terms take the worse of
the two, so the label is the heuristic's or higher; the collision flag (and the label 50) stays the
heuristic's (an overlap now): a human who only later walks onto the segment costs the path risk's
maximum ``lambda_dist / eps`` = 20, which the robot can still avoid by re-planning. The heuristic
sees a human walking into the segment only through the orientation term; this label sees the
crossing. The future is one sample of what the crowd does, so the label carries the aleatoric
uncertainty the PENN's variance and the CVaR filter are for, on the heuristic's scale and with no
extra simulation (in robot-aware scenarios the crowd reacts to HR-MPC's chosen motion, not to the
candidate's). Why these choices (the horizon, "now" kept, no collision flag from the future) is
measured in ``src/lrmpc/models/penn.md``.

``outcome`` (beyond the paper): several counterfactual rollouts per candidate on the exact
simulator state, the robot tracking the candidate with a cheap controller and then heading for the
guide, all candidates of a decision in one compiled kernel call; the label is the mean outcome
(collision, closest approach, zone time, progress) and its spread is stored as ``label_std``: the
equation is in :mod:`lrmpc.planning.outcome_labels`.

Partial results are safe: each finished episode is written (atomically) as one shard
``<out-dir>/.<out-name>.parts-<config hash>/<scenario>-<episode>.npz``; a rerun of the same command
reuses the shards it finds, and the final dataset is written atomically at the end, after which
the shards are removed. An ``.npz`` output is assembled in memory; a directory output (any other
path: a memory-mapped dataset, :mod:`lrmpc.learning.dataset`) keeps only a summary of each episode
in memory and is written from the shards, one at a time, so it may be larger than the memory.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lrmpc.learning.features import FEATURE_VERSION, SUPPORTED_VERSIONS, feature_schema
from lrmpc.planning.outcome_labels import COLLISION_LABEL, OutcomeConfig, RolloutScore, outcome_labels

#: The benchmark's evaluation seed: never collect training data on it.
EVALUATION_SEED = 0
DEFAULT_TRAINING_SEED = 1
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
        if self.driver not in DRIVERS:
            raise CollectError(f"--driver must be one of {', '.join(DRIVERS)}, got {self.driver!r}")
        if self.driver_checkpoint is not None:
            if self.driver != "lr-mpc":
                raise CollectError("--driver-checkpoint needs --driver lr-mpc")
            object.__setattr__(self, "driver_checkpoint", os.fspath(self.driver_checkpoint))
            if not Path(self.driver_checkpoint).is_file():
                raise CollectError(f"--driver-checkpoint {self.driver_checkpoint} does not exist")
        if self.feature_version not in SUPPORTED_VERSIONS:
            raise CollectError(f"feature_version must be one of {SUPPORTED_VERSIONS}, got {self.feature_version!r}")
        if isinstance(self.rollout, dict):
            object.__setattr__(self, "rollout", RolloutScore(**self.rollout))
        if isinstance(self.outcome, dict):
            object.__setattr__(self, "outcome", OutcomeConfig(**self.outcome))
        from lrmpc.learning.dataset import LABEL_KINDS

        if self.labels not in LABEL_KINDS:
            raise CollectError(f"--labels must be one of {', '.join(LABEL_KINDS)}, got {self.labels!r}")
        if self.candidates_per_step < 0:
            raise CollectError(f"--candidates-per-step must be >= 0, got {self.candidates_per_step}")
        if not self.collision_label > 0:
            raise CollectError(f"--collision-label must be positive, got {self.collision_label}")
        if not self.rollout_horizon_s > 0:
            raise CollectError(f"--rollout-horizon must be positive, got {self.rollout_horizon_s}")
        if self.max_steps is not None and self.max_steps < 1:
            raise CollectError(f"max_steps must be >= 1, got {self.max_steps}")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @property
    def schema(self) -> dict:
        """The feature schema of the samples (:func:`~lrmpc.learning.features.feature_schema`)."""
        return feature_schema(version=self.feature_version)


def check_training_seed(seed: int) -> None:
    """Refuse the evaluation seed (and negative seeds) with one clear message."""
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise CollectError(f"--seed must be an integer >= 1, got {seed!r}")
    if seed == EVALUATION_SEED:
        raise CollectError(
            f"seed {EVALUATION_SEED} is the evaluation seed (lrmpc benchmark --seed 0); collect training data "
            f"on another seed (default {DEFAULT_TRAINING_SEED})"
        )


# --------------------------------------------------------------------------------------------------
# labels


def heuristic_labels(explanation: dict, keep: np.ndarray, collision_label: float) -> tuple[np.ndarray, np.ndarray]:
    """``(raw (M,), collision (M,))`` of the kept candidates from HR-MPC's explanation."""
    raw = np.asarray(explanation["risk"], float)[keep]
    col = np.asarray(explanation["risk_terms"]["collision"], bool)[keep]
    return raw, col


def _driver(cfg: CollectConfig):
    """The planner that drives the robot while collecting (``cfg.driver``)."""
    from lrmpc.planning.registry import spec

    options = {**(spec(cfg.driver).paper_options if cfg.paper_setup else {}), "guide": cfg.guide}
    if cfg.driver == "lr-mpc":
        from lrmpc.planning.lr_mpc import LRMPCPlanner

        return LRMPCPlanner.from_overrides(checkpoint=cfg.driver_checkpoint, **options)
    from lrmpc.planning.hr_mpc import HRMPCPlanner

    return HRMPCPlanner.from_overrides(**options)


def _with_heuristic_risk(explanation: dict, obs, risk_config) -> dict:
    """``explanation`` with HR-MPC's ``risk`` and ``risk_terms`` of its ``candidates`` (computed when
    another planner drove: the labels are HR-MPC's heuristic whoever drives)."""
    if "risk_terms" in explanation:
        return explanation
    from lrmpc.risk.heuristic import heuristic_risk

    r = obs.robot
    t = heuristic_risk(
        risk_config, r.position, r.radius, explanation["candidates"], explanation["guide_waypoint"],
        obs.humans, obs.obstacles,
    )  # fmt: skip
    return {**explanation, "risk": t.total, "risk_terms": {"collision": t.collision}}


def _clearance(sim) -> tuple[float, float]:
    """Surface clearance of the robot to the nearest human (inf without humans) and to anything."""
    r = sim.scenario.robot.radius
    p = sim.robot_position
    h = np.linalg.norm(sim.human_positions - p, axis=1) - sim.human_radii - r if sim.n_humans else np.zeros(0)
    o = np.linalg.norm(sim.obstacles.centers - p, axis=1) - sim.obstacles.radii - r
    ch = float(h.min()) if len(h) else float("inf")
    co = float(o.min()) if len(o) else float("inf")
    return ch, min(ch, co)


class HumanTrack:
    """The crowd's recorded positions and velocities ``(T, N, 2)``, one row per step from the start."""

    def __init__(self, sim):
        self._pos = [sim.human_positions.copy()]
        self._vel = [sim.human_velocities.copy()]
        self._stacked = None

    def record(self, sim) -> None:
        self._pos.append(sim.human_positions.copy())
        self._vel.append(sim.human_velocities.copy())
        self._stacked = None

    def at(self, steps: np.ndarray, ids: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Positions and velocities ``steps.shape + (len(ids), 2)`` of humans ``ids`` at step indices
        ``steps``; past the recorded end, the last state moves on at constant velocity."""
        if self._stacked is None:  # stacked once per recorded length, not once per query
            self._stacked = np.asarray(self._pos), np.asarray(self._vel)
        pos, vel = self._stacked[0][:, ids], self._stacked[1][:, ids]
        last = len(pos) - 1
        k = np.minimum(steps, last)
        extra = (np.maximum(steps - last, 0) * dt)[..., None, None]
        return pos[k] + extra * vel[last], vel[k]


def hindsight_labels(
    risk_config, sim, track: HumanTrack, step: int, p0, candidates, guide_point, ids, collision, horizon: int
):
    """Raw labels ``(M,)``: the heuristic risk of the candidates (decided at ``step`` from ``p0``)
    against the humans sensed then (``ids``) where they actually were when a robot driving straight
    at ``v_max`` would have reached each sampled point, at most ``horizon`` steps ahead (module
    docstring). ``collision`` ``(M,)``: the heuristic's own collision flag of the candidates at that
    decision, which the label keeps."""
    from lrmpc.risk.heuristic import arrival_steps, segment_samples, space_time_risk

    r = sim.scenario.robot
    samples = segment_samples(p0, candidates, risk_config.n_samples)
    arrival = arrival_steps(p0, samples, r.v_max, sim.dt)
    when = step + np.where(arrival <= horizon, arrival, 0)  # beyond the horizon: the heuristic's "now"
    pos, vel = track.at(when, ids, sim.dt)
    now_pos, now_vel = track.at(np.full_like(when, step), ids, sim.dt)  # each human also where it is now
    terms = space_time_risk(
        risk_config,
        p0,
        r.radius,
        candidates,
        guide_point,
        np.concatenate([now_pos, pos], axis=2),
        np.concatenate([now_vel, vel], axis=2),
        np.concatenate([sim.human_radii[ids]] * 2),
        sim.obstacles,
    )
    # a collision is what the heuristic calls one (an overlap now, or with an obstacle); a human who
    # only later walks onto the straight segment costs the path risk's maximum, lambda_dist / eps
    return np.where(
        collision, risk_config.collision_risk, terms.path + terms.orientation + terms.goal + terms.direction
    )


def rollout_label(sim, candidate, guide_point, controller, steps: int, score: RolloutScore) -> tuple[float, bool]:
    """Drive a clone of ``sim`` towards ``candidate`` with ``controller`` for ``steps`` steps; returns
    ``(label without the collision cap, collided)`` (module docstring). ``sim`` is not changed."""
    s = sim.clone()
    controller.reset()
    r = s.scenario.robot
    g = np.asarray(guide_point, float)
    d0 = float(np.linalg.norm(g - s.robot_position))
    c_min, n_int, n_pers, n = float("inf"), 0, 0, 0
    for _ in range(steps):
        obs = s.observe()
        res = controller.solve(obs.robot.position, candidate, r.v_max, r.radius, obs.humans, obs.obstacles)
        s.step(np.asarray(res.velocity, float))
        n += 1
        ch, c = _clearance(s)
        c_min = min(c_min, c)
        n_int += ch < score.intimate
        n_pers += score.intimate <= ch < score.personal
        if s.outcome is not None:
            break
    if s.outcome == "collision":
        return float("inf"), True
    progress = (d0 - float(np.linalg.norm(g - s.robot_position))) / (r.v_max * steps * s.dt)
    value = (
        score.lambda_dist / (max(c_min, 0.0) + score.eps)
        + score.w_intimate * n_int / n
        + score.w_personal * n_pers / n
        + score.w_progress * (1.0 - float(np.clip(progress, -1.0, 1.0)))
    )
    return value, False


def rollout_labels(sim, candidates, guide_point, controller, steps: int, score: RolloutScore):
    """:func:`rollout_label` of every candidate ``(M, 2)``: ``(raw (M,), collision (M,))``."""
    out = [rollout_label(sim, c, guide_point, controller, steps, score) for c in np.asarray(candidates, float)]
    return np.array([o[0] for o in out], float), np.array([o[1] for o in out], bool)


def final_labels(raw: np.ndarray, collision: np.ndarray, collision_label: float) -> np.ndarray:
    """The stored label: ``raw`` capped at ``collision_label``, colliding candidates at ``collision_label``."""
    return np.where(collision, collision_label, np.minimum(raw, collision_label)).astype(np.float32)


# --------------------------------------------------------------------------------------------------
# one episode (a worker task)


def collect_episode(scenario, scenario_index: int, seed: int, episode: int, config: dict) -> dict:
    """Samples of one HR-MPC episode: ``features``, ``labels``, ``raw_labels``, ``collision``, ``group``
    and stats (``steps``, ``outcome``, ``wall_s``); ``{"error": ...}`` instead of raising."""
    import traceback

    try:
        return _collect_episode(scenario, scenario_index, seed, episode, CollectConfig(**config))
    except Exception as exc:  # a task turns its errors into a result (lrmpc.eval.executors)
        return {
            "scenario": scenario.name,
            "episode": episode,
            "error": f"{type(exc).__name__}: {exc}",
            "traceback": traceback.format_exc(),
        }


def _collect_episode(scenario, scenario_index: int, seed: int, episode: int, cfg: CollectConfig) -> dict:
    from lrmpc.learning.features import candidate_features
    from lrmpc.planning.mpc.controller import DCBFController
    from lrmpc.sim.simulator import CrowdSim

    t0 = time.perf_counter()
    sim = CrowdSim(scenario, seed=seed, episode=episode)
    planner = _driver(cfg)
    planner.reset(seed=int(np.random.SeedSequence([seed, episode, 1]).generate_state(1)[0]))  # as run_episode
    rng = np.random.default_rng([seed, scenario_index, episode, 7])
    rollout_ctrl = None
    if cfg.labels == "rollout":
        rollout_ctrl = DCBFController(dataclasses.replace(planner.config.mpc, dt=sim.dt))
    horizon = max(1, int(round(cfg.rollout_horizon_s / sim.dt)))
    feats, raws, cols, spreads, pcols = [], [], [], [], []
    intent_rng = np.random.default_rng([seed, scenario_index, episode, 13])
    track = HumanTrack(sim) if cfg.labels == "hindsight" else None
    pending = []  # hindsight: (step, robot position, kept candidates, guide point, sensed ids, collision)
    steps = 0
    while sim.outcome is None and (cfg.max_steps is None or steps < cfg.max_steps):
        obs = sim.observe()
        action = planner.act(obs, explain=True)
        ex = _with_heuristic_risk(action.explanation, obs, planner.config.risk)
        cands = np.asarray(ex["candidates"], float)
        c = len(cands)
        k = c if cfg.candidates_per_step == 0 else min(cfg.candidates_per_step, c)
        keep = np.sort(rng.choice(c, size=k, replace=False))
        guide_point = np.asarray(ex["guide_waypoint"], float)
        feats.append(candidate_features(obs, cands[keep], guide_point, version=cfg.feature_version))
        if cfg.labels == "heuristic":
            raw, col = heuristic_labels(ex, keep, cfg.collision_label)
        elif cfg.labels == "rollout":
            raw, col = rollout_labels(sim, cands[keep], guide_point, rollout_ctrl, horizon, cfg.rollout)
        elif cfg.labels == "outcome":
            raw, std, pcol = outcome_labels(
                sim, cands[keep], guide_point, cfg.outcome, cfg.rollout, cfg.collision_label, intent_rng,
                mpc=planner.config.mpc,
            )  # fmt: skip
            col = pcol >= 1.0
            spreads.append(std)
            pcols.append(pcol)
        else:  # hindsight: labelled once the episode's future is known
            _, col = heuristic_labels(ex, keep, cfg.collision_label)
            pending.append((steps, obs.robot.position.copy(), cands[keep], guide_point, obs.humans.ids.copy(), col))
            raw = None
        raws.append(raw)
        cols.append(col)
        sim.step(np.asarray(action.velocity, float))
        steps += 1
        if track is not None:
            track.record(sim)
    if track is not None:
        for i, (step, p0, cands, guide_point, ids, col) in enumerate(pending):
            raws[i] = hindsight_labels(planner.config.risk, sim, track, step, p0, cands, guide_point, ids, col, horizon)
    raw = np.concatenate(raws) if raws else np.zeros(0)
    col = np.concatenate(cols) if cols else np.zeros(0, bool)
    out = {
        "scenario": scenario.name,
        "episode": episode,
        "features": np.concatenate(feats) if feats else np.zeros((0, cfg.schema["dim"]), np.float32),
        "labels": final_labels(raw, col, cfg.collision_label),
        "raw_labels": np.where(col, np.nan, raw).astype(np.float32),
        "collision": col,
        "group": scenario_index * GROUP_STRIDE + episode,
        "steps": steps,
        "outcome": sim.outcome or "stopped",
        "wall_s": time.perf_counter() - t0,
    }
    if cfg.labels == "outcome":
        out["label_std"] = np.concatenate(spreads).astype(np.float32) if spreads else np.zeros(0, np.float32)
        out["collision_prob"] = np.concatenate(pcols).astype(np.float32) if pcols else np.zeros(0, np.float32)
    return out


# --------------------------------------------------------------------------------------------------
# the driver


@dataclass
class CollectResult:
    path: Path
    samples: int
    episodes: int
    errors: list
    wall_s: float
    reused: int
    meta: dict


def _shard_dir(out: Path, identity: dict) -> Path:
    digest = hashlib.sha256(json.dumps(identity, sort_keys=True).encode()).hexdigest()[:12]
    return out.parent / f".{out.name}.parts-{digest}"


#: per-sample arrays of an episode's result; the optional ones only with some label kinds
_SAMPLE_KEYS = ("features", "labels", "raw_labels", "collision")
_OPTIONAL_KEYS = ("label_std", "collision_prob")


def _save_shard(path: Path, result: dict) -> None:
    from lrmpc.io import atomic_path

    with atomic_path(path) as tmp:
        np.savez(
            tmp,
            **{k: np.asarray(result[k]) for k in _SAMPLE_KEYS + _OPTIONAL_KEYS if k in result},
            group=np.int64(result["group"]),
            stats=np.array(json.dumps({k: result[k] for k in ("steps", "outcome", "wall_s")})),
        )


def _load_shard(path: Path) -> dict | None:
    try:
        with np.load(path, allow_pickle=False) as z:
            out = {k: z[k] for k in _SAMPLE_KEYS + _OPTIONAL_KEYS if k in z.files}
            out["group"] = int(z["group"])
            out.update(json.loads(str(z["stats"])))
        return out
    except Exception:  # a damaged shard is simply collected again
        return None


def _stored(name: str, column: np.ndarray) -> np.ndarray:
    """A collected column as the dataset stores it: ``raw_labels`` with its NaNs (colliding samples)
    as -1 (both outputs, the ``.npz`` and the directory, go through here)."""
    return np.nan_to_num(column, nan=-1.0) if name == "raw_labels" else column


def _summary(result: dict) -> dict:
    """What a directory collection keeps of an episode in memory (its rows stay in the shard)."""
    return {"n": len(result["labels"]), "group": result["group"], "outcome": result["outcome"]}


class _ShardRows:
    """One shard's rows as a part of :func:`lrmpc.learning.dataset.save_dataset_by_blocks`: the arrays
    are read from the shard when asked for (``column(name)``), one at a time."""

    def __init__(self, path: Path):
        self.path = path
        with np.load(path, allow_pickle=False) as z:
            self.keys = set(z.files)

    def column(self, name: str, rows: np.ndarray | None = None) -> np.ndarray:
        with np.load(self.path, allow_pickle=False) as z:
            a = z[name]
        return a if rows is None else a[rows]


class _LazyColumn:
    """Rows ``rows`` (None: all) of one shard's array ``name``, read from the shard at every slice
    (not kept: the writer holds one shard's column at a time)."""

    def __init__(self, shard: _ShardRows, name: str, rows, n: int, dtype, tail: tuple):
        self.shard, self.name, self.rows, self.n, self.dtype, self.tail = shard, name, rows, n, dtype, tail

    def __len__(self) -> int:
        return self.n

    @property
    def shape(self) -> tuple:
        return (self.n, *self.tail)

    def __getitem__(self, sl):
        data = self.shard.column(self.name, self.rows)
        return _stored(self.name, data)[sl]


def _save_from_shards(out: Path, parts: list[_ShardRows], sizes, pick, groups, meta: dict, schema: dict) -> Path:
    """Write the dataset directory ``out`` from the episodes' shards (``sizes`` rows each), a shard at
    a time; ``pick``: the kept rows of their concatenation (None: all)."""
    from lrmpc.learning.dataset import save_dataset_by_blocks

    starts = np.concatenate([[0], np.cumsum(sizes)])
    rows = [None if pick is None else pick[(pick >= a) & (pick < b)] - a for a, b in zip(starts[:-1], starts[1:])]
    names = ["features", "labels", "collision", "raw_labels"]
    names += [k for k in _OPTIONAL_KEYS if all(k in p.keys for p in parts)]
    columns = {}
    for name in names:
        probe = parts[0].column(name)
        columns[name] = [
            _LazyColumn(p, name, r, n if r is None else len(r), probe.dtype, probe.shape[1:])
            for p, r, n in zip(parts, rows, sizes)
        ]
    columns["groups"] = [groups]
    save_dataset_by_blocks(out, columns, meta, schema=schema)
    return out


def collect(
    out,
    *,
    scenarios: str | Sequence = "all",
    episodes: int = 22,
    seed: int = DEFAULT_TRAINING_SEED,
    config: CollectConfig | None = None,
    max_samples: int | None = 40_000,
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
    from lrmpc import __version__
    from lrmpc.eval.executors import DEFAULT_MAX_RETRIES, make_executor
    from lrmpc.learning.dataset import META_FILE, save_dataset
    from lrmpc.sim.scenario import SCENARIO_NAMES, load_scenario

    check_training_seed(seed)
    config = config or CollectConfig()
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise CollectError(f"--episodes must be an integer >= 1, got {episodes!r}")
    if max_samples is not None and max_samples < 1:
        raise CollectError(f"--max-samples must be >= 1, got {max_samples}")
    names = (
        list(SCENARIO_NAMES)
        if scenarios == "all"
        else ([s.strip() for s in scenarios.split(",") if s.strip()] if isinstance(scenarios, str) else list(scenarios))
    )
    if not names:
        raise CollectError("--scenarios is empty")
    loaded = [load_scenario(n) for n in names]
    if config.labels == "outcome":
        from lrmpc.sim.batch import unsupported_crowd

        for sc in loaded:
            why = unsupported_crowd(sc)
            if why is not None:
                raise CollectError(f"--labels outcome: scenario {sc.name!r}: the rollouts {why}")
    out = Path(out)
    if out.is_dir() and not (out / META_FILE).is_file():
        raise CollectError(f"--out {out} is a directory but not a dataset; give a path such as {out / 'risk.npz'}")
    out.parent.mkdir(parents=True, exist_ok=True)
    identity = {"config": config.to_dict(), "seed": seed, "package_version": __version__}
    if config.driver == "lr-mpc":  # the shards depend on the driver's weights, not only on its path
        from lrmpc.planning.lr_mpc import shipped_checkpoint

        ckpt = Path(config.driver_checkpoint) if config.driver_checkpoint else shipped_checkpoint()
        identity["driver_sha256"] = hashlib.sha256(ckpt.read_bytes()).hexdigest()
    shards = _shard_dir(out, identity)
    shards.mkdir(exist_ok=True)
    streamed = out.suffix != ".npz"  # a dataset directory: written from the shards, never whole in memory

    def shard_path(si: int, e: int) -> Path:
        return shards / f"{si}-{loaded[si].name}-{e}.npz"

    results: dict[tuple[int, int], dict] = {}
    tasks = []
    for si, sc in enumerate(loaded):
        for e in range(episodes):
            shard = shard_path(si, e)
            old = _load_shard(shard) if shard.is_file() else None
            if old is not None:
                results[(si, e)] = _summary(old) if streamed else old
            else:
                tasks.append((sc, si, seed, e, config.to_dict()))
    reused = len(results)
    if on_start is not None:
        on_start(len(tasks), reused)
    errors = []
    t0 = time.perf_counter()

    def lost(task, exc):
        return {"scenario": task[0].name, "episode": task[3], "error": f"worker lost: {exc}"}

    retries = DEFAULT_MAX_RETRIES if max_retries is None else max_retries
    with make_executor(backend, workers=workers, address=address, max_retries=retries) as ex:
        for i, res in ex.imap_unordered(collect_episode, tasks, on_lost=lost):
            _, si, _, e, _ = tasks[i]
            if "error" in res:
                errors.append(res)
            else:
                _save_shard(shard_path(si, e), res)
                results[(si, e)] = _summary(res) if streamed else res
            if on_episode is not None:
                on_episode(res)
    wall = time.perf_counter() - t0

    order = sorted(results)
    sizes = [results[o]["n"] if streamed else len(results[o]["labels"]) for o in order]
    if streamed:  # every episode's rows stay in its shard; the metadata needs two small arrays of them
        parts = [_ShardRows(shard_path(*o)) for o in order]
        for o, part in zip(order, parts):
            results[o].update(collision=part.column("collision"), raw_labels=part.column("raw_labels"))
        keys = ("collision", "raw_labels")
    else:
        keys = _SAMPLE_KEYS + tuple(k for k in _OPTIONAL_KEYS if order and all(k in results[o] for o in order))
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
    if len(groups) == 0:
        raise CollectError("no samples collected (every episode failed?): " + "; ".join(r["error"] for r in errors))
    if streamed:
        path = _save_from_shards(out, parts, sizes, pick, groups, meta, config.schema)
    else:
        path = save_dataset(
            out,
            cat["features"],
            cat["labels"],
            meta,
            groups=groups,
            schema=config.schema,
            extra={
                "collision": col,
                "raw_labels": _stored("raw_labels", cat["raw_labels"]),
                **{k: cat[k] for k in _OPTIONAL_KEYS if k in cat},
            },
        )
    if not errors:
        shutil.rmtree(shards, ignore_errors=True)
    return CollectResult(path, len(groups), len(order), errors, wall, reused, meta)
