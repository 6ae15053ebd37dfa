"""The files of an AttnRNN training run besides its checkpoint (:mod:`lrmpc.learning.rl`): the
learning curve, ``history.json`` and the weights' model card."""

from __future__ import annotations

import json
from pathlib import Path

from lrmpc.io import git_commit, write_atomic


def plot_curve(history: dict[str, list], path: Path) -> None:
    """The learning curve (training return; training and evaluation success and collisions) as a PNG."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 4), dpi=100)
    FigureCanvasAgg(fig)
    ax1, ax2 = fig.subplots(1, 2)
    tr = history["train"]
    if tr:
        t = [p["timesteps"] for p in tr]
        ax1.plot(t, [p["return"] for p in tr], color="tab:blue")
        ax2.plot(t, [p["success"] for p in tr], color="tab:blue", alpha=0.5, label="train episodes (stochastic)")
        ax2.plot(t, [p["collision"] for p in tr], color="tab:red", alpha=0.4, label="train collisions")
    ev = history["eval"]
    if ev:
        t = [p["timesteps"] for p in ev]
        ax2.plot(t, [p["mean_success"] for p in ev], "k-o", ms=3, label="eval SR (deterministic, mean)")
        for name in ev[-1]["scenarios"]:
            ax2.plot(t, [p["scenarios"][name]["success"] for p in ev], "--", lw=0.8, label=f"eval {name}")
    ax1.set_xlabel("timesteps")
    ax1.set_ylabel("episode return (unscaled)")
    ax1.set_title("training return")
    ax2.set_xlabel("timesteps")
    ax2.set_ylabel("rate")
    ax2.set_ylim(-0.02, 1.02)
    ax2.set_title("success / collision")
    if tr or ev:
        ax2.legend(fontsize=6, loc="best")
    fig.tight_layout()
    write_atomic(path, lambda f: fig.savefig(f, format="png"))


def write_json(obj, path: Path) -> None:
    write_atomic(path, json.dumps(obj, indent=1))


def write_model_card(weights: str | Path, run_dir: str | Path, command: str, commit: str | None = None) -> Path:
    """``<weights>.json`` next to the weights: the command, timesteps, wall time, commit, configs, evaluations."""
    from lrmpc.learning.attn_rnn import read_weights_file

    weights, run_dir = Path(weights), Path(run_dir)
    data = read_weights_file(weights)
    history = json.loads((run_dir / "history.json").read_text()) if (run_dir / "history.json").is_file() else {}
    meta = dict(data.get("meta") or {})
    card = {
        "weights": weights.name,
        "command": command,
        "commit": commit if commit is not None else git_commit(),
        "timesteps": meta.get("timesteps"),
        "wall_s": meta.get("wall_s"),
        "library": meta.get("library"),
        "architecture": data["architecture"],
        "train_config": meta.get("train_config"),
        "segments": history.get("segments"),
        "evaluations_on_training_seeds": [
            {"timesteps": e["timesteps"], "mean_success": e["mean_success"]} for e in history.get("eval", [])
        ],
        "last_training_window": (history.get("train") or [None])[-1],
    }
    path = weights.with_suffix(".json")
    write_json(card, path)
    return path
