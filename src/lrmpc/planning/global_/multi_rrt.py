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
* **Extension** is RRT-Connect-like: from the nearest node (over all trees, by a scan over the node
  array in a compiled loop; cheaper than keeping a k-d tree for a growing tree of a few hundred
  nodes) up to ``max_extend_steps`` steps of ``step_size`` m towards the sample, stopping at the
  first blocked edge. Every edge is checked exactly against the inflated circles (segment-to-centre
  distances, :mod:`lrmpc.planning.global_.collision`). With ``connect_trees`` (the default), after
  each extension of the start or the goal tree the other of the two grows from its node nearest the
  new node straight towards it, edge by edge until one is blocked (RRT-Connect's greedy connect,
  Kuffner & LaValle 2000); reaching it is a start-goal connection.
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

from lrmpc.planning.global_ import _rrt_kernels as _k
from lrmpc.planning.global_.base import GlobalPath, World, path_length
from lrmpc.planning.global_.collision import CollisionChecker
from lrmpc.planning.global_.shortcut import as_polyline as _as_polyline
from lrmpc.planning.global_.shortcut import shortcut_path

__all__ = ["MultiRRT", "MultiRRTConfig", "MultiRRTResult", "shortcut_path"]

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
    connect_trees: bool = True
    """After every extension of the start or the goal tree, the other one grows straight towards
    the new node until blocked (RRT-Connect's greedy connect)."""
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
        if not isinstance(self.connect_trees, bool):
            raise ValueError(f"MultiRRTConfig.connect_trees must be true or false, got {self.connect_trees!r}")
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
        n = self.n
        self.xy[n : n + m] = points
        self.parent[n] = parent
        self.parent[n + 1 : n + m] = np.arange(n, n + m - 1)
        self.label[n : n + m] = label
        self.n += m
        return n + m - 1

    def d2(self, q: np.ndarray) -> np.ndarray:
        diff = self.xy[: self.n] - q
        return np.einsum("ij,ij->i", diff, diff)

    def branch(self, i: int) -> np.ndarray:
        """Node indices from ``i`` up to its root."""
        out = np.empty(self.n, np.int64)
        return out[: _k.branch_into(self.parent, i, out)]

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
        _k.warm_up()  # compiled before any plan's clock starts
        self.last_result: MultiRRTResult | None = None

    def plan(self, start, goal, world: World, budget_s: float, *, seed=None, heuristic=None) -> GlobalPath:
        """A path from ``start`` to ``goal`` (``(2,)`` each) in ``world`` within ``budget_s`` s.

        ``heuristic``: an optional polyline ``(P, 2)`` (e.g. the previous path) that guided sampling
        follows until this call finds its own solution. See :meth:`plan_detailed` for the forest.
        """
        return self.plan_detailed(start, goal, world, budget_s, seed=seed, heuristic=heuristic).path

    def plan_detailed(self, start, goal, world: World, budget_s: float, *, seed=None, heuristic=None) -> MultiRRTResult:
        """:meth:`plan` with the whole forest and the search's counts (:class:`MultiRRTResult`)."""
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
        search = _Search(cfg, rng, checker, start, goal, heuristic, t0)
        if checker.segment_free(start, goal):
            wp = np.array([start, goal])
            return self._finish(wp, wp, search, True, 0.0, 1)
        search.run(t0 + float(budget_s))
        if not search.candidates:
            wp = search.branch_towards_goal()
            return self._finish(wp, wp, search, False, None, 0)
        best_raw, best = search.best_smoothed()
        return self._finish(best, best_raw, search, True, search.first_ms, len(search.candidates))

    @staticmethod
    def _raw_path(forest: _Forest, s: int, g: int) -> np.ndarray:
        return forest.xy[np.concatenate([forest.branch(s)[::-1], forest.branch(g)])]

    def _finish(self, wp, raw, search: _Search, found: bool, first_ms, n_cand: int) -> MultiRRTResult:
        forest, n = search.forest, search.forest.n
        ms = (time.perf_counter() - search.t0) * 1e3
        result = MultiRRTResult(
            path=GlobalPath(np.array(wp, float), path_length(wp), ms, found),
            raw_path=np.array(raw, float),
            nodes=forest.xy[:n].copy(),
            parents=forest.parent[:n].copy(),
            labels=forest.label[:n].copy(),
            iterations=search.iterations,
            subtrees_started=search.subtrees_started,
            merges=search.merges,
            first_solution_ms=first_ms,
            candidates=n_cand,
        )
        self.last_result = result
        return result


