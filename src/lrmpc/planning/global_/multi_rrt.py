"""Multi-RRT: a multi-directional, multi-tree RRT with heuristic-informed sampling (paper Sec. III.C).

After Sun et al. (multi-tree guided RRT, Procedia CS 2022; Multi-Risk-RRT, IEEE T-IV 2024), with
the kinematic constraints removed (holonomic 2-D points, straight edges):

* **Trees.** One forest of nodes with a label per node: ``0`` the tree rooted at the start (the
  robot), ``1`` the tree rooted at the goal, ``>= 2`` sub-trees rooted at samples that no tree could
  reach (the extension from the nearest node towards the sample was blocked and the sample is more
  than ``connect_distance`` from every node), at most ``max_subtrees`` of them. After every new node
  the nearest node of each other tree within ``connect_distance`` is tried with a straight,
  collision-checked edge: a sub-tree that meets another tree is merged into it (re-rooted at the
  meeting node), so a sub-tree that meets a rooted tree hands it a whole explored corridor at once.
  While no start-goal path exists, the branch from the root into the most recently merged sub-tree
  (up to its node nearest the other root) is the *heuristic* that guided sampling follows. The start
  and goal trees meeting is a solution.
* **Sampling.** Each iteration is, with probability ``goal_bias``, a goal-directed extension (the
  start tree towards the goal, the goal tree towards the start, alternately). Otherwise a point is
  drawn: with probability ``heuristic_ratio`` from a Gaussian (std ``heuristic_std`` m) around a
  point taken uniformly by arc length on the current heuristic path, when there is one, else
  uniformly in the bounds. Samples inside inflated obstacles are rejected. The heuristic path is,
  in order of preference: the best start-goal path found so far in this call, the previous path
  given by the caller (re-planning), the merged sub-tree branch above. With the defaults
  (``goal_bias`` 0.1, ``heuristic_ratio`` 0.5) the split is 10% goal-directed, 45% Gaussian around
  the heuristic and 45% uniform when a heuristic exists, and 10% / 90% uniform otherwise.
* **Extension** is RRT-Connect-like: from the nearest node (over all trees, by a vectorised distance
  scan over the node array; cheaper than rebuilding a k-d tree for a growing tree of a few hundred
  nodes) up to ``max_extend_steps`` steps of ``step_size`` m towards the sample, stopping at the
  first blocked edge. Every edge is checked exactly against the inflated circles (vectorised
  segment-to-centre distances, :mod:`lrmpc.planning.global_.collision`).
* **After the first solution** the search goes on for ``refine_iterations`` more iterations (a count,
  not a time, so that a seed fixes the result); every start-goal connection is a candidate. The
  ``candidates_smoothed`` shortest raw candidates are shortcut (greedy farthest-visible pulling,
  then ``smoothing_rounds`` rounds of cutting every corner as deeply as is free and pulling again)
  and the shortest result is returned.
* **Time budget.** ``plan`` stops at ``budget_s`` in any case (checked every iteration); without a
  solution by then it returns ``GlobalPath(found=False)`` whose waypoints run from the start along
  the start tree to its node nearest the goal. A start or goal outside the bounds or inside an
  inflated obstacle raises ``ValueError`` naming which and why. A free straight start-goal segment
  is returned at once.
* **Determinism.** The random stream is a seeded ``np.random.Generator``; the result depends only on
  the seed as long as the search ends before the budget (the usual case; the budget is a safety cap).

Re-planning from the robot's moving position, with the previous path as heuristic and a switching
margin for stability, is :mod:`lrmpc.planning.global_.replanning`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from lrmpc.planning.global_.base import GlobalPath, World, path_length
from lrmpc.planning.global_.collision import CollisionChecker

START_TREE = 0
GOAL_TREE = 1
_TRIES_PER_TREE = 3  # edges tried from one new chain to one other tree (closest pairs first)


@dataclass(frozen=True)
class MultiRRTConfig:
    """Every default of Multi-RRT and of its re-planning wrapper (distances m, times s)."""

    step_size: float = 1.0
    """Length of one tree edge (m) when extending towards a sample (the last step may be shorter)."""
    max_extend_steps: int = 6
    """Steps of ``step_size`` taken towards one sample at most (1 = classic RRT extend)."""
    connect_distance: float = 2.5
    """Trees whose nodes come within this distance (m) are joined by a collision-checked edge; also
    the minimum distance of a sample from every node for it to start a new sub-tree."""
    goal_bias: float = 0.1
    """Probability of a goal-directed extension (start tree towards the goal / goal tree towards the start)."""
    heuristic_ratio: float = 0.5
    """Of the other iterations, the fraction sampled around the heuristic path (when there is one);
    the rest are uniform in the bounds."""
    heuristic_std: float = 0.75
    """Standard deviation (m, per axis) of the Gaussian samples around the heuristic path."""
    max_subtrees: int = 8
    """Most sub-trees alive at once (the start and goal trees not counted)."""
    max_iterations: int = 20_000
    """Hard cap on iterations per ``plan`` call (the time budget usually ends it first)."""
    refine_iterations: int = 50
    """Iterations run after the first start-goal connection to collect more candidate paths."""
    candidates_smoothed: int = 3
    """How many of the shortest raw candidate paths are shortcut; the shortest result wins."""
    smoothing_rounds: int = 6
    """Rounds of (cut every corner as deeply as is free, greedy shortcut) after the first greedy
    shortcut; 0 = greedy shortcut only."""
    collision_margin: float = 1e-3
    """Extra inflation (m) of every obstacle inside the checks, against round-off on grazing edges."""
    switch_margin: float = 0.05
    """Re-planning stability: a new path replaces the (still valid) previous one only when it is
    shorter than ``(1 - switch_margin)`` times the previous path's remaining length."""
    replan_period: int = 10
    """Synchronous re-planning: re-plan on every ``replan_period``-th ``update`` call (10 steps = 2.5 s at dt 0.25)."""
    replan_budget_s: float = 0.05
    """Time budget (s) of each asynchronous re-plan (the first plan of ``reset`` uses ``initial_budget_s``)."""
    initial_budget_s: float = 0.5
    """Time budget (s) of the first plan made by ``reset`` in the asynchronous mode."""
    sync_budget_s: float = 2.0
    """Time cap (s) of every plan in the synchronous mode, the benchmark's: a safety cap only, far
    above what a plan takes, so that the iteration counts (the first solution +
    ``refine_iterations``, at most ``max_iterations``) end each plan and an episode's seed fixes its
    paths on any machine (the plan times behind it: ``docs/studies/tuning.md``)."""
    lookahead_m: float = 3.0
    """Arc length (m) ahead of the robot's closest path point at which the global waypoint is taken;
    kept inside the 5 m sensing range so that the waypoint is a point the local planner can see."""
    async_min_period_s: float = 0.05
    """Asynchronous re-planning: minimum time (s) between the starts of two re-plans of the worker."""

    def __post_init__(self):
        positive = ("step_size", "connect_distance", "heuristic_std", "replan_budget_s",
                    "initial_budget_s", "sync_budget_s", "lookahead_m")  # fmt: skip
        for name in positive:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"MultiRRTConfig.{name} must be a positive number, got {value!r}")
        for name in ("goal_bias", "heuristic_ratio", "switch_margin"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and 0.0 <= value < 1.0):
                raise ValueError(f"MultiRRTConfig.{name} must be in [0, 1), got {value!r}")
        ints = {"max_extend_steps": 1, "max_subtrees": 0, "max_iterations": 1, "refine_iterations": 0,
                "candidates_smoothed": 1, "smoothing_rounds": 0, "replan_period": 1}  # fmt: skip
        for name, low in ints.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"MultiRRTConfig.{name} must be an integer >= {low}, got {value!r}")
        if not (isinstance(self.collision_margin, (int, float)) and 0.0 <= self.collision_margin < 0.1):
            raise ValueError(f"MultiRRTConfig.collision_margin must be in [0, 0.1), got {self.collision_margin!r}")
        if not (isinstance(self.async_min_period_s, (int, float)) and self.async_min_period_s >= 0):
            raise ValueError(f"MultiRRTConfig.async_min_period_s must be >= 0, got {self.async_min_period_s!r}")


