import numpy as np
import pytest

pytest.importorskip("casadi")

from lrmpc.planning.mpc import MPCConfig  # noqa: E402
from lrmpc.planning.mpc.barriers import CircleBarrier  # noqa: E402
from lrmpc.planning.mpc.controller import DCBFController  # noqa: E402
from lrmpc.planning.mpc.evade import evade_clearance, evade_velocity  # noqa: E402
from lrmpc.sim.geometry import integrate_single_integrator  # noqa: E402
from lrmpc.sim.types import HumanArrays, StaticObstacles  # noqa: E402

SMALL = dict(horizon=8, n_human_slots=6, n_obstacle_slots=1, dt=0.25)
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
    action = planner.act(Observation(0.0, robot, h, obstacle, 0.25, 5.0), explain=True)
    assert isinstance(action, Action) and action.fallback
    assert action.explanation["mpc_fallback"] in ("relaxed", "brake", "shifted")


def test_fallback_uses_shifted_plan_then_brakes(monkeypatch):
    ctl = DCBFController(MPCConfig(**SMALL))
    ok = ctl.solve(np.zeros(2), np.array([5.0, 0.0]), 1.0, R, HumanArrays.empty(), StaticObstacles())
    assert ok.fallback is None and ok.velocity[0] > 0.5

    def broken(*a, **k):
        raise RuntimeError("solver crashed")

    monkeypatch.setattr(ctl.solver, "solve", broken)  # the solver is shared process-wide: restored after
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


def test_slot_priority_prefers_the_closest_predicted_approach():
    # robot at the origin heading +x at 1 m/s; human 0 is 1.5 m away walking away from the path,
    # human 1 is 3 m away but walks straight into the robot's predicted path
    ctl = DCBFController(MPCConfig(horizon=8, n_human_slots=1, n_obstacle_slots=1, dt=0.25))
    traj = np.stack([np.arange(9) * 0.25, np.zeros(9)], 1)
    h = HumanArrays(
        np.array([[-1.5, 0.0], [3.0, 0.0]]), np.array([[-1.0, 0.0], [-1.0, 0.0]]), np.full(2, 0.3), np.array([7, 8])
    )
    pri = ctl.slot_priority(np.zeros(2), h, traj)
    assert pri[1] < pri[0]
    assert ctl.assign_slots(h.ids, pri).tolist() == [-1, 0]
    # the same humans by current distance alone: the near one wins
    near = DCBFController(MPCConfig(horizon=8, n_human_slots=1, n_obstacle_slots=1, slot_priority="distance", dt=0.25))
    assert near.assign_slots(h.ids, near.slot_priority(np.zeros(2), h, traj)).tolist() == [0, -1]
    with pytest.raises(ValueError):
        MPCConfig(slot_priority="nearest")


def test_solve_picks_the_approaching_human_and_avoids_it():
    # K = 1: of a near human walking away and a farther one standing on the way, the constrained
    # slot holds the one on the way, so the plan keeps the safety distance from it
    ctl = DCBFController(MPCConfig(horizon=8, n_human_slots=1, n_obstacle_slots=1, dt=0.25))
    h = HumanArrays(
        np.array([[-1.5, 0.2], [2.5, 0.1]]), np.array([[-1.0, 0.0], [0.0, 0.0]]), np.full(2, 0.3), np.array([0, 1])
    )
    res = ctl.solve(np.zeros(2), np.array([5.0, 0.0]), 1.0, R, h, StaticObstacles())
    assert ctl._slot_ids.tolist() == [1] and res.fallback is None
    eta = R + 0.3 + ctl.config.margin
    t = np.arange(len(res.trajectory)) * ctl.config.dt
    pred = h.positions[1] + t[:, None] * h.velocities[1]
    assert np.all(np.linalg.norm(res.trajectory - pred, axis=1) >= eta - 1e-2)


