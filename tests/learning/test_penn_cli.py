"""``lrmpc train`` on a tiny synthetic dataset."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("torch")

from lrmpc.cli.main import main  # noqa: E402
from lrmpc.learning.dataset import save_dataset  # noqa: E402
from lrmpc.learning.features import FEATURE_SCHEMA, feature_schema  # noqa: E402
from lrmpc.learning.penn import load_checkpoint  # noqa: E402


def tiny_dataset(path, n=300, schema=FEATURE_SCHEMA):
    rng = np.random.default_rng(0)
    x = rng.normal(size=(n, schema["dim"])).astype(np.float32)
    y = (x[:, 0] ** 2 + 0.1 * rng.standard_normal(n)).astype(np.float32)
    meta = {"label_kind": "heuristic", "scenarios": ["synthetic"], "seeds": [1000]}
    return save_dataset(path, x, y, meta, groups=np.arange(n) // 10, schema=schema)


def test_train_cli_writes_checkpoint_and_curves(tmp_path, capsys):
    data = tiny_dataset(tmp_path / "risk.npz")
    out = tmp_path / "models" / "penn.pt"
    argv = ["train-risk", "--data", str(data), "--out", str(out), "--seed", "3", "--max-epochs", "4", "--hidden", "16"]
    assert main(argv) == 0
    model, header = load_checkpoint(out)
    assert model.config.hidden == 16 and model.ensemble_size == 3
    assert header["training"]["config"]["seed"] == 3 and header["training"]["config"]["lr"] == 1e-4
    assert header["training"]["summary"]["epochs_run"] == 4 and header["training"]["summary"]["split"] == "group"
    assert header["data"]["label_kind"] == "heuristic" and header["data"]["scenarios"] == ["synthetic"]
    curve = json.loads((tmp_path / "models" / "penn.curve.json").read_text())
    assert len(curve["epoch"]) == 4 and len(curve["val"]) == 3
    assert (tmp_path / "models" / "penn.curve.png").read_bytes()[:4] == b"\x89PNG"
    printed = capsys.readouterr()
    assert "penn.pt" in printed.out and "validation NLL" in printed.out
    assert sorted(p.name for p in out.parent.iterdir()) == ["penn.curve.json", "penn.curve.png", "penn.pt"]


def test_train_cli_streams_a_dataset_directory(tmp_path, capsys):
    data = tiny_dataset(tmp_path / "risk")  # no .npz: a memory-mapped directory
    out = tmp_path / "penn.pt"
    argv = [
        "train-risk",
        "--data",
        str(data),
        "--out",
        str(out),
        "--max-epochs",
        "2",
        "--hidden",
        "8",
        "--batch-size",
        "32",
    ]
    assert main([*argv, "--stream-rows", "100"]) == 0
    assert "read 100 rows at a time" in capsys.readouterr().err
    _, header = load_checkpoint(out)
    assert header["training"]["summary"]["stream_rows"] == 100 and header["training"]["config"]["stream_rows"] == 100
    assert main([*argv, "--stream-rows", "10"]) == 2  # fewer than a batch
    assert "--stream-rows must be >= --batch-size (32)" in capsys.readouterr().err
    # a directory and an .npz together: merged block by block into a temporary directory, then streamed
    other = tiny_dataset(tmp_path / "other.npz", n=200)
    assert main([*argv, "--data", str(other)]) == 0
    assert "500 samples" in capsys.readouterr().err
    _, header = load_checkpoint(out)
    assert [s["name"] for s in header["data"]["sources"]] == [str(data), str(other)]
    assert header["training"]["summary"]["stream_rows"] is not None
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "other.npz",
        "penn.curve.json",
        "penn.curve.png",
        "penn.pt",
        "risk",
    ]


def test_train_cli_takes_several_datasets(tmp_path, capsys):
    a, b = tiny_dataset(tmp_path / "hr.npz"), tiny_dataset(tmp_path / "lr.npz", n=200)
    out = tmp_path / "penn.pt"
    argv = ["train-risk", "--data", str(a), "--data", str(b), "--out", str(out), "--max-epochs", "2", "--hidden", "8",
            "--ensemble-size", "5"]  # fmt: skip
    assert main(argv) == 0
    model, header = load_checkpoint(out)
    assert model.ensemble_size == 5 and len(header["training"]["summary"]["best_epoch"]) == 5
    assert header["data"]["path"] == [str(a), str(b)]
    assert [s["samples"] for s in header["data"]["sources"]] == [300, 200]
    assert header["data"]["counts"] == {"samples": 500, "features": FEATURE_SCHEMA["dim"], "groups": 50}
    assert "500 samples" in capsys.readouterr().err


def test_train_cli_errors_are_one_line(tmp_path, capsys):
    assert main(["train-risk", "--data", str(tmp_path / "missing.npz"), "--out", str(tmp_path / "m.pt")]) == 2
    assert "no such file" in capsys.readouterr().err
    bad = [
        "train-risk",
        "--data",
        str(tmp_path / "missing.npz"),
        "--out",
        str(tmp_path / "m.pt"),
        "--ensemble-size",
        "0",
    ]
    assert main(bad) == 2
    assert capsys.readouterr().err.strip().endswith("--ensemble-size must be >= 1, got 0")
    assert main([*bad[:-2], "--beta-nll", "1.5"]) == 2
    assert capsys.readouterr().err.strip().endswith("--beta-nll must be in [0, 1], got 1.5")
    assert main([*bad[:-2], "--rank-weight", "-1"]) == 2
    assert capsys.readouterr().err.strip().endswith("--rank-weight must be >= 0, got -1.0")
    s4 = feature_schema(4)
    data = tiny_dataset(tmp_path / "k4.npz", schema=s4)
    assert main(["train-risk", "--data", str(data), "--out", str(tmp_path / "m.pt")]) == 2
    err = capsys.readouterr().err
    assert "k_humans" in err and err.count("\n") == 1
    assert not (tmp_path / "m.pt").exists()
