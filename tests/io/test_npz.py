import os
import zipfile
from pathlib import Path

import numpy as np
import pytest

from monocap.io.npz import (
    from_json_field,
    json_field,
    npz_bytes,
    read_npz,
    write_npz,
)


def test_npz_bytes_are_reproducible_and_sorted():
    arrays = {"b": np.arange(5, dtype=np.float32), "a": np.eye(3), "s": np.array("text")}
    one = npz_bytes(arrays)
    two = npz_bytes(dict(reversed(list(arrays.items()))))
    assert one == two
    names = zipfile.ZipFile(__import__("io").BytesIO(one)).namelist()
    assert names == ["a.npy", "b.npy", "s.npy"]


def test_round_trip_and_fields(tmp_path: Path):
    path = tmp_path / "x.npz"
    write_npz(path, {"a": np.arange(4), "meta": json_field({"k": [1, 2]})})
    data = read_npz(path)
    np.testing.assert_array_equal(data["a"], np.arange(4))
    assert from_json_field(data["meta"]) == {"k": [1, 2]}
    assert set(read_npz(path, ("a", "missing"))) == {"a"}
    assert not list(tmp_path.glob("*.tmp"))


def test_object_arrays_are_refused(tmp_path: Path):
    with pytest.raises(TypeError):
        write_npz(tmp_path / "o.npz", {"o": np.array([{"x": 1}], dtype=object)})
    assert not (tmp_path / "o.npz").exists()
    assert not list(tmp_path.iterdir())


def test_pickled_file_is_not_unpickled(tmp_path: Path):
    path = tmp_path / "p.npz"
    np.savez(path, o=np.array([{"x": 1}], dtype=object))
    with pytest.raises(ValueError):
        read_npz(path)


def _numpy_view(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as d:
        return {k: d[k] for k in d.files}


def test_fast_reader_matches_numpy_on_every_kind_of_array(tmp_path: Path):
    arrays = {
        "f32_fortran": np.asfortranarray(np.arange(12, dtype=np.float32).reshape(3, 4)),
        "empty": np.zeros((0, 3), np.int64),
        "scalar": np.float64(2.5),
        "text": np.array("fingerprint"),
        "names": np.array(["a", "bcd"]),
        "flags": np.array([True, False]),
        "big_endian": np.arange(3, dtype=">i4"),
        "record": np.zeros(2, dtype=[("x", "<f8"), ("n", "<i2")]),
    }
    for compress in (True, False):
        path = tmp_path / f"a{compress}.npz"
        write_npz(path, arrays, compress=compress)
        got, want = read_npz(path), _numpy_view(path)
        assert list(got) == list(want)
        for name, value in want.items():
            assert got[name].dtype == value.dtype and got[name].shape == value.shape
            assert got[name].tobytes(order="A") == value.tobytes(order="A")
            assert got[name].flags.f_contiguous == value.flags.f_contiguous
        # numpy's own writer (timestamps, no fixed order) is read the same way.
        np.savez_compressed(tmp_path / "np.npz", **arrays)
        assert read_npz(tmp_path / "np.npz", ("text",))["text"] == "fingerprint"


def test_arrays_read_are_the_callers_own(tmp_path: Path):
    path = tmp_path / "x.npz"
    write_npz(path, {"a": np.arange(4.0)})
    first = read_npz(path)["a"]
    first[:] = -1.0
    np.testing.assert_array_equal(read_npz(path)["a"], np.arange(4.0))
    # A settled file's arrays are kept decoded: still a fresh writable copy each read.
    st = path.stat()
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns - 10**10))
    for _ in range(3):
        got = read_npz(path)["a"]
        assert got.flags.writeable
        np.testing.assert_array_equal(got, np.arange(4.0))
        got[:] = -1.0


def test_a_rewritten_file_is_read_anew(tmp_path: Path):
    path = tmp_path / "x.npz"
    for value in range(5):  # same size each time; atomic rewrites and rewrites in place
        write_npz(path, {"a": np.full(3, value)})
        assert int(read_npz(path)["a"][0]) == value
        path.write_bytes(npz_bytes({"a": np.full(3, value + 100)}))
        assert int(read_npz(path)["a"][0]) == value + 100


@pytest.mark.parametrize("where", ["member", "directory", "truncated"])
def test_damaged_files_raise_value_error(tmp_path: Path, where: str):
    blob = bytearray(npz_bytes({"a": np.arange(100.0), "b": np.ones(3)}))
    if where == "member":
        blob[60] ^= 0xFF  # inside the first member's compressed data
    elif where == "directory":
        blob[blob.rfind(b"PK\x01\x02") + 10] = 99  # an unknown compression method
    else:
        del blob[len(blob) // 2 :]
    path = tmp_path / "bad.npz"
    path.write_bytes(bytes(blob))
    with pytest.raises(ValueError):
        read_npz(path)


def test_the_record_cache_is_bounded():
    from monocap.io.npz import _LRU, _Entry

    cache = _LRU(max_bytes=8000)
    for k in range(50):
        cache.put((k,), _Entry(bytes(900), {}))
    assert cache.bytes <= 8000 and len(cache.entries) == 8
    assert cache.get((49,)) is not None and cache.get((0,)) is None
    cache.put((99,), _Entry(bytes(5000), {}))  # over an eighth of the bound: not kept
    assert cache.get((99,)) is None