def test_humans_beyond_the_slots_do_not_break_the_solve():
    rng = np.random.default_rng(11)
    ctl = DCBFController(MPCConfig(**SMALL))
    k = ctl.config.n_human_slots
    p = np.zeros(2)
    for _ in range(12):
        pos = rng.uniform(-4.5, 4.5, (25, 2))
        pos = pos[np.linalg.norm(pos - p, axis=1) > 1.0]
        h = HumanArrays(pos, rng.uniform(-1, 1, pos.shape), np.full(len(pos), 0.3), np.arange(len(pos)))
        target = p + np.array([5.0, 0.0])
        w0, _, _ = ctl._initial_guess(p, target, 1.0)
        expected = set(h.ids[np.argsort(ctl.slot_priority(p, h, w0[ctl.problem.x_idx]))[:k]].tolist())
        res = ctl.solve(p, target, 1.0, R, h, StaticObstacles())
        assert np.all(np.isfinite(res.velocity)) and np.linalg.norm(res.velocity) <= 1.0 + 1e-6
        # exactly K humans hold slots, and they are the K of smallest priority
        held = ctl._slot_ids[ctl._slot_ids >= 0]
        assert len(held) == k and set(held.tolist()) == expected
        p = integrate_single_integrator(p, res.velocity, ctl.config.dt)


def test_reassigned_slot_starts_without_the_previous_humans_duals(monkeypatch):
    ctl = DCBFController(MPCConfig(**SMALL, solver="ipopt"))
    seen = []
    real = ctl.solver.solve

    def spy(p, lbx, ubx, x0, lam_g0, lam_x0):
        seen.append(lam_g0.copy())
        return real(p, lbx, ubx, x0, lam_g0, lam_x0)

    monkeypatch.setattr(ctl.solver, "solve", spy)
    goal = np.array([5.0, 0.0])
    # one human right ahead: its DCBF rows are active, their multipliers non-zero
    h1 = HumanArrays(np.array([[1.2, 0.05]]), np.zeros((1, 2)), np.array([0.3]), np.array([1]))
    res = ctl.solve(np.zeros(2), goal, 1.0, R, h1, StaticObstacles())
    assert res.fallback is None
    slot = int(np.flatnonzero(ctl._slot_ids == 1)[0])
    rows = ctl.problem.g_dcbf[:, slot]
    # the same human again: its shifted duals are the warm start
    ctl.solve(np.zeros(2), goal, 1.0, R, h1, StaticObstacles())
    assert np.abs(seen[-1][rows]).max() > 0
    # another human takes the slot: its rows start from zero multipliers
    h2 = HumanArrays(np.array([[0.0, 3.0]]), np.zeros((1, 2)), np.array([0.3]), np.array([2]))
    ctl.solve(np.zeros(2), goal, 1.0, R, h2, StaticObstacles())
    assert ctl._slot_ids[slot] == 2
    np.testing.assert_array_equal(seen[-1][rows], 0.0)


@pytest.mark.slow
def test_compiled_functions_give_the_same_plans(controllers, tmp_path, monkeypatch):
    import shutil

    if shutil.which("gcc") is None:
        pytest.skip("jit needs gcc")
    monkeypatch.chdir(tmp_path)  # CasADi writes the generated C source in the working directory
    jit = DCBFController(MPCConfig(solver="fatrop", jit=True, **SMALL))
    rng = np.random.default_rng(5)
    for _ in range(10):
        h, target = random_scene(rng, 6), rng.uniform(-5, 5, 2)
        controllers["fatrop"].reset()
        jit.reset()
        a = controllers["fatrop"].solve(np.zeros(2), target, 1.0, R, h, StaticObstacles())
        b = jit.solve(np.zeros(2), target, 1.0, R, h, StaticObstacles())
        assert a.fallback == b.fallback
        np.testing.assert_allclose(b.trajectory, a.trajectory, atol=1e-9)


