"""The MPC's per-stage human predictions and the privileged oracle."""

import dataclasses

import numpy as np
import pytest

pytest.importorskip("casadi")

from lrmpc.eval.episode import run_episode  # noqa: E402
from lrmpc.eval.metrics import episode_record  # noqa: E402
from lrmpc.eval.report import headroom_lines  # noqa: E402
from lrmpc.planning.mpc import MPCConfig  # noqa: E402
from lrmpc.planning.mpc.controller import DCBFController  # noqa: E402
from lrmpc.planning.oracle import HRMPCOraclePlanner, HumanFuture, OutcomeOraclePlanner, outcome_labeller  # noqa: E402
from lrmpc.planning.registry import make_planner  # noqa: E402
from lrmpc.sim.geometry import integrate_single_integrator  # noqa: E402
from lrmpc.sim.scenario import builtin_scenario, scenario_from_dict  # noqa: E402
from lrmpc.sim.simulator import CrowdSim  # noqa: E402
from lrmpc.sim.types import HumanArrays, StaticObstacles  # noqa: E402

CFG = MPCConfig(horizon=8, dt=0.25, n_human_slots=4, n_obstacle_slots=1, solver="ipopt")
R = 0.3


def scene(rng, n=4):
    pos = rng.uniform(-3, 3, (n, 2))
    pos[np.linalg.norm(pos, axis=1) < 1.2] *= 2.0
    return HumanArrays(pos, rng.uniform(-1, 1, (n, 2)), np.full(n, 0.3), np.arange(n))


@pytest.mark.parametrize("growth", [0.0, 0.2])
def test_constant_velocity_constraints_are_the_hand_computed_dcbf_rows(growth):
    """The NLP's human rows equal psi(x_{t+1}; p + (t+1) dt v, eta_{t+1}) - (1 - xi) psi(x_t; p + t dt v,
    eta_t) + s_t computed here, at arbitrary points, with eta_t = r + r_h + margin + growth t dt (the
    paper's constant eta at growth 0); the hard first-step check uses the same eta_0 and eta_1."""
    import casadi as ca

    ctl = DCBFController(dataclasses.replace(CFG, margin_growth=growth))
    pr, c = ctl.problem, ctl.config
    g_fn = ca.Function("g", [pr.w, pr.p], [pr.g])
    rng = np.random.default_rng(1)
    eta = R + 0.3 + c.margin
    for _ in range(3):
        h = scene(rng)
        slots = np.array([2, 0, -1, 3])  # human j in slot slots[j]; human 2 unconstrained
        p = ctl.parameters(np.zeros(2), np.array([4.0, 1.0]), 1.0, R, h, StaticObstacles(), slots)
        w = rng.normal(size=pr.n_w)
        g = np.asarray(g_fn(w, p)).ravel()
        for t in range(c.horizon):
            x, x1, s = w[pr.x_idx[t]], integrate_single_integrator(w[pr.x_idx[t]], w[pr.u_idx[t]], c.dt), w[pr.s_idx[t]]
            for j, slot in enumerate(slots):
                if slot < 0:
                    continue
                o0 = h.positions[j] + t * c.dt * h.velocities[j]
                o1 = h.positions[j] + (t + 1) * c.dt * h.velocities[j]
                e0, e1 = eta + growth * t * c.dt, eta + growth * (t + 1) * c.dt
                expect = (np.sum((x1 - o1) ** 2) - e1**2) - (1 - c.xi) * (np.sum((x - o0) ** 2) - e0**2) + s
                assert g[pr.g_dcbf[t, slot]] == pytest.approx(expect, abs=1e-9)
        # the hard step check: a step that ends exactly on the grown disc of human 0 passes, 1 cm inside fails
        x0 = np.zeros(2)
        h0 = np.sum((x0 - h.positions[0]) ** 2) - eta**2
        o1 = h.positions[0] + c.dt * h.velocities[0]
        radius1 = np.sqrt((1 - c.xi) * max(h0, 0.0) + (eta + growth * c.dt) ** 2)
        for inside, ok in ((0.0, True), (0.01, False)):
            direction = (x0 - o1) / np.linalg.norm(x0 - o1)
            u = (o1 + (radius1 - inside) * direction - x0) / c.dt
            lone = HumanArrays(h.positions[:1], h.velocities[:1], h.radii[:1], h.ids[:1])
            p1 = ctl.parameters(x0, np.array([4.0, 1.0]), 10.0, R, lone, StaticObstacles(), np.array([0]))
            assert ctl.dcbf_step_ok(x0, u, p1) is ok


