"""Global guidance: planners of a collision-free path through the static obstacles.

``MultiRRT`` (paper Sec. III.C) and the ``Replanner`` that keeps a path up to date while the
robot moves (synchronous and seeded, or asynchronous in a background thread).
"""

from lrmpc.planning.global_.base import GlobalPath, GlobalPlanner, StraightLinePlanner, World, lookahead_point
from lrmpc.planning.global_.multi_rrt import MultiRRT, MultiRRTConfig
from lrmpc.planning.global_.replanning import Replanner

__all__ = [
    "GlobalPath",
    "GlobalPlanner",
    "MultiRRT",
    "MultiRRTConfig",
    "Replanner",
    "StraightLinePlanner",
    "World",
    "lookahead_point",
]
