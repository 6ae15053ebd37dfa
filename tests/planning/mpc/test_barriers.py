import numpy as np

from lrmpc.planning.mpc.barriers import CircleBarrier, dcbf_residual


def test_h_sign_and_gradient_matches_finite_differences():
    b = CircleBarrier()
    rng = np.random.default_rng(0)
    for _ in range(20):
        p, o, eta = rng.normal(size=2) * 3, rng.normal(size=2), rng.uniform(0.3, 1.5)
        h = b.h(p, o, eta)
        assert (h >= 0) == (np.linalg.norm(p - o) >= eta)
        g = np.array(b.grad(p, o))
        fd = np.array([(b.h(p + e, o, eta) - b.h(p - e, o, eta)) / 2e-6 for e in np.eye(2) * 1e-6])
        np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-6)


def test_dcbf_property_on_random_safe_states():
    """Every step satisfying the DCBF row keeps h(x_{t+1}) >= (1 - xi) h(x_t) >= 0 (forward invariance)."""
    b = CircleBarrier()
    rng = np.random.default_rng(1)
    checked = 0
    for _ in range(2000):
        xi = rng.uniform(0.05, 1.0)
        o, eta = rng.normal(size=2), rng.uniform(0.3, 1.2)
        p = o + rng.uniform(eta, eta + 3) * np.array([np.cos(a := rng.uniform(0, 6.3)), np.sin(a)])
        p_next = p + 0.25 * rng.uniform(-1, 1, 2)
        o_next = o + 0.25 * rng.uniform(-1, 1, 2)
        h0, h1 = b.h(p, o, eta), b.h(p_next, o_next, eta)
        assert h0 >= 0
        if dcbf_residual(h0, h1, xi) >= 0:
            checked += 1
            assert h1 >= (1 - xi) * h0 - 1e-12
            assert h1 >= 0
    assert checked > 500
