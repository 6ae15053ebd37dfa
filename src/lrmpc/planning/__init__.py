"""Planners (reactive baselines, MPC-based methods) behind one Planner protocol."""

from lrmpc.planning.base import Action, Planner
from lrmpc.planning.registry import UnknownMethodError, make_planner, method_names

__all__ = ["Action", "Planner", "UnknownMethodError", "make_planner", "method_names"]
