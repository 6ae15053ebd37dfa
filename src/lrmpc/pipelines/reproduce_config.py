"""The reproduction's layout and shared state: stage and file names, :class:`ReproduceConfig`, the
stages' :class:`Context`, and the Fig. 9 episode rule. Read by :mod:`lrmpc.pipelines.reproduce` (the
stages and the driver) and :mod:`lrmpc.pipelines.reproduce_report` (``report.md``)."""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

from lrmpc.checks import integer_at_least, positive
from lrmpc.pipelines.engine import StageContext
from lrmpc.planning.registry import DEFAULT_METHOD  # the GIF's method and the Fig. 9 episode rule's

STATE_FILE = "reproduce.json"
REPORT_FILE = "report.md"
STAGES = ("collect", "train", "rl", "flagship", "benchmark", "report")
FLAGSHIP_CHECKPOINT = "penn_outcome.pt"
FIGURE_SCENARIO = "obstacle-unaware"
DATASET = "risk.npz"
CHECKPOINT = "penn.pt"
RL_WEIGHTS = "attn_rnn.pt"


def _penn_width() -> int:
    from lrmpc.learning.penn import PENNConfig

    return PENNConfig.hidden


def _reproduced_methods() -> list[str]:
    from lrmpc.planning.registry import reproduced_methods

    return reproduced_methods()


def _scenario_names() -> list[str]:
    from lrmpc.sim.scenario import SCENARIO_NAMES

    return list(SCENARIO_NAMES)


def _collect_default(name: str):
    """A default of ``lrmpc collect`` (its module constant, or a :class:`CollectConfig` field)."""
    from lrmpc.pipelines import collect

    return getattr(collect, name) if name.isupper() else getattr(collect.CollectConfig, name)


class ReproduceError(ValueError):
    """A reproduction that cannot start or continue as asked (one line, says what to do)."""


@dataclass(frozen=True)
class ReproduceConfig:
    """What the reproduction computes (every field enters some stage's config hash).

    Benchmark: ``episodes`` per (method, scenario), evaluation ``seed``, ``methods``, ``scenarios``,
    ``scenario_time_limit`` (s; None: the scenarios' own 200 s; a test option). Collection:
    ``collect_episodes`` per scenario on ``collect_seed``, ``candidates_per_step``,
    ``collect_max_steps`` (decisions per episode; None: whole episodes), ``max_samples``. PENN:
    ``max_epochs``, ``train_seed``, ``hidden``. AttnRNN: the shipped weights unless ``train_rl``
    (then ``rl_steps`` PPO timesteps). The flagship's PENN: the shipped one unless ``train_flagship``
    (then by :class:`~lrmpc.pipelines.flagship.FlagshipRecipe`). Report: ``figure_scenario`` (Fig. 9 and the GIF),
    ``gif_max_frames``, ``figure_dpi`` (the GIF has the demo's size).
    """

    episodes: int = 100
    seed: int = 0
    methods: tuple[str, ...] = field(default_factory=lambda: tuple(_reproduced_methods()))
    scenarios: tuple[str, ...] = field(default_factory=lambda: tuple(_scenario_names()))
    scenario_time_limit: float | None = None
    collect_episodes: int = field(default_factory=lambda: _collect_default("DEFAULT_EPISODES"))
    collect_seed: int = 1
    candidates_per_step: int = field(default_factory=lambda: _collect_default("candidates_per_step"))
    collect_max_steps: int | None = None
    max_samples: int | None = field(default_factory=lambda: _collect_default("DEFAULT_MAX_SAMPLES"))
    max_epochs: int = 1000
    train_seed: int = 0
    hidden: int = field(default_factory=_penn_width)
    train_rl: bool = False
    rl_steps: int = 3_000_000
    train_flagship: bool = False
    figure_scenario: str = FIGURE_SCENARIO
    gif_max_frames: int = 50
    figure_dpi: int = 80

    def __post_init__(self):
        object.__setattr__(self, "methods", tuple(self.methods))
        object.__setattr__(self, "scenarios", tuple(self.scenarios))
        integer_at_least(self, 1, "episodes", "collect_episodes", "max_epochs", "rl_steps", "gif_max_frames")
        if self.collect_seed == self.seed:
            raise ReproduceError(f"the collection seed must differ from the evaluation seed {self.seed}")
        positive(self, "scenario_time_limit", optional=True)
        if not self.methods or not self.scenarios:
            raise ReproduceError("methods and scenarios must not be empty")
        if self.figure_scenario not in self.scenarios:
            raise ReproduceError(f"figure scenario {self.figure_scenario!r} is not among the scenarios")

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["methods"], d["scenarios"] = list(self.methods), list(self.scenarios)
        return d


# --------------------------------------------------------------------------------------------------
# stages


@dataclass
class Context(StageContext):
    """The stages' shared state: :class:`~lrmpc.pipelines.engine.StageContext` plus the configuration,
    the backend options, and for ``report.md`` the command, the earlier invocations (``state``) and
    when this invocation started (``t_start``, ``perf_counter``)."""

    config: ReproduceConfig = field(default_factory=lambda: ReproduceConfig())
    backend: dict = field(default_factory=lambda: {"workers": 1})
    command: str | None = None
    state: dict = field(default_factory=dict)
    t_start: float = field(default_factory=time.perf_counter)


def records(ctx: Context) -> list[dict]:
    """The benchmark stage's episode records."""
    from lrmpc.eval.records import EPISODES_FILE, read_records

    return read_records(ctx.out / "benchmark" / EPISODES_FILE)[0]


def figure_episode(records: list[dict], scenario: str, method: str = DEFAULT_METHOD) -> int:
    """The Fig. 9 episode: the lowest-index episode of ``scenario`` that ``method`` finished successfully
    (an episode where the comparison is informative), else 0."""
    ok = sorted(
        int(r["episode"])
        for r in records
        if r.get("scenario") == scenario and r.get("method") == method and r.get("outcome") == "success"
    )
    return ok[0] if ok else 0


def figure_times(n_steps: list[int], dt: float) -> list[float]:
    """Fig. 9's three time points: a third, two thirds and all of the *median* episode length of the
    methods (on the ``dt`` grid), so that most methods are still under way in the first panels."""
    import numpy as np

    n = float(np.median(n_steps))
    return [round(k * n / 3) * dt for k in (1, 2, 3)]
