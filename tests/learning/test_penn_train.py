"""PENN training: learns a heteroscedastic 1-D function, members independent, scalers, determinism."""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from lrmpc.learning.ensemble_adam import EnsembleAdam  # noqa: E402
from lrmpc.learning.train import TrainConfig, split_indices, train_penn, write_curve  # noqa: E402
from lrmpc.risk.filters import jensen_renyi_divergence  # noqa: E402


def hetero_data(n=1500, seed=0):
    """y = sin(x) + noise, noise std 0.05 for x < 0 and 0.5 for x > 0, x in [-3, 3]."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-3, 3, (n, 1)).astype(np.float32)
    sigma = np.where(x[:, 0] < 0, 0.05, 0.5)
    return x, (np.sin(x[:, 0]) + sigma * rng.standard_normal(n)).astype(np.float32)


# lr 1e-3 instead of the paper's 1e-4 so that the test runs in seconds; everything else is the recipe
FAST = TrainConfig(lr=1e-3, max_epochs=150, seed=0)
ARCH = {"hidden": 32}


@pytest.fixture(scope="module")
def trained():
    torch.set_num_threads(1)
    x, y = hetero_data()
    return x, y, train_penn(x, y, config=FAST, arch=ARCH)


def test_learns_mean_and_variance(trained):
    x, y, res = trained
    val = np.array([[v for v in member if v is not None] for member in res.curve["val"]], dtype=object)
    for member in val:
        assert min(member) < member[0] - 0.5  # validation NLL falls
    grid = np.linspace(-2.8, 2.8, 57, dtype=np.float32)[:, None]
    mu, var = res.model.predict(grid)
    mean_mu = mu.mean(0)
    assert np.abs(mean_mu - np.sin(grid[:, 0])).max() < 0.3
    sigma = np.sqrt(var.mean(0))
    quiet, noisy = sigma[grid[:, 0] < -0.3], sigma[grid[:, 0] > 0.3]
    assert noisy.min() > 2 * quiet.max()  # predicted variance is larger where the noise is
    assert np.median(quiet) == pytest.approx(0.05, rel=0.6) and np.median(noisy) == pytest.approx(0.5, rel=0.3)


def test_out_of_distribution_inputs_get_larger_epistemic_score(trained):
    _, _, res = trained
    inside = np.linspace(-2.5, 2.5, 21, dtype=np.float32)[:, None]
    outside = np.array([[-12.0], [-9.0], [9.0], [12.0]], np.float32)
    jrd_in = jensen_renyi_divergence(*res.model.predict(inside))
    jrd_out = jensen_renyi_divergence(*res.model.predict(outside))
    assert jrd_out.min() > np.median(jrd_in) and jrd_out.mean() > jrd_in.max()


def test_members_are_independent(trained):
    _, _, res = trained
    w = res.model.layers[0].weight
    assert not torch.equal(w[0], w[1]) and not torch.equal(w[1], w[2])
    s = res.summary
    assert len(set(s["stopped_epoch"])) > 1 or len(set(s["best_epoch"])) > 1  # own early stopping
    # a member's curve ends at its own stopping epoch while others may go on
    for e, stop in enumerate(s["stopped_epoch"]):
        vals = res.curve["val"][e]
        if stop is not None:
            assert all(v is not None for v in vals[: stop + 1]) and all(v is None for v in vals[stop + 1 :])
            assert stop - s["best_epoch"][e] == FAST.patience
    # each member was restored to its own best snapshot: its validation NLL now is its best one
    x, y, _ = trained
    _, va = split_indices(len(x), FAST.val_fraction, FAST.seed)
    m = res.model
    with torch.no_grad():
        nll = m.nll(m.normalize_inputs(torch.from_numpy(x[va])), m.normalize_targets(torch.from_numpy(y[va])))
    np.testing.assert_allclose(nll.numpy(), s["best_val_nll"], rtol=1e-4, atol=1e-5)


def test_each_member_gets_only_its_own_gradient():
    from lrmpc.learning.penn import PENN, PENNConfig

    model = PENN(PENNConfig(in_dim=4, hidden=8), seed=0)
    x, y = torch.randn(3, 16, 4), torch.randn(3, 16)
    losses = model.nll(x, y)
    losses.sum().backward()
    full = model.layers[0].weight.grad.clone()
    for e in range(3):
        model.zero_grad()
        model.nll(x, y)[e].backward()
        g = model.layers[0].weight.grad
        torch.testing.assert_close(g[e], full[e])
        assert all(torch.count_nonzero(g[k]) == 0 for k in range(3) if k != e)


def test_ensemble_adam_equals_torch_adam_and_masks_frozen_members():
    torch.manual_seed(0)
    p_ref = torch.nn.Parameter(torch.randn(1, 5, 3))
    p_ens = torch.nn.Parameter(p_ref.detach().clone())
    ref = torch.optim.Adam([p_ref], lr=1e-2)
    ens = EnsembleAdam([p_ens], 1, lr=1e-2)
    for _step in range(20):
        target = torch.randn(1, 5, 3)
        for p, opt in ((p_ref, ref), (p_ens, ens)):
            opt.zero_grad()
            ((p - target) ** 2).sum().backward()
            opt.step()
        torch.testing.assert_close(p_ens, p_ref, rtol=1e-6, atol=1e-7)
    # two members, the second frozen: it does not move and its moments stay put
    q = torch.nn.Parameter(torch.randn(2, 4))
    opt = EnsembleAdam([q], 2, lr=0.1)
    opt.lr = [0.1, 0.5]
    before = q.detach().clone()
    (q**2).sum().backward()
    opt.step(torch.tensor([True, False]))
    assert not torch.equal(q[0], before[0]) and torch.equal(q[1], before[1])
    assert torch.count_nonzero(opt.exp_avg[0][1]) == 0 and opt.steps.tolist() == [1.0, 0.0]


def test_scalers_fit_on_the_training_split_only():
    x, y = hetero_data(400, seed=3)
    x = x.copy()
    tr, va = split_indices(len(x), 0.25, 7)
    x[va] += 100.0  # validation rows are far away: they must not move the scaler
    res = train_penn(x, y, config=TrainConfig(lr=1e-3, max_epochs=2, seed=7, val_fraction=0.25), arch=ARCH)
    np.testing.assert_allclose(res.model.in_mean.numpy(), x[tr].mean(0), rtol=1e-5)
    np.testing.assert_allclose(res.model.in_std.numpy(), x[tr].std(0), rtol=1e-4)
    np.testing.assert_allclose(float(res.model.target_mean), y[tr].mean(), rtol=1e-5)
    assert res.summary["n_train"] == len(tr) and res.summary["n_val"] == len(va)


def test_group_split_keeps_groups_on_one_side():
    groups = np.repeat(np.arange(20), 5)
    tr, va = split_indices(len(groups), 0.2, 0, groups)
    assert not set(groups[tr]) & set(groups[va]) and len(set(groups[va])) == 4
    assert len(tr) + len(va) == 100


def test_deterministic_given_seed():
    x, y = hetero_data(300, seed=1)
    cfg = TrainConfig(lr=1e-3, max_epochs=3, seed=11)
    a = train_penn(x, y, config=cfg, arch=ARCH)
    b = train_penn(x, y, config=cfg, arch=ARCH)
    c = train_penn(x, y, config=TrainConfig(lr=1e-3, max_epochs=3, seed=12), arch=ARCH)
    for k, v in a.model.state_dict().items():
        assert torch.equal(v, b.model.state_dict()[k]), k
    assert a.curve["val"] == b.curve["val"] and a.curve["val"] != c.curve["val"]


def test_learning_curve_written(tmp_path, trained):
    _, _, res = trained
    paths = write_curve(res, tmp_path / "curve.json", tmp_path / "curve.png")
    curve = json.loads(paths[0].read_text())
    assert len(curve["train"]) == len(curve["val"]) == 3 and len(curve["epoch"]) == res.summary["epochs_run"]
    assert paths[1].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bootstrap_and_learnable_bounds_variants_train():
    x, y = hetero_data(300, seed=2)
    res = train_penn(
        x, y, config=TrainConfig(lr=1e-3, max_epochs=3, bootstrap=True), arch={**ARCH, "learn_logvar_bounds": True}
    )
    assert res.summary["epochs_run"] == 3
    lo, hi = res.model.min_logvar, res.model.max_logvar
    assert not torch.equal(lo, torch.full_like(lo, -6.0)) and torch.all(hi > lo)  # the bounds were trained
    with pytest.raises(ValueError, match="val_fraction"):
        TrainConfig(val_fraction=1.0)


def test_input_noise_is_drawn_fresh_for_every_batch(monkeypatch):
    draws = []
    original = torch.randn

    def recording_randn(*args, **kwargs):
        out = original(*args, **kwargs)
        draws.append(out.clone())
        return out

    monkeypatch.setattr(torch, "randn", recording_randn)
    x, y = hetero_data(600, seed=4)  # 540 training rows -> 3 batches of <= 256 per epoch
    train_penn(x, y, config=TrainConfig(lr=1e-3, max_epochs=2, seed=0), arch=ARCH)
    assert len(draws) == 2 * 3
    assert [tuple(d.shape) for d in draws[:3]] == [(3, 256, 1), (3, 256, 1), (3, 28, 1)]
    flat = [d.flatten()[:28] for d in draws]
    assert all(not torch.equal(a, b) for i, a in enumerate(flat) for b in flat[i + 1 :])


def test_block_moments_equal_numpy_on_the_chosen_rows():
    from lrmpc.learning.train import block_moments

    rng = np.random.default_rng(3)
    x = (rng.normal(5.0, 3.0, (1001, 4)) * [1, 10, 1e-3, 1]).astype(np.float32)
    rows = np.sort(rng.choice(1001, 700, replace=False))
    mean, std = block_moments(x, rows, 64)
    np.testing.assert_allclose(mean, x[rows].astype(np.float64).mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(std, x[rows].astype(np.float64).std(axis=0), rtol=1e-10)


def test_streamed_training_from_a_memory_mapped_dataset_learns_as_in_memory(tmp_path):
    """The same data trained block by block from a dataset directory and all in memory: the same
    validation NLL within 0.1; and the streamed training keeps only a block, not the data, in memory
    (numpy's allocations, traced: 8 x the data adds less than a quarter of it, 0.06 when measured)."""
    import tracemalloc

    from lrmpc.learning.dataset import load_dataset, save_dataset
    from lrmpc.learning.features import FEATURE_SCHEMA

    d = FEATURE_SCHEMA["dim"]

    def dataset(n, name):
        rng = np.random.default_rng(0)
        x = rng.normal(size=(n, d)).astype(np.float32)
        y = (np.sin(x[:, 0]) + 0.1 * rng.standard_normal(n)).astype(np.float32)
        path = save_dataset(tmp_path / name, x, y, {"label_kind": "outcome"}, groups=np.arange(n) // 100)
        return load_dataset(path)

    small = dataset(6000, "small")
    cfg = {"lr": 3e-3, "max_epochs": 8, "batch_size": 128, "seed": 0}
    streamed = train_penn(
        small.features, small.labels, groups=small.groups, config=TrainConfig(stream_rows=1000, **cfg), arch=ARCH
    )
    whole = train_penn(
        np.array(small.features), small.labels, groups=small.groups, config=TrainConfig(**cfg), arch=ARCH
    )
    assert max(streamed.summary["best_val_nll"]) < 0.0
    assert np.abs(np.array(streamed.summary["best_val_nll"]) - whole.summary["best_val_nll"]).max() < 0.1
    assert streamed.summary["stream_rows"] == 1000 and whole.summary["stream_rows"] is None

    def peak(ds):
        tracemalloc.start()
        train_penn(
            ds.features,
            ds.labels,
            groups=ds.groups,
            config=TrainConfig(stream_rows=4096, max_epochs=1, batch_size=1024),
            arch={"hidden": 8},
        )
        top = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        return top

    one, eight = dataset(40_000, "one"), dataset(320_000, "eight")
    peak(one)  # the first call's one-time allocations
    grown, data = peak(eight) - peak(one), (320_000 - 40_000) * d * 4
    assert grown < data / 4, f"{grown / 1e6:.1f} MB more for {data / 1e6:.1f} MB more data"  # in memory: 2.75 x
    with pytest.raises(ValueError, match="stream_rows"):
        TrainConfig(stream_rows=10, batch_size=256)