@dataclass(frozen=True)
class MultiRRTResult:
    """Everything one ``plan`` call produced (for plots and diagnostics).

    ``path``: the :class:`GlobalPath`. ``raw_path`` ``(R, 2)``: the chosen tree path before
    shortcutting. ``nodes`` ``(N, 2)``, ``parents`` ``(N,)`` (``-1`` at roots) and ``labels`` ``(N,)``
    (0 start tree, 1 goal tree, >= 2 sub-trees; labels after merging): the forest. ``iterations``;
    ``subtrees_started`` and ``merges`` counts; ``first_solution_ms``: time to the first start-goal
    connection (None if none, 0.0 for a free straight segment); ``candidates``: start-goal
    connections found.
    """

    path: GlobalPath
    raw_path: np.ndarray
    nodes: np.ndarray
    parents: np.ndarray
    labels: np.ndarray
    iterations: int
    subtrees_started: int
    merges: int
    first_solution_ms: float | None
    candidates: int


class _Forest:
    """Nodes of all trees in flat, growing arrays: positions, parent index (-1 at a root), tree label."""

    def __init__(self, capacity: int = 256):
        self.xy = np.empty((capacity, 2))
        self.parent = np.empty(capacity, dtype=np.int64)
        self.label = np.empty(capacity, dtype=np.int64)
        self.n = 0

    def add(self, points: np.ndarray, parent: int, label: int) -> int:
        """Append a chain ``points`` ``(M, 2)`` hanging from ``parent``; returns the index of the last one."""
        m = len(points)
        if self.n + m > len(self.xy):
            cap = max(2 * len(self.xy), self.n + m)
            for name in ("xy", "parent", "label"):
                old = getattr(self, name)
                new = np.empty((cap, *old.shape[1:]), dtype=old.dtype)
                new[: self.n] = old[: self.n]
                setattr(self, name, new)
        idx = np.arange(self.n, self.n + m)
        self.xy[idx] = points
        self.parent[idx] = np.concatenate([[parent], idx[:-1]])
        self.label[idx] = label
        self.n += m
        return int(idx[-1])

    def d2(self, q: np.ndarray) -> np.ndarray:
        diff = self.xy[: self.n] - q
        return np.einsum("ij,ij->i", diff, diff)

    def branch(self, i: int) -> list[int]:
        """Node indices from ``i`` up to its root."""
        out = []
        while i != -1:
            out.append(i)
            i = int(self.parent[i])
        return out

    def reroot_under(self, b: int, a: int) -> None:
        """Make ``b`` the root of its tree (reversing the parent links on its branch), then hang it from ``a``."""
        prev, cur = a, b
        while cur != -1:
            nxt = int(self.parent[cur])
            self.parent[cur] = prev
            prev, cur = cur, nxt


