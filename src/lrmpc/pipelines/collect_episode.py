"""One collection episode, a worker task of ``lrmpc collect``: the driver's decisions, the kept
candidates' features and their labels (:mod:`lrmpc.pipelines.risk_labels`,
:mod:`lrmpc.planning.outcome_labels`)."""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from lrmpc.pipelines.collect_config import GROUP_STRIDE, CollectConfig
from lrmpc.pipelines.risk_labels import (
    HumanTrack,
    final_labels,
    heuristic_labels,
    hindsight_labels,
    with_heuristic_risk,
)
from lrmpc.planning.outcome_labels import outcome_labels, rollout_labels


def make_driver(cfg: CollectConfig):
    """The planner that drives the robot while collecting (``cfg.driver``)."""
    from lrmpc.planning.registry import spec

    options = {**(spec(cfg.driver).paper_options if cfg.paper_setup else {}), "guide": cfg.guide}
    if cfg.driver == "lr-mpc":
        from lrmpc.planning.lr_mpc import LRMPCPlanner

        return LRMPCPlanner.from_overrides(checkpoint=cfg.driver_checkpoint, **options)
    from lrmpc.planning.hr_mpc import HRMPCPlanner

    return HRMPCPlanner.from_overrides(**options)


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
    from lrmpc.sim.simulator import CrowdSim

    t0 = time.perf_counter()
    sim = CrowdSim(scenario, seed=seed, episode=episode)
    planner = make_driver(cfg)
    planner.reset(seed=int(np.random.SeedSequence([seed, episode, 1]).generate_state(1)[0]))  # as run_episode
    rng = np.random.default_rng([seed, scenario_index, episode, 7])
    labeller = _Labeller(cfg, sim, planner, np.random.default_rng([seed, scenario_index, episode, 13]))
    feats = []
    steps = 0
    while sim.outcome is None and (cfg.max_steps is None or steps < cfg.max_steps):
        obs = sim.observe()
        action = planner.act(obs, explain=True)
        ex = with_heuristic_risk(action.explanation, obs, planner.config.risk)
        cands = np.asarray(ex["candidates"], float)
        c = len(cands)
        k = c if cfg.candidates_per_step == 0 else min(cfg.candidates_per_step, c)
        keep = np.sort(rng.choice(c, size=k, replace=False))
        guide_point = np.asarray(ex["guide_waypoint"], float)
        feats.append(candidate_features(obs, cands[keep], guide_point, version=cfg.feature_version))
        labeller.label(steps, obs, ex, keep, cands[keep], guide_point)
        sim.step(np.asarray(action.velocity, float))
        steps += 1
        labeller.after_step()
    raw, col = labeller.finish()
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
        out["label_std"] = _cat32(labeller.spreads)
        out["collision_prob"] = _cat32(labeller.pcols)
    return out


def _cat32(parts: list) -> np.ndarray:
    return np.concatenate(parts).astype(np.float32) if parts else np.zeros(0, np.float32)


class _Labeller:
    """The labels of one episode's kept candidates, decision by decision (``cfg.labels``); hindsight
    labels wait for the episode's end, when the crowd's future is known."""

    def __init__(self, cfg: CollectConfig, sim, planner, intent_rng):
        from lrmpc.planning.mpc.controller import DCBFController

        self.cfg, self.sim, self.planner, self.intent_rng = cfg, sim, planner, intent_rng
        self.rollout_ctrl = None
        if cfg.labels == "rollout":
            self.rollout_ctrl = DCBFController(dataclasses.replace(planner.config.mpc, dt=sim.dt))
        self.horizon = max(1, int(round(cfg.rollout_horizon_s / sim.dt)))
        self.track = HumanTrack(sim) if cfg.labels == "hindsight" else None
        self.pending = []  # hindsight: (step, robot position, kept candidates, guide point, sensed ids, collision)
        self.raws, self.cols, self.spreads, self.pcols = [], [], [], []

    def label(self, step: int, obs, ex: dict, keep, cands, guide_point) -> None:
        cfg, sim = self.cfg, self.sim
        if cfg.labels == "heuristic":
            raw, col = heuristic_labels(ex, keep, cfg.collision_label)
        elif cfg.labels == "rollout":
            raw, col = rollout_labels(sim, cands, guide_point, self.rollout_ctrl, self.horizon, cfg.rollout)
        elif cfg.labels == "outcome":
            raw, std, pcol = outcome_labels(
                sim, cands, guide_point, cfg.outcome, cfg.rollout, cfg.collision_label, self.intent_rng,
                mpc=self.planner.config.mpc,
            )  # fmt: skip
            col = pcol >= 1.0
            self.spreads.append(std)
            self.pcols.append(pcol)
        else:  # hindsight: labelled once the episode's future is known
            _, col = heuristic_labels(ex, keep, cfg.collision_label)
            self.pending.append((step, obs.robot.position.copy(), cands, guide_point, obs.humans.ids.copy(), col))
            raw = None
        self.raws.append(raw)
        self.cols.append(col)

    def after_step(self) -> None:
        if self.track is not None:
            self.track.record(self.sim)

    def finish(self) -> tuple[np.ndarray, np.ndarray]:
        """``(raw (M,), collision (M,))`` of every kept candidate of the episode."""
        raws, risk = self.raws, self.planner.config.risk
        if self.track is not None:
            for i, (step, p0, cands, guide_point, ids, col) in enumerate(self.pending):
                raws[i] = hindsight_labels(
                    risk, self.sim, self.track, step, p0, cands, guide_point, ids, col, self.horizon
                )
        raw = np.concatenate(raws) if raws else np.zeros(0)
        col = np.concatenate(self.cols) if self.cols else np.zeros(0, bool)
        return raw, col
