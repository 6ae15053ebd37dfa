"""Episodes for figures: several methods on the same (scenario, seed, episode), run as executor tasks.

The one implementation behind ``lrmpc figure compare`` (Fig. 9) and the Fig. 9 / animation episodes
of ``lrmpc reproduce``'s report stage.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence


class FigureEpisodeError(ValueError):
    """An episode of a figure failed (the message names the method and the error)."""


def figure_trace(method: str, scenario, seed: int, episode: int, overrides: dict, explain: bool, spec=None):
    """One episode's full trace (an executor task; ``spec``: as :func:`lrmpc.eval.runner.run_one`'s);
    ``{"error": ...}`` instead of raising."""
    try:
        from lrmpc.eval.episode import run_episode
        from lrmpc.planning.registry import adopt, make_planner

        adopt(spec)

        return run_episode(make_planner(method, **overrides), scenario, seed=seed, episode=episode, explain=explain)
    except Exception as exc:  # a task turns its errors into a result (lrmpc.eval.executors)
        return {"error": f"{method}: {type(exc).__name__}: {exc}"}


def episode_traces(
    methods: Sequence[str],
    scenario,
    *,
    seed: int,
    episode: int,
    overrides: dict | None = None,
    explain: Sequence[str] = (),
    backend: dict | None = None,
    on_trace: Callable[[str, object], None] | None = None,
) -> dict:
    """``{method: EpisodeTrace}`` of ``methods`` (in that order) on one episode of ``scenario``
    (a :class:`~lrmpc.sim.scenario.ScenarioConfig`). ``overrides``: ``{method: config overrides}``;
    ``explain``: the methods whose traces keep their explanations; ``backend``: keyword arguments of
    :func:`lrmpc.eval.executors.make_executor` (``backend``, ``workers``, ``address``,
    ``max_retries``; default: in this process). ``on_trace(method, trace)`` as each finishes.
    A failed episode raises :class:`FigureEpisodeError`."""
    from lrmpc.eval.executors import make_executor
    from lrmpc.planning.registry import shipped_spec

    overrides, backend = overrides or {}, dict(backend or {})
    tasks = [(m, scenario, seed, episode, overrides.get(m, {}), m in explain, shipped_spec(m)) for m in methods]
    opts = {k: v for k, v in backend.items() if k in ("workers", "address", "max_retries")}
    results = {}
    with make_executor(backend.get("backend", "local"), **opts) as ex:
        for i, res in ex.imap_unordered(figure_trace, tasks, on_lost=lambda t, e: {"error": f"worker lost: {e}"}):
            if isinstance(res, dict):
                raise FigureEpisodeError(f"the figure episode failed: {res['error']}")
            results[tasks[i][0]] = res
            if on_trace is not None:
                on_trace(tasks[i][0], res)
    return {m: results[m] for m in methods}
