"""Training on labels that are means of rollouts, with their spread as a target (outcome labels)."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from lrmpc.learning.penn import PENN, PENNConfig  # noqa: E402
from lrmpc.learning.train import TrainConfig, train_penn  # noqa: E402


def test_nll_with_target_variance_is_the_mean_nll_over_the_samples():
    model = PENN(PENNConfig(in_dim=3, hidden=8), seed=0)
    g = torch.Generator().manual_seed(0)
    x = torch.randn(10, 3, generator=g)
    samples = torch.randn(10, 7, generator=g) * 2 + 1  # 7 rollouts per row
    mean, var = samples.mean(1), samples.var(1, unbiased=False)
    per_sample = torch.stack([model.nll(x, samples[:, k]) for k in range(7)]).mean(0)
    torch.testing.assert_close(model.nll(x, mean, var), per_sample, rtol=1e-5, atol=1e-6)


def test_spread_alone_teaches_the_variance():
    """Labels are exact means (no noise on them); only label_var says that x > 0 is uncertain."""
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    x = rng.uniform(-3, 3, (1500, 1)).astype(np.float32)
    y = np.sin(x[:, 0]).astype(np.float32)
    spread = np.where(x[:, 0] < 0, 0.05, 0.5)
    cfg = TrainConfig(lr=2e-3, max_epochs=60, seed=0)
    res = train_penn(x, y, label_var=spread**2, config=cfg, arch={"hidden": 32})
    assert res.summary["target_spread"] is True
    grid = np.linspace(-2.8, 2.8, 57, dtype=np.float32)[:, None]
    mu, var = res.model.predict(grid)
    sigma = np.sqrt(var.mean(0))
    quiet, noisy = sigma[grid[:, 0] < -0.3], sigma[grid[:, 0] > 0.3]
    assert np.median(noisy) == pytest.approx(0.5, rel=0.3) and np.median(quiet) < 0.2
    # without the spread the same labels look noise-free everywhere
    plain = train_penn(x, y, config=cfg, arch={"hidden": 32})
    assert np.median(np.sqrt(plain.model.predict(grid)[1].mean(0))[grid[:, 0] > 0.3]) < 0.2


def test_beta_nll_weights_each_sample_by_its_variance_held_constant():
    """beta-NLL (Seitzer et al. 2022): loss s^(2 beta) NLL with s^2 detached; at beta = 1 the mean's
    gradient is the squared error's, whatever the predicted variance."""
    model = PENN(PENNConfig(in_dim=3, hidden=8), seed=1)
    g = torch.Generator().manual_seed(1)
    x, y = torch.randn(16, 3, generator=g), torch.randn(16, generator=g)
    torch.testing.assert_close(model.nll(x, y, beta=0.0), model.nll(x, y))
    mean, logvar = model(x)
    by_hand = (torch.exp(0.5 * logvar) * 0.5 * (logvar + (y - mean) ** 2 * torch.exp(-logvar))).mean(-1)
    torch.testing.assert_close(model.nll(x, y, beta=0.5), by_hand)

    # the mean's output weights (column 0 of the last layer) get the squared error's gradient at beta = 1
    last = model.layers[-1].weight
    (grad,) = torch.autograd.grad(model.nll(x, y, beta=1.0).sum(), last)
    mean, _ = model(x)
    (grad_sq,) = torch.autograd.grad((0.5 * (y - mean) ** 2).mean(-1).sum(), last)
    torch.testing.assert_close(grad[..., 0], grad_sq[..., 0])
    assert not torch.allclose(torch.autograd.grad(model.nll(x, y).sum(), last)[0][..., 0], grad_sq[..., 0])


def test_beta_nll_must_lie_in_zero_one():
    with pytest.raises(ValueError, match="beta_nll"):
        TrainConfig(beta_nll=1.5)
