"""Human motion models: vectorised social force (default, the paper's), ORCA via RVO2 (pyrvo) and
recorded crowds replayed from ETH/UCY-style files."""

from lrmpc.sim.humans.orca_crowd import OrcaCrowd, OrcaCrowdConfig
from lrmpc.sim.humans.replay import ReplayConfig
from lrmpc.sim.humans.social_force import SocialForceConfig, social_force_accelerations

__all__ = ["OrcaCrowd", "OrcaCrowdConfig", "ReplayConfig", "SocialForceConfig", "social_force_accelerations"]
