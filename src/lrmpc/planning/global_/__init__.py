"""Global guidance: planners of a collision-free path through the static obstacles."""

from lrmpc.planning.global_.base import GlobalPath, GlobalPlanner, StraightLinePlanner, World, lookahead_point

__all__ = ["GlobalPath", "GlobalPlanner", "StraightLinePlanner", "World", "lookahead_point"]
