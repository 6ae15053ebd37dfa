import pytest

from lrmpc.io import atomic_path, write_atomic


def test_write_atomic_replaces_and_leaves_no_temp_files(tmp_path):
    target = tmp_path / "out.json"
    write_atomic(target, "old")
    write_atomic(target, b"new")
    assert target.read_text() == "new"
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]


def test_failed_write_keeps_the_old_file(tmp_path):
    target = tmp_path / "fig.png"
    target.write_text("old")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        assert tmp.suffix == ".png" and tmp.parent == tmp_path
        tmp.write_text("half")
        raise RuntimeError("killed mid-write")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["fig.png"]


def test_every_writer_gives_the_mode_of_a_normally_created_file(tmp_path):
    """The dataset, PENN checkpoint and learning-curve writers go through write_atomic: no 0600 files."""
    import numpy as np

    from lrmpc.learning.dataset import save_dataset
    from lrmpc.learning.features import FEATURE_SCHEMA

    plain = tmp_path / "plain.txt"
    plain.write_text("x")
    want = plain.stat().st_mode & 0o777
    data = save_dataset(
        tmp_path / "d" / "risk.npz",
        np.zeros((3, FEATURE_SCHEMA["dim"]), np.float32),
        np.zeros(3, np.float32),
        meta={"label_kind": "heuristic"},
    )
    streamed = write_atomic(tmp_path / "s.bin", lambda f: f.write(b"abc"))
    assert streamed.read_bytes() == b"abc"
    assert [p.stat().st_mode & 0o777 for p in (data, streamed)] == [want, want]
    assert sorted(p.name for p in (tmp_path / "d").iterdir()) == ["risk.npz"]


def test_provenance_names_versions_and_the_commit():
    import platform

    import numpy as np

    import lrmpc
    from lrmpc.io import provenance

    p = provenance()
    assert p["lrmpc_version"] == lrmpc.__version__ and p["numpy"] == np.__version__
    assert p["python"] == platform.python_version() and "git_commit" in p
    assert "git_commit" not in provenance(commit=False)