class _Search:
    """The state of one :meth:`MultiRRT.plan_detailed` search: the forest, the candidates, the
    heuristic guide and the counts. :meth:`run` iterates until the iteration count or the deadline."""

    def __init__(self, cfg: MultiRRTConfig, rng, checker: CollisionChecker, start, goal, heuristic, t0: float):
        self.cfg, self.rng, self.checker, self.start, self.goal, self.t0 = cfg, rng, checker, start, goal, t0
        self.forest = _Forest()
        self.forest.add(start[None], -1, START_TREE)
        self.forest.add(goal[None], -1, GOAL_TREE)
        self.geom = (checker.lo, checker.hi, checker.centers, checker._r2)
        self.pts = np.empty((cfg.max_extend_steps, 2))
        diag = float(np.hypot(*(checker.hi - checker.lo)))
        self.long_pts = np.empty((math.ceil(diag / cfg.step_size) + 1, 2))
        self.guide = None if heuristic is None else _as_polyline(heuristic)
        self.guide_cum = None if self.guide is None else _cumlen(self.guide)
        self.guide_from_merge = False
        self.candidates: list[tuple[float, int, int]] = []  # (raw length, start-tree node, goal-tree node)
        self.guided_by = 0  # number of candidates when the heuristic was last taken from them
        self.guide_key = None  # the candidate the heuristic was last taken from
        self.next_label = GOAL_TREE + 1
        self.n_subtrees = self.subtrees_started = self.merges = 0
        self.first_ms: float | None = None
        self.iterations = 0
        self.stop_at = cfg.max_iterations
        self.conn2 = cfg.connect_distance**2

    def run(self, deadline: float) -> None:
        while self.iterations < self.stop_at and time.perf_counter() < deadline:
            self.iterations += 1
            self.iterate()

    def sample(self) -> tuple[float, np.ndarray | None, int]:
        """``(r, q, tree)``: the draw ``r`` that chose the kind of iteration, the target ``q`` (None
        when the sample is not free) and the tree to extend (``-1``: the nearest node of any tree)."""
        cfg, rng = self.cfg, self.rng
        r = rng.random()
        if r < cfg.goal_bias:
            tree = START_TREE if self.iterations % 2 else GOAL_TREE
            return r, (self.goal if tree == START_TREE else self.start), tree
        lo, hi = self.checker.lo, self.checker.hi
        if self.guide is not None and rng.random() < cfg.heuristic_ratio:
            q = _point_at(self.guide, self.guide_cum, rng.random() * self.guide_cum[-1])
            q = np.clip(q + rng.normal(0.0, cfg.heuristic_std, 2), lo, hi)
        else:
            q = lo + rng.random(2) * (hi - lo)
        return r, (q if self.checker.point_free(q) else None), -1

    def iterate(self) -> None:
        """One sample, one extension (up to ``max_extend_steps`` edges towards it, stopping before
        the first blocked one), the connections it makes, and the guide's update."""
        cfg, forest = self.cfg, self.forest
        r, q, tree = self.sample()
        if q is None:
            return
        qx, qy = float(q[0]), float(q[1])
        nearest, d2 = _k.nearest_node(forest.xy, forest.label, forest.n, qx, qy, tree)
        base = forest.xy[nearest]
        n_ok = _k.extend_chain(base[0], base[1], qx, qy, cfg.step_size, cfg.max_extend_steps, *self.geom, self.pts)
        if n_ok < 0:
            return
        if n_ok:
            first_new = forest.n
            forest.add(self.pts[:n_ok], nearest, int(forest.label[nearest]))
            self.try_connect(first_new)
            if cfg.connect_trees:
                self.connect_other_root(forest.n - 1)
        elif r >= cfg.goal_bias and self.n_subtrees < cfg.max_subtrees and d2 > self.conn2:
            forest.add(q[None], -1, self.next_label)  # a sample no tree reaches starts a sub-tree
            self.next_label += 1
            self.n_subtrees += 1
            self.subtrees_started += 1
            self.try_connect(forest.n - 1)
        if len(self.candidates) != self.guided_by:  # the best start-goal path found so far becomes the heuristic
            self.guided_by, self.guide_from_merge = len(self.candidates), False
            best = min(self.candidates)
            if best != self.guide_key:  # (the rooted trees' branches never change, so neither does its path)
                self.guide_key = best
                self.guide = MultiRRT._raw_path(forest, *best[1:])
                self.guide_cum = _cumlen(self.guide)

    def connect_other_root(self, target: int) -> None:
        """RRT-Connect's greedy step: when ``target`` belongs to the start or the goal tree, the other
        rooted tree grows from its node nearest ``target`` straight towards it, in ``step_size``
        edges until one is blocked; the chain then goes through :meth:`try_connect` (which records
        the start-goal connection when the chain reached ``target``)."""
        forest, cfg = self.forest, self.cfg
        own = int(forest.label[target])
        if own > GOAL_TREE:
            return
        tx, ty = float(forest.xy[target, 0]), float(forest.xy[target, 1])
        nearest, _ = _k.nearest_node(forest.xy, forest.label, forest.n, tx, ty, 1 - own)
        base = forest.xy[nearest]
        n_ok = _k.extend_chain(base[0], base[1], tx, ty, cfg.step_size, len(self.long_pts), *self.geom, self.long_pts)
        if n_ok >= 2 and n_ok == math.ceil(math.hypot(tx - base[0], ty - base[1]) / cfg.step_size):
            n_ok -= 1  # reached: the last point is ``target`` itself, joined by try_connect's edge
        if n_ok > 0:
            first_new = forest.n
            forest.add(self.long_pts[:n_ok], nearest, 1 - own)
            self.try_connect(first_new)

    def try_connect(self, first: int) -> None:
        """Join the tree of the new nodes ``first..n-1`` (one chain, one tree) to each other tree
        within ``connect_distance``: the closest (new node, other node) pairs are tried in order,
        up to ``_TRIES_PER_TREE`` per other tree (by the trees when the chain was added), with a
        collision-checked edge."""
        forest, n = self.forest, self.forest.n
        flat = np.empty((n - first) * n, np.int64)
        k = _k.connect_pairs(forest.xy, forest.label, first, n, self.conn2, _TRIES_PER_TREE, flat)
        tries: dict[int, int] = {}
        for f in flat[:k].tolist():
            i, j = first + f // n, f % n
            li, lj = int(forest.label[i]), int(forest.label[j])
            if li == lj or tries.get(lj, 0) >= _TRIES_PER_TREE:
                continue
            tries[lj] = tries.get(lj, 0) + 1
            if not self.checker.segment_free(forest.xy[i], forest.xy[j]):
                continue
            tries[lj] = _TRIES_PER_TREE  # joined: no more edges to that tree from this chain
            if {li, lj} == {START_TREE, GOAL_TREE}:
                sg = (i, j) if li == START_TREE else (j, i)
                self.candidates.append((_raw_len(forest, sg), *sg))
                if self.first_ms is None:
                    self.first_ms = (time.perf_counter() - self.t0) * 1e3
                    self.stop_at = min(self.stop_at, self.iterations + self.cfg.refine_iterations)
                continue
            self.merge(i, j, li, lj)

    def merge(self, i: int, j: int, li: int, lj: int) -> None:
        """Merge the trees ``li`` and ``lj`` joined by the edge ``i - j``: the sub-tree side (the
        smaller one if both are sub-trees) is re-rooted and relabelled."""
        forest = self.forest
        if li <= GOAL_TREE or (lj > GOAL_TREE and _count(forest, li) >= _count(forest, lj)):
            keep, gone, a, b = li, lj, i, j
        else:
            keep, gone, a, b = lj, li, j, i
        forest.reroot_under(b, a)
        forest.label[: forest.n][forest.label[: forest.n] == gone] = keep
        self.n_subtrees -= 1
        self.merges += 1
        if keep <= GOAL_TREE and not self.candidates and (self.guide is None or self.guide_from_merge):
            # the merged sub-tree becomes heuristic guidance: root -> its node nearest the other root
            other = self.goal if keep == START_TREE else self.start
            members = np.flatnonzero(forest.label[: forest.n] == keep)
            tip = int(members[np.argmin(forest.d2(other)[members])])
            self.guide = forest.xy[forest.branch(tip)]
            self.guide_cum, self.guide_from_merge = _cumlen(self.guide), True

    def branch_towards_goal(self) -> np.ndarray:
        """Without a solution: the start tree's branch from the start to its node nearest the goal."""
        forest = self.forest
        members = np.flatnonzero(forest.label[: forest.n] == START_TREE)
        tip = int(members[np.argmin(forest.d2(self.goal)[members])])
        return forest.xy[forest.branch(tip)[::-1]]

    def best_smoothed(self) -> tuple[np.ndarray, np.ndarray]:
        """``(raw, smoothed)`` of the shortest result among the ``candidates_smoothed`` shortest raw
        candidates, each shortcut by :func:`shortcut_path`."""
        best_raw = best = None
        for _, s_node, g_node in sorted(set(self.candidates))[: self.cfg.candidates_smoothed]:
            raw = MultiRRT._raw_path(self.forest, s_node, g_node)
            smooth = shortcut_path(raw, self.checker, self.cfg.smoothing_rounds)
            if best is None or path_length(smooth) < path_length(best):
                best_raw, best = raw, smooth
        return best_raw, best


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
    return _k.raw_length(forest.xy, forest.parent, *c)
