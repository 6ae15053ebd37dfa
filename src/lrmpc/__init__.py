"""lrmpc: socially aware robot navigation in crowds (LR-MPC and its baselines).

Importing the package is cheap: heavy dependencies (pyrvo, matplotlib, gymnasium, torch, casadi)
are imported lazily by the modules that need them. Importing it makes the Gymnasium id
``lrmpc/CrowdNav-v0`` available (:mod:`lrmpc.gym_registration`).
"""

from lrmpc.gym_registration import register_when_gymnasium_loads

__version__ = "0.1.0"

register_when_gymnasium_loads()
