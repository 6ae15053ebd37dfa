"""Candidate local waypoints in the sensing field (shared by HR-MPC and LR-MPC)."""

from __future__ import annotations

import numpy as np


def ring_candidates(center, radii, n_angles: int, phase: float = 0.0) -> np.ndarray:
    """Rings x angles around ``center``: ``(len(radii) * n_angles, 2)``; ring ``k`` is rotated by
    half an angular step when ``k`` is odd (staggered, so the rings do not line up radially)."""
    radii = np.asarray(radii, float)
    step = 2 * np.pi / n_angles
    a = phase + step * (np.arange(n_angles)[None, :] + 0.5 * (np.arange(len(radii))[:, None] % 2))
    pts = np.asarray(center, float) + radii[:, None, None] * np.stack([np.cos(a), np.sin(a)], axis=-1)
    return pts.reshape(-1, 2)
