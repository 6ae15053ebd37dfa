"""Property-based tests (hypothesis) of the geometry, the metrics and the uncertainty filters on random inputs:
bounds hold and finite inputs never give NaN. ``max_examples`` is kept modest so the suite stays fast."""

from __future__ import annotations

import math

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.extra.numpy import arrays  # noqa: E402

from lrmpc.eval.aggregate import summarize_cell  # noqa: E402
from lrmpc.eval.episode import EpisodeTrace  # noqa: E402
from lrmpc.eval.metrics import ZONE_NAMES, episode_record, time_to_collision, zone_masks  # noqa: E402
from lrmpc.risk.filters import (  # noqa: E402
    cvar_gaussian,
    filter_candidates,
    jensen_renyi_divergence,
    worst_case_cvar,
)
from lrmpc.sim.geometry import clip_speed, swept_min_distance  # noqa: E402
from lrmpc.sim.humans._sf_kernel import swept_min_distances  # noqa: E402
from lrmpc.sim.scenario import builtin_scenario  # noqa: E402

FAST = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
coord = st.floats(-50.0, 50.0, allow_nan=False, allow_infinity=False)
point = st.tuples(coord, coord).map(lambda t: np.array(t, float))


# ------------------------------------------------------------------------------------------ geometry
@FAST
@given(point, point)
def test_swept_distance_is_bounded_by_the_endpoints_and_symmetric(a, b):
    d = float(swept_min_distance(a, b))
    assert math.isfinite(d) and d >= 0.0
    assert d <= min(np.linalg.norm(a), np.linalg.norm(b)) + 1e-9
    assert d == pytest.approx(float(swept_min_distance(b, a)), abs=1e-9)  # direction of travel does not matter
    # no sampled point of the segment is closer than the swept minimum
    s = np.linspace(0.0, 1.0, 101)[:, None]
    assert d <= np.linalg.norm(a + s * (b - a), axis=1).min() + 1e-9
    assert d >= np.linalg.norm(a + s * (b - a), axis=1).min() - np.linalg.norm(b - a) / 100 - 1e-9


@FAST
@given(point, point, arrays(float, (5, 2), elements=coord), arrays(float, (5, 2), elements=coord))
def test_the_simulators_swept_kernel_agrees_with_the_geometry_and_swapping_bodies(p0, p1, q0, q1):
    kernel = swept_min_distances(p0, p1, q0, q1)
    ref = swept_min_distance(p0 - q0, p1 - q1)
    assert np.allclose(kernel, ref, atol=1e-7) and np.all(kernel >= 0)
    # swapping the robot and one human gives the same distance
    for i in range(len(q0)):
        assert swept_min_distances(q0[i], q1[i], p0[None], p1[None])[0] == pytest.approx(kernel[i], abs=1e-7)


@FAST
@given(arrays(float, (7, 2), elements=coord), st.floats(0.0, 5.0))
def test_clip_speed_bounds_the_norm_and_keeps_the_direction(v, v_max):
    out = clip_speed(v, v_max)
    norms = np.linalg.norm(out, axis=1)
    assert np.all(np.isfinite(out)) and np.all(norms <= v_max + 1e-9)
    slow = np.linalg.norm(v, axis=1) <= v_max
    assert np.allclose(out[slow], v[slow])
    cross = v[:, 0] * out[:, 1] - v[:, 1] * out[:, 0]
    assert np.allclose(cross, 0.0, atol=1e-6 * (1 + np.abs(v).max() ** 2))


@FAST
@given(point, point, st.floats(0.01, 3.0))
def test_time_to_collision_is_nonnegative_and_consistent(rel_pos, rel_vel, radius):
    t = float(time_to_collision(rel_pos, rel_vel, radius))
    assert not math.isnan(t) and t >= 0.0
    if math.isfinite(t) and t > 0:  # at time t the bodies just touch
        assert np.linalg.norm(rel_pos + rel_vel * t) == pytest.approx(radius, rel=1e-6, abs=1e-6)


# ------------------------------------------------------------------------------------------- metrics
@st.composite
def traces(draw):
    steps = draw(st.integers(1, 12))
    n = draw(st.integers(0, 6))
    dt = draw(st.sampled_from([0.1, 0.25, 0.5]))
    robot = draw(arrays(float, (steps + 1, 2), elements=st.floats(-8, 8, allow_nan=False)))
    humans = draw(arrays(float, (steps + 1, n, 2), elements=st.floats(-8, 8, allow_nan=False)))
    human_vel = draw(arrays(float, (steps + 1, n, 2), elements=st.floats(-2, 2, allow_nan=False)))
    radii = draw(arrays(float, (n,), elements=st.floats(0.1, 0.5)))
    outcome = draw(st.sampled_from(["success", "collision", "timeout"]))
    robot_vel = np.vstack([np.zeros((1, 2)), np.diff(robot, axis=0) / dt])
    rel = humans - robot[:, None, :]
    min_step = swept_min_distance(rel[:-1], rel[1:]).min(axis=1) if n else np.full(steps, np.inf)
    return EpisodeTrace(
        scenario=builtin_scenario("free-aware"),
        method="random",
        seed=0,
        episode=0,
        outcome=outcome,
        collision_kind="human" if outcome == "collision" else None,
        dt=dt,
        robot_radius=0.3,
        human_radii=radii,
        robot_goal=np.array([4.0, 4.0]),
        robot_positions=robot,
        robot_velocities=robot_vel,
        human_positions=humans,
        human_velocities=human_vel,
        visible=np.ones((steps + 1, n), bool),
        decision_ms=np.ones(steps),
        fallbacks=np.zeros(steps, bool),
        min_step_distance=min_step,
        obstacle_centers=np.zeros((0, 2)),
        obstacle_radii=np.zeros(0),
    )