def test_explicit_constant_velocity_predictions_give_identical_solutions():
    a, b = DCBFController(CFG), DCBFController(CFG)
    rng = np.random.default_rng(2)
    x = np.zeros(2)
    for _ in range(6):  # a short closed loop, warm starts included
        h = scene(rng)
        ra = a.solve(x, np.array([5.0, 0.0]), 1.0, R, h, StaticObstacles())
        rb = b.solve(x, np.array([5.0, 0.0]), 1.0, R, h, StaticObstacles(), b.predictions(h))
        np.testing.assert_array_equal(ra.velocity, rb.velocity)
        np.testing.assert_array_equal(ra.trajectory, rb.trajectory)
        x = integrate_single_integrator(x, ra.velocity, CFG.dt)


def test_predictions_enter_the_constraints():
    """A human predicted to stand in the robot's way (instead of walking off at constant velocity)
    makes the plan keep the DCBF distance from that predicted path."""
    ctl = DCBFController(CFG)
    h = HumanArrays(np.array([[1.5, 0.0]]), np.array([[0.0, 3.0]]), np.array([0.3]), np.array([0]))
    cv = ctl.solve(np.zeros(2), np.array([4.0, 0.0]), 1.0, R, h, StaticObstacles())
    ctl.reset()
    stay = np.repeat(h.positions[:, None], CFG.horizon + 1, axis=1)
    held = ctl.solve(np.zeros(2), np.array([4.0, 0.0]), 1.0, R, h, StaticObstacles(), stay)
    eta = R + 0.3 + CFG.margin
    assert np.linalg.norm(held.trajectory - h.positions[0], axis=1).min() >= eta - 1e-3
    assert np.linalg.norm(cv.trajectory - h.positions[0], axis=1).min() < eta  # CV: it walks away


@pytest.mark.parametrize("oracle", ["oracle", "oracle-hr-mpc", "oracle-outcome"])
def test_oracle_gets_the_true_future_through_the_runner_and_is_marked_privileged(oracle):
    s = builtin_scenario("free-unaware")
    trace = run_episode(make_planner(oracle), s, seed=0, episode=1, guard=False)
    assert trace.privileged and episode_record(trace)["privileged"] is True
    assert "privileged" not in episode_record(run_episode(make_planner("orca"), s, seed=0, episode=1))


@pytest.mark.parametrize("oracle", ["oracle", "oracle-hr-mpc", "oracle-outcome"])
def test_oracle_predictions_are_the_simulators_real_future(oracle):
    s = builtin_scenario("free-unaware")
    sim = CrowdSim(s, seed=2, episode=0)
    planner = make_planner(oracle)
    obs = sim.observe()
    pos, present = sim.true_future(planner.future_steps)
    planner.observe_future(HumanFuture(sim.time, sim.dt, pos, present))
    ctl = planner._controller_for(obs.dt)
    pred = planner.human_predictions(obs, ctl)
    ids = obs.humans.ids
    for t in range(1, planner.future_steps + 1):
        sim.step(np.array([0.3, 0.2]))
        np.testing.assert_array_equal(pred[:, t], sim.human_positions[ids])


def test_oracle_without_its_future_refuses_to_act():
    sim = CrowdSim(builtin_scenario("free-unaware"), seed=0, episode=0)
    for planner in (HRMPCOraclePlanner(), make_planner("oracle-outcome"), make_planner("oracle")):
        with pytest.raises(RuntimeError, match=f"{planner.name} is privileged"):
            planner.act(sim.observe())