@pytest.mark.parametrize("solver", ["fatrop", "rti"])
def test_straight_warm_start_solves_from_the_straight_line_and_ranks_slots_along_the_shifted_plan(monkeypatch, solver):
    """``warm_start="straight"``: every solve (an NLP's, or the first RTI step) starts from the
    straight line to the target with zero multipliers, while the humans are still ranked for the
    slots along the shifted previous plan."""
    ctl = DCBFController(MPCConfig(**SMALL, solver=solver, warm_start="straight"))
    starts, ranked = [], []
    solve, priority = ctl.solver.solve, ctl.slot_priority

    def spy_solve(p, lbx, ubx, x0, lam_g0, lam_x0, **kw):
        starts.append((x0.copy(), lam_g0.copy(), lam_x0.copy()))
        return solve(p, lbx, ubx, x0, lam_g0, lam_x0, **kw)

    def spy_priority(position, humans, trajectory=None, predictions=None):
        ranked.append(np.array(trajectory))
        return priority(position, humans, trajectory, predictions)

    monkeypatch.setattr(ctl.solver, "solve", spy_solve)
    monkeypatch.setattr(ctl, "slot_priority", spy_priority)
    h = random_scene(np.random.default_rng(2), 14)
    p, target = np.zeros(2), np.array([5.0, 1.0])
    differed = 0
    for _ in range(3):
        shifted = ctl._initial_guess(p, target, 1.0)[0]
        straight = ctl._straight_guess(p, target, 1.0)[0]
        first = len(starts)  # an RTI retry continues from where its first steps ended
        ctl.solve(p, target, 1.0, R, h, StaticObstacles())
        np.testing.assert_array_equal(ranked[-1], shifted[ctl.problem.x_idx])
        np.testing.assert_array_equal(starts[first][0], straight)
        assert not starts[first][1].any() and not starts[first][2].any()
        differed += not np.array_equal(shifted, straight)
        target = target + np.array([0.0, 1.5])  # the waypoint jumps: the shifted plan heads elsewhere
    assert differed >= 2  # there was a previous plan to rank along


def test_warm_start_is_checked():
    with pytest.raises(ValueError, match="warm_start must be one of"):
        MPCConfig(warm_start="previous")


def _evade_params(ctl, x, target, h, obstacles=None):
    ids = np.asarray(h.ids)
    slots = ctl.assign_slots(ids, ctl.slot_priority(x, h))
    return ctl.parameters(x, target, 1.0, R, h, obstacles or StaticObstacles(), slots)


@pytest.mark.parametrize("growth", [0.0, 0.2])
def test_evade_clearance_matches_dense_sampling(growth):
    # reference: the smallest gap on a fine grid of [tau_1, tau_j] (the look-ahead from its first
    # sample: the gap now is the same for every move), humans walking at constant velocity (the MPC's
    # prediction); the controller samples every half control period, so it may miss the true minimum
    # by at most |v_rel| * (half period) / 2 between samples, and never undercuts it
    cfg = MPCConfig(**SMALL, margin_growth=growth, evade_horizon_s=1.5)
    ctl = DCBFController(cfg)
    rng = np.random.default_rng(7)
    for _ in range(5):
        pos, vel = rng.uniform(-2.5, 2.5, (4, 2)), rng.uniform(-1, 1, (4, 2))
        h = humans(pos, vel)
        x = rng.uniform(-0.5, 0.5, 2)
        p = _evade_params(ctl, x, np.array([4.0, 0.0]), h)
        u = rng.uniform(-0.7, 0.7, (6, 2))
        got = evade_clearance(cfg, x, p, u)
        n_sub = got.shape[1]
        eta = R + 0.3 + cfg.margin
        step = cfg.evade_horizon_s / n_sub
        for j in range(n_sub):
            tau = np.linspace(step, (j + 1) * step, 2000)
            rob = x + tau[None, :, None] * u[:, None]  # (K, T, 2)
            hum = pos[:, None] + tau[None, :, None] * vel[:, None]  # (H, T, 2)
            gap = np.linalg.norm(rob[:, None] - hum[None], axis=-1) - (eta + growth * tau)
            ref = gap.min(axis=(1, 2))
            v_rel = np.linalg.norm(u[:, None] - vel[None], axis=-1).max(axis=1)
            assert np.all(got[:, j] >= ref - 1e-6)
            assert np.all(got[:, j] <= ref + v_rel * step / 2 + 1e-6)