@FAST
@given(traces())
def test_zone_counts_and_ratios_stay_within_bounds_and_finite(trace):
    record = episode_record(trace)
    n = trace.n_humans
    for value in record.values():  # finite inputs: no NaN or inf anywhere (undefined is None)
        assert not (isinstance(value, float) and not math.isfinite(value))
    time_sum = 0.0
    for z in ZONE_NAMES:
        assert 0 <= record[f"zone_{z}_entered"] <= n
        assert -1e-12 <= record[f"zone_{z}_time"] <= n + 1e-9
        time_sum += record[f"zone_{z}_time"]
    assert time_sum <= n + 1e-9  # the zones are disjoint: each human's time fractions sum to <= 1
    row = summarize_cell("random", "free-aware", [record])
    for z in ZONE_NAMES:
        for kind in ("entry", "time"):
            ratio = row[f"zone_{z}_{kind}_ratio"]
            assert (ratio is None) == (n == 0)
            assert ratio is None or 0.0 <= ratio <= 1.0 + 1e-12
    assert record["min_ttc_s"] is None or record["min_ttc_s"] >= 0
    assert 0.0 <= record["spl"] <= 1.0 and record["path_length_m"] >= 0


@FAST
@given(arrays(float, (6, 4), elements=st.floats(-3.0, 10.0, allow_nan=False)))
def test_zone_masks_partition_everything_below_the_public_limit(surface):
    masks = zone_masks(surface)
    total = sum(m.astype(int) for m in masks.values())
    assert np.all(total <= 1)  # disjoint
    assert np.array_equal(total == 1, surface < 7.6)  # and together they cover (-inf, 7.6)


# ------------------------------------------------------------------------------------------- filters
@st.composite
def ensembles(draw, equal_var=False):
    e = draw(st.integers(1, 5))
    m = draw(st.integers(1, 8))
    mu = draw(arrays(float, (e, m), elements=st.floats(-5.0, 5.0, allow_nan=False)))
    if equal_var:
        row = draw(arrays(float, (1, m), elements=st.floats(1e-4, 10.0)))
        var = np.repeat(row, e, axis=0)
    else:
        var = draw(arrays(float, (e, m), elements=st.floats(1e-4, 10.0)))
    return mu, var


@FAST
@given(ensembles())
def test_jrd_is_finite_and_at_most_log_m(pair):
    mu, var = pair
    jrd = jensen_renyi_divergence(mu, var)
    assert jrd.shape == (mu.shape[1],) and np.all(np.isfinite(jrd))
    assert np.all(jrd <= math.log(mu.shape[0]) + 1e-9)
    # exact lower bound for unequal variances (module docstring of lrmpc.risk.filters)
    half_log_d = -0.25 * np.log(2.0 * var)  # log D_jj^(1/2)
    peak = half_log_d.max(axis=0)
    log_mean = peak + np.log(np.exp(half_log_d - peak).mean(axis=0))
    assert np.all(jrd >= -2.0 * (log_mean - half_log_d.mean(axis=0)) - 1e-9)


@FAST
@given(ensembles(equal_var=True))
def test_jrd_is_nonnegative_with_equal_variances(pair):
    mu, var = pair
    assert np.all(jensen_renyi_divergence(mu, var) >= -1e-9)
    assert np.allclose(jensen_renyi_divergence(np.repeat(mu[:1], len(mu), 0), var), 0.0, atol=1e-9)


@FAST
@given(ensembles(), st.floats(0.001, 0.999))
def test_cvar_is_at_least_the_mean_and_the_worst_case_is_the_maximum(pair, eps):
    mu, var = pair
    cvar = cvar_gaussian(mu, var, eps)
    assert cvar.shape == mu.shape and np.all(np.isfinite(cvar)) and np.all(cvar >= mu - 1e-12)
    worst = worst_case_cvar(mu, var, eps)
    assert np.allclose(worst, cvar.max(axis=0))
    # a smaller tail is further out: CVaR grows as eps shrinks
    assert np.all(cvar_gaussian(mu, var, eps / 2) >= cvar - 1e-9)


@FAST
@given(
    ensembles(),
    st.one_of(st.none(), st.floats(-0.5, 1.5)),
    st.floats(0.01, 0.5),
    st.one_of(st.none(), st.floats(-5.0, 15.0)),
)
def test_filter_masks_have_the_right_shape_and_logic(pair, jrd_t, eps, cvar_t):
    mu, var = pair
    m = mu.shape[1]
    r = filter_candidates(mu, var, jrd_t, eps, cvar_t)
    for mask in (r.epistemic_ok, r.aleatoric_ok, r.accepted):
        assert mask.shape == (m,) and mask.dtype == bool
    for score in (r.risk, r.jrd, r.cvar):
        assert score.shape == (m,) and np.all(np.isfinite(score))
    assert np.array_equal(r.accepted, r.epistemic_ok & r.aleatoric_ok)
    assert 0 <= r.choice < m and r.fallback == (not r.accepted.any())
    if not r.fallback:
        assert r.accepted[r.choice] and r.risk[r.choice] == r.risk[r.accepted].min()
        assert r.fallback_reason is None
    else:
        assert r.fallback_reason == ("aleatoric" if r.epistemic_ok.any() else "epistemic")
    if jrd_t is None:
        assert r.epistemic_ok.all()
    if cvar_t is None:
        assert r.aleatoric_ok.all()
