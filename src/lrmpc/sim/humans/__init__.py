"""Human motion models: vectorised social force (default, the paper's) and ORCA via RVO2 (pyrvo)."""

from lrmpc.sim.humans.orca_crowd import OrcaCrowd, OrcaCrowdConfig
from lrmpc.sim.humans.social_force import SocialForceConfig, social_force_accelerations

__all__ = ["OrcaCrowd", "OrcaCrowdConfig", "SocialForceConfig", "social_force_accelerations"]
