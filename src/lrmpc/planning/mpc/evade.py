"""The MPC's evasive step (``MPCConfig.fallback_chain`` ``"evade"``): a constant velocity kept clear
of every slot of a decision's parameter vector over the longest look-ahead that allows one.

Everything is read from the parameter vector ``p`` of :meth:`DCBFController.parameters
<lrmpc.planning.mpc.controller.DCBFController.parameters>` (the target, the speed limit, each human
slot's predicted positions ``o_0 .. o_N`` and safety distance, the obstacle slots), so the step sees
exactly what the MPC's constraints see. Units m, s, m/s.
"""

from __future__ import annotations

import numpy as np

from lrmpc.planning.mpc.config import MPCConfig
from lrmpc.planning.mpc.problem import human_eta, slot_parameters


def evade_velocity(config: MPCConfig, position, p, u_ref=None) -> tuple[np.ndarray, float]:
    """``(velocity (2,), clearance m)``: the ``"evade"`` fallback's step, a constant velocity kept
    clear of every slot over the longest look-ahead that allows one.

    Candidates: ``evade_directions`` headings at ``evade_speeds`` speeds up to ``v_max`` (``p``'s),
    standing still, and ``u_ref`` (the relaxation's first control, when usable). A candidate's
    clearance over a look-ahead ``T`` is :func:`evade_clearance`'s. The look-ahead is the longest
    of ``evade_horizon_s`` times 1, 3/4, 1/2 and 1/4 for which some candidate keeps a clearance of
    at least 0; among those, the one closest to ``u_ref`` wins (else to the straight-line
    velocity towards the target). When none does even at the shortest, the candidate of largest
    clearance over the shortest look-ahead wins. A long look-ahead sees a crossing coming in a
    sparse crowd; in a dense one no move stays clear that long, and the nearest threats decide."""
    c = config
    x = np.asarray(position, float)
    v_max, target = float(p[4]), p[2:4]
    ang = np.linspace(0.0, 2 * np.pi, c.evade_directions, endpoint=False)
    speeds = v_max * np.arange(1, c.evade_speeds + 1) / c.evade_speeds
    heads = np.stack([np.cos(ang), np.sin(ang)], 1)
    u = np.concatenate([np.zeros((1, 2)), (speeds[:, None, None] * heads[None]).reshape(-1, 2)])
    if u_ref is None:
        d = target - x
        dist = float(np.linalg.norm(d))
        u_ref = d / max(dist, 1e-9) * min(v_max, dist / c.dt)
    else:
        u = np.concatenate([u, np.asarray(u_ref, float)[None]])
    clear = evade_clearance(c, x, p, u)  # (K, J)
    n_sub = clear.shape[1]
    for frac in (1.0, 0.75, 0.5, 0.25):
        j = max(1, int(round(frac * n_sub))) - 1
        safe = clear[:, j] >= 0.0
        if safe.any():
            k = int(np.argmin(np.where(safe, np.linalg.norm(u - u_ref, axis=1), np.inf)))
            return u[k].copy(), float(clear[k, j])
    k = int(np.argmax(clear[:, j]))
    return u[k].copy(), float(clear[k, j])


def evade_clearance(config: MPCConfig, position, p, u) -> np.ndarray:
    """``(K, J)`` m: the clearance of each constant velocity ``u`` ``(K, 2)`` m/s from ``position``
    over the look-ahead up to ``tau_j = j evade_horizon_s / J`` (``j = 1..J``, ``J`` twice the
    control periods in ``evade_horizon_s``): the smallest gap ``||x + tau u - o(tau)|| - eta(tau)``
    over the samples ``tau_1 .. tau_j`` (not ``tau = 0``: the gap now is every move's, and a move
    out of a disc the robot is already in must count as clearing), with ``o(tau)`` a slot's
    predicted position of ``p`` interpolated between stages (held at the last one) and ``eta`` its
    safety distance at that lead time (:func:`~lrmpc.planning.mpc.problem.human_eta`); obstacle
    slots too (centre, ``eta``)."""
    c = config
    x = np.asarray(position, float)
    n_sub = max(1, int(np.ceil(2 * c.evade_horizon_s / c.dt)))
    tau = np.arange(1, n_sub + 1) * (c.evade_horizon_s / n_sub)  # (J,) s
    hp, op = slot_parameters(p, c)
    o = hp[:, :-1].reshape(len(hp), c.horizon + 1, 2)  # (S, N+1, 2)
    stage = np.minimum(tau / c.dt, c.horizon)
    lo = np.minimum(np.floor(stage).astype(int), c.horizon - 1)
    w = (stage - lo)[None, :, None]
    o_tau = (1 - w) * o[:, lo] + w * o[:, lo + 1]  # (S, J, 2)
    eta = human_eta(hp[:, -1][:, None], stage[None, :], c)  # (S, J)
    robot = x[None, None] + tau[None, :, None] * np.asarray(u, float)[:, None, :]  # (K, J, 2)
    gap = (np.linalg.norm(robot[:, None] - o_tau[None], axis=-1) - eta[None]).min(axis=1)  # (K, J)
    if len(op):
        og = np.linalg.norm(robot[:, None] - op[None, :, None, 0:2], axis=-1) - op[None, :, None, 2]
        gap = np.minimum(gap, og.min(axis=1))
    return np.minimum.accumulate(gap, axis=1)