def test_oracle_outcome_is_lr_mpc_outcome_but_for_the_predictions():
    """The same config as the flagship ``lr-mpc``; with no human sensed the MPC has nothing to predict,
    so both take the same action."""
    from lrmpc.planning.registry import method_config

    oracle, plain = method_config("oracle-outcome"), method_config("lr-mpc")
    assert oracle == plain and isinstance(make_planner("oracle-outcome"), OutcomeOraclePlanner)
    free = builtin_scenario("free-unaware")
    sim = CrowdSim(free.replace(crowd=dataclasses.replace(free.crowd, n_humans=(0, 0))), seed=0, episode=0)
    obs = sim.observe()
    a, b = make_planner("oracle-outcome"), make_planner("lr-mpc")
    pos, present = sim.true_future(a.future_steps)
    a.observe_future(HumanFuture(sim.time, sim.dt, pos, present))
    np.testing.assert_array_equal(a.act(obs).velocity, b.act(obs).velocity)


def test_headroom_line():
    rows = [{"method": "hr-mpc", "sr": 0.80}, {"method": "oracle", "sr": 0.93}, {"method": "orca", "sr": 0.95}]
    (line,) = headroom_lines(rows)
    assert "hr-mpc +13.0" in line and "orca -2.0" in line and "privileged" in line
    assert headroom_lines(rows[:1]) == []


def _labelled_decision(sim, seed=0, episode=0):
    planner = make_planner("oracle")
    planner.observe_outcomes(outcome_labeller(sim, seed, episode))
    planner.observe_future(HumanFuture(sim.time, sim.dt, *sim.true_future(planner.future_steps)))
    return planner.act(sim.observe(), explain=True).explanation


def test_oracle_in_an_empty_arena_heads_for_the_guide_waypoint_by_hand():
    """No humans: every label is the progress term ``15 (1 - progress / 3 m)``. Only a candidate
    5 m straight towards the guide waypoint gives the rollout its full 3 m (8 steps at 1 m/s while
    more than ``N dt`` = 2.5 m away, then 4 towards the guide): label 0, every other one more."""
    free = builtin_scenario("free-unaware")
    sim = CrowdSim(free.replace(crowd=dataclasses.replace(free.crowd, n_humans=(0, 0))), seed=0, episode=0)
    ex = _labelled_decision(sim)
    np.testing.assert_allclose(ex["chosen"], ex["guide_waypoint"], atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(ex["guide_waypoint"] - sim.robot_position), 5.0)
    assert ex["risk"].min() == pytest.approx(0.0, abs=1e-9)
    ahead = np.linalg.norm(ex["candidates"] - ex["guide_waypoint"], axis=1) < 1e-9
    assert (ex["risk"][~ahead] > 1e-6).all()


def test_oracle_turns_away_from_a_walker_coming_head_on():
    """A walker 2 m ahead on the guide line, walking at the robot at 1 m/s (unaware): the tracking
    robot heading straight on meets it within a second in every rollout (collision label 50); the
    oracle's choice is a candidate none of whose rollouts collide."""
    free = builtin_scenario("free-unaware")
    sim = CrowdSim(free.replace(crowd=dataclasses.replace(free.crowd, n_humans=(1, 1))), seed=0, episode=0)
    p = sim.robot_position
    e = (sim.robot_goal - p) / np.linalg.norm(sim.robot_goal - p)
    sim.human_positions[:] = p + 2.6 * e
    sim.human_velocities[:] = -e
    sim.human_goals[:] = p - 10 * e
    ex = _labelled_decision(sim)
    straight = int(np.argmin(np.linalg.norm(ex["candidates"] - ex["guide_waypoint"], axis=1)))
    assert ex["collision_prob"][straight] == 1.0 and ex["risk"][straight] == 50.0
    assert ex["collision_prob"][ex["chosen_index"]] == 0.0
    assert ex["risk"][ex["chosen_index"]] == ex["risk"].min() < 50.0


