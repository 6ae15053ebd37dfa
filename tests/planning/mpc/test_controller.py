import numpy as np
import pytest

pytest.importorskip("casadi")

from lrmpc.planning.mpc import MPCConfig  # noqa: E402
from lrmpc.planning.mpc.barriers import CircleBarrier  # noqa: E402
from lrmpc.planning.mpc.controller import DCBFController  # noqa: E402
from lrmpc.sim.geometry import integrate_single_integrator  # noqa: E402
from lrmpc.sim.types import HumanArrays, StaticObstacles  # noqa: E402

SMALL = dict(horizon=8, n_human_slots=6, n_obstacle_slots=1)
R = 0.3


def humans(pos, vel):
    pos, vel = np.asarray(pos, float).reshape(-1, 2), np.asarray(vel, float).reshape(-1, 2)
    return HumanArrays(pos, vel, np.full(len(pos), 0.3), np.arange(len(pos)))


@pytest.fixture(scope="module")
def controllers():
    return {s: DCBFController(MPCConfig(solver=s, **SMALL)) for s in ("ipopt", "fatrop")}


def random_scene(rng, n):
    pos = rng.uniform(-3, 3, (n, 2))
    pos = pos[np.linalg.norm(pos, axis=1) > 1.2]
    vel = rng.uniform(-1, 1, (len(pos), 2))
    return humans(pos, vel)


def test_fast_solver_agrees_with_ipopt(controllers):
    rng = np.random.default_rng(3)
    compared = 0
    for _ in range(15):
        h = random_scene(rng, 6)
        target = rng.uniform(-5, 5, 2)
        res = {}
        for s, ctl in controllers.items():
            ctl.reset()
            res[s] = ctl.solve(np.zeros(2), target, 1.0, R, h, StaticObstacles())
        if res["ipopt"].fallback is None and res["fatrop"].fallback is None:
            compared += 1
            a, b = res["ipopt"].cost, res["fatrop"].cost
            assert abs(a - b) <= 1e-3 * max(1.0, abs(a)), (a, b)
    assert compared >= 10


@pytest.mark.parametrize("solver", ["ipopt", "fatrop"])
def test_closed_loop_crossing_human_never_enters_unsafe_set(controllers, solver):
    ctl = controllers[solver]
    ctl.reset()
    c = ctl.config
    eta = R + 0.3 + c.margin
    p = np.array([-4.0, 0.0])
    q, v = np.array([0.0, -3.0]), np.array([0.0, 0.8])  # crosses the robot's straight path
    b = CircleBarrier()
    for _ in range(40):
        res = ctl.solve(p, np.array([4.0, 0.0]), 1.0, R, humans(q, v), StaticObstacles())
        u = res.velocity
        if res.fallback is None and res.slack[0] <= 1e-6:
            p_next, q_next = integrate_single_integrator(p, u, c.dt), q + c.dt * v
            assert b.h(p_next, q_next, eta) >= (1 - c.xi) * b.h(p, q, eta) - 1e-4
        p, q = integrate_single_integrator(p, u, c.dt), q + c.dt * v
        assert np.linalg.norm(p - q) >= eta - 1e-3
    assert p[0] > 0.0  # it did get past


def boxed_in_scene():
    # six humans rushing at the robot from all sides and the robot inside an obstacle's safety margin:
    # no step satisfies the hard DCBF
    ang = np.linspace(0, 2 * np.pi, 6, endpoint=False)
    pos = 0.7 * np.stack([np.cos(ang), np.sin(ang)], 1)
    return humans(pos, -1.0 * pos / 0.7), StaticObstacles(np.array([[0.0, 0.0]]), np.array([0.2]))


@pytest.mark.parametrize("solver", ["ipopt", "fatrop"])
def test_boxed_in_robot_falls_back_without_raising(solver):
    h, obstacle = boxed_in_scene()
    ctl = DCBFController(MPCConfig(**SMALL, solver=solver))
    res = ctl.solve(np.zeros(2), np.array([5.0, 5.0]), 1.0, R, h, obstacle)
    assert res.fallback == "relaxed"  # no previous plan: the penalised relaxation's least-bad step
    assert np.all(np.isfinite(res.velocity)) and np.linalg.norm(res.velocity) <= 1.0 + 1e-6
    ctl = DCBFController(MPCConfig(**SMALL, solver=solver, fallback_chain=("shifted", "brake")))
    res = ctl.solve(np.zeros(2), np.array([5.0, 5.0]), 1.0, R, h, obstacle)
    assert res.fallback == "brake"
    np.testing.assert_allclose(res.velocity, 0.0)


def test_planner_reports_fallback_in_boxed_in_scene():
    from lrmpc.planning.base import Action
    from lrmpc.planning.hr_mpc import HRMPCPlanner
    from lrmpc.sim.types import Observation, RobotState

    h, obstacle = boxed_in_scene()
    planner = HRMPCPlanner.from_overrides(mpc=SMALL)
    robot = RobotState(np.zeros(2), np.zeros(2), R, 1.0, np.array([5.0, 5.0]))
    action = planner.act(Observation(0.0, robot, h, obstacle, 0.25), explain=True)
    assert isinstance(action, Action) and action.fallback
    assert action.explanation["mpc_fallback"] in ("relaxed", "brake", "shifted")


def test_fallback_uses_shifted_plan_then_brakes():
    ctl = DCBFController(MPCConfig(**SMALL))
    ok = ctl.solve(np.zeros(2), np.array([5.0, 0.0]), 1.0, R, HumanArrays.empty(), StaticObstacles())
    assert ok.fallback is None and ok.velocity[0] > 0.5

    def broken(*a, **k):
        raise RuntimeError("solver crashed")

    ctl.solver.solve = broken
    pos = integrate_single_integrator(np.zeros(2), ok.velocity, ctl.config.dt)
    res = ctl.solve(pos, np.array([5.0, 0.0]), 1.0, R, HumanArrays.empty(), StaticObstacles())
    assert res.fallback == "shifted"
    np.testing.assert_allclose(res.velocity, ok.controls[1])
    for _ in range(ctl.config.horizon):
        res = ctl.solve(pos, np.array([5.0, 0.0]), 1.0, R, HumanArrays.empty(), StaticObstacles())
    assert res.fallback == "brake"
    np.testing.assert_allclose(res.velocity, 0.0)


def test_slots_are_stable_and_nearest_are_kept():
    ctl = DCBFController(MPCConfig(**SMALL))
    ids = np.array([10, 11, 12])
    s1 = ctl.assign_slots(ids, np.array([1.0, 2.0, 3.0]))
    s2 = ctl.assign_slots(ids[::-1], np.array([3.0, 2.0, 1.0]))
    assert dict(zip(ids, s1)) == dict(zip(ids[::-1], s2))
    many = np.arange(20)
    s3 = ctl.assign_slots(many, many.astype(float))
    assert (s3[:6] >= 0).all() and (s3[6:] == -1).all() and len(set(s3[:6])) == 6
