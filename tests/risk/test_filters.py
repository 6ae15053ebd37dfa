"""Uncertainty filters: JRD against Monte-Carlo Renyi-2 entropies, bounds, CVaR against sampling."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lrmpc.risk.filters import (
    cvar_gaussian,
    filter_candidates,
    jensen_renyi_divergence,
    worst_case_cvar,
)


def _pdf(x, mu, var):
    return np.exp(-0.5 * (x - mu) ** 2 / var) / np.sqrt(2 * np.pi * var)


def _mc_jrd(mu, var, n, rng):
    """JRD = H2(mixture) - mean_j H2(member j), each H2(p) = -log E_{x~p}[p(x)] estimated by sampling."""
    e = len(mu)
    comp = rng.integers(0, e, n)
    x = rng.normal(mu[comp], np.sqrt(var[comp]))
    mix = np.mean([_pdf(x, mu[j], var[j]) for j in range(e)], axis=0)
    h_mix = -np.log(mix.mean())
    h_members = []
    for j in range(e):
        xj = rng.normal(mu[j], np.sqrt(var[j]), n)
        h_members.append(-np.log(_pdf(xj, mu[j], var[j]).mean()))
    return h_mix - np.mean(h_members)


@pytest.mark.parametrize(
    "mu, var",
    [
        ([0.0, 0.5, 1.0], [0.2, 0.3, 0.25]),
        ([0.0, 0.0, 0.0], [0.1, 1.0, 4.0]),  # slightly negative JRD
        ([0.0, 3.0, -2.0], [0.5, 0.5, 0.1]),
        ([1.0, 1.2], [1e-2, 2e-2]),
    ],
)
def test_jrd_matches_monte_carlo_renyi2_entropies(mu, var):
    mu, var = np.array(mu), np.array(var)
    closed = jensen_renyi_divergence(mu[:, None], var[:, None])[0]
    mc = _mc_jrd(mu, var, 400_000, np.random.default_rng(1))
    assert closed == pytest.approx(mc, abs=0.02)


def test_jrd_bounds_on_random_inputs():
    rng = np.random.default_rng(0)
    for e in (2, 3, 5):
        mu = rng.normal(0, rng.uniform(0.01, 10), size=(e, 2000))
        var = np.exp(rng.uniform(-12, 4, size=(e, 2000)))
        jrd = jensen_renyi_divergence(mu, var)
        assert np.all(np.isfinite(jrd))
        assert np.all(jrd <= math.log(e) + 1e-12)
        # exact lower bound: -2 (log mean sqrt D_jj - mean log sqrt D_jj), from D_jk <= sqrt(D_jj D_kk)
        log_sqrt_d = -0.25 * np.log(2 * var)
        lower = -2 * (np.log(np.exp(log_sqrt_d).mean(axis=0)) - log_sqrt_d.mean(axis=0))
        assert np.all(jrd >= lower - 1e-9)
        # equal variances: JRD >= 0 (up to round-off)
        same = jensen_renyi_divergence(mu, np.broadcast_to(var[:1], var.shape))
        assert np.all(same >= -1e-12)


def test_jrd_zero_for_identical_members_and_log_m_for_far_apart():
    mu = np.tile(np.array([[0.3, -2.0, 7.0]]), (3, 1))
    var = np.tile(np.array([[1e-6, 0.5, 30.0]]), (3, 1))
    np.testing.assert_allclose(jensen_renyi_divergence(mu, var), 0.0, atol=1e-12)
    far = jensen_renyi_divergence(np.array([[0.0], [1e3], [2e3]]), np.full((3, 1), 1e-4))
    assert far[0] == pytest.approx(math.log(3), abs=1e-12)


def test_jrd_no_underflow_with_tiny_variances():
    # naive exp(log D) would be exp(-huge) = 0 for every pair -> log(0); log-sum-exp stays finite
    jrd = jensen_renyi_divergence(np.array([[0.0], [1.0], [2.0]]), np.full((3, 1), 1e-300))
    assert np.isfinite(jrd[0]) and jrd[0] == pytest.approx(math.log(3))


def test_jrd_grows_with_mean_spread_relative_to_sigma():
    spreads = np.linspace(0, 3, 7)
    mu = np.stack([-spreads, 0 * spreads, spreads])
    jrd = jensen_renyi_divergence(mu, np.ones_like(mu))
    assert np.all(np.diff(jrd) > 0)


@pytest.mark.parametrize("eps", [0.01, 0.05, 0.2, 0.5])
def test_cvar_matches_sampling(eps):
    rng = np.random.default_rng(2)
    mu, sigma = 1.5, 0.7
    x = np.sort(rng.normal(mu, sigma, 2_000_000))
    tail = x[int(np.floor((1 - eps) * len(x))) :]  # the worst eps fraction (upper tail)
    assert cvar_gaussian(mu, sigma**2, eps) == pytest.approx(tail.mean(), abs=3e-3 / math.sqrt(eps))
    # and the Rockafellar-Uryasev form of the paper: inf_rho rho + E[(x - rho)^+] / eps at rho = VaR
    var_eps = x[int((1 - eps) * len(x))]
    ru = var_eps + np.maximum(x - var_eps, 0).mean() / eps
    assert cvar_gaussian(mu, sigma**2, eps) == pytest.approx(ru, abs=3e-3 / math.sqrt(eps))


def test_cvar_is_above_mean_and_grows_with_smaller_eps():
    c = [cvar_gaussian(0.0, 1.0, eps) for eps in (0.5, 0.2, 0.05, 0.01)]
    assert c[0] > 0 and np.all(np.diff(c) > 0)
    with pytest.raises(ValueError):
        cvar_gaussian(0.0, 1.0, 0.0)


def test_worst_case_is_the_maximum_over_members():
    mu = np.array([[0.0, 5.0], [1.0, 0.0], [0.5, 0.1]])
    var = np.array([[4.0, 0.01], [0.01, 0.01], [1.0, 9.0]])
    per_member = cvar_gaussian(mu, var, 0.1)
    worst = worst_case_cvar(mu, var, 0.1)
    np.testing.assert_allclose(worst, per_member.max(axis=0))
    assert worst[0] == pytest.approx(per_member[0, 0]) and worst[1] == pytest.approx(per_member[2, 1])
    assert np.all(worst > per_member.min(axis=0))


def test_filter_picks_min_mean_among_survivors():
    # candidate 0: lowest mean but members disagree (epistemic reject)
    # candidate 1: confident but a wide tail (aleatoric reject)
    # candidates 2, 3 pass; 3 has the lower mean risk
    mu = np.array([[0.0, 1.0, 2.0, 1.5], [3.0, 1.0, 2.0, 1.5], [-3.0, 1.0, 2.0, 1.5]])
    var = np.array([[0.01, 4.0, 0.01, 0.01]] * 3)
    r = filter_candidates(mu, var, jrd_threshold=0.5, cvar_eps=0.1, cvar_threshold=3.0)
    assert r.epistemic_ok.tolist() == [False, True, True, True]
    assert r.aleatoric_ok.tolist() == [False, False, True, True]
    assert r.accepted.tolist() == [False, False, True, True]
    assert r.choice == 3 and not r.fallback and r.fallback_reason is None
    off = filter_candidates(mu, var, jrd_threshold=None, cvar_eps=0.1, cvar_threshold=None)
    assert off.accepted.all() and off.choice == 0


def test_select_cvar_picks_the_lowest_worst_case_cvar_among_survivors():
    # both pass; candidate 0 has the lower mean, candidate 1 the lower CVaR (0.5 + 1.755 x 0.1)
    mu = np.array([[0.0, 0.5]] * 3)
    var = np.array([[1.0, 0.01]] * 3)
    assert filter_candidates(mu, var, 0.5, 0.1, 10.0).choice == 0
    r = filter_candidates(mu, var, 0.5, 0.1, 10.0, select="cvar")
    assert r.choice == 1 and r.cvar[1] < r.cvar[0] and not r.fallback
    with pytest.raises(ValueError, match="select"):
        filter_candidates(mu, var, 0.5, 0.1, 10.0, select="median")


def test_filter_fallbacks_are_defined_and_flagged():
    mu = np.array([[5.0, 4.0, 0.0], [5.0, 4.0, 9.0], [5.0, 4.0, -9.0]])
    var = np.array([[1.0, 2.0, 0.01]] * 3)
    # everything too risky, candidate 2 out of distribution -> min CVaR among the confident ones
    r = filter_candidates(mu, var, jrd_threshold=0.5, cvar_eps=0.1, cvar_threshold=1.0)
    assert not r.accepted.any() and r.fallback and r.fallback_reason == "aleatoric"
    assert r.choice == int(np.argmin(np.where(r.epistemic_ok, r.cvar, np.inf)))
    # every prediction out of distribution -> min worst-case CVaR over all
    r = filter_candidates(mu, var, jrd_threshold=-1.0, cvar_eps=0.1, cvar_threshold=100.0)
    assert r.fallback and r.fallback_reason == "epistemic" and r.choice == int(np.argmin(r.cvar))


def test_filter_rejects_bad_input():
    with pytest.raises(ValueError):
        filter_candidates(np.zeros((3, 2)), np.zeros((3, 2)), 0.1, 0.1, 1.0)
    with pytest.raises(ValueError):
        jensen_renyi_divergence(np.zeros((3, 2)), np.ones((2, 2)))


def test_compiled_scores_equal_the_closed_forms_in_numpy():
    """The filters' one compiled pass against the module docstring's formulas written with arrays."""
    rng = np.random.default_rng(4)
    for e in (1, 3, 5):
        mu = rng.normal(0, 3, (e, 200))
        var = np.exp(rng.uniform(-8, 3, (e, 200)))
        s = var[:, None] + var[None]  # (E, E, M): var_j + var_k
        log_d = -0.5 * np.log(s) - 0.5 * (mu[:, None] - mu[None]) ** 2 / s
        jrd = -np.log(np.exp(log_d).sum(axis=(0, 1)) / e**2) + (-0.5 * np.log(2 * var)).mean(axis=0)
        np.testing.assert_allclose(jensen_renyi_divergence(mu, var), jrd, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(worst_case_cvar(mu, var, 0.1), cvar_gaussian(mu, var, 0.1).max(axis=0), rtol=1e-12)
        f = filter_candidates(mu, var, 0.5, 0.1, 2.0)
        np.testing.assert_allclose(f.risk, mu.mean(axis=0), rtol=1e-12, atol=1e-15)
        ok = (jrd <= 0.5) & (cvar_gaussian(mu, var, 0.1).max(axis=0) <= 2.0)
        assert ok.any() and f.choice == int(np.argmin(np.where(ok, mu.mean(axis=0), np.inf)))
