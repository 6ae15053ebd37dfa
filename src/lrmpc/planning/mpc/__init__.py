"""DCBF-MPC (paper Sec. III.E). CasADi is imported only when a controller is built.

- :mod:`.config` - :class:`MPCConfig` (all defaults)
- :mod:`.barriers` - barrier objects ``h(x)`` and the DCBF row
- :mod:`.problem` - *what* is solved (stage-ordered NLP, parameters)
- :mod:`.solver` - *how* (IPOPT / fatrop through ``nlpsol``), violation check
- :mod:`.rti` - *how*, alternatively: real-time iteration (one SQP step per decision, DAQP)
- :mod:`.controller` - :class:`DCBFController`: warm start, acceptance, fallback chain
"""

from lrmpc.planning.mpc.barriers import CircleBarrier, dcbf_residual
from lrmpc.planning.mpc.config import MPCConfig

__all__ = ["CircleBarrier", "MPCConfig", "dcbf_residual", "DCBFController", "MPCResult"]


def __getattr__(name):
    if name in ("DCBFController", "MPCResult"):
        from lrmpc.planning.mpc import controller

        return getattr(controller, name)
    raise AttributeError(name)