class MultiRRT:
    """The Multi-RRT global planner (a :class:`~lrmpc.planning.global_.base.GlobalPlanner`).

    ``MultiRRT(config, seed=K)`` owns a ``np.random.Generator`` seeded with ``K``; successive ``plan``
    calls continue its stream, and ``plan(..., seed=K)`` uses a fresh generator for that call only.
    """

    name = "multi-rrt"

    def __init__(self, config: MultiRRTConfig | None = None, seed: int | None = None):
        self.config = config or MultiRRTConfig()
        self.rng = np.random.default_rng(seed)
        self.last_result: MultiRRTResult | None = None

    def plan(self, start, goal, world: World, budget_s: float, *, seed=None, heuristic=None) -> GlobalPath:
        """A path from ``start`` to ``goal`` (``(2,)`` each) in ``world`` within ``budget_s`` s.

        ``heuristic``: an optional polyline ``(P, 2)`` (e.g. the previous path) that guided sampling
        follows until this call finds its own solution. See :meth:`plan_detailed` for the forest.
        """
        return self.plan_detailed(start, goal, world, budget_s, seed=seed, heuristic=heuristic).path

    def plan_detailed(self, start, goal, world: World, budget_s: float, *, seed=None, heuristic=None) -> MultiRRTResult:
        t0 = time.perf_counter()
        cfg = self.config
        rng = self.rng if seed is None else np.random.default_rng(seed)
        checker = CollisionChecker(world, cfg.collision_margin)
        start = np.asarray(start, float).reshape(2)
        goal = np.asarray(goal, float).reshape(2)
        for label, point in (("start", start), ("goal", goal)):
            why = checker.explain(point, label)
            if why:
                raise ValueError(why)
        if not (isinstance(budget_s, (int, float)) and budget_s > 0):
            raise ValueError(f"budget_s must be a positive number of seconds, got {budget_s!r}")
        deadline = t0 + float(budget_s)

        forest = _Forest()
        forest.add(start[None], -1, START_TREE)
        forest.add(goal[None], -1, GOAL_TREE)

        if checker.segment_free(start, goal):
            wp = np.array([start, goal])
            ms = (time.perf_counter() - t0) * 1e3
            return self._finish(wp, wp, forest, ms, True, 0, 0, 0, 0.0, 1)

        lo, hi = checker.lo, checker.hi
        guide = None if heuristic is None else _as_polyline(heuristic)
        guide_cum = None if guide is None else _cumlen(guide)
        guide_from_merge = False
        candidates: list[tuple[float, int, int]] = []  # (raw length, start-tree node, goal-tree node)
        guided_by = 0  # number of candidates when the heuristic was last taken from them
        next_label = GOAL_TREE + 1
        n_subtrees = subtrees_started = merges = 0
        first_ms = None
        iterations = 0
        stop_at = cfg.max_iterations
        step, conn2 = cfg.step_size, cfg.connect_distance**2

        def try_connect(first: int) -> None:
            """Join the tree of the new nodes ``first..n-1`` (one chain, one tree) to each other tree
            within ``connect_distance``: the closest (new node, other node) pairs are tried in order,
            up to ``_TRIES_PER_TREE`` per other tree, with a collision-checked edge."""
            nonlocal n_subtrees, merges, first_ms, stop_at, guide, guide_cum, guide_from_merge
            n = forest.n
            diff = forest.xy[first:n, None, :] - forest.xy[None, :n, :]
            d2 = np.einsum("mnj,mnj->mn", diff, diff)
            d2[:, forest.label[:n] == forest.label[first]] = np.inf
            flat = np.flatnonzero(d2 <= conn2)
            if not len(flat):
                return
            flat = flat[np.argsort(d2.ravel()[flat], kind="stable")]
            tries: dict[int, int] = {}
            for f in flat.tolist():
                i, j = first + f // n, f % n
                li, lj = int(forest.label[i]), int(forest.label[j])
                if li == lj or tries.get(lj, 0) >= _TRIES_PER_TREE:
                    continue
                tries[lj] = tries.get(lj, 0) + 1
                if not checker.segment_free(forest.xy[i], forest.xy[j]):
                    continue
                tries[lj] = _TRIES_PER_TREE  # joined: no more edges to that tree from this chain
                if {li, lj} == {START_TREE, GOAL_TREE}:
                    sg = (i, j) if li == START_TREE else (j, i)
                    candidates.append((_raw_len(forest, sg), *sg))
                    if first_ms is None:
                        first_ms = (time.perf_counter() - t0) * 1e3
                        stop_at = min(stop_at, iterations + cfg.refine_iterations)
                    continue
                # merge: the sub-tree side (the smaller one if both are sub-trees) is re-rooted
                if li <= GOAL_TREE or (lj > GOAL_TREE and _count(forest, li) >= _count(forest, lj)):
                    keep, gone, a, b = li, lj, i, j
                else:
                    keep, gone, a, b = lj, li, j, i
                forest.reroot_under(b, a)
                forest.label[: forest.n][forest.label[: forest.n] == gone] = keep
                n_subtrees -= 1
                merges += 1
                if keep <= GOAL_TREE and not candidates and (guide is None or guide_from_merge):
                    # the merged sub-tree becomes heuristic guidance: root -> its node nearest the other root
                    other = goal if keep == START_TREE else start
                    members = np.flatnonzero(forest.label[: forest.n] == keep)
                    tip = int(members[np.argmin(forest.d2(other)[members])])
                    guide = forest.xy[forest.branch(tip)]
                    guide_cum, guide_from_merge = _cumlen(guide), True

        while iterations < stop_at and time.perf_counter() < deadline:
            iterations += 1
            r = rng.random()
            if r < cfg.goal_bias:
                tree = START_TREE if iterations % 2 else GOAL_TREE
                q = goal if tree == START_TREE else start
                members = np.flatnonzero(forest.label[: forest.n] == tree)
                nearest = int(members[np.argmin(forest.d2(q)[members])])
            else:
                if guide is not None and rng.random() < cfg.heuristic_ratio:
                    q = _point_at(guide, guide_cum, rng.random() * guide_cum[-1]) + rng.normal(
                        0.0, cfg.heuristic_std, 2
                    )
                    q = np.clip(q, lo, hi)
                else:
                    q = lo + rng.random(2) * (hi - lo)
                if not checker.point_free(q):
                    continue
                d2 = forest.d2(q)
                nearest = int(np.argmin(d2))
            # extend towards q: up to max_extend_steps edges, stopping before the first blocked one
            base = forest.xy[nearest]
            delta = q - base
            dist = float(np.hypot(delta[0], delta[1]))
            if dist < 1e-9:
                continue
            n_steps = min(cfg.max_extend_steps, math.ceil(dist / step))
            s = np.minimum(np.arange(1, n_steps + 1) * step, dist) / dist
            pts = base + s[:, None] * delta
            ok = checker.segments_free(np.vstack([base[None], pts[:-1]]), pts)
            n_ok = len(ok) if ok.all() else int(np.argmin(ok))
            if n_ok:
                first_new = forest.n
                forest.add(pts[:n_ok], nearest, int(forest.label[nearest]))
                try_connect(first_new)
            elif r >= cfg.goal_bias and n_subtrees < cfg.max_subtrees and float(d2[nearest]) > conn2:
                forest.add(q[None], -1, next_label)  # a sample no tree reaches starts a sub-tree
                next_label += 1
                n_subtrees += 1
                subtrees_started += 1
                try_connect(forest.n - 1)
            if len(candidates) != guided_by:  # the best start-goal path found so far becomes the heuristic
                guided_by, guide_from_merge = len(candidates), False
                guide = self._raw_path(forest, *min(candidates)[1:])
                guide_cum = _cumlen(guide)

        if not candidates:
            members = np.flatnonzero(forest.label[: forest.n] == START_TREE)
            tip = int(members[np.argmin(forest.d2(goal)[members])])
            wp = forest.xy[forest.branch(tip)[::-1]]
            ms = (time.perf_counter() - t0) * 1e3
            return self._finish(wp, wp, forest, ms, False, iterations, subtrees_started, merges, None, 0)

        best_raw = best = None
        for _, s_node, g_node in sorted(set(candidates))[: cfg.candidates_smoothed]:
            raw = self._raw_path(forest, s_node, g_node)
            smooth = shortcut_path(raw, checker, cfg.smoothing_rounds)
            if best is None or path_length(smooth) < path_length(best):
                best_raw, best = raw, smooth
        ms = (time.perf_counter() - t0) * 1e3
        return self._finish(best, best_raw, forest, ms, True, iterations, subtrees_started, merges, first_ms,
                            len(candidates))  # fmt: skip

    @staticmethod
    def _raw_path(forest: _Forest, s: int, g: int) -> np.ndarray:
        return forest.xy[forest.branch(s)[::-1] + forest.branch(g)]

    def _finish(self, wp, raw, forest, ms, found, iterations, started, merges, first_ms, n_cand) -> MultiRRTResult:
        n = forest.n
        result = MultiRRTResult(
            path=GlobalPath(np.array(wp, float), path_length(wp), ms, found),
            raw_path=np.array(raw, float),
            nodes=forest.xy[:n].copy(),
            parents=forest.parent[:n].copy(),
            labels=forest.label[:n].copy(),
            iterations=iterations,
            subtrees_started=started,
            merges=merges,
            first_solution_ms=first_ms,
            candidates=n_cand,
        )
        self.last_result = result
        return result


