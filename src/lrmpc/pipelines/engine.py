"""A small engine for chains of skippable, resumable stages, each in its own folder of ``OUT``.

Every stage writes ``<stage>/manifest.json`` next to its outputs: the stage's configuration (its own
options plus, for every upstream stage, that stage's config hash and output digests), its SHA-256
``config_hash``, the SHA-256 and size of every output file, its status (``running`` / ``done``), its
wall time (summed over attempts) and the git commit it ran at. :func:`stage_state` says what to do
with a stage: ``done`` (same config hash, status done, every output still has its digest: skip),
``partial`` (same hash, interrupted: continue), ``stale`` (another configuration or a damaged
output: start over, the old outputs are removed first) or ``new``. Because a downstream stage's
configuration holds the upstream hashes and digests, a change redoes that stage and every later one.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from lrmpc.io import git_commit, write_atomic

MANIFEST = "manifest.json"


class Progress:
    """What the stages report (the CLI draws it; the default does nothing). ``total`` may be None."""

    def stage_start(self, stage: str, total: int | None, note: str = "") -> None: ...

    def stage_advance(self, stage: str, n: int = 1, status: str = "", total: int | None = None) -> None: ...

    def stage_end(self, stage: str, note: str) -> None: ...

    def log(self, message: str) -> None: ...


def canonical_json(obj) -> str:
    """The JSON text a configuration is hashed as (sorted keys; other objects as ``str``)."""
    return json.dumps(obj, sort_keys=True, default=str)


def config_hash(config: dict) -> str:
    return hashlib.sha256(canonical_json(config).encode()).hexdigest()


def file_digest(path: Path) -> dict:
    """``{"sha256": hex, "bytes": size}`` of a file."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return {"sha256": h.hexdigest(), "bytes": Path(path).stat().st_size}


def now() -> str:
    """The current UTC time, ISO 8601 to the second."""
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def read_manifest(stage_dir: Path) -> dict | None:
    try:
        data = json.loads((Path(stage_dir) / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def outputs_valid(out: Path, manifest: dict) -> bool:
    """Every output of ``manifest`` exists with its recorded digest."""
    outputs = manifest.get("outputs")
    if not isinstance(outputs, dict) or not outputs:
        return False
    for rel, want in outputs.items():
        p = Path(out) / rel
        if not p.is_file() or p.stat().st_size != want.get("bytes") or file_digest(p) != want:
            return False
    return True


def stage_state(out: Path, stage: str, chash: str) -> str:
    """``"done"`` (skip), ``"partial"`` (continue), ``"stale"`` (start over) or ``"new"`` (nothing there)."""
    m = read_manifest(Path(out) / stage)
    if m is None:
        return "new" if not (Path(out) / stage).exists() else "stale"
    if m.get("config_hash") != chash:
        return "stale"
    if m.get("status") == "done":
        return "done" if outputs_valid(out, m) else "stale"
    return "partial"


def write_manifest(out: Path, stage: str, data: dict) -> None:
    write_atomic(Path(out) / stage / MANIFEST, json.dumps(data, indent=1, default=str) + "\n")


def clear_stage(out: Path, stage: str) -> None:
    d = Path(out) / stage
    if d.is_dir():
        shutil.rmtree(d)


@dataclass
class StageContext:
    """What stage functions share: the output folder, the progress display, the manifests of the
    stages done or skipped so far, and per-stage timings of this invocation (``timings[stage]``:
    ``status``, ``wall_s``, ``total_wall_s``; ``stage_t0``: ``perf_counter`` when the running stage started)."""

    out: Path
    progress: Progress = field(default_factory=Progress)
    manifests: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    stage_t0: float = 0.0

    def upstream(self, *stages: str) -> dict:
        """The config hashes and output digests of ``stages`` (for a downstream stage's configuration)."""
        return {
            s: {"config_hash": self.manifests[s]["config_hash"], "outputs": self.manifests[s]["outputs"]}
            for s in stages
            if s in self.manifests
        }

    def path(self, stage: str, name: str) -> Path:
        return self.out / stage / name


@dataclass(frozen=True)
class Stage:
    """``config(ctx) -> dict`` (what the stage's outputs depend on), ``run(ctx, partial) -> written
    paths`` (``partial``: continue an interrupted attempt), a ``title`` for progress displays;
    ``adjust(state, old_manifest, ctx) -> state`` may revise :func:`stage_state`'s verdict and
    ``extra(ctx) -> dict`` adds fields to the manifest."""

    name: str
    config: Callable[[StageContext], dict]
    run: Callable[[StageContext, bool], list[Path]]
    title: str
    adjust: Callable[[str, dict, StageContext], str] | None = None
    extra: Callable[[StageContext], dict] | None = None


def run_stages(ctx: StageContext, stages: list[Stage], *, redo: str | None = None) -> dict:
    """Run every stage of ``stages`` that is not already valid, in order; ``redo``: a stage name whose
    stage and every later one start over (for code changes, which no config hash sees). Returns
    ``ctx.timings``."""
    out = ctx.out
    names = [s.name for s in stages]
    for stage in stages:
        cfg = stage.config(ctx)
        chash = config_hash(cfg)
        st = stage_state(out, stage.name, chash)
        if redo is not None and names.index(stage.name) >= names.index(redo) and st != "new":
            st = "stale"
        old = read_manifest(out / stage.name) or {}
        if stage.adjust is not None and st in ("done", "partial"):
            st = stage.adjust(st, old, ctx)
        if st == "done":
            ctx.manifests[stage.name] = old
            ctx.progress.stage_start(stage.name, 1, "")
            ctx.progress.stage_end(stage.name, f"skipped: valid for this configuration ({old.get('wall_s', 0):.0f} s)")
            ctx.timings[stage.name] = {"status": "skipped", "wall_s": 0.0, "total_wall_s": old.get("wall_s", 0.0)}
            continue
        if st == "stale":
            clear_stage(out, stage.name)
            old = {}
        partial = st == "partial"
        (out / stage.name).mkdir(parents=True, exist_ok=True)
        previous = float(old.get("wall_s", 0.0)) if partial else 0.0
        manifest = {
            "stage": stage.name,
            "status": "running",
            "config": cfg,
            "config_hash": chash,
            "outputs": {},
            "wall_s": previous,
            "attempts": (list(old.get("attempts", [])) if partial else []) + [{"started": now(), "wall_s": None}],
            **(stage.extra(ctx) if stage.extra is not None else {}),
        }
        write_manifest(out, stage.name, manifest)
        ctx.stage_t0 = t0 = time.perf_counter()
        written = stage.run(ctx, partial)
        wall = time.perf_counter() - t0
        manifest.update(
            status="done",
            finished=now(),
            outputs={str(Path(p).resolve().relative_to(out.resolve())): file_digest(Path(p)) for p in written},
            wall_s=previous + wall,
        )
        manifest["attempts"][-1]["wall_s"] = wall
        manifest["git_commit"] = git_commit()
        write_manifest(out, stage.name, manifest)
        ctx.manifests[stage.name] = manifest
        ctx.timings[stage.name] = {
            "status": "continued" if partial else "ran",
            "wall_s": wall,
            "total_wall_s": previous + wall,
        }
        ctx.progress.stage_end(stage.name, f"done in {wall:.0f} s")
    return ctx.timings
