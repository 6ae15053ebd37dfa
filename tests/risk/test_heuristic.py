import numpy as np

from lrmpc.risk import HeuristicRiskConfig, heuristic_risk, ring_candidates
from lrmpc.risk.heuristic import segment_samples
from lrmpc.sim.types import HumanArrays, StaticObstacles

CFG = HeuristicRiskConfig()
R = 0.3


def one_human(pos, vel):
    return HumanArrays(np.array([pos], float), np.array([vel], float), np.array([0.3]), np.array([0]))


def test_head_on_human_scores_higher_orientation_risk_than_same_way():
    cand = np.array([[3.0, 0.0]])
    head_on = heuristic_risk(CFG, np.zeros(2), R, cand, [5.0, 0.0], one_human([4.0, 1.5], [-1.0, 0.0]))
    same_way = heuristic_risk(CFG, np.zeros(2), R, cand, [5.0, 0.0], one_human([4.0, 1.5], [1.0, 0.0]))
    assert head_on.orientation[0] > same_way.orientation[0]
    n = CFG.n_samples
    np.testing.assert_allclose(head_on.orientation[0], CFG.lambda_ori * n * np.e)  # cos = -1 at every sample
    np.testing.assert_allclose(same_way.orientation[0], CFG.lambda_ori * n / np.e)
    np.testing.assert_allclose(head_on.path, same_way.path)  # same geometry, same path risk


def test_candidate_behind_obstacle_scores_collision_maximum():
    obstacles = StaticObstacles(np.array([[2.0, 0.0]]), np.array([1.0]))
    cand = np.array([[4.0, 0.0], [0.0, 4.0]])
    t = heuristic_risk(CFG, np.zeros(2), R, cand, [4.0, 0.0], None, obstacles)
    assert t.collision.tolist() == [True, False]
    assert t.total[0] == CFG.collision_risk
    assert t.total[1] < CFG.collision_risk
    # a human in the way is a collision too
    t = heuristic_risk(CFG, np.zeros(2), R, cand, [4.0, 0.0], one_human([0.0, 2.0], [0.0, 0.0]))
    assert t.collision.tolist() == [False, True]


def test_towards_goal_scores_lower_direction_and_goal_terms():
    cand = ring_candidates(np.zeros(2), [2.0], 8)  # angle 0 points at the goal
    t = heuristic_risk(CFG, np.zeros(2), R, cand, [5.0, 0.0])
    assert np.argmin(t.direction) == 0 and np.argmin(t.goal) == 0 and np.argmin(t.total) == 0
    np.testing.assert_allclose(t.direction[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(t.direction[4], 2 * CFG.lambda_dir)  # opposite direction
    np.testing.assert_allclose(t.goal, np.linalg.norm(cand - [5.0, 0.0], axis=1))


def test_path_risk_is_max_inverse_clearance_along_segment():
    # human 1 m beside the middle of the segment: clearance there is 1 - 0.3 - 0.3 = 0.4 m
    t = heuristic_risk(CFG, np.zeros(2), R, np.array([[4.0, 0.0]]), [4.0, 0.0], one_human([2.0, 1.0], [0.0, 0.0]))
    np.testing.assert_allclose(t.path[0], CFG.lambda_dist / (0.4 + CFG.eps))
    # no humans, no obstacles: no path risk, no orientation risk
    t = heuristic_risk(CFG, np.zeros(2), R, np.array([[4.0, 0.0]]), [4.0, 0.0])
    assert t.path[0] == 0.0 and t.orientation[0] == 0.0


def test_vectorised_matches_per_candidate():
    rng = np.random.default_rng(0)
    h = HumanArrays(rng.uniform(-4, 4, (7, 2)), rng.uniform(-1, 1, (7, 2)), np.full(7, 0.3), np.arange(7))
    obs = StaticObstacles(np.array([[1.0, 1.0]]), np.array([0.5]))
    cand = rng.uniform(-5, 5, (20, 2))
    all_at_once = heuristic_risk(CFG, np.zeros(2), R, cand, [5, 5], h, obs).total
    one_by_one = [heuristic_risk(CFG, np.zeros(2), R, c[None], [5, 5], h, obs).total[0] for c in cand]
    np.testing.assert_allclose(all_at_once, one_by_one)
    assert segment_samples(np.zeros(2), cand, 5).shape == (20, 5, 2)


def test_space_time_risk_with_humans_held_still_is_the_heuristic_risk():
    from lrmpc.risk.heuristic import space_time_risk

    rng = np.random.default_rng(4)
    for _ in range(30):
        m = int(rng.integers(1, 7))
        humans = HumanArrays(rng.uniform(-4, 4, (m, 2)), rng.normal(0, 1, (m, 2)), np.full(m, 0.3), np.arange(m))
        obstacles = StaticObstacles(rng.uniform(-4, 4, (2, 2)), np.array([0.5, 0.8]))
        cand = ring_candidates(np.zeros(2), [1.0, 2.5, 4.0], 9, phase=float(rng.uniform(0, 6)))
        ref = heuristic_risk(CFG, np.zeros(2), R, cand, [5.0, 1.0], humans, obstacles)
        shape = (len(cand), CFG.n_samples, m, 2)
        got = space_time_risk(
            CFG,
            np.zeros(2),
            R,
            cand,
            [5.0, 1.0],
            np.broadcast_to(humans.positions, shape),
            np.broadcast_to(humans.velocities, shape),
            humans.radii,
            obstacles,
        )
        for name in ("path", "orientation", "goal", "direction", "collision", "total"):
            np.testing.assert_allclose(getattr(got, name), getattr(ref, name), rtol=1e-12, err_msg=name)


def test_space_time_risk_sees_a_human_walking_onto_the_segment():
    from lrmpc.risk.heuristic import arrival_steps, space_time_risk

    # robot at the origin, candidate 2 m ahead; a human 1 m to the side of the segment's midpoint walks
    # towards it at 1 m/s and is on it after 1 s, when a robot at 1 m/s gets there
    cand = np.array([[2.0, 0.0]])
    samples = segment_samples(np.zeros(2), cand, CFG.n_samples)
    steps = arrival_steps(np.zeros(2), samples, speed=1.0, dt=0.25)
    np.testing.assert_array_equal(steps[0], [1, 2, 3, 4, 5, 6, 7, 8])  # 0.25 m per step
    now = heuristic_risk(CFG, np.zeros(2), R, cand, [5.0, 0.0], one_human([1.0, -1.0], [0.0, 1.0]))
    assert not now.collision[0]  # 1 m away now: clearance 0.4 m
    t = steps * 0.25  # (1, S) s
    pos = np.stack([np.full_like(t, 1.0), -1.0 + t], axis=-1)[:, :, None, :]  # (1, S, 1, 2)
    vel = np.broadcast_to([0.0, 1.0], pos.shape)
    moving = space_time_risk(CFG, np.zeros(2), R, cand, [5.0, 0.0], pos, vel, np.array([0.3]))
    assert moving.collision[0]
