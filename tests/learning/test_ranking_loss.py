"""The listwise ranking term of PENN training and the decision ids it groups candidates by."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from lrmpc.learning.dataset import decision_ids  # noqa: E402
from lrmpc.learning.train import TrainConfig, listwise_loss, train_penn  # noqa: E402


def reference_listnet(mean, y, decision, temperature):
    """ListNet by hand: per member, sum over decisions of n_d * H(softmax(-y/T), softmax(-mean/T)) / B."""
    e, b = mean.shape
    out = []
    for m in range(e):
        total = 0.0
        for d in np.unique(decision):
            rows = np.flatnonzero(decision == d)
            p = np.exp(-y[rows] / temperature)
            p /= p.sum()
            logits = -mean[m, rows] / temperature
            log_q = logits - np.log(np.exp(logits).sum())
            total += -(p * log_q).sum() * len(rows)
        out.append(total / b)
    return np.array(out)


def test_listwise_loss_matches_the_hand_computed_cross_entropy():
    rng = np.random.default_rng(3)
    mean, y = rng.normal(size=(3, 9)), rng.normal(size=9)
    decision = np.array([4, 4, 4, 7, 7, 1, 1, 1, 1])
    got = listwise_loss(torch.tensor(mean), torch.tensor(y), torch.tensor(decision), 0.7)
    np.testing.assert_allclose(got.numpy(), reference_listnet(mean, y, decision, 0.7), rtol=1e-10)


def test_listwise_loss_sees_only_the_order_within_a_decision():
    rng = np.random.default_rng(4)
    mean, y = torch.tensor(rng.normal(size=(2, 6))), torch.tensor(rng.normal(size=6))
    decision = torch.tensor([0, 0, 0, 1, 1, 1])
    shifted = mean + torch.tensor([3.0, 3.0, 3.0, -2.0, -2.0, -2.0])
    torch.testing.assert_close(listwise_loss(shifted, y, decision, 1.0), listwise_loss(mean, y, decision, 1.0))
    # the targets themselves are the minimum (the cross-entropy's minimum is the target's entropy)
    best = listwise_loss(y.expand(2, 6).clone(), y, decision, 1.0)
    assert torch.all(best <= listwise_loss(mean, y, decision, 1.0))


def test_decision_ids_split_on_the_shared_columns_and_the_group():
    f = np.zeros((6, 8))
    f[:, 6] = np.arange(6)  # candidate columns differ within a decision
    f[3:, 0] = 1.0  # the robot's velocity changes at row 3
    groups = np.array([0, 0, 0, 0, 1, 1])  # a new episode at row 4, same robot columns
    np.testing.assert_array_equal(decision_ids(f, groups), [0, 0, 0, 1, 2, 2])
    np.testing.assert_array_equal(decision_ids(f), [0, 0, 0, 1, 1, 1])


def test_ranking_term_learns_the_best_candidate_of_each_decision():
    """Decisions of 8 candidates, label = a decision offset (from a shared column) + the candidate's
    own term: trained with the ranking term the PENN picks each held-out decision's best candidate."""
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    n_dec, c = 300, 8
    shared = np.repeat(rng.uniform(-1, 1, (n_dec, 6)), c, axis=0)
    own = rng.uniform(-2, 2, (n_dec * c, 1))
    x = np.hstack([shared, own]).astype(np.float32)
    y = (10 * shared[:, 0] + own[:, 0] ** 2).astype(np.float32)
    groups = np.repeat(np.arange(n_dec) // 10, c)
    cfg = TrainConfig(lr=3e-3, max_epochs=40, batch_size=64, rank_weight=1.0, rank_temperature=0.5, seed=1)
    model = train_penn(x, y, groups=groups, config=cfg, arch={"hidden": 32}).model
    mean = model.predict(x)[0].mean(axis=0).reshape(n_dec, c)
    picked = np.argmin(mean, axis=1)
    best = np.argmin(y.reshape(n_dec, c), axis=1)
    assert np.mean(picked == best) > 0.8


def test_ranking_needs_whole_decisions():
    with pytest.raises(ValueError, match="bootstrap"):
        TrainConfig(rank_weight=1.0, bootstrap=True)
    with pytest.raises(ValueError, match="rank_temperature"):
        TrainConfig(rank_temperature=0.0)
