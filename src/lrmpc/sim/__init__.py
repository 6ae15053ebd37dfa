"""Pure, vectorised crowd simulator (no imports from planning, eval or cli)."""

from lrmpc.sim.scenario import SCENARIO_NAMES, ScenarioConfig, ScenarioError, builtin_scenario, load_scenario
from lrmpc.sim.simulator import OUTCOMES, CrowdSim, SimulationError, StepResult
from lrmpc.sim.types import HumanArrays, Observation, RobotState, StaticObstacles

__all__ = [
    "OUTCOMES",
    "SCENARIO_NAMES",
    "CrowdSim",
    "HumanArrays",
    "Observation",
    "RobotState",
    "ScenarioConfig",
    "ScenarioError",
    "SimulationError",
    "StaticObstacles",
    "StepResult",
    "builtin_scenario",
    "load_scenario",
]
