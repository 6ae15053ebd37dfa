"""CrowdNav's test protocol as built-in scenarios (``crowdnav-circle``, ``crowdnav-square``; Chen et al.,
ICRA 2019, and the ``crowd_sim`` code of vita-epfl/CrowdNav): every value and what differs in
docs/crowdnav.md."""

from __future__ import annotations

from lrmpc.sim.humans import OrcaCrowdConfig
from lrmpc.sim.layouts import CrowdLayoutConfig
from lrmpc.sim.scenario import CrowdConfig, RobotConfig, ScenarioConfig

#: the sensing range (m) of the CrowdNav presets: every circle-crossing human (within 4.71 m of the centre)
#: is inside it while the robot is within 5.29 m of the centre, every square-crossing one (7.07 m) within
#: 2.93 m (CrowdNav's robot observes every human; the planners here scale their look-ahead by it)
CROWDNAV_SENSING_RANGE = 10.0


def crowdnav_scenario(kind: str) -> ScenarioConfig:
    """CrowdNav's test protocol (``crowd_nav/configs/env.config`` and ``crowd_sim`` of
    vita-epfl/CrowdNav) with the ``"circle"`` or ``"square"`` crossing layout: 5 ORCA humans
    (radius 0.3 m, preferred speed 1 m/s) that do not see the robot and stay at their goals, each
    placed ``discomfort_dist`` 0.2 m clear; circle radius 4 m with 1 m position noise, square width
    10 m; robot radius 0.3 m, 1 m/s, from (0, -4) to (0, 4), done within its radius of the goal;
    ``time_step`` 0.25 s; 24 s (their ``time_limit`` 25 ends an episode at ``global_time >= 24``);
    their ORCA (neighbour distance 10 m, 10 neighbours, time horizons 5 s, radius + 0.01 m, no
    noise, a unit preferred velocity shortened inside 1 m of the goal); open space. Every value and
    what differs: docs/crowdnav.md."""
    orca = OrcaCrowdConfig(
        neighbor_dist=10.0,
        max_neighbors=10,
        time_horizon=5.0,
        time_horizon_obst=5.0,
        pref_noise=0.0,
        radius_margin=0.01,
        arrival_time=1.0,
    )
    crowd = CrowdConfig(
        n_humans=(5, 5),
        radius=0.3,
        v_max=1.0,
        v_pref=1.0,
        model="orca",
        aware=False,
        orca=orca,
        layout=CrowdLayoutConfig(kind=kind, radius=4.0, noise=1.0, width=10.0, gap=0.2),
        at_goal="stay",
    )
    robot = RobotConfig(
        start=(0.0, -4.0),
        goal=(0.0, 4.0),
        radius=0.3,
        v_max=1.0,
        sensing_range=CROWDNAV_SENSING_RANGE,
        goal_tolerance=0.3,
    )
    return ScenarioConfig(
        name=f"crowdnav-{kind}",
        arena_size=(12.0, 12.0),
        dt=0.25,
        time_limit=24.0,
        robot=robot,
        crowd=crowd,
        walls=False,
    )
