import numpy as np
import pytest

from lrmpc.sim import builtin_scenario
from lrmpc.sim.layouts import uniform_points


def test_uniform_points_keep_their_distances():
    s = builtin_scenario("obstacle-unaware")
    anchors = np.array([s.robot.start, s.robot.goal])
    pts = uniform_points(np.random.default_rng(3).random, 40, s, anchors, 1.0, 0.7, "start")
    d = np.linalg.norm(pts[:, None] - pts[None], axis=-1) + np.eye(40) * 9
    assert d.min() >= 0.7
    assert np.linalg.norm(pts[:, None] - anchors[None], axis=-1).min() >= 1.0
    assert np.all(np.abs(pts) <= 10 - s.crowd.radius)
    assert np.linalg.norm(pts, axis=1).min() >= 1.0 + s.crowd.radius + 0.1  # the central obstacle


def test_points_that_cannot_fit_are_refused_by_name():
    # 50 points kept 5 m apart do not fit in a 20 x 20 m arena (at most 25 on a 5 m grid)
    s = builtin_scenario("free-unaware")
    with pytest.raises(ValueError, match="could not place 50 human goals; the arena is too full"):
        uniform_points(np.random.default_rng(0).random, 50, s, np.zeros((0, 2)), 0.0, 5.0, "goal")


def test_a_layout_that_cannot_place_its_humans_fails_naming_the_scenario(monkeypatch):
    # the scenario checks refuse crowds that cannot fit; a layout that still jams (rejection sampling
    # out of draws) reaches the simulator as a ValueError, which it names the scenario in
    import lrmpc.sim.simulator as simulator

    def jammed(*args, **kwargs):
        raise ValueError("could not place 5 human starts; the arena is too full")

    monkeypatch.setattr(simulator, "uniform_points", jammed)
    with pytest.raises(simulator.SimulationError, match="scenario 'free-unaware': could not place 5 human starts"):
        simulator.CrowdSim(builtin_scenario("free-unaware"), seed=0, episode=0)
