import numpy as np

from lrmpc.planning.risk import HeuristicRiskConfig, heuristic_risk, ring_candidates
from lrmpc.planning.risk.heuristic import segment_samples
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
