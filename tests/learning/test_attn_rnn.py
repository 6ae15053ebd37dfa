"""AttnRNN network: shapes and masks (0, 1, max humans), permutation invariance, weights files."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("sb3_contrib")

from lrmpc.learning.attn_rnn import (  # noqa: E402
    ArchitectureMismatchError,
    AttnRNNArch,
    build_policy,
    initial_state,
    load_weights,
    save_weights,
)

SMALL = AttnRNNArch(max_humans=6, embed_dim=16, heads=2, obstacle_dim=8, lstm_hidden=16, net_arch=(16,))


@pytest.fixture(scope="module")
def policy():
    torch.manual_seed(0)
    p = build_policy(SMALL)
    p.set_training_mode(False)
    return p


def _obs(rng, n_visible: int, batch: int = 1, arch: AttnRNNArch = SMALL) -> dict[str, np.ndarray]:
    """Random observations with ``n_visible`` real human rows (the rest padding filled with garbage)."""
    h = arch.max_humans
    humans = rng.normal(0, 2, (batch, h, 4)).astype(np.float32)
    mask = np.zeros((batch, h), np.float32)
    mask[:, :n_visible] = 1.0
    robot = np.concatenate(
        [
            rng.normal(0, 5, (batch, 2)),
            rng.normal(0, 0.5, (batch, 2)),
            rng.normal(0, 5, (batch, 2)),
            [[0.3, 1.0]] * batch,
        ],
        axis=1,
    ).astype(np.float32)
    obstacles = np.concatenate([rng.normal(0, 4, (batch, 1, 2)), np.ones((batch, 1, 1))], axis=2).astype(np.float32)
    return {
        "robot": robot,
        "humans": humans,
        "humans_mask": mask,
        "obstacles": obstacles,
        "obstacles_mask": np.ones((batch, 1), np.float32),
    }


def _features(policy, obs) -> np.ndarray:
    with torch.no_grad():
        t = {k: torch.as_tensor(v) for k, v in obs.items()}
        return policy.features_extractor(t).numpy()


def _action(policy, obs) -> np.ndarray:
    state = initial_state(policy, len(obs["robot"]))
    a, _ = policy.predict(obs, state=state, episode_start=np.ones(len(obs["robot"]), bool), deterministic=True)
    return a


@pytest.mark.parametrize("n_visible", [0, 1, SMALL.max_humans])
def test_shapes_and_masks(policy, n_visible):
    rng = np.random.default_rng(n_visible)
    obs = _obs(rng, n_visible, batch=3)
    f = _features(policy, obs)
    d = SMALL.embed_dim
    assert f.shape == (3, 2 * d + SMALL.obstacle_dim)
    assert np.all(np.isfinite(f))
    human_part = f[:, d : 2 * d]
    if n_visible == 0:
        np.testing.assert_array_equal(human_part, 0.0)  # no sensed human: zero attention output
    else:
        assert np.abs(human_part).max() > 0
    # padded rows are ignored whatever they contain
    garbage = {**obs, "humans": obs["humans"].copy()}
    garbage["humans"][:, n_visible:] = rng.normal(0, 50, garbage["humans"][:, n_visible:].shape)
    np.testing.assert_allclose(_features(policy, garbage), f, rtol=1e-5, atol=1e-6)
    a = _action(policy, obs)
    assert a.shape == (3, 2) and np.all(np.abs(a) <= 1.0)


def test_no_obstacle_rows_give_zero_obstacle_features(policy):
    obs = _obs(np.random.default_rng(3), 2)
    obs["obstacles_mask"][:] = 0.0
    f = _features(policy, obs)
    np.testing.assert_array_equal(f[:, 2 * SMALL.embed_dim :], 0.0)


@pytest.mark.parametrize("n_visible", [2, 4, SMALL.max_humans])
def test_permuting_humans_does_not_change_the_action(policy, n_visible):
    rng = np.random.default_rng(10 + n_visible)
    obs = _obs(rng, n_visible, batch=2)
    perm = rng.permutation(SMALL.max_humans)  # mixes real rows with padding rows too
    permuted = {**obs, "humans": obs["humans"][:, perm], "humans_mask": obs["humans_mask"][:, perm]}
    np.testing.assert_allclose(_features(policy, permuted), _features(policy, obs), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(_action(policy, permuted), _action(policy, obs), rtol=1e-5, atol=1e-6)


def test_humans_change_the_features(policy):
    """Sanity: the attention actually reads the humans (not a constant)."""
    rng = np.random.default_rng(5)
    obs = _obs(rng, 3)
    moved = {**obs, "humans": obs["humans"].copy()}
    moved["humans"][:, 0, :2] += 1.0
    assert not np.allclose(_features(policy, moved), _features(policy, obs))


def test_weights_round_trip_is_weights_only(policy, tmp_path):
    path = save_weights(tmp_path / "w.pt", policy, SMALL, {"note": "test"})
    raw = torch.load(path, weights_only=True)  # no pickled code inside
    assert raw["architecture"]["embed_dim"] == SMALL.embed_dim
    loaded, arch, meta = load_weights(path, expected=SMALL)
    assert arch == SMALL and meta == {"note": "test"}
    obs = _obs(np.random.default_rng(1), 3)
    np.testing.assert_allclose(_action(loaded, obs), _action(policy, obs), rtol=1e-6)


def test_mismatched_architecture_is_a_clear_error(policy, tmp_path):
    path = save_weights(tmp_path / "w.pt", policy, SMALL)
    other = AttnRNNArch(max_humans=6, embed_dim=32, heads=2, obstacle_dim=8, lstm_hidden=16, net_arch=(16,))
    with pytest.raises(ArchitectureMismatchError, match=r"embed_dim: 16 != 32"):
        load_weights(path, expected=other)


def test_weights_that_do_not_fit_their_header_are_a_clear_error(policy, tmp_path):
    """A header claiming another architecture than the tensors: names the tensor and both shapes."""
    path = tmp_path / "w.pt"
    save_weights(path, policy, SMALL)
    raw = torch.load(path, weights_only=True)
    raw["architecture"]["lstm_hidden"] = 32
    torch.save(raw, path)
    with pytest.raises(ArchitectureMismatchError, match=r"do not fit the AttnRNN architecture.*shape"):
        load_weights(path)


def test_foreign_files_are_rejected(tmp_path):
    path = tmp_path / "foreign.pt"
    torch.save({"state_dict": {}}, path)
    with pytest.raises(ArchitectureMismatchError, match="not an AttnRNN weights file"):
        load_weights(path)
    (tmp_path / "junk.pt").write_bytes(b"not a torch file")
    with pytest.raises(ArchitectureMismatchError, match="not an AttnRNN weights file"):
        load_weights(tmp_path / "junk.pt")
    future = tmp_path / "future.pt"
    torch.save({"format": "lrmpc-attn-rnn", "version": 1, "architecture": {"new_field": 1}, "state_dict": {}}, future)
    with pytest.raises(ArchitectureMismatchError, match="unknown architecture field"):
        load_weights(future)


def test_arch_validates_heads():
    with pytest.raises(ValueError, match="divisible"):
        AttnRNNArch(embed_dim=10, heads=4)
