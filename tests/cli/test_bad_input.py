"""Bad files and options: one clear line naming the problem, a non-zero exit code, nothing half-written;
and no loader of the project ever executes code from a file (crafted malicious pickles are refused)."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from lrmpc.cli.main import main


def one_line_error(capsys, *needles: str) -> str:
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    for needle in needles:
        assert needle in lines[0], lines[0]
    assert "Traceback" not in err
    return lines[0]


def empty_or_absent(path) -> bool:
    return not path.exists() or not any(path.iterdir())


# ------------------------------------------------------------------ unknown method or scenario
@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["demo", "--method", "no-such-method"], "unknown method 'no-such-method'"),
        (["demo", "--scenario", "no-such-scenario"], "unknown scenario 'no-such-scenario'"),
        (["benchmark", "--methods", "orca,no-such-method"], "unknown method 'no-such-method'"),
        (["benchmark", "--scenarios", "no-such-scenario"], "unknown scenario 'no-such-scenario'"),
        (["figure", "compare", "--methods", "orca,no-such-method"], "unknown method 'no-such-method'"),
        (["figure", "compare", "--scenario", "no-such-scenario"], "unknown scenario 'no-such-scenario'"),
        (["plan", "--scenario", "no-such-scenario"], "unknown scenario 'no-such-scenario'"),
    ],
)
def test_unknown_method_or_scenario(tmp_path, capsys, argv, needle):
    out = tmp_path / "out"
    assert main([*argv, "--out", str(out)]) == 2
    one_line_error(capsys, needle)
    assert empty_or_absent(out)


def test_a_broken_scenario_file(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("crowd: [unclosed\n")
    out = tmp_path / "out"
    assert main(["benchmark", "--scenarios", str(bad), "--out", str(out)]) == 2
    one_line_error(capsys, "bad.yaml")
    assert empty_or_absent(out)


# ------------------------------------------------------------------ out-of-range options
@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["benchmark", "--episodes", "-1"], "--episodes"),
        (["benchmark", "--episodes", "0"], "--episodes"),
        (["benchmark", "--workers", "0"], "--workers"),
        (["benchmark", "--seed", "-4"], "--seed"),
        (["benchmark", "--dropout", "1.5"], "--dropout"),
        (["benchmark", "--dropout", "-0.2"], "--dropout"),
        (["benchmark", "--obs-noise", "-0.1"], "--obs-noise"),
        (["benchmark", "--obs-noise", "lots"], "--obs-noise"),
        (["benchmark", "--latency-steps", "-2"], "--latency-steps"),
        (["benchmark", "--glitch", "2"], "--glitch"),
        (["benchmark", "--decision-budget-ms", "0"], "--decision-budget-ms"),
        (["benchmark", "--decision-budget-ms", "-10"], "--decision-budget-ms"),
        (["demo", "--fps", "0"], "--fps"),
        (["demo", "--max-frames", "1"], "--max-frames"),
        (["plan", "--budget-ms", "-5"], "--budget-ms"),
    ],
)
def test_out_of_range_options(tmp_path, capsys, argv, needle):
    out = tmp_path / "out"
    assert main([*argv, "--out", str(out)]) == 2
    one_line_error(capsys, needle)
    assert empty_or_absent(out)


def test_a_wrong_type_is_an_argparse_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["benchmark", "--latency-steps", "1.5", "--out", str(tmp_path / "out")])
    assert exc.value.code == 2 and "--latency-steps" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_resume_with_other_fault_settings_is_refused(tmp_path, capsys):
    short = tmp_path / "short.yaml"
    short.write_text("time_limit: 3\n")
    out = tmp_path / "run"
    base = ["benchmark", "--methods", "sf", "--scenarios", str(short), "--episodes", "1", "--workers", "1"]
    assert main([*base, "--dropout", "0.1", "--out", str(out)]) == 0
    capsys.readouterr()
    before = (out / "episodes.jsonl").read_bytes()
    assert main([*base, "--dropout", "0.2", "--out", str(out), "--resume"]) == 2
    one_line_error(capsys, "--resume", "dropout")
    assert (out / "episodes.jsonl").read_bytes() == before


# ------------------------------------------------------------------ datasets and checkpoints
torch = pytest.importorskip("torch")

from lrmpc.learning.dataset import DatasetError, load_dataset, save_dataset  # noqa: E402
from lrmpc.learning.features import FEATURE_SCHEMA, feature_schema  # noqa: E402


def tiny_dataset(path, n=64, schema=FEATURE_SCHEMA):
    rng = np.random.default_rng(0)
    x = rng.normal(size=(n, schema["dim"])).astype(np.float32)
    y = rng.normal(size=n).astype(np.float32)
    return save_dataset(path, x, y, {"label_kind": "heuristic"}, groups=np.arange(n) // 8, schema=schema)


class _Evil:
    """Unpickling this would create ``marker`` (code execution)."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), "w"))


def _train(tmp_path, data) -> int:
    return main(["train-risk", "--data", str(data), "--out", str(tmp_path / "models" / "penn.pt"), "--max-epochs", "1"])


def _nothing_trained(tmp_path) -> bool:
    return empty_or_absent(tmp_path / "models")


