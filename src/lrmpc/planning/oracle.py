"""The oracles: risk-guided MPC planners that know the humans' true future. PRIVILEGED: bounds, not methods.

``oracle`` is :class:`~lrmpc.planning.hr_mpc.HRMPCPlanner` unchanged (the same guide, candidate
rings, heuristic risk and DCBF-MPC with the same config), except that the MPC's human constraints
use the sensed humans' *true* positions at stages ``0..N`` instead of the constant-velocity
prediction ``o_t = position + t dt velocity``. Its success rate minus a method's is the headroom that
better prediction alone could give HR-MPC's risk (``oracle SR - method SR`` in the reports).
``oracle-outcome`` is ``lr-mpc-outcome`` with the same change (:class:`TrueFutureMPC` mixed into
either planner): the headroom that better prediction would give the outcome-learned risk, which
with constant-velocity prediction already reaches ``oracle``'s success rate in some scenes.

**The privileged channel.** A planner never touches the simulator. An oracle declares
``privileged = True``; before each decision the episode runner (:func:`lrmpc.eval.episode.run_episode`,
the only caller that does) asks the simulator for the true future
(:meth:`lrmpc.sim.simulator.CrowdSim.true_future`) and hands it over with :meth:`observe_future` as a
:class:`HumanFuture`. Without it :meth:`act` raises (the guard then brakes). What "true future" is:

- replayed crowds: the recording (exact when unaware; for ``reactive`` replay the recorded path
  without the deviation the robot will cause);
- unaware social-force crowds: a copy of the simulator stepped ahead (exact: the humans ignore the
  robot and the copy draws the same random numbers);
- aware social-force crowds: the same copy with the robot moving on at its current velocity (the
  assumption: exact only while the robot keeps that velocity, so there it is no strict bound);
- ORCA crowds: no future (the RVO2 state cannot be copied): the episode is an error record.

Only the humans the robot senses now are constrained (as in HR-MPC); a human that leaves the
recording within the horizon is placed far away for the remaining stages.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lrmpc.planning.hr_mpc import HRMPCConfig, HRMPCPlanner
from lrmpc.planning.lr_mpc import LRMPCConfig, LRMPCPlanner
from lrmpc.sim.types import Observation


@dataclass(frozen=True)
class HumanFuture:
    """PRIVILEGED. The true positions ``(N, S+1, 2)`` m of all ``N`` humans of the simulator (rows
    indexed by the track ids of :class:`~lrmpc.sim.types.HumanArrays`) at ``time + s dt`` for
    ``s = 0..S``; ``present`` ``(N, S+1)`` False where a human is absent (NaN positions)."""

    time: float
    dt: float
    positions: np.ndarray
    present: np.ndarray

    @property
    def steps(self) -> int:
        return self.positions.shape[1] - 1


class TrueFutureMPC:
    """PRIVILEGED. Mixed into a risk-guided MPC planner (before it in the bases), it puts the sensed
    humans' true future into the MPC's constraints: nothing else of the planner changes."""

    privileged = True

    def __init__(self, config=None):
        super().__init__(config)
        self._future: HumanFuture | None = None

    @property
    def future_steps(self) -> int:
        """How many steps ahead it needs (the MPC horizon N)."""
        return int(self.config.mpc.horizon)

    def observe_future(self, future: HumanFuture) -> None:
        """PRIVILEGED channel: the humans' true future for the next decision (the runner calls it)."""
        self._future = future

    def reset(self, *, seed: int | None = None) -> None:
        super().reset(seed=seed)
        self._future = None

    def human_predictions(self, obs: Observation, controller) -> np.ndarray | None:
        future, self._future = self._future, None  # one future per decision
        if future is None:
            raise RuntimeError(
                f"{self.name} is privileged: it needs the humans' true future before each decision "
                "(lrmpc.eval.episode.run_episode gives it; a robot cannot)"
            )
        n = controller.config.horizon
        if future.steps < n or abs(future.dt - obs.dt) > 1e-9:
            raise ValueError(f"{self.name} needs {n} future steps of {obs.dt} s, got {future.steps} of {future.dt} s")
        ids = np.asarray(obs.humans.ids, dtype=np.int64)
        pred = np.array(future.positions[ids, : n + 1], dtype=float)  # (M, N+1, 2)
        gone = np.isnan(pred).any(axis=2)
        if gone.any():  # left the scene within the horizon: far away from here on
            pred[gone] = obs.robot.position + np.array([controller.config.dummy_distance, 0.0])
        return pred


class OraclePlanner(TrueFutureMPC, HRMPCPlanner):
    """HR-MPC with the true future of the humans in the MPC constraints (``oracle``, privileged)."""

    Config = HRMPCConfig
    name = "oracle"


class OutcomeOraclePlanner(TrueFutureMPC, LRMPCPlanner):
    """LR-MPC with the outcome-learned PENN and the true future of the humans in the MPC constraints
    (``oracle-outcome``, privileged): the bound for what better prediction would add to
    ``lr-mpc-outcome``, whose learned risk already beats HR-MPC's heuristic."""

    Config = LRMPCConfig
    name = "oracle-outcome"
