"""``lrmpc plan``: plan a scenario robot's global path with Multi-RRT; print it, write path.png and path.json."""

from __future__ import annotations

import json
from pathlib import Path

from lrmpc.io import atomic_path, write_atomic


def add_parser(sub) -> None:
    p = sub.add_parser("plan", help="plan the global path of a scenario's robot (Multi-RRT); write path.png/json")
    p.add_argument("--scenario", default="obstacle-unaware", help="scenario name or .yaml/.json file")
    p.add_argument("--seed", type=int, default=0, help="planner seed (default 0)")
    p.add_argument("--budget-ms", type=float, default=500.0, help="planning time budget in ms (default 500)")
    p.add_argument("--out", type=Path, default=Path("runs/plan"), help="output directory (default runs/plan)")
    p.set_defaults(run=run)


def run(args) -> int:
    import numpy as np

    from lrmpc.planning.global_.base import World
    from lrmpc.planning.global_.multi_rrt import MultiRRT
    from lrmpc.sim.scenario import load_scenario

    if not args.budget_ms > 0:
        raise ValueError(f"--budget-ms must be positive, got {args.budget_ms}")
    scenario = load_scenario(args.scenario)
    if scenario.crowd.model == "replay" and scenario.crowd.replay.robot_layout == "sampled":
        raise ValueError(
            f"{scenario.name}: the robot's start and goal are drawn per episode in a replayed scene; "
            "give robot.start and robot.goal in the scenario file to plan between them"
        )
    world = World.from_scenario(scenario)
    start, goal = np.array(scenario.robot.start, float), np.array(scenario.robot.goal, float)
    result = MultiRRT(seed=args.seed).plan_detailed(start, goal, world, args.budget_ms / 1e3)
    path = result.path
    straight = float(np.linalg.norm(goal - start))
    args.out.mkdir(parents=True, exist_ok=True)
    record = {
        "path": path.waypoints.tolist(),
        "length_m": path.length_m,
        "plan_ms": path.plan_ms,
        "found": path.found,
        "first_solution_ms": result.first_solution_ms,
        "straight_line_m": straight,
        "scenario": scenario.name,
        "seed": args.seed,
        "budget_ms": args.budget_ms,
        "mode": "single plan (synchronous, seeded)",
    }
    write_atomic(args.out / "path.json", json.dumps(record, indent=2) + "\n")
    with atomic_path(args.out / "path.png") as tmp, open(tmp, "wb") as f:
        _draw(f, result, world, start, goal, scenario.name)
    if not path.found:
        print(f"multi-rrt in {scenario.name}: no path within {args.budget_ms:g} ms "
              f"(searched {path.plan_ms:.1f} ms); wrote {args.out}/path.png, path.json")  # fmt: skip
        return 1
    print(f"multi-rrt in {scenario.name}: path {path.length_m:.2f} m (straight line {straight:.2f} m), "
          f"planned in {path.plan_ms:.1f} ms (first solution {result.first_solution_ms:.1f} ms); "
          f"wrote {args.out}/path.png, path.json")  # fmt: skip
    return 0


def _draw(f, result, world, start, goal, title: str) -> None:
    import matplotlib
    import numpy as np

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Circle

    fig, ax = plt.subplots(figsize=(6.4, 6.4), dpi=110)
    try:
        xmin, ymin, xmax, ymax = world.bounds
        ax.add_patch(plt.Rectangle((xmin, ymin), xmax - xmin, ymax - ymin, fill=False, lw=1.0, ec="black"))
        for c, r in zip(world.obstacles.centers, world.obstacles.radii):
            ax.add_patch(Circle(c, r + world.clearance, fill=False, ls="--", lw=0.8, ec="0.45"))
            ax.add_patch(Circle(c, r, color="0.6"))
        nodes, parents, labels = result.nodes, result.parents, result.labels
        colours = {0: "tab:orange", 1: "tab:green"}
        has_edge = parents >= 0
        for label in np.unique(labels):
            sel = has_edge & (labels == label)
            if sel.any():
                segs = np.stack([nodes[parents[sel]], nodes[sel]], axis=1)
                name = {0: "start tree", 1: "goal tree"}.get(int(label), None)
                ax.add_collection(LineCollection(segs, colors=colours.get(int(label), "tab:purple"), lw=0.5,
                                                 alpha=0.6, label=name))  # fmt: skip
        sub = labels > 1
        if sub.any():
            ax.plot(*nodes[sub].T, ".", ms=2, color="tab:purple", label="sub-trees")
        if len(result.raw_path) > 1:
            ax.plot(*result.raw_path.T, lw=1.0, color="tab:blue", alpha=0.5, ls=":", label="tree path")
        wp = result.path.waypoints
        if result.path.found:
            ax.plot(*wp.T, lw=2.2, color="tab:blue", label=f"path {result.path.length_m:.2f} m")
        else:
            ax.plot(*wp.T, lw=1.5, color="tab:red", label="partial (no path in budget)")
        ax.plot(*start, "o", color="gold", mec="black", ms=9, label="start")
        ax.plot(*goal, "*", color="red", mec="black", ms=13, label="goal")
        ax.set_xlim(xmin - 0.5, xmax + 0.5)
        ax.set_ylim(ymin - 0.5, ymax + 0.5)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_title(f"Multi-RRT, {title}: {result.path.plan_ms:.1f} ms, {result.iterations} iterations")
        ax.legend(loc="upper left", fontsize=7, framealpha=0.85)
        fig.tight_layout()
        fig.savefig(f, format="png")
    finally:
        plt.close(fig)
