"""A one-step safety filter against the static obstacles, for policies that never learned them.

The filter keeps the discrete control barrier condition (the paper's DCBF, Eq. (5), with one step
and the robot as a single integrator) for every static obstacle ``i``, ``h_i(p + v dt) >= (1 - gamma)
h_i(p)`` with ``h_i(p) = ||p - c_i|| - (r_i + R + margin)`` (m), through its linearisation
``-n_i . v dt <= gamma h_i(p)``: the conditions of :func:`lrmpc.sim.geometry.dcbf_halfplanes`, which
the simulator's batched rollouts use too (there against moving humans as well).
The command is the velocity closest to the policy's that meets every linear condition (a 2-D QP
solved exactly by enumerating its active sets: at most two conditions are active at a 2-D optimum),
scaled into the speed disk. The zero velocity meets every condition outside the obstacles, and
scaling a feasible velocity towards zero keeps it feasible, so the result is always safe there.
"""

from __future__ import annotations

import numpy as np

from lrmpc.sim.geometry import closest_in_halfplanes, dcbf_halfplanes
from lrmpc.sim.types import Observation


def barrier_halfplanes(obs: Observation, gamma: float, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """The linear conditions ``A v <= b`` (``A`` (K, 2), ``b`` (K,), v in m/s) of the module docstring
    for the K static obstacles of ``obs``, with decay rate ``gamma`` in (0, 1] and ``margin`` m."""
    o, r = obs.obstacles, obs.robot
    centers = np.ascontiguousarray(o.centers, float).reshape(-1, 2)
    A, b = np.zeros((len(centers), 2)), np.zeros(len(centers))
    px, py = float(r.position[0]), float(r.position[1])
    radii = np.ascontiguousarray(o.radii, float)
    m = dcbf_halfplanes(px, py, float(r.radius), centers, centers, radii, False, gamma, margin, obs.dt, np.inf, A, b, 0)
    return A[:m], b[:m]


def closest_feasible(v_ref: np.ndarray, A: np.ndarray, b: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """``argmin ||v - v_ref||`` subject to ``A v <= b`` (2-D, :func:`lrmpc.sim.geometry.closest_in_halfplanes`):
    ``v_ref`` itself (the same array) when it meets every condition, else the exact solution, or the
    zero velocity when no velocity meets them all (the robot is already inside an inflated obstacle)."""
    v_ref = np.asarray(v_ref, float)
    A = np.ascontiguousarray(A, float).reshape(-1, 2)
    b = np.ascontiguousarray(b, float).reshape(-1)
    vx, vy, violation = closest_in_halfplanes(A, b, len(b), float(v_ref[0]), float(v_ref[1]), tol)
    if violation > tol:
        return np.zeros(2)
    if (vx, vy) == (v_ref[0], v_ref[1]):
        return v_ref
    return np.array([vx, vy])


def filter_static(v_ref: np.ndarray, obs: Observation, gamma: float, margin: float) -> tuple[np.ndarray, bool]:
    """The policy's velocity ``v_ref`` (2,) m/s made safe against ``obs``'s static obstacles (module
    docstring); returns the command and whether the filter changed it. A command the filter keeps is
    returned as it is (the simulator applies the speed limit)."""
    v_ref = np.asarray(v_ref, float)
    A, b = barrier_halfplanes(obs, gamma, margin)
    v = closest_feasible(v_ref, A, b)
    if v is v_ref:
        return v_ref, False
    speed = float(np.linalg.norm(v))
    if speed > obs.robot.v_max:
        v = v * (obs.robot.v_max / speed)
    return v, True