def test_oracle_refuses_crowds_it_cannot_roll_out_and_bad_options():
    from lrmpc.planning.oracle import LabelOracleConfig

    orca = builtin_scenario("free-aware")
    orca = orca.replace(crowd=dataclasses.replace(orca.crowd, model="orca"))
    with pytest.raises(ValueError, match="oracle needs a social-force or replayed crowd"):
        run_episode(make_planner("oracle"), orca, seed=0, episode=0)
    with pytest.raises(ValueError, match="label_controller"):
        LabelOracleConfig(label_controller="mpc")


def test_oracle_from_the_present_rolls_out_against_the_sensed_humans_at_constant_velocity():
    """``label_future="constant-velocity"``: the labels are those of rollouts against the sensed humans
    walking on at their observed velocities (built here by hand), and it needs nothing the rollouts
    cannot copy: an ORCA crowd is fine."""
    from lrmpc.planning.outcome_labels import COLLISION_LABEL, OutcomeConfig, RolloutScore, outcome_labels

    s = builtin_scenario("free-unaware")
    sim = CrowdSim(s, seed=4, episode=0)
    for _ in range(8):
        sim.step(np.array([0.5, 0.5]))
    planner = make_planner("oracle", label_future="constant-velocity")
    planner.observe_outcomes(outcome_labeller(sim, 4, 0, predicted=True))
    obs = sim.observe()
    ex = planner.act(obs, explain=True).explanation
    h = obs.humans
    assert len(h.ids) > 0
    future = np.full((13, sim.n_humans, 2), np.nan)
    for k, i in enumerate(h.ids):
        future[:, i] = h.positions[k] + np.arange(13)[:, None] * sim.dt * h.velocities[k]
    cfg = OutcomeConfig(controller="track")
    ref = outcome_labels(sim, ex["candidates"], ex["guide_waypoint"], cfg, RolloutScore(), COLLISION_LABEL, None,
                         mpc=planner.config.mpc, future=future)[0]  # fmt: skip
    np.testing.assert_allclose(ex["risk"], ref, atol=1e-12)
    orca = s.replace(crowd=dataclasses.replace(s.crowd, model="orca"))
    trace = run_episode(make_planner("oracle", label_future="constant-velocity"), orca, seed=0, episode=0)
    assert trace.planner_error is None and trace.privileged


def test_the_benchmark_refuses_an_oracle_in_a_world_it_cannot_know_before_it_starts(tmp_path):
    """ORCA crowds cannot be copied (no rollouts, no true future); a reactive recording cannot be
    rolled out: one line naming method, scenario and why, nothing written. ``oracle`` from the
    present (constant-velocity rollouts) needs no copy and is accepted."""
    from lrmpc.eval.runner import BenchmarkError, plan_benchmark

    free = builtin_scenario("free-aware")
    orca = free.replace(name="orca-crowd", crowd=dataclasses.replace(free.crowd, model="orca"))
    for method, why in (("oracle", "needs a social-force or replayed crowd"), ("oracle-hr-mpc", "no true future")):
        with pytest.raises(BenchmarkError, match=f"method {method} cannot run in scenario orca-crowd: .*{why}"):
            plan_benchmark(method, [orca], episodes=1)
    plan_benchmark("oracle", [orca], episodes=1, method_overrides={"oracle": {"label_future": "constant-velocity"}})
    plan_benchmark("oracle,oracle-hr-mpc,hr-mpc", [free], episodes=1)
    recording = tmp_path / "walk.txt"
    recording.write_text("".join(f"{10 * k} 1 {0.4 * k} {0.1 * k}\n" for k in range(100)))
    reactive = scenario_from_dict(
        {"name": "reactive", "crowd": {"model": "replay", "file": str(recording), "reactive": True}}
    )
    with pytest.raises(BenchmarkError, match="oracle cannot run in scenario reactive: cannot replay a reactive"):
        plan_benchmark("oracle", [reactive], episodes=1)
