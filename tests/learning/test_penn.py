"""PENN model: shapes (E x B x D), the batched layer vs a per-member loop, bounds, predict, checkpoints."""

from __future__ import annotations

import dataclasses
import json
import pickle

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from lrmpc.learning.features import FEATURE_SCHEMA, feature_schema  # noqa: E402
from lrmpc.learning.penn import (  # noqa: E402
    PENN,
    CheckpointError,
    EnsembleLinear,
    PENNConfig,
    load_checkpoint,
    save_checkpoint,
    soft_bound,
)

D = FEATURE_SCHEMA["dim"]


def fitted_model(seed=0, **arch):
    model = PENN(PENNConfig(in_dim=D, **arch), seed=seed)
    rng = np.random.default_rng(seed)
    model.fit_scalers(rng.normal(2.0, 3.0, (200, D)), rng.normal(5.0, 2.0, 200))
    return model.eval()


def test_shapes_e_by_b_by_d():
    model = PENN(PENNConfig(in_dim=7, hidden=16), seed=0)
    x = torch.randn(3, 11, 7)
    mean, logvar = model(x)
    assert mean.shape == logvar.shape == (3, 11)
    shared = torch.randn(11, 7)  # B x D is given to every member
    m2, lv2 = model(shared)
    m3, lv3 = model(shared.expand(3, -1, -1))
    assert m2.shape == (3, 11)
    torch.testing.assert_close(m2, m3)
    torch.testing.assert_close(lv2, lv3)
    assert len(model.layers) == 5 and [tuple(layer.weight.shape) for layer in model.layers] == [
        (3, 7, 16),
        (3, 16, 16),
        (3, 16, 16),
        (3, 16, 16),
        (3, 16, 2),
    ]


def test_batched_layer_equals_a_per_member_loop():
    layer = EnsembleLinear(3, 5, 4, generator=torch.Generator().manual_seed(0))
    x = torch.randn(3, 9, 5)
    out = layer(x)
    for e in range(3):
        torch.testing.assert_close(out[e], x[e] @ layer.weight[e] + layer.bias[e, 0])
    model = PENN(PENNConfig(in_dim=5, hidden=8), seed=1)
    mean, logvar = model(x)
    for e in range(3):
        h = x[e]
        for i, lyr in enumerate(model.layers):
            h = torch.nn.functional.linear(h, lyr.weight[e].T, lyr.bias[e, 0])
            if i < len(model.layers) - 1:
                h = torch.relu(h)
        torch.testing.assert_close(mean[e], h[:, 0])
        torch.testing.assert_close(logvar[e], soft_bound(h[:, 1], model.min_logvar[e], model.max_logvar[e]))


def test_members_get_different_initialisations_and_seeds_are_reproducible():
    a, b = PENN(PENNConfig(in_dim=D), seed=3), PENN(PENNConfig(in_dim=D), seed=3)
    for la, lb in zip(a.layers, b.layers):
        torch.testing.assert_close(la.weight, lb.weight)
        assert not torch.equal(la.weight[0], la.weight[1]) and not torch.equal(la.weight[1], la.weight[2])


def test_soft_logvar_bounds():
    raw = torch.linspace(-100, 100, 2001)
    lv = soft_bound(raw, torch.tensor(-6.0), torch.tensor(2.0))
    # the lower clamp is applied last, so the upper bound is exceeded by at most softplus(min - max)
    assert torch.all(lv >= -6.0) and torch.all(lv <= 2.0 + np.log1p(np.exp(-8.0)) + 1e-6)
    assert torch.all(torch.diff(lv) >= 0)  # monotone
    mid = soft_bound(torch.tensor(-2.0), torch.tensor(-6.0), torch.tensor(2.0))
    assert float(mid) == pytest.approx(-2.0, abs=0.05)  # about the identity between the bounds
    fixed = PENN(PENNConfig(in_dim=3))
    learn = PENN(PENNConfig(in_dim=3, learn_logvar_bounds=True))
    assert "min_logvar" in dict(fixed.named_buffers()) and "min_logvar" in dict(learn.named_parameters())
    assert float(fixed.bound_penalty().sum()) == 0 and float(learn.bound_penalty().sum().detach()) == pytest.approx(
        0.24
    )


