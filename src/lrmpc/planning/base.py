"""The Planner protocol: everything that drives the robot (ORCA, SF, AttnRNN, HR-MPC, LR-MPC).

A planner maps an :class:`~lrmpc.sim.types.Observation` to an :class:`Action` (a desired
velocity). It never touches the simulator. When asked (``explain=True``) it also returns what it
"thought" for that decision, for animations and debugging.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from lrmpc.checks import ConfigError
from lrmpc.sim.types import Observation


@dataclass(frozen=True)
class Action:
    """A planner's decision: ``velocity`` (2,) m/s in the world frame; ``fallback`` True when the
    planner could not make its normal decision and used a safe fallback instead; ``explanation``
    (only when asked) maps names such as ``"candidates"`` ``(K, 2)``, ``"risk"`` ``(K,)``,
    ``"chosen"`` ``(2,)``, ``"global_path"`` ``(P, 2)``, ``"predicted_trajectory"`` ``(H, 2)`` to arrays."""

    velocity: np.ndarray
    fallback: bool = False
    explanation: dict[str, Any] = field(default_factory=dict)


@runtime_checkable
class Planner(Protocol):
    """Anything that drives the robot."""

    name: str

    def reset(self, *, seed: int | None = None) -> None:
        """Forget the previous episode (internal state, warm starts); ``seed`` any randomness."""

    def act(self, obs: Observation, *, explain: bool = False) -> Action:
        """Decide the desired velocity for this step."""


#: Optional, beside :class:`Planner`: ``prepare(obs)``, called by the episode runner once after
#: :meth:`Planner.reset` with the episode's first observation, before the decision clock starts, so
#: that one-off work (building a solver for ``obs.dt``) does not land in the first decision.
PREPARE = "prepare"

#: Optional, a classmethod of a planner class: ``unsupported_world(scenario, config) -> str | None``,
#: why the planner with ``config`` (its resolved config as a mapping) cannot work in ``scenario`` (one line, e.g. an oracle that cannot
#: copy an ORCA crowd), None when it can. ``lrmpc benchmark`` refuses such a pair before it starts.
UNSUPPORTED_WORLD = "unsupported_world"


class ConfiguredPlanner:
    """Base for planners configured by one frozen ``Config`` dataclass (defaults live there).

    ``name``: the class's method name, unless :meth:`from_overrides` is given another (the registry
    gives its own: a variant such as ``lr-mpc-paper`` is an ``LRMPCPlanner`` named after the variant)."""

    Config: type
    name: str

    def __init__(self, config=None):
        self.config = config if config is not None else self.Config()

    @classmethod
    def from_overrides(cls, *, name: str | None = None, **overrides):
        """A planner of config ``Config(**overrides)`` named ``name`` (None: the class's ``name``); the
        name is set before ``__init__`` runs, so a subclass's ``__init__`` needs no extra argument."""
        import dataclasses

        allowed = {f.name for f in dataclasses.fields(cls.Config)}
        unknown = set(overrides) - allowed
        if unknown:
            raise ValueError(
                f"{cls.name}: unknown option {sorted(unknown)[0]!r}; allowed: {', '.join(sorted(allowed))}"
            )
        try:
            config = cls.Config(**overrides)
        except ConfigError as exc:  # named after the method: "orca.time_horizon must be > 0, got -1.0"
            raise (exc.renamed(name or cls.name) if exc.owner == cls.Config.__name__ else exc) from None
        planner = cls.__new__(cls)
        if name is not None:
            planner.name = name
        planner.__init__(config)
        return planner

    @classmethod
    def config_dict(cls, **overrides) -> dict:
        import dataclasses

        return dataclasses.asdict(cls.from_overrides(**overrides).config)

    def reset(self, *, seed: int | None = None) -> None:
        """Stateless by default."""
