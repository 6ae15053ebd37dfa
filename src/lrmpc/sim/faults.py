"""Observation faults: what a real robot's perception gets wrong, injected between sensing and planning.

A :class:`FaultInjector` sits between :meth:`lrmpc.sim.simulator.CrowdSim.observe` and a planner's
``act``: ``obs = injector(sim.observe())``. It corrupts only the *sensed humans* (the robot's own
state, its goal and the static map stay exact: odometry and maps are not what fails here) and
never touches the simulator, so the crowd and the collision checks see the true state.

Faults (:class:`ObservationFaults`, all off by default), applied in this order each step:

1. **Stale observations** (``latency_steps = K``): the humans handed to the planner at step ``t``
   are those sensed at step ``t - K`` (positions, velocities, which humans were in range), as a
   perception pipeline with ``K dt`` seconds of latency delivers them. Before ``K`` steps have
   passed the oldest frame (``t = 0``) is repeated. ``Observation.time`` and the robot stay current.
2. **Missed detections** (``dropout = P``): every sensed human is independently missing from the
   observation with probability ``P`` at each step (``0 <= P <= 1``; 1 is a blind robot).
3. **Gaussian noise** on each remaining human's position and velocity, i.i.d. per axis:

   - ``noise_mode="relative"`` (the default; the paper's "5% Gaussian noise" is
     ``noise_sigma=0.05``): position noise has standard deviation ``noise_sigma * range`` metres,
     ``range`` being the true robot-human centre distance (range-proportional, as depth sensors
     err), and velocity noise ``noise_sigma * ||v_i||`` m/s (a fraction of that human's speed);
   - ``noise_mode="absolute"``: ``noise_sigma`` metres on positions and ``noise_sigma`` m/s on
     velocities, whatever the range or speed.
4. **Sensor glitches** (``glitch = P``): with probability ``P`` per step, the observation carries
   one non-finite value (a NaN position of one sensed human), to exercise the planner guard
   (:mod:`lrmpc.planning.guard`). No glitch is possible on a step without sensed humans.

Randomness: one :class:`numpy.random.SeedSequence` per episode, built from ``(seed, episode)`` and a
constant of this module, spawned into one independent stream per fault kind (dropout, noise, glitch), so the same
``(seed, episode)`` corrupts the observations identically in every process, worker and backend,
the glitch draws never depend on the other settings, and the crowd's own random streams
(:func:`lrmpc.sim.simulator.episode_rngs`) are untouched. With every fault off the injector hands
back the very same observation object (records are identical to a run without faults).
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections import deque
from dataclasses import asdict, dataclass

import numpy as np

from lrmpc.sim.types import HumanArrays, Observation

NOISE_MODES = ("relative", "absolute")
#: Entropy word that separates the fault streams from the simulator's (which use ``[seed, episode]``).
_FAULT_STREAM = 0x0FA17
_KINDS = ("dropout", "noise", "glitch")


class FaultConfigError(ValueError):
    """An out-of-range fault setting; the message names the option."""


@dataclass(frozen=True)
class ObservationFaults:
    """Which observation faults to inject (module docstring); the defaults inject nothing.

    ``noise_sigma`` >= 0 (a fraction for ``noise_mode="relative"``, metres and m/s for
    ``"absolute"``), ``dropout`` in ``[0, 1]``, ``latency_steps`` an integer >= 0, ``glitch`` in
    ``[0, 1]``.
    """

    noise_sigma: float = 0.0
    noise_mode: str = "relative"
    dropout: float = 0.0
    latency_steps: int = 0
    glitch: float = 0.0

    def __post_init__(self):
        def number(name, value):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise FaultConfigError(f"{name} must be a finite number, got {value!r}")
            return float(value)

        sigma = number("noise sigma (--obs-noise)", self.noise_sigma)
        if sigma < 0:
            raise FaultConfigError(f"noise sigma (--obs-noise) must be >= 0, got {self.noise_sigma!r}")
        if self.noise_mode not in NOISE_MODES:
            raise FaultConfigError(f"noise_mode must be one of {', '.join(NOISE_MODES)}, got {self.noise_mode!r}")
        p = number("--dropout", self.dropout)
        if not 0.0 <= p <= 1.0:
            raise FaultConfigError(f"--dropout must be a probability in [0, 1], got {self.dropout!r}")
        k = self.latency_steps
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 0:
            raise FaultConfigError(f"--latency-steps must be an integer >= 0, got {k!r}")
        g = number("--glitch", self.glitch)
        if not 0.0 <= g <= 1.0:
            raise FaultConfigError(f"--glitch must be a probability in [0, 1], got {self.glitch!r}")
        object.__setattr__(self, "noise_sigma", sigma)
        object.__setattr__(self, "dropout", p)
        object.__setattr__(self, "latency_steps", int(k))
        object.__setattr__(self, "glitch", g)

    @property
    def active(self) -> bool:
        """Whether any fault is switched on."""
        return bool(self.noise_sigma > 0 or self.dropout > 0 or self.latency_steps > 0 or self.glitch > 0)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict | None) -> ObservationFaults:
        if data is None:
            return cls()
        if not isinstance(data, dict):
            raise FaultConfigError(f"observation faults must be a mapping, got {type(data).__name__}")
        allowed = set(cls.__dataclass_fields__)
        unknown = sorted(set(data) - allowed)
        if unknown:
            raise FaultConfigError(f"unknown fault setting {unknown[0]!r}; allowed: {', '.join(sorted(allowed))}")
        return cls(**data)

    def label(self) -> str:
        """A short human-readable name, e.g. ``"noise 5% + dropout 0.2"`` or ``"none"``."""
        parts = []
        if self.noise_sigma > 0:
            parts.append(
                f"noise {100 * self.noise_sigma:g}%"
                if self.noise_mode == "relative"
                else f"noise {self.noise_sigma:g} m"
            )
        if self.dropout > 0:
            parts.append(f"dropout {self.dropout:g}")
        if self.latency_steps > 0:
            parts.append(f"latency {self.latency_steps} step{'s' if self.latency_steps > 1 else ''}")
        if self.glitch > 0:
            parts.append(f"glitch {self.glitch:g}")
        return " + ".join(parts) or "none"


NO_FAULTS = ObservationFaults()

_NOISE_RE = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(%|m|abs)?\s*$")


def parse_noise(text: str) -> tuple[float, str]:
    """``--obs-noise`` text to ``(sigma, mode)``: ``"0.05"`` or ``"5%"`` are relative (a fraction of the
    range and speed), ``"0.1m"`` absolute (0.1 m on positions, 0.1 m/s on velocities)."""
    match = _NOISE_RE.match(str(text))
    if not match:
        raise FaultConfigError(
            f"--obs-noise must be a number (fraction, e.g. 0.05), a percentage (5%) or metres (0.1m), got {text!r}"
        )
    value, unit = float(match.group(1)), match.group(2)
    if unit == "%":
        value /= 100.0
    if value < 0 or not math.isfinite(value):
        raise FaultConfigError(f"--obs-noise must be >= 0, got {text!r}")
    return value, "absolute" if unit in ("m", "abs") else "relative"


def fault_rngs(seed: int, episode: int) -> dict[str, np.random.Generator]:
    """One independent generator per fault kind for episode ``(seed, episode)``."""
    if seed < 0 or episode < 0:
        raise ValueError(f"seed and episode must be >= 0, got seed={seed}, episode={episode}")
    children = np.random.SeedSequence([int(seed), int(episode), _FAULT_STREAM]).spawn(len(_KINDS))
    return {kind: np.random.default_rng(c) for kind, c in zip(_KINDS, children)}


class FaultInjector:
    """Applies :class:`ObservationFaults` to the observations of one episode, in order (stateful:
    it keeps the last ``latency_steps`` frames). Call :meth:`reset` (or make a new one) per episode.

    ``injector(obs)`` returns the corrupted observation; ``counts`` says what it did so far
    (``steps``, ``dropped`` detections, ``stale_steps``, ``glitches``).
    """

    def __init__(self, faults: ObservationFaults | None = None, *, seed: int = 0, episode: int = 0):
        self.faults = faults if faults is not None else NO_FAULTS
        self.reset(seed=seed, episode=episode)

    def reset(self, *, seed: int = 0, episode: int = 0) -> None:
        self._rngs = fault_rngs(seed, episode)
        self._frames: deque[HumanArrays] = deque(maxlen=self.faults.latency_steps + 1)
        self.counts = {"steps": 0, "dropped": 0, "stale_steps": 0, "glitches": 0}

    def __call__(self, obs: Observation) -> Observation:
        return self.apply(obs)

    def apply(self, obs: Observation) -> Observation:
        f = self.faults
        self.counts["steps"] += 1
        if not f.active:
            return obs
        humans = obs.humans
        if f.latency_steps > 0:
            self._frames.append(humans)
            humans = self._frames[0]  # K steps old once the buffer is full, else the oldest
            self.counts["stale_steps"] += len(self._frames) > 1
        pos, vel, radii, ids = humans.positions, humans.velocities, humans.radii, humans.ids
        if f.dropout > 0:
            # one draw per sensed human and step, always (the stream does not depend on the outcome)
            keep = self._rngs["dropout"].random(len(ids)) >= f.dropout
            self.counts["dropped"] += int(len(ids) - keep.sum())
            pos, vel, radii, ids = pos[keep], vel[keep], radii[keep], ids[keep]
        if f.noise_sigma > 0 and len(ids):
            rng = self._rngs["noise"]
            e_pos, e_vel = rng.standard_normal(pos.shape), rng.standard_normal(vel.shape)
            if f.noise_mode == "relative":
                rng_m = np.linalg.norm(pos - obs.robot.position, axis=1, keepdims=True)
                speed = np.linalg.norm(vel, axis=1, keepdims=True)
                pos = pos + f.noise_sigma * rng_m * e_pos
                vel = vel + f.noise_sigma * speed * e_vel
            else:
                pos = pos + f.noise_sigma * e_pos
                vel = vel + f.noise_sigma * e_vel
        if f.glitch > 0:
            u, which = self._rngs["glitch"].random(2)
            if u < f.glitch and len(ids):
                pos = np.array(pos, float, copy=True)
                pos[int(which * len(ids)), 0] = np.nan
                self.counts["glitches"] += 1
        if pos is humans.positions and humans is obs.humans:
            return obs
        out = HumanArrays(np.array(pos, float), np.array(vel, float), np.array(radii, float), np.array(ids))
        return dataclasses.replace(obs, humans=out)


__all__ = [
    "NOISE_MODES",
    "NO_FAULTS",
    "FaultConfigError",
    "FaultInjector",
    "ObservationFaults",
    "fault_rngs",
    "parse_noise",
]