def shortcut_path(waypoints, checker: CollisionChecker, rounds: int = 4) -> np.ndarray:
    """Shorten a collision-free polyline ``(P, 2)`` while keeping it collision-free and its end points.

    Greedy farthest-visible pulling (from each kept vertex jump to the farthest later vertex whose
    straight segment is free; all later vertices are checked at once), then ``rounds`` times: cut
    every corner as deeply as is free (the corner ``v`` between ``p`` and ``n`` is replaced by
    ``v + t (p - v)`` and ``v + t (n - v)`` for the largest free ``t`` of a few fractions, all tested
    at once) and pull again. The vertices slide towards the taut (locally shortest) path, which
    wraps the inflated circles as a fine polygon. Never longer than the input.
    """
    wp = _as_polyline(waypoints)
    out = _greedy_pull(wp, checker)
    for _ in range(rounds):
        if len(out) <= 2:
            break
        out = _greedy_pull(_cut_corners(out, checker), checker)
    return out if path_length(out) <= path_length(wp) else wp


_CUT_FRACTIONS = np.array([0.95, 0.8, 0.6, 0.4, 0.25, 0.12, 0.05, 0.02])


def _cut_corners(wp: np.ndarray, checker: CollisionChecker) -> np.ndarray:
    out = [wp[0]]
    for i in range(1, len(wp) - 1):
        p, v, n = out[-1], wp[i], wp[i + 1]
        t = _CUT_FRACTIONS[:, None]
        a, b = v + t * (p - v), v + t * (n - v)
        free = checker.segments_free(a, b)
        if free.any():
            k = int(np.argmax(free))
            out.extend([a[k], b[k]])
        else:
            out.append(v)
    out.append(wp[-1])
    return np.array(out)


