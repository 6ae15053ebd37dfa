"""Barrier functions of the DCBF-MPC (paper Sec. III.E) as small objects.

A barrier ``h(x)`` is safe where ``h >= 0``. The discrete-time CBF condition (paper eq. (e)) is

    Delta h + xi * h(x_t) >= 0,   i.e.   h(x_{t+1}) >= (1 - xi) h(x_t),   xi in (0, 1],

so ``h`` decays no faster than geometrically with rate ``1 - xi`` and a state with ``h(x_t) >= 0``
stays safe. The *relaxed* (soft) form used by the controller adds a non-negative slack ``s_t``
penalised in the cost: ``h(x_{t+1}) - (1 - xi) h(x_t) + s_t >= 0``; with ``s_t = 0`` it is the hard
condition. Everything here works with numpy arrays and with CasADi symbols (only ``+ - *`` are used).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class CircleBarrier:
    """Keep a point ``p`` (2,) at least ``eta`` m from a (possibly moving) centre ``o`` (2,):

        h(p; o, eta) = ||p - o||^2 - eta^2        (paper's psi, eta = eta_safe)

    ``eta`` is the sum of the two radii plus a margin. The gradient is ``dh/dp = 2 (p - o)``.
    """

    def h(self, p, o, eta):
        d0 = p[0] - o[0]
        d1 = p[1] - o[1]
        return d0 * d0 + d1 * d1 - eta * eta

    def grad(self, p, o):
        return 2.0 * (p[0] - o[0]), 2.0 * (p[1] - o[1])


def dcbf_residual(h_now, h_next, xi: float, slack=0.0):
    """The DCBF row ``h(x_{t+1}) - (1 - xi) h(x_t) + slack``; the condition holds where it is ``>= 0``."""
    return h_next - (1.0 - xi) * h_now + slack
