"""Risk dataset: round trip, metadata, atomic save, and one clear error per kind of bad file."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

from lrmpc import __version__
from lrmpc.learning.dataset import DatasetError, DatasetWriter, load_dataset, save_dataset
from lrmpc.learning.features import FEATURE_SCHEMA, feature_schema

D = FEATURE_SCHEMA["dim"]


def _data(n=50, seed=0):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, D)).astype(np.float32), rng.uniform(0, 5, n).astype(np.float32)


def test_round_trip_with_metadata(tmp_path):
    x, y = _data()
    path = save_dataset(
        tmp_path / "d" / "risk.npz",
        x,
        y,
        {"label_kind": "heuristic", "scenarios": ["circle-crossing"], "seeds": [1000, 1001], "note": "t"},
        groups=np.repeat(np.arange(5), 10),
    )
    ds = load_dataset(path)
    np.testing.assert_array_equal(ds.features, x)
    np.testing.assert_array_equal(ds.labels, y)
    np.testing.assert_array_equal(ds.groups, np.repeat(np.arange(5), 10))
    m = ds.meta
    assert m["label_kind"] == "heuristic" and m["scenarios"] == ["circle-crossing"] and m["seeds"] == [1000, 1001]
    assert m["feature_schema"] == FEATURE_SCHEMA and m["package_version"] == __version__ and m["note"] == "t"
    assert m["counts"] == {"samples": 50, "features": D, "groups": 5}
    assert len(ds) == 50
    assert [p.name for p in (tmp_path / "d").iterdir()] == ["risk.npz"]  # no temporary left behind
    with np.load(path, allow_pickle=False) as z:  # readable without pickle, meta is a JSON string
        assert json.loads(str(z["meta"]))["format"] == "lrmpc-risk-dataset"


def test_writer_accumulates_chunks(tmp_path):
    w = DatasetWriter(label_kind="rollout", scenarios=["a", "b"])
    for ep in range(3):
        x, y = _data(7, seed=ep)
        w.add(x, y, group=ep)
    assert len(w) == 21
    ds = load_dataset(w.save(tmp_path / "r.npz", seeds=[5, 6, 7]))
    assert ds.features.shape == (21, D) and ds.meta["label_kind"] == "rollout" and ds.meta["seeds"] == [5, 6, 7]
    assert ds.groups.tolist() == [0] * 7 + [1] * 7 + [2] * 7
    with pytest.raises(DatasetError, match="label_kind"):
        DatasetWriter(label_kind="oracle")


def test_save_validates_input(tmp_path):
    x, y = _data()
    with pytest.raises(DatasetError, match="label_kind"):
        save_dataset(tmp_path / "a.npz", x, y, {})
    with pytest.raises(DatasetError, match="columns"):
        save_dataset(tmp_path / "a.npz", x[:, :-1], y, {"label_kind": "heuristic"})
    y2 = y.copy()
    y2[3] = np.nan
    with pytest.raises(DatasetError, match="NaN"):
        save_dataset(tmp_path / "a.npz", x, y2, {"label_kind": "heuristic"})
    assert not list(tmp_path.iterdir())


def test_failed_save_keeps_the_old_file(tmp_path, monkeypatch):
    x, y = _data()
    path = save_dataset(tmp_path / "risk.npz", x, y, {"label_kind": "heuristic"})
    before = path.read_bytes()

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez_compressed", boom)
    with pytest.raises(OSError, match="disk full"):
        save_dataset(path, x * 2, y, {"label_kind": "heuristic"})
    assert path.read_bytes() == before and [p.name for p in tmp_path.iterdir()] == ["risk.npz"]


def test_truncated_file_is_one_clear_error(tmp_path):
    x, y = _data(400)
    path = save_dataset(tmp_path / "risk.npz", x, y, {"label_kind": "heuristic"})
    data = path.read_bytes()
    for cut in (len(data) // 2, len(data) - 30, 10):
        bad = tmp_path / f"cut{cut}.npz"
        bad.write_bytes(data[:cut])
        with pytest.raises(DatasetError, match="corrupt or truncated") as exc:
            load_dataset(bad)
        assert str(bad) in str(exc.value)
    (tmp_path / "text.npz").write_text("hello")
    with pytest.raises(DatasetError, match="corrupt or truncated"):
        load_dataset(tmp_path / "text.npz")
    with pytest.raises(DatasetError, match="no such file"):
        load_dataset(tmp_path / "missing.npz")


def test_missing_array_and_foreign_npz(tmp_path):
    x, y = _data()
    np.savez(tmp_path / "nolabels.npz", features=x, meta=np.array("{}"))
    with pytest.raises(DatasetError, match="missing array.*labels"):
        load_dataset(tmp_path / "nolabels.npz")
    np.savez(tmp_path / "foreign.npz", features=x, labels=y, meta=np.array(json.dumps({"format": "x"})))
    with pytest.raises(DatasetError, match="not an lrmpc risk dataset"):
        load_dataset(tmp_path / "foreign.npz")


def test_pickled_object_arrays_are_not_loaded(tmp_path):
    x, y = _data()
    np.savez(tmp_path / "obj.npz", features=x, labels=y, meta=np.array([{"evil": 1}], dtype=object))
    with pytest.raises(DatasetError, match="refused: the file holds pickled object arrays"):
        load_dataset(tmp_path / "obj.npz")


def test_schema_version_mismatch(tmp_path):
    x, y = _data()
    path = save_dataset(tmp_path / "risk.npz", x, y, {"label_kind": "heuristic"})
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays["meta"]))
    meta["feature_schema"]["version"] = 99
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez(tmp_path / "v99.npz", **arrays)
    with pytest.raises(DatasetError, match=f"feature schema version is 99, expected {FEATURE_SCHEMA['version']}"):
        load_dataset(tmp_path / "v99.npz")
    assert load_dataset(tmp_path / "v99.npz", expect_schema=None).meta["feature_schema"]["version"] == 99
    # another K is another schema, refused against the default
    s4 = feature_schema(4)
    x4 = np.zeros((3, s4["dim"]), np.float32)
    p4 = save_dataset(tmp_path / "k4.npz", x4, np.zeros(3), {"label_kind": "heuristic"}, schema=s4)
    with pytest.raises(DatasetError, match="k_humans"):
        load_dataset(p4)
    assert load_dataset(p4, expect_schema=s4).features.shape == (3, s4["dim"])


def test_file_is_a_plain_zip_of_npy(tmp_path):
    x, y = _data()
    path = save_dataset(tmp_path / "risk.npz", x, y, {"label_kind": "heuristic"})
    with zipfile.ZipFile(path) as z:
        assert sorted(z.namelist()) == ["features.npy", "labels.npy", "meta.npy"]


def _saved(tmp_path, name, seed, groups, **meta):
    x, y = _data(len(groups), seed)
    meta = {"label_kind": "heuristic", "seeds": [seed], "collect_config": {"collision_label": 50.0}, **meta}
    extra = {"collision": y > 4}
    return load_dataset(save_dataset(tmp_path / name, x, y, meta, groups=np.asarray(groups), extra=extra))


def test_merged_datasets_keep_each_sources_groups_apart(tmp_path):
    from lrmpc.learning.dataset import merge_datasets

    a = _saved(tmp_path, "a.npz", 1, [0, 0, 1, 1, 1], scenarios=["free-aware", "zara01"])
    b = _saved(
        tmp_path, "b.npz", 8, [0, 1, 1, 7], scenarios=["zara01", "students001"]
    )  # same group ids: other episodes
    m = merge_datasets([a, b], ["a.npz", "b.npz"])
    assert m.meta["scenarios"] == ["free-aware", "zara01", "students001"]
    np.testing.assert_array_equal(m.features, np.concatenate([a.features, b.features]))
    np.testing.assert_array_equal(m.labels, np.concatenate([a.labels, b.labels]))
    np.testing.assert_array_equal(m.groups, [0, 0, 1, 1, 1, 2, 3, 3, 4])
    np.testing.assert_array_equal(m.extra["collision"], np.concatenate([a.extra["collision"], b.extra["collision"]]))
    assert m.meta["seeds"] == [1, 8] and [s["name"] for s in m.meta["sources"]] == ["a.npz", "b.npz"]
    assert m.meta["counts"] == {"samples": 9, "features": D, "groups": 5}
    assert merge_datasets([a]) is a
    # the same merge written block by block into a directory: the same arrays and metadata, memory-mapped
    on_disk = merge_datasets([a, b], ["a.npz", "b.npz"], out=tmp_path / "merged")
    assert on_disk.mapped and on_disk.meta == m.meta and on_disk.extra.keys() == m.extra.keys()
    for name in ("features", "labels", "groups"):
        np.testing.assert_array_equal(getattr(on_disk, name), getattr(m, name))
    np.testing.assert_array_equal(on_disk.extra["collision"], m.extra["collision"])


def test_datasets_that_do_not_fit_are_not_merged(tmp_path):
    from lrmpc.learning.dataset import merge_datasets

    a = _saved(tmp_path, "a.npz", 1, [0, 1])
    other_kind = _saved(tmp_path, "r.npz", 2, [0, 1], label_kind="rollout")
    with pytest.raises(DatasetError, match="r.npz: label kind 'rollout'"):
        merge_datasets([a, other_kind], ["a.npz", "r.npz"])
    other_cap = _saved(tmp_path, "c.npz", 2, [0, 1], collect_config={"collision_label": 20.0})
    with pytest.raises(DatasetError, match="c.npz: collision label 20.0"):
        merge_datasets([a, other_cap], ["a.npz", "c.npz"])


def test_a_directory_dataset_is_memory_mapped_and_replaced_whole(tmp_path):
    x, y = _data()
    path = save_dataset(tmp_path / "big", x, y, {"label_kind": "outcome"}, groups=np.repeat(np.arange(5), 10))
    assert sorted(p.name for p in path.iterdir()) == ["features.npy", "groups.npy", "labels.npy", "meta.json"]
    ds = load_dataset(path)
    assert ds.mapped and isinstance(ds.features.base, np.memmap)  # on disk, not read into memory
    np.testing.assert_array_equal(ds.features, x)
    np.testing.assert_array_equal(ds.labels, y)
    assert ds.meta["counts"] == {"samples": 50, "features": D, "groups": 5}
    assert not load_dataset(save_dataset(tmp_path / "risk.npz", x, y, {"label_kind": "outcome"})).mapped
    save_dataset(path, x[:7], y[:7], {"label_kind": "outcome"})  # an earlier dataset directory is replaced
    assert len(load_dataset(path)) == 7 and sorted(p.name for p in tmp_path.iterdir()) == ["big", "risk.npz"]
    (tmp_path / "notes").mkdir()
    with pytest.raises(DatasetError, match="notes: exists and is not a dataset directory"):
        save_dataset(tmp_path / "notes", x, y, {"label_kind": "outcome"})


def test_a_failed_directory_save_keeps_the_old_dataset(tmp_path, monkeypatch):
    x, y = _data()
    path = save_dataset(tmp_path / "big", x, y, {"label_kind": "outcome"})
    calls = []

    def full_disk(*args, **kw):  # the second array's file cannot be written
        calls.append(1)
        if len(calls) == 2:
            raise OSError(28, "No space left on device")
        return real_open(*args, **kw)

    real_open = np.lib.format.open_memmap
    monkeypatch.setattr(np.lib.format, "open_memmap", full_disk)
    with pytest.raises(OSError, match="No space left"):
        save_dataset(path, x[:7], y[:7], {"label_kind": "outcome"})
    monkeypatch.undo()
    assert len(load_dataset(path)) == 50 and sorted(p.name for p in tmp_path.iterdir()) == ["big"]


def test_a_damaged_directory_dataset_is_one_clear_error(tmp_path):
    x, y = _data()
    path = save_dataset(tmp_path / "d", x, y, {"label_kind": "outcome"})
    np.save(path / "labels.npy", y[:5])
    with pytest.raises(DatasetError, match=r"labels must have shape \(50,\)"):
        load_dataset(path)
    (path / "features.npy").write_bytes((path / "features.npy").read_bytes()[:1000])  # cut off
    with pytest.raises(DatasetError, match="corrupt or truncated array features.npy"):
        load_dataset(path)
    (path / "meta.json").unlink()
    with pytest.raises(DatasetError, match="not a dataset directory"):
        load_dataset(path)