def test_evade_steps_aside_from_a_human_walking_at_the_robot():
    # a human 1.6 m ahead walks straight at the robot at 1 m/s: braking or driving on meets them
    # within the look-ahead; the evasive step leaves the line and keeps clear of their disc
    ctl = DCBFController(MPCConfig(**SMALL, evade_horizon_s=1.0))
    x, target = np.zeros(2), np.array([5.0, 0.0])
    h = humans([[1.6, 0.0]], [[-1.0, 0.0]])
    p = _evade_params(ctl, x, target, h)
    v, clear = evade_velocity(ctl.config, x, p)
    assert clear >= 0.0 and abs(v[1]) > 0.3
    assert evade_clearance(ctl.config, x, p, np.zeros((1, 2)))[0, -1] < 0  # standing still would not be
    for tau in np.linspace(0, 1.0, 101):
        assert np.linalg.norm(x + tau * v - (np.array([1.6, 0.0]) + tau * np.array([-1.0, 0.0]))) >= 0.75 - 1e-9


def test_boxed_in_robot_evades_with_the_largest_clearance():
    # nothing keeps clear even for the shortest look-ahead: the step of largest clearance over it,
    # checked against every candidate speed and heading of a finer grid
    h, obstacle = boxed_in_scene()
    ctl = DCBFController(MPCConfig(**SMALL, fallback_chain=("shifted", "evade")))
    res = ctl.solve(np.zeros(2), np.array([5.0, 5.0]), 1.0, R, h, obstacle)
    assert res.fallback == "evade" and np.linalg.norm(res.velocity) <= 1.0 + 1e-9
    p = _evade_params(ctl, np.zeros(2), np.array([5.0, 5.0]), h, obstacle)
    clear = evade_clearance(ctl.config, np.zeros(2), p, res.velocity[None])
    n_sub = clear.shape[1]
    j = max(1, round(0.25 * n_sub)) - 1
    assert clear[0, j] < 0
    ang = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    grid = np.concatenate(
        [np.zeros((1, 2))] + [s * np.stack([np.cos(ang), np.sin(ang)], 1) for s in (0.25, 0.5, 0.75, 1.0)]
    )
    assert clear[0, j] >= evade_clearance(ctl.config, np.zeros(2), p, grid)[:, j].max() - 1e-12


@pytest.mark.parametrize("distance", [0.5, 1.0, 1.5])
def test_first_speed_is_the_hand_computed_optimum_of_the_terminal_cost(distance):
    # no one near, no stage cost: the plan is the constant control u minimising
    # N r |u|^2 + q |d - N dt u|^2, u = q dt d / (r + q N dt^2) (below v_max for these distances)
    c = MPCConfig(dt=0.25, warm_start="straight")
    ctl = DCBFController(c)
    res = ctl.solve(np.zeros(2), np.array([distance, 0.0]), 1.0, R, HumanArrays.empty(), StaticObstacles())
    u = c.q_terminal * c.dt * distance / (c.r_control + c.q_terminal * c.horizon * c.dt**2)
    np.testing.assert_allclose(res.velocity, [u, 0.0], atol=1e-3)
    staged = DCBFController(MPCConfig(dt=0.25, warm_start="straight", q_stage=0.5))
    faster = staged.solve(np.zeros(2), np.array([distance, 0.0]), 1.0, R, HumanArrays.empty(), StaticObstacles())
    assert faster.velocity[0] > u + 0.1  # a stage cost heads for the waypoint sooner