def test_scalers_and_predict_in_original_units():
    model = PENN(PENNConfig(in_dim=3, hidden=8), seed=0)
    x = np.array([[1.0, 5.0, 2.0], [3.0, 5.0, 4.0], [5.0, 5.0, 9.0]])
    model.fit_scalers(x, [10.0, 20.0, 30.0])
    np.testing.assert_allclose(model.in_mean.numpy(), x.mean(0), rtol=1e-6)
    np.testing.assert_allclose(model.in_std.numpy(), [x[:, 0].std(), 1.0, x[:, 2].std()], rtol=1e-6)  # constant -> 1
    assert float(model.target_mean) == pytest.approx(20.0) and float(model.target_std) == pytest.approx(
        np.std([10, 20, 30])
    )
    feats = np.random.default_rng(0).normal(size=(6, 3)).astype(np.float32)
    mu, var = model.predict(feats)
    assert mu.shape == var.shape == (3, 6) and mu.dtype == var.dtype == np.float32 and np.all(var > 0)
    with torch.no_grad():
        m, lv = model(model.normalize_inputs(torch.from_numpy(feats)))
    np.testing.assert_allclose(mu, (m * model.target_std + model.target_mean).numpy(), rtol=1e-6)
    np.testing.assert_allclose(var, (torch.exp(lv) * model.target_std**2).numpy(), rtol=1e-6)
    with pytest.raises(ValueError, match="features must be"):
        model.predict(np.zeros((2, 4)))