def test_train_refuses_a_corrupt_dataset(tmp_path, capsys):
    bad = tmp_path / "noise.npz"
    bad.write_bytes(np.random.default_rng(0).bytes(2000))
    assert _train(tmp_path, bad) == 2
    one_line_error(capsys, "noise.npz", "corrupt or truncated")
    assert _nothing_trained(tmp_path)


def test_train_refuses_a_truncated_dataset(tmp_path, capsys):
    good = tiny_dataset(tmp_path / "risk.npz")
    data = good.read_bytes()
    cut = tmp_path / "cut.npz"
    cut.write_bytes(data[: len(data) // 2])
    assert _train(tmp_path, cut) == 2
    one_line_error(capsys, "cut.npz", "corrupt or truncated")
    assert _nothing_trained(tmp_path)


def test_train_refuses_a_dataset_of_another_feature_schema(tmp_path, capsys):
    other = tiny_dataset(tmp_path / "k4.npz", schema=feature_schema(4))
    assert _train(tmp_path, other) == 2
    one_line_error(capsys, "k4.npz", "another feature schema")
    assert _nothing_trained(tmp_path)


def test_train_refuses_a_checkpoint_given_as_dataset(tmp_path, capsys):
    ckpt = tmp_path / "model.pt"
    torch.save({"header": "{}", "state_dict": {}}, ckpt)  # a zip archive, but no dataset
    assert _train(tmp_path, ckpt) == 2
    one_line_error(capsys, "model.pt", "missing array")
    assert _nothing_trained(tmp_path)


def test_train_refuses_pickled_object_arrays_without_running_them(tmp_path, capsys):
    marker = tmp_path / "pwned"
    evil = tmp_path / "evil.npz"
    np.savez(
        evil, features=np.array([_Evil(marker)], dtype=object), labels=np.zeros(1, np.float32), meta=np.array("{}")
    )
    assert _train(tmp_path, evil) == 2
    one_line_error(capsys, "evil.npz", "refused")
    assert not marker.exists() and _nothing_trained(tmp_path)
    with pytest.raises(DatasetError, match="refused"):
        load_dataset(evil)
    assert not marker.exists()


def _rl_resume(tmp_path, run_dir) -> int:
    pytest.importorskip("sb3_contrib")
    out = tmp_path / "final.pt"
    return main(["train-rl", "--steps", "8", "--resume", "--run-dir", str(run_dir), "--out", str(out)])


@pytest.mark.parametrize("kind", ["corrupt", "truncated", "malicious"])
def test_train_rl_resume_refuses_bad_checkpoints(tmp_path, capsys, kind):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    ckpt = run_dir / "checkpoint.pt"
    marker = tmp_path / "pwned"
    if kind == "corrupt":
        ckpt.write_bytes(np.random.default_rng(1).bytes(3000))
    elif kind == "truncated":
        torch.save({"format": "whatever", "state_dict": {"w": torch.zeros(64, 64)}}, ckpt)
        ckpt.write_bytes(ckpt.read_bytes()[:2000])
    else:
        torch.save({"format": "lrmpc-attn-rnn-train", "evil": _Evil(marker)}, ckpt)
    assert _rl_resume(tmp_path, run_dir) == 2
    line = one_line_error(capsys, "checkpoint.pt")
    assert ("refused" if kind != "truncated" else "corrupt or truncated") in line
    assert not marker.exists()
    assert not (tmp_path / "final.pt").exists() and sorted(p.name for p in run_dir.iterdir()) == ["checkpoint.pt"]


@pytest.mark.filterwarnings("ignore:Detected pickle protocol")
def test_no_loader_executes_a_malicious_pickle(tmp_path):
    """Every loader of the project, given a torch file and a raw pickle that would run code."""
    from lrmpc.learning.attn_rnn import read_weights_file
    from lrmpc.learning.penn import load_checkpoint
    from lrmpc.learning.rl import read_checkpoint

    marker = tmp_path / "pwned"
    as_torch = tmp_path / "evil.pt"
    torch.save({"format": "x", "evil": _Evil(marker)}, as_torch)
    raw = tmp_path / "evil.pkl"
    with open(raw, "wb") as fh:
        pickle.dump(_Evil(marker), fh)
    for path in (as_torch, raw):
        for loader in (load_checkpoint, read_weights_file, read_checkpoint, load_dataset):
            with pytest.raises(ValueError):
                loader(path)
            assert not marker.exists(), (loader.__name__, path.name)
    from lrmpc.planning.registry import make_planner

    with pytest.raises(ValueError):
        make_planner("attn-rnn", weights=str(as_torch)).reset(seed=0)
    assert not marker.exists()


# ------------------------------------------------------------------ collect driver options
@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--driver-checkpoint", "penn.pt"], "--driver-checkpoint must be given only with driver 'lr-mpc'"),
        (
            ["--driver", "lr-mpc", "--driver-checkpoint", "missing.pt"],
            "--driver-checkpoint must be an existing file, got '",
        ),
    ],
)
def test_collect_driver_options_are_one_line_errors(tmp_path, capsys, extra, needle):
    out = tmp_path / "risk.npz"
    argv = ["collect", "--seed", "3", "--episodes", "1", "--out", str(out), *extra]
    assert main([a.replace("missing.pt", str(tmp_path / "missing.pt")) for a in argv]) == 2
    one_line_error(capsys, needle)
    assert empty_or_absent(tmp_path)