def _greedy_pull(wp: np.ndarray, checker: CollisionChecker) -> np.ndarray:
    keep = [0]
    i, last = 0, len(wp) - 1
    while i < last:
        later = wp[i + 1 :]
        free = checker.segments_free(wp[i], later)
        free[0] = True  # an edge of a valid path (guards against round-off on the margin)
        i = i + 1 + int(np.flatnonzero(free)[-1])
        keep.append(i)
    return wp[keep]


def _as_polyline(points) -> np.ndarray:
    wp = np.asarray(points, float).reshape(-1, 2)
    if len(wp) == 0:
        raise ValueError("a path needs at least one point")
    return wp


def _cumlen(wp: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(wp, axis=0), axis=1))])


def _point_at(wp: np.ndarray, cum: np.ndarray, s: float) -> np.ndarray:
    if len(wp) == 1 or cum[-1] <= 0:
        return wp[0].copy()
    j = min(int(np.searchsorted(cum, s, side="right")) - 1, len(wp) - 2)
    frac = (s - cum[j]) / max(cum[j + 1] - cum[j], 1e-12)
    return wp[j] + frac * (wp[j + 1] - wp[j])


def _count(forest: _Forest, label: int) -> int:
    return int(np.count_nonzero(forest.label[: forest.n] == label))


def _raw_len(forest: _Forest, c: tuple[int, int]) -> float:
    return path_length(MultiRRT._raw_path(forest, *c))
