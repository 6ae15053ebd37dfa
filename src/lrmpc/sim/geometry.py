"""Kinematics and geometry shared by the simulator and the planners (the physics exists once).

All positions are metres in the world frame, velocities m/s, times s. Arrays are numpy
``float64``. Functions are vectorised over leading axes.
"""

from __future__ import annotations

import numpy as np


def integrate_single_integrator(position, velocity, dt: float):
    """Omnidirectional single-integrator step ``p_{t+1} = p_t + dt * u_t``.

    Works with numpy arrays and with symbolic types that support ``+`` and ``*`` (CasADi),
    so the MPC and the simulator share one definition of the robot kinematics.
    """
    return position + dt * velocity


def clip_speed(velocity: np.ndarray, v_max) -> np.ndarray:
    """Scale each row of ``velocity`` ``(..., 2)`` so that its norm is ``<= v_max`` (scalar or ``(...,)``)."""
    velocity = np.asarray(velocity, dtype=float)
    speed = np.linalg.norm(velocity, axis=-1)
    v_max = np.asarray(v_max, dtype=float)
    scale = np.where(speed > v_max, v_max / np.maximum(speed, 1e-12), 1.0)
    return velocity * scale[..., None]


def swept_min_distance(rel_start: np.ndarray, rel_end: np.ndarray) -> np.ndarray:
    """Minimum norm of ``r(s) = rel_start + s (rel_end - rel_start)`` for ``s`` in ``[0, 1]``.

    With two bodies moving at constant velocity during a step, ``rel_start``/``rel_end``
    ``(..., 2)`` are their centre offsets at the start and end of the step, and the result
    ``(...,)`` is the closest centre distance reached *during* the step (a swept check, so
    that a fast body cannot tunnel through another between two samples).
    """
    rel_start = np.asarray(rel_start, dtype=float)
    delta = np.asarray(rel_end, dtype=float) - rel_start
    dd = np.einsum("...i,...i->...", delta, delta)
    s = np.where(dd > 1e-18, -np.einsum("...i,...i->...", rel_start, delta) / np.maximum(dd, 1e-18), 0.0)
    s = np.clip(s, 0.0, 1.0)
    closest = rel_start + s[..., None] * delta
    return np.linalg.norm(closest, axis=-1)


def pairwise_offsets(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Offsets ``a_i - b_j`` ``(N, M, 2)`` and centre distances ``(N, M)`` between point sets."""
    diff = a[:, None, :] - b[None, :, :]
    return diff, np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))


def circle_polygon(center, radius: float, n_vertices: int = 16) -> np.ndarray:
    """Counter-clockwise polygon ``(n_vertices, 2)`` that circumscribes a circle (contains it)."""
    angles = np.linspace(0.0, 2.0 * np.pi, n_vertices, endpoint=False)
    r_out = radius / np.cos(np.pi / n_vertices)
    return np.asarray(center, dtype=float) + r_out * np.stack([np.cos(angles), np.sin(angles)], axis=-1)