def test_numpy_predictor_gives_the_same_numbers():
    model = fitted_model()
    feats = np.random.default_rng(1).normal(2.0, 3.0, (64, D)).astype(np.float32)
    mu_t, var_t = model.predict(feats)
    mu_n, var_n = model.numpy_predictor().predict(feats)
    assert mu_n.dtype == np.float32 and mu_n.shape == (3, 64)
    np.testing.assert_allclose(mu_n, mu_t, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(var_n, var_t, rtol=1e-5)


@pytest.mark.parametrize("variant", ["heuristic", "outcome"])
def test_numpy_predictor_of_the_shipped_checkpoints_gives_the_torch_numbers(variant):
    """``NumpyPENN`` (what LR-MPC runs) against the torch forward of each shipped PENN, on inputs
    spread over the training scalers' range and on the features of a crowded decision."""
    from lrmpc.learning.features import candidate_features
    from lrmpc.planning.lr_mpc import shipped_checkpoint
    from lrmpc.risk.candidates import ring_candidates
    from lrmpc.sim.types import HumanArrays, Observation, RobotState, StaticObstacles

    model, header = load_checkpoint(shipped_checkpoint(variant))
    version, dim = header["feature_schema"]["version"], model.config.in_dim
    rng = np.random.default_rng(3)
    spread = model.in_mean.numpy() + model.in_std.numpy() * rng.normal(0, 2, (256, dim))
    humans = rng.uniform(-4.5, 4.5, (30, 2))
    obs = Observation(
        0.0,
        RobotState(np.zeros(2), np.array([0.5, 0.1]), 0.3, 1.0, np.array([12.0, 3.0])),
        HumanArrays(humans, rng.normal(0, 0.7, (30, 2)), np.full(30, 0.3), np.arange(30)),
        StaticObstacles(np.array([[2.0, 2.0]]), np.array([1.0])),
        0.25,
        5.0,
    )
    guide = np.array([5.0, 1.25]) * 5.0 / np.hypot(5.0, 1.25)
    cands = np.vstack([ring_candidates(np.zeros(2), [1, 2, 3, 4, 5], 16), guide])
    decision = candidate_features(obs, cands, guide, version=version)
    fast = model.numpy_predictor()
    for feats in (spread.astype(np.float32), decision):
        mu_t, var_t = model.predict(feats)
        mu_n, var_n = fast.predict(feats)
        assert mu_n.dtype == var_n.dtype == np.float32 and mu_n.shape == mu_t.shape == (3, len(feats))
        np.testing.assert_allclose(mu_n, mu_t, rtol=1e-5, atol=1e-5 * float(np.abs(mu_t).max()))
        np.testing.assert_allclose(var_n, var_t, rtol=1e-5)


def test_predict_builds_no_graph():
    model = fitted_model()
    model.predict(np.zeros((4, D), np.float32))
    assert all(p.grad is None for p in model.parameters())


def test_checkpoint_round_trip(tmp_path):
    model = fitted_model(seed=4, hidden=32, learn_logvar_bounds=True)
    path = save_checkpoint(tmp_path / "m" / "penn.pt", model, {"training": {"note": "x"}})
    assert [p.name for p in path.parent.iterdir()] == ["penn.pt"]
    loaded, header = load_checkpoint(path)
    assert header["feature_schema"] == FEATURE_SCHEMA and header["training"] == {"note": "x"}
    assert header["architecture"] == dataclasses.asdict(model.config)
    feats = np.random.default_rng(2).normal(size=(10, D)).astype(np.float32)
    for a, b in zip(model.predict(feats), loaded.predict(feats)):
        np.testing.assert_array_equal(a, b)
    blob = torch.load(path, weights_only=True)  # plain data only
    assert set(blob) == {"header", "state_dict"} and isinstance(blob["header"], str)


class _Evil:
    marker = None

    def __reduce__(self):
        return (open, (str(self.marker), "w"))  # would create a file when unpickled


@pytest.mark.filterwarnings("ignore:Detected pickle protocol")
def test_malicious_pickle_is_refused(tmp_path):
    marker = tmp_path / "pwned"
    _Evil.marker = marker
    path = tmp_path / "evil.pt"
    torch.save({"header": json.dumps({"format": "lrmpc-penn"}), "state_dict": {}, "x": _Evil()}, path)
    with pytest.raises(CheckpointError, match="refused"):
        load_checkpoint(path)
    assert not marker.exists()
    with open(tmp_path / "plain.pkl", "wb") as f:  # a raw pickle, not a torch zip
        pickle.dump(_Evil(), f)
    with pytest.raises(CheckpointError):
        load_checkpoint(tmp_path / "plain.pkl")
    assert not marker.exists()


def test_schema_mismatch_is_a_clear_error(tmp_path):
    s4 = feature_schema(4)
    model = PENN(PENNConfig(in_dim=s4["dim"]))
    path = save_checkpoint(tmp_path / "k4.pt", model, schema=s4)
    with pytest.raises(CheckpointError, match="k_humans is 4, expected 8.*retrain"):
        load_checkpoint(path)
    assert load_checkpoint(path, expect_schema=s4)[0].config.in_dim == s4["dim"]
    with pytest.raises(CheckpointError, match="input dim"):
        save_checkpoint(tmp_path / "bad.pt", model)


def _rewrite(path, out, edit):
    blob = torch.load(path, weights_only=True)
    edit(blob)
    torch.save(blob, out)
    return out


def test_architecture_mismatch_and_bad_files(tmp_path):
    path = save_checkpoint(tmp_path / "penn.pt", fitted_model(hidden=16))

    def wider(blob):
        h = json.loads(blob["header"])
        h["architecture"]["hidden"] = 32
        blob["header"] = json.dumps(h)

    with pytest.raises(CheckpointError, match="weights do not match the architecture"):
        load_checkpoint(_rewrite(path, tmp_path / "wide.pt", wider))

    def old_version(blob):
        h = json.loads(blob["header"])
        h["feature_schema"]["version"] = 0
        blob["header"] = json.dumps(h)

    with pytest.raises(CheckpointError, match=f"feature schema version is 0, expected {FEATURE_SCHEMA['version']}"):
        load_checkpoint(_rewrite(path, tmp_path / "v0.pt", old_version))
    data = path.read_bytes()
    (tmp_path / "cut.pt").write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="corrupt or truncated"):
        load_checkpoint(tmp_path / "cut.pt")
    torch.save({"weights": torch.zeros(3)}, tmp_path / "other.pt")
    with pytest.raises(CheckpointError, match="not an lrmpc PENN checkpoint"):
        load_checkpoint(tmp_path / "other.pt")
    with pytest.raises(CheckpointError, match="no such file"):
        load_checkpoint(tmp_path / "nope.pt")
