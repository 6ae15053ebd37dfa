"""Outcome labels (``lrmpc collect --labels outcome``, and the privileged ``oracle``'s risk): what happens if
the robot heads for a candidate.

At a decision with robot position ``p``, guide waypoint ``g`` and candidate ``c``, ``K`` counterfactual
rollouts start from the simulator's exact state (:func:`lrmpc.sim.batch.rollout_batch`, all
candidates x rollouts of the decision in one compiled kernel call). In rollout ``k`` the robot
tracks ``c`` for ``T_c = track_s / dt`` steps (2 s) (or until it is within 5 cm of it), then heads for
``g`` until ``T = (track_s + continue_s) / dt`` steps (3 s), with the tracking controller
``u = (x - p) / |x - p| min(v_max, |x - p| / T_x)`` (:mod:`lrmpc.sim.batch`). ``approach="mpc"``
(default): towards ``c``, ``T_x = N dt``, the driver MPC's horizon, because that is how its MPC
closes in on a waypoint (it plans to reach it at the end of its horizon, so a near candidate means a
slow robot); towards ``g``, and towards ``c`` when ``c`` is the robot's goal (where the MPC's
final-approach cost drives on), or with ``approach="direct"``, ``T_x = dt`` (full speed, stopping
on it). ``controller="dcbf"``: the command made safe by a one-step DCBF filter against every human
at constant velocity and every obstacle, with the driver MPC's ``xi`` and ``margin``;
``avoid_obstacles``: every rollout's command made safe against the obstacles by that filter (the
driver's MPC never drives into a static obstacle, whatever the candidate). The crowd is
the simulator's social force. The
crowd's intent is what a robot cannot know, so each rollout draws it: every human's goal direction
is turned by ``delta ~ N(0, intent_noise^2)`` about its position and its preferred speed scaled by
``clip(1 + speed_noise z, 0.5, 1.5)``, ``z ~ N(0, 1)`` (``K = 1``: the true intent, no noise).
A recorded crowd (``crowd.model: replay``, unaware of the robot) has one future, the recording's:
one rollout per candidate (``K = 1``, spread 0), its humans at their recorded positions.

One rollout's outcome (lower = better; surface distances; ``C`` = ``collision_label``)::

    y_k = C                                                               if rollout k collided
    y_k = lambda_dist / (max(d_min,k, 0) + eps)                           closest approach (human, obstacle)
        + w_intimate * n_int,k / n_k + w_personal * n_pers,k / n_k        share of its n_k steps with the
                                                                          nearest human in the intimate
                                                                          (< 0.45 m) / personal (< 1.2 m) zone
        + w_progress * (1 - clip((|g - p| - |g - p_k,end|) / (v_max T dt), -1, 1))   progress to the guide
                                                                          (1 if it reached the goal)

with the weights of :class:`RolloutScore` (``lambda_dist = 1``, ``eps =
0.05``, ``w_intimate = 5``, ``w_personal = 2``) and the outcome label's own progress weight
``w_progress`` = :attr:`OutcomeConfig.w_progress` (15, chosen in closed loop on training seeds:
``src/lrmpc/models/penn_outcome.md``); at most ``20 + 5 + 2 + 2 w_progress`` without a collision,
capped at ``C``.
The stored label is the mean ``y = (1/K) sum_k y_k`` (the PENN's mean target); ``label_std`` (the
spread ``sqrt((1/K) sum_k (y_k - y)^2)``, the aleatoric part) and ``collision_prob`` (the share of
colliding rollouts) are stored beside it. ``collision`` (the dataset's flag) is set when every
rollout collided.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lrmpc.checks import integer_at_least, non_negative, one_of, positive, require


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


#: the rollouts' controllers (:attr:`OutcomeConfig.controller`)
ROLLOUT_CONTROLLERS = ("track", "dcbf", "mixed")

#: the label of a colliding candidate and the cap of every label (``lrmpc collect --collision-label``)
COLLISION_LABEL = 50.0


@dataclass(frozen=True)
class RolloutScore:
    """Weights of the rollout labels (this module's and :mod:`lrmpc.pipelines.collect`'s ``rollout``
    and ``hindsight`` labels): ``lambda_dist`` / (closest approach m + ``eps``), ``w_intimate`` /
    ``w_personal`` times the share of steps with the nearest human within ``intimate`` / ``personal``
    m (surface), ``w_progress`` times the missing progress (the outcome label uses
    :attr:`OutcomeConfig.w_progress` instead)."""

    lambda_dist: float = 1.0
    eps: float = 0.05
    w_intimate: float = 5.0
    w_personal: float = 2.0
    w_progress: float = 5.0
    intimate: float = 0.45
    personal: float = 1.2

    def __post_init__(self):
        positive(self, "eps", "intimate")
        non_negative(self, "lambda_dist", "w_intimate", "w_personal", "w_progress")
        require(self, "personal", _is_number(self.personal) and self.personal > self.intimate, "> intimate")


@dataclass(frozen=True)
class OutcomeConfig:
    """Outcome-label rollouts (module docstring): seconds tracking the candidate (``track_s``), then
    heading for the guide (``continue_s``); ``n_rollouts`` K per candidate; the crowd's intent noise
    (``intent_noise`` rad, ``speed_noise`` relative); ``w_progress``: the weight of missing progress;
    ``controller``: ``"track"`` (the plain tracking controller), ``"dcbf"`` (the same, made safe by
    the one-step DCBF filter of :mod:`lrmpc.sim.batch` with the driver's MPC ``xi`` and ``margin``) or
    ``"mixed"`` (every second rollout filtered: a robot that may or may not dodge in time; a
    recording gets one rollout of each); ``approach``: ``"mpc"`` (the robot closes in on the
    candidate as the driver's MPC does) or ``"direct"`` (at full speed); ``avoid_obstacles``: every
    rollout's command is also made safe against the static obstacles (the same one-step DCBF filter,
    the humans left out where the controller does not filter), as the driver's DCBF-MPC keeps off
    them: a candidate behind an obstacle then costs the detour, not a collision (module docstring)."""

    track_s: float = 2.0
    continue_s: float = 1.0
    n_rollouts: int = 4
    intent_noise: float = 0.35
    speed_noise: float = 0.15
    w_progress: float = 15.0
    controller: str = "track"
    approach: str = "mpc"
    avoid_obstacles: bool = False

    def __post_init__(self):
        positive(self, "track_s")
        non_negative(self, "continue_s", "intent_noise", "speed_noise", "w_progress")
        integer_at_least(self, 1, "n_rollouts")
        one_of(self, "controller", ROLLOUT_CONTROLLERS)
        one_of(self, "approach", ("mpc", "direct"))


def rollout_value(score: RolloutScore, w_progress: float, min_clearance, n_intimate, n_personal, n_steps, progress):
    """One rollout's label without the collision cap (module docstring; scalars or arrays alike):
    ``lambda_dist / (max(min_clearance, 0) + eps) + w_intimate n_intimate / n_steps + w_personal
    n_personal / n_steps + w_progress (1 - progress)``, ``min_clearance`` in m (surface), ``progress``
    already clipped to [-1, 1] (1 at the goal)."""
    return (
        score.lambda_dist / (np.maximum(min_clearance, 0.0) + score.eps)
        + score.w_intimate * n_intimate / n_steps
        + score.w_personal * n_personal / n_steps
        + w_progress * (1.0 - progress)
    )


def rollout_steps(cfg: OutcomeConfig, dt: float) -> tuple[int, int]:
    """``(T_c, T)``: the steps tracking the candidate and the rollout's whole length at step ``dt`` s."""
    track = max(1, int(round(cfg.track_s / dt)))
    return track, track + int(round(cfg.continue_s / dt))


def perturbed_intents(sim, k: int, cfg: OutcomeConfig, rng) -> tuple[np.ndarray, np.ndarray]:
    """``k`` draws of the crowd's intent: goals ``(k, N, 2)`` and preferred speeds ``(k, N)``."""
    n = sim.n_humans
    if cfg.n_rollouts == 1:
        return np.repeat(sim.human_goals[None], k, 0), np.repeat(sim.human_v_pref[None], k, 0)
    rel = sim.human_goals - sim.human_positions
    a = rng.normal(0.0, cfg.intent_noise, size=(k, n)) if cfg.intent_noise else np.zeros((k, n))
    c, s = np.cos(a), np.sin(a)
    goals = sim.human_positions + np.stack([c * rel[:, 0] - s * rel[:, 1], s * rel[:, 0] + c * rel[:, 1]], axis=-1)
    scale = np.clip(1.0 + cfg.speed_noise * rng.standard_normal((k, n)), 0.5, 1.5)
    return goals, sim.human_v_pref * scale


def outcome_labels(
    sim, candidates, guide_point, cfg: OutcomeConfig, score, collision_label: float, rng, mpc=None, future=None
):
    """Outcome labels of candidates ``(M, 2)`` from the state of ``sim`` (not changed; module
    docstring); ``score``: the other weights and the zone radii; ``mpc``: the driver's
    :class:`~lrmpc.planning.mpc.config.MPCConfig` (its ``xi``, ``margin`` and ``horizon``; None: the
    defaults); ``future``: the humans' positions ``(T + 1, N, 2)`` over the rollouts' ``T`` steps
    (NaN where absent) to roll out against instead of the crowd (one future: one rollout per
    candidate, as for a recording; :func:`lrmpc.sim.batch.rollout_batch`).
    Returns ``(mean (M,), std (M,), collision_prob (M,))``."""
    from lrmpc.planning.mpc.config import MPCConfig, is_final_approach
    from lrmpc.sim.batch import rollout_batch

    mpc = MPCConfig() if mpc is None else mpc
    cands = np.asarray(candidates, float).reshape(-1, 2)
    recorded = sim.scenario.crowd.model == "replay" or future is not None
    mixed = cfg.controller == "mixed"
    m, K = len(cands), (2 if mixed else 1) if recorded else cfg.n_rollouts
    track, total = rollout_steps(cfg, sim.dt)
    goals, v_pref = (None, None) if recorded else perturbed_intents(sim, m * K, cfg, rng)
    filtered = np.tile(np.arange(K) % 2 == 1, m) if mixed else cfg.controller == "dcbf"
    g = np.asarray(guide_point, float)
    at_goal = is_final_approach(cands, sim.robot_goal)  # the MPC drives on to its goal (final-approach cost)
    approach = np.where(at_goal | (cfg.approach == "direct"), 0.0, mpc.horizon * sim.dt)
    out = rollout_batch(
        sim, np.repeat(cands, K, axis=0), g, switch_steps=track, n_steps=total, goals=goals, v_pref=v_pref,
        intimate=score.intimate, personal=score.personal, safety=(mpc.xi, mpc.margin), filtered=filtered,
        approach_time=np.repeat(approach, K), future=future, obstacle_safety=cfg.avoid_obstacles,
    )  # fmt: skip
    r = sim.scenario.robot
    d0 = float(np.linalg.norm(g - sim.robot_position))
    progress = (d0 - np.linalg.norm(g - out.final_position, axis=1)) / (r.v_max * total * sim.dt)
    progress = np.where(out.reached_goal, 1.0, np.clip(progress, -1.0, 1.0))
    steps = np.maximum(out.steps, 1)
    y = rollout_value(score, cfg.w_progress, out.min_clearance, out.intimate_steps, out.personal_steps, steps, progress)
    y = np.where(out.collided, collision_label, np.minimum(y, collision_label)).reshape(m, K)
    return y.mean(axis=1), y.std(axis=1), out.collided.reshape(m, K).mean(axis=1)


def _clearance(sim) -> tuple[float, float]:
    """Surface clearance of the robot to the nearest human (inf without humans) and to anything."""
    r = sim.scenario.robot.radius
    p = sim.robot_position
    h = np.linalg.norm(sim.human_positions - p, axis=1) - sim.human_radii - r if sim.n_humans else np.zeros(0)
    o = np.linalg.norm(sim.obstacles.centers - p, axis=1) - sim.obstacles.radii - r
    ch = float(h.min()) if len(h) else float("inf")
    co = float(o.min()) if len(o) else float("inf")
    return ch, min(ch, co)


def rollout_label(sim, candidate, guide_point, controller, steps: int, score: RolloutScore) -> tuple[float, bool]:
    """Drive a clone of ``sim`` towards ``candidate`` with ``controller`` for ``steps`` steps; returns
    ``(label without the collision cap, collided)`` (:class:`RolloutScore`, the ``rollout`` label of ``lrmpc collect``). ``sim`` is not changed."""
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
    value = rollout_value(score, score.w_progress, c_min, n_int, n_pers, n, float(np.clip(progress, -1.0, 1.0)))
    return float(value), False


def rollout_labels(sim, candidates, guide_point, controller, steps: int, score: RolloutScore):
    """:func:`rollout_label` of every candidate ``(M, 2)``: ``(raw (M,), collision (M,))``."""
    out = [rollout_label(sim, c, guide_point, controller, steps, score) for c in np.asarray(candidates, float)]
    return np.array([o[0] for o in out], float), np.array([o[1] for o in out], bool)
