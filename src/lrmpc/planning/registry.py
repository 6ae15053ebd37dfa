"""Methods found by name, imported lazily (so ``lrmpc benchmark --methods orca`` never imports torch).

Each method is one :class:`PlannerSpec`: its registry name, where its planner class lives
(``"module:Class"``, a :class:`~lrmpc.planning.base.ConfiguredPlanner` whose ``from_overrides`` takes
keyword overrides of its config), its display name, its name in the paper's tables, its position in
every table and list, and its artefacts (files it loads, such as a PENN checkpoint or policy
weights) with the config option and CLI flag that override each one. Everything that lists, orders
or feeds methods (the benchmark, its report, the paper's tables, ``lrmpc reproduce``, the CLI's
``--checkpoint``/``--weights``) reads these specs; nothing else names a method. A new planner is one
:func:`register` call (or one entry in :data:`PLANNERS`) and its module.

A user's planner reaches every worker process (``spawn`` pools, Ray) in any of three ways:

- an installed package declares it in the entry-point group :data:`ENTRY_POINT_GROUP`
  (``[project.entry-points."lrmpc.planners"] my-planner = "my_pkg.module:MyPlanner"``): every process
  registers those at import, without importing them until the method is built;
- the method is named by its module path, ``--methods my_pkg.module:MyPlanner`` (any importable
  :class:`~lrmpc.planning.base.ConfiguredPlanner`): every process resolves the name by itself;
- a spec given to :func:`register` at run time is shipped with each task (:func:`shipped_spec`) and
  registered in the worker before the episode (:func:`adopt`); its module must be importable there.

:func:`make_planner` returns the plain planner, not guarded: the planner guard
(:mod:`lrmpc.planning.guard`: non-finite observations, exceptions, invalid velocities, time budget)
is applied in exactly one place, :func:`lrmpc.eval.episode.run_episode` (``guard=True`` by default),
so every demo, figure and benchmark episode runs guarded while tests and library code can still
reach the planner itself. On a robot, wrap it once: ``guard(make_planner("orca"))``.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lrmpc.planning.base import UNSUPPORTED_WORLD, Planner


@dataclass(frozen=True)
class Artefact:
    """A file a planner loads. ``option``: the config field holding its path (None there means the
    default file); ``flag``: the CLI option that sets it (``"checkpoint"`` is ``--checkpoint``);
    ``description``: what it is, for help texts; ``default``: ``"module:function"`` returning the
    default file's path (imported only when asked); ``produced_by``: ``(stage, file name)`` of the
    ``lrmpc reproduce`` stage that trains it there, or None when a reproduction uses the default."""

    option: str
    flag: str
    description: str
    default: str | None = None
    produced_by: tuple[str, str] | None = None

    def default_path(self) -> Path | None:
        if self.default is None:
            return None
        module, attr = self.default.split(":")
        return Path(getattr(importlib.import_module(module), attr)())


@dataclass(frozen=True)
class PlannerSpec:
    """One method: ``name`` (registry and record name), ``factory`` (``"module:Class"``),
    ``display`` (human-readable name), ``paper`` (its name in the paper's Tables I-IV, None if the
    paper has no such row), ``options`` (config options this method sets over its class's defaults:
    a variant of another method, named in ``variant_of``), ``paper_options`` (config options that
    differ from the defaults in the paper's set-up, which ``lrmpc reproduce`` uses; a nested config such as
    ``mpc`` is a dict of the fields that differ), ``order`` (position in tables and lists,
    ascending), ``artefacts`` and ``privileged``: it gets what no robot has (the humans' true future, :mod:`lrmpc.planning.oracle`),
    so it is a bound, marked in records and reports, and never a default; ``research``: a research
    variant, runnable by name but left out of the short lists (``--help``, the README), which
    :func:`listed_methods` gives; docs/methods.md lists every method."""

    name: str
    factory: str
    display: str
    paper: str | None = None
    options: Mapping[str, Any] = field(default_factory=dict)
    variant_of: str | None = None
    paper_options: Mapping[str, Any] = field(default_factory=dict)
    order: int = 100
    artefacts: tuple[Artefact, ...] = ()
    privileged: bool = False
    research: bool = False

    def artefact(self, flag: str) -> Artefact | None:
        """The artefact set by CLI option ``--flag``, or None."""
        return next((a for a in self.artefacts if a.flag == flag), None)


PLANNERS: dict[str, PlannerSpec] = {}


def register(spec: PlannerSpec, *, replace: bool = False) -> PlannerSpec:
    """Add ``spec`` to the registry (``replace``: allow overwriting an entry of the same name)."""
    if spec.name in PLANNERS and not replace:
        raise ValueError(f"method {spec.name!r} is already registered")
    PLANNERS[spec.name] = spec
    return spec


def unregister(name: str) -> None:
    """Remove a method (for tests that register a planner of their own)."""
    PLANNERS.pop(name, None)


#: the entry-point group of installed planners: ``name = "module:Class"``
ENTRY_POINT_GROUP = "lrmpc.planners"


def entry_point_specs(entry_points=None) -> list[PlannerSpec]:
    """A spec per installed entry point of :data:`ENTRY_POINT_GROUP` (``entry_points``: the
    ``importlib.metadata`` ones by default); nothing is imported until the method is built."""
    if entry_points is None:
        from importlib.metadata import entry_points as installed

        entry_points = installed(group=ENTRY_POINT_GROUP)
    return [PlannerSpec(ep.name, ep.value, ep.name) for ep in entry_points]


def _module_path_spec(name: str) -> PlannerSpec | None:
    """The spec of a method named by module path (``"pkg.module:Class"``), or None if ``name`` is none."""
    module, colon, attr = name.partition(":")
    if not colon or not module or not attr.isidentifier():
        return None
    try:
        cls = getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as exc:
        raise UnknownMethodError(f"method {name!r}: cannot import {attr} from {module}: {exc}") from None
    if not callable(getattr(cls, "from_overrides", None)):
        raise UnknownMethodError(f"method {name!r}: {attr} is not a planner class (no from_overrides)")
    return PlannerSpec(name, name, getattr(cls, "name", attr))


#: the flagship's MPC over the library's: every solve starts from the straight line to the chosen
#: waypoint (``MPCConfig.warm_start``), since its learned risk's waypoint often turns between decisions
#: (``docs/studies/warm-start.md``); a plan it cannot accept falls back on the previous plan, else on
#: the evasive step (``"evade"``) instead of the relaxation's step or a brake (``docs/studies/evade.md``);
#: a stage cost towards the waypoint (``q_stage``) makes it head there at once rather than by the
#: horizon's end (``docs/studies/stage-cost.md``). The oracles that drive the flagship's MPC
#: (``oracle``, ``oracle-outcome``) use it too
FLAGSHIP_MPC = {"mpc": {"warm_start": "straight", "fallback_chain": ("shifted", "evade"), "q_stage": 0.5}}
#: the paper's DCBF-MPC cost, eq. (a): terminal cost and control effort only (no stage costs)
PAPER_MPC = {"mpc": {"q_goal_stage": 0.0, "q_stage": 0.0}}
#: what ``lr-mpc-paper`` sets over LR-MPC's defaults: the paper's PENN (heuristic labels) and its fallback
PAPER_RECIPE = {"checkpoint": "heuristic", "fallback": "heuristic"}
FLAGSHIP_CHECKPOINT = Artefact(
    "checkpoint",
    "checkpoint",
    "PENN risk checkpoint (outcome labels) of lrmpc train-risk",
    default="lrmpc.planning.lr_mpc:shipped_outcome_checkpoint",
    produced_by=("flagship", "penn_outcome.pt"),
)

for _spec in (
    PlannerSpec("orca", "lrmpc.planning.orca:OrcaPlanner", "ORCA", paper="ORCA", order=10),
    PlannerSpec("sf", "lrmpc.planning.social_force:SocialForcePlanner", "Social force", paper="SF", order=20),
    PlannerSpec(
        "attn-rnn",
        "lrmpc.planning.attn_rnn:AttnRNNPlanner",
        "AttnRNN",
        paper="AttnRNN",
        paper_options={"guide": "none", "safety_filter": False},
        order=30,
        artefacts=(
            Artefact(
                "weights",
                "weights",
                "AttnRNN policy weights of lrmpc train-rl",
                default="lrmpc.planning.attn_rnn:shipped_weights_path",
                produced_by=("rl", "attn_rnn.pt"),
            ),
        ),
    ),
    PlannerSpec(
        "hr-mpc", "lrmpc.planning.hr_mpc:HRMPCPlanner", "HR-MPC", paper="HR-MPC", paper_options=PAPER_MPC, order=40
    ),
    PlannerSpec(
        "lr-mpc-paper",
        "lrmpc.planning.lr_mpc:LRMPCPlanner",
        "LR-MPC (paper recipe)",
        paper="LR-MPC",
        options=PAPER_RECIPE,
        paper_options=PAPER_MPC,
        order=50,
        artefacts=(
            Artefact(
                "checkpoint",
                "checkpoint",
                "PENN risk checkpoint (heuristic labels) of lrmpc train-risk",
                default="lrmpc.planning.lr_mpc:shipped_paper_checkpoint",
                produced_by=("train", "penn.pt"),
            ),
        ),
    ),
    PlannerSpec(
        "lr-mpc",
        "lrmpc.planning.lr_mpc:LRMPCPlanner",
        "LR-MPC",
        variant_of="lr-mpc-paper",
        options=FLAGSHIP_MPC,
        paper_options=PAPER_MPC,
        order=55,
        artefacts=(FLAGSHIP_CHECKPOINT,),
    ),
    PlannerSpec("mppi", "lrmpc.planning.mppi:MPPIPlanner", "MPPI (nav2-style sampling MPC)", order=45),
    PlannerSpec(
        "oracle",
        "lrmpc.planning.oracle:LabelOraclePlanner",
        "Oracle, true outcome labels (privileged)",
        options=FLAGSHIP_MPC,
        order=90,
        privileged=True,
    ),
    PlannerSpec(
        "oracle-hr-mpc",
        "lrmpc.planning.oracle:HRMPCOraclePlanner",
        "Oracle, HR-MPC told the true future (privileged)",
        order=95,
        privileged=True,
        research=True,
    ),
    PlannerSpec(
        "oracle-outcome",
        "lrmpc.planning.oracle:OutcomeOraclePlanner",
        "Oracle, flagship told the true future (privileged)",
        options=FLAGSHIP_MPC,
        order=97,
        artefacts=(FLAGSHIP_CHECKPOINT,),
        privileged=True,
        research=True,
    ),
):
    register(_spec)
for _spec in entry_point_specs():
    if _spec.name not in PLANNERS:
        register(_spec)

#: methods every process registers by itself (built in or installed): no worker needs to be given them
_SELF_REGISTERED = frozenset(PLANNERS)

#: names that went away, with the method that replaced each (asking for one fails naming it)
RETIRED = {
    "lr-mpc-outcome": "lr-mpc (the outcome-learned PENN with the evade fallback is now the flagship; "
    "the paper's recipe is lr-mpc-paper)",
    "oracle-label": "oracle (choosing by the true outcome labels is now the one oracle; HR-MPC told the "
    "true future is oracle-hr-mpc)",
}

DEFAULT_METHOD = "lr-mpc"


class UnknownMethodError(ValueError):
    """A method name that is not in the registry."""


def spec(name: str) -> PlannerSpec:
    """The spec of method ``name``, a registered name or a module path ``"pkg.module:Class"``
    (:class:`UnknownMethodError` if it is neither, naming the replacement of a retired name)."""
    if name not in PLANNERS:
        if name in RETIRED:
            raise UnknownMethodError(f"method {name!r} was renamed: use {RETIRED[name]}")
        found = _module_path_spec(name)
        if found is None:
            raise UnknownMethodError(
                f"unknown method {name!r}; known: {', '.join(method_names())}, or a planner class as module:Class"
            )
        return found
    return PLANNERS[name]


def shipped_spec(name: str) -> PlannerSpec | None:
    """What a worker process must be given to build method ``name``: its spec when it was registered at
    run time in this process, None when every process finds it by itself (built in, installed, or
    named by module path)."""
    if name in _SELF_REGISTERED or name not in PLANNERS:
        return None
    return PLANNERS[name]


def adopt(shipped: PlannerSpec | None) -> None:
    """A worker's side of :func:`shipped_spec`: register the parent's spec here (replacing a stale one)."""
    if shipped is not None and PLANNERS.get(shipped.name) != shipped:
        PLANNERS[shipped.name] = shipped


def listed_methods() -> list[str]:
    """The methods a user is shown first (``--help``, the README): all but the research variants."""
    return [n for n in method_names() if not PLANNERS[n].research]


def method_names() -> list[str]:
    """Every registered method, in table order."""
    return [s.name for s in sorted(PLANNERS.values(), key=lambda s: s.order)]


def privileged_methods() -> list[str]:
    """The privileged methods (bounds such as ``oracle``), in table order."""
    return [n for n in method_names() if PLANNERS[n].privileged]


def paper_methods() -> list[str]:
    """The methods that have a row in the paper's tables, in table order."""
    return [n for n in method_names() if PLANNERS[n].paper is not None]


def reproduced_methods() -> list[str]:
    """The paper's methods and the variants of them (rows ``lrmpc reproduce`` shows), in table order."""
    paper = set(paper_methods())
    return [n for n in method_names() if n in paper or PLANNERS[n].variant_of in paper]


def method_order(name: str) -> tuple[int, str]:
    """Sort key: registered methods by their ``order``, then unknown names alphabetically."""
    s = PLANNERS.get(name)
    return (s.order, "") if s is not None else (1 << 30, name)


def artefact_flags() -> list[str]:
    """Every artefact flag of the registered methods (``checkpoint``, ``weights``), sorted."""
    return sorted({a.flag for s in PLANNERS.values() for a in s.artefacts})


def artefact_overrides(methods, flag: str, path) -> dict[str, dict]:
    """``{method: {option: path}}`` for CLI option ``--flag PATH``: every method in ``methods`` that has
    an artefact of that flag gets it. A flag that none of them has is a ``ValueError`` naming the
    methods that do."""
    out = {m: {a.option: str(path)} for m in methods if (a := spec(m).artefact(flag)) is not None}
    if not out:
        owners = [n for n in method_names() if PLANNERS[n].artefact(flag) is not None]
        which = f"{', '.join(owners)}, which {'is' if len(owners) == 1 else 'are'}" if owners else "no method, which is"
        raise ValueError(f"--{flag} applies to {which} not among the methods ({', '.join(methods)})")
    return out


def _factory(name: str):
    module, attr = spec(name).factory.split(":")
    return getattr(importlib.import_module(module), attr)


def unsupported_world(name: str, scenario, config) -> str | None:
    """Why method ``name`` with ``config`` cannot run in ``scenario`` (one line), or None: the planner
    class's optional ``unsupported_world(scenario, config)`` (:data:`lrmpc.planning.base.UNSUPPORTED_WORLD`)."""
    check = getattr(_factory(name), UNSUPPORTED_WORLD, None)
    return check(scenario, config) if check is not None else None


def merged_options(base: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict:
    """``base`` with ``overrides`` on top, nested option dicts merged key by key (``{"mpc": {"a": 1}}``
    and ``{"mpc": {"b": 2}}`` give ``{"mpc": {"a": 1, "b": 2}}``); any other value replaces."""
    out = dict(base)
    for key, value in overrides.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merged_options(out[key], value)
        else:
            out[key] = value
    return out


def make_planner(name: str, **overrides) -> Planner:
    """A new planner of method ``name`` with config ``overrides`` (keyword arguments of its config) over
    the method's registered ``options`` (:func:`merged_options`)."""
    return _factory(name).from_overrides(name=name, **merged_options(spec(name).options, overrides))


def buildable_methods(warn=None) -> list[str]:
    """The registered methods whose planner can be built and reset here, in table order (not, e.g., one
    whose model file is missing). ``warn``: called with one line per method left out, naming why."""
    ok = []
    for name in method_names():
        try:
            make_planner(name).reset(seed=0)
        except Exception as exc:  # noqa: BLE001 -- any failure to build means "not here"
            if warn is not None:
                warn(f"skipping method {name}: {type(exc).__name__}: {exc}")
        else:
            ok.append(name)
    return ok


def method_config(name: str, **overrides) -> dict:
    """The fully resolved config of method ``name`` as plain data (for ``config.json``)."""
    return _factory(name).config_dict(**merged_options(spec(name).options, overrides))
