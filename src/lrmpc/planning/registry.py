"""Methods found by name, imported lazily (so ``lrmpc benchmark --methods orca`` never imports torch).

Each entry is ``"module:factory"``; the factory takes keyword overrides of the planner's config.

:func:`make_planner` returns the plain planner, not guarded: the planner guard
(:mod:`lrmpc.planning.guard`: non-finite observations, exceptions, invalid velocities, time budget)
is applied in exactly one place, :func:`lrmpc.eval.episode.run_episode` (``guard=True`` by default),
so every demo, figure and benchmark episode runs guarded while tests and library code can still
reach the planner itself. On a robot, wrap it once: ``guard(make_planner("orca"))``.
"""

from __future__ import annotations

import importlib

from lrmpc.planning.base import Planner

METHODS: dict[str, str] = {
    "orca": "lrmpc.planning.orca:OrcaPlanner",
    "sf": "lrmpc.planning.social_force:SocialForcePlanner",
    "hr-mpc": "lrmpc.planning.hr_mpc:HRMPCPlanner",
    "attn-rnn": "lrmpc.planning.attn_rnn:AttnRNNPlanner",
    "lr-mpc": "lrmpc.planning.lr_mpc:LRMPCPlanner",
    "oracle": "lrmpc.planning.oracle:OraclePlanner",  # privileged: knows the humans' true future
}

#: Methods that get what no robot has (the humans' true future): bounds, never defaults.
PRIVILEGED_METHODS: tuple[str, ...] = ("oracle",)

DEFAULT_METHOD = "lr-mpc"


class UnknownMethodError(ValueError):
    """A method name that is not in the registry."""


def method_names() -> list[str]:
    return list(METHODS)


def _factory(name: str):
    if name not in METHODS:
        raise UnknownMethodError(f"unknown method {name!r}; known: {', '.join(METHODS)}")
    module, attr = METHODS[name].split(":")
    return getattr(importlib.import_module(module), attr)


def make_planner(name: str, **overrides) -> Planner:
    """A new planner of method ``name`` with config ``overrides`` (keyword arguments of its config)."""
    return _factory(name).from_overrides(**overrides)


def method_config(name: str, **overrides) -> dict:
    """The fully resolved config of method ``name`` as plain data (for ``config.json``)."""
    return _factory(name).config_dict(**overrides)
