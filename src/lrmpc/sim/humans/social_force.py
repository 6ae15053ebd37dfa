"""Social force model (Helbing & Molnar 1995), vectorised over agents, in acceleration units.

For agent ``i`` with goal direction ``e_i`` and preferred speed ``v0_i``::

    a_i = (v0_i e_i - v_i) / tau                                     goal attraction (relaxation)
        + sum_j A exp((r_i + r_j - d_ij) / B) n_ij w(phi_ij)         repulsion from other agents
        + sum_k A_obs exp((r_i + R_k - d_ik) / B_obs) n_ik           repulsion from static circles
        + sum_w A_wall exp((r_i - d_iw) / B_wall) n_iw               repulsion from the 4 arena walls

with ``d`` centre distances, ``n`` unit vectors pointing away from the source and the anisotropy
``w(phi) = lam + (1 - lam) (1 + cos phi) / 2`` (``phi`` the angle between ``i``'s heading and the
direction to ``j``), so that agents react less to what is behind them. The velocity is then
integrated explicitly over ``dt`` and clipped to ``v_max``.

Optionally (``others_horizon`` = Delta t > 0) the extra agents ``others`` repel with the
velocity-dependent elliptical specification II of Johansson, Helbing & Shukla (2007): with the
offset ``d = x_i - x_j`` and the relative displacement ``y = (v_j - v_i) Delta t``, the semi-minor
axis ``b = 0.5 sqrt((|d| + |d - y|)^2 - |y|^2)`` replaces ``d`` in the exponential and the force acts
along ``grad_d b = (|d| + |d - y|) / (4 b) (d/|d| + (d - y)/|d - y|)``, so an agent on a collision
course is avoided sideways rather than only pushed back. (At ``y = 0`` this is the circular form.)

The same function drives the simulated humans and the ``sf`` robot baseline.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lrmpc.checks import in_interval, non_negative, positive


@dataclass(frozen=True)
class SocialForceConfig:
    """Social-force parameters (accelerations in m/s^2, lengths in m, times in s).

    Chosen so that, at dt = 0.25 s and 1 m/s, agents keep apart: the agent repulsion reaches
    ``A`` (= 4 m/s^2, i.e. 1 m/s of speed change per step) at body contact and decays over
    ``B`` = 0.35 m; ``tau`` = 0.5 s as in Helbing & Molnar; ``lam`` = 0.35 weights what is behind.
    Agents further than ``cutoff`` (surface distance) are ignored.
    """

    tau: float = 0.5
    A: float = 4.0
    B: float = 0.35
    lam: float = 0.35
    A_obs: float = 6.0
    B_obs: float = 0.25
    A_wall: float = 4.0
    B_wall: float = 0.25
    cutoff: float = 3.0

    def __post_init__(self):
        positive(self, "tau", "B", "B_obs", "B_wall", "cutoff")
        non_negative(self, "A", "A_obs", "A_wall")
        in_interval(self, "lam", 0.0, 1.0)


def social_force_accelerations(
    positions: np.ndarray,
    velocities: np.ndarray,
    radii: np.ndarray,
    goals: np.ndarray,
    v_pref: np.ndarray,
    cfg: SocialForceConfig,
    *,
    others_pos: np.ndarray | None = None,
    others_vel: np.ndarray | None = None,
    others_radii: np.ndarray | None = None,
    obstacle_centers: np.ndarray | None = None,
    obstacle_radii: np.ndarray | None = None,
    half_extent: tuple[float, float] | None = None,
    mutual: bool = True,
    others_horizon: float = 0.0,
) -> np.ndarray:
    """Social-force accelerations ``(N, 2)`` of ``N`` agents.

    ``positions``, ``velocities``, ``goals`` ``(N, 2)``; ``radii``, ``v_pref`` ``(N,)``.
    ``mutual``: agents repel each other. ``others_*`` ``(M, ...)``: extra agents that repel these
    ones but are not moved (e.g. the robot, for aware humans). Obstacles ``(K, 2)``/``(K,)``.
    ``half_extent``: arena half width/height for the wall term (None: no walls).
    ``others_horizon``: Delta t (s) of the elliptical specification for ``others`` (needs ``others_vel``).
    """
    acc = _goal_acceleration(positions, velocities, goals, v_pref, cfg.tau)
    heading = velocities / np.maximum(np.linalg.norm(velocities, axis=1, keepdims=True), 1e-9)
    src_pos, src_rad = [], []
    if mutual:
        src_pos.append(positions)
        src_rad.append(radii)
    elliptic = others_horizon > 0 and others_pos is not None and len(others_pos)
    if others_pos is not None and len(others_pos) and not elliptic:
        src_pos.append(np.asarray(others_pos, float))
        src_rad.append(np.asarray(others_radii, float))
    if elliptic:
        others = tuple(np.asarray(a, float) for a in (others_pos, others_vel, others_radii))
        acc += _elliptic_repulsion(positions, velocities, radii, heading, *others, others_horizon, cfg)
    if src_pos:
        sources = np.concatenate(src_pos), np.concatenate(src_rad)
        acc += _circular_repulsion(positions, radii, heading, *sources, mutual, cfg)
    if obstacle_centers is not None and len(obstacle_centers):
        diff = positions[:, None, :] - obstacle_centers[None, :, :]
        dist = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
        surface = dist - radii[:, None] - obstacle_radii[None, :]
        mag = cfg.A_obs * np.exp(-np.maximum(surface, -1.0) / cfg.B_obs)
        acc += np.einsum("ij,ijk->ik", mag / np.maximum(dist, 1e-9), diff)
    if half_extent is not None:
        hx, hy = half_extent
        x, y = positions[:, 0], positions[:, 1]
        gap = np.stack([hx - x, x + hx, hy - y, y + hy], axis=1) - radii[:, None]  # right, left, top, bottom
        mag = cfg.A_wall * np.exp(-np.maximum(gap, -1.0) / cfg.B_wall)
        acc[:, 0] += mag[:, 1] - mag[:, 0]
        acc[:, 1] += mag[:, 3] - mag[:, 2]
    return acc


def _goal_acceleration(positions, velocities, goals, v_pref, tau: float) -> np.ndarray:
    """The goal relaxation ``(v0 e - v) / tau`` ``(N, 2)``, the desired speed scaled down inside the
    last 0.5 m so that agents do not orbit their goal."""
    to_goal = goals - positions
    dist_goal = np.linalg.norm(to_goal, axis=1, keepdims=True)
    desired = v_pref[:, None] * to_goal / np.maximum(dist_goal, 1e-9)
    desired *= np.minimum(1.0, dist_goal / 0.5)
    return (desired - velocities) / tau


def _anisotropic_magnitude(heading, n_ij, surface, cfg: SocialForceConfig) -> np.ndarray:
    """``A exp(-surface / B) w(phi)`` ``(N, S)``, zero beyond the cutoff; ``n_ij`` ``(N, S, 2)`` are the
    unit vectors from each source to each agent (``cos phi = -heading . n_ij``)."""
    cos_phi = -np.einsum("ik,ijk->ij", heading, n_ij)
    weight = cfg.lam + (1.0 - cfg.lam) * 0.5 * (1.0 + cos_phi)
    return np.where(surface < cfg.cutoff, cfg.A * np.exp(-surface / cfg.B) * weight, 0.0)


def _circular_repulsion(positions, radii, heading, sp, sr, mutual: bool, cfg: SocialForceConfig) -> np.ndarray:
    """The circular agent repulsion ``(N, 2)`` from the sources ``sp`` ``(S, 2)``, ``sr`` ``(S,)``; with
    ``mutual`` the first ``N`` sources are the agents themselves (no self-interaction)."""
    diff = positions[:, None, :] - sp[None, :, :]  # (N, S, 2) from source to agent
    dist = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
    if mutual:
        n = len(positions)
        dist[np.arange(n), np.arange(n)] = np.inf
    surface = dist - radii[:, None] - sr[None, :]
    n_ij = diff / np.maximum(dist, 1e-9)[..., None]
    return np.einsum("ij,ijk->ik", _anisotropic_magnitude(heading, n_ij, surface, cfg), n_ij)


def _elliptic_repulsion(positions, velocities, radii, heading, o_pos, o_vel, o_radii, horizon, cfg) -> np.ndarray:
    """Specification II's repulsion ``(N, 2)`` from the ``M`` others (module docstring): the semi-minor
    axis ``b`` of the ellipse through the relative displacement over ``horizon`` s replaces the distance,
    the force acts along ``grad_d b``."""
    d = positions[:, None, :] - o_pos[None]  # (N, M, 2)
    y = (o_vel[None] - velocities[:, None, :]) * horizon
    dy = d - y
    nd, ndy, ny = (np.maximum(np.linalg.norm(a, axis=-1), 1e-9) for a in (d, dy, y))
    b = 0.5 * np.sqrt(np.maximum((nd + ndy) ** 2 - ny**2, 1e-18))
    grad = ((nd + ndy) / (4.0 * np.maximum(b, 1e-9)))[..., None] * (d / nd[..., None] + dy / ndy[..., None])
    surface = b - radii[:, None] - o_radii[None]
    return np.einsum("ij,ijk->ik", _anisotropic_magnitude(heading, d / nd[..., None], surface, cfg), grad)
