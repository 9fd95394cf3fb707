"""Atomic, byte-reproducible ``.npz`` files, and a loader that never unpickles.

``numpy.savez_compressed`` stamps each zip member with the current time, so two runs that
compute the same arrays write different bytes. :func:`write_npz` fixes the timestamps and
the member order, writes to a temporary file in the target's folder and renames it into
place (``os.replace``), so a killed process leaves either the old file or the new one.
"""

from __future__ import annotations

import io
import json
import os
import tempfile
import zipfile
import zlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

_EPOCH = (1980, 1, 1, 0, 0, 0)


def write_bytes_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temporary file in the same folder + rename)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; results are meant to be shared
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        # No fsync: os.replace already survives a killed process, and after a machine crash
        # a truncated file fails to load and is recomputed. fsync cost 14 ms per frame.
        os.replace(tmp, path)
    except BaseException:
        # Leave no temporary behind, whatever stopped us (including KeyboardInterrupt).
        Path(tmp).unlink(missing_ok=True)
        raise


def write_json_atomic(path: Path, obj: Any) -> None:
    """Write ``obj`` as indented, key-sorted JSON, atomically."""
    write_bytes_atomic(path, (json.dumps(obj, indent=2, sort_keys=True) + "\n").encode())


def npz_bytes(arrays: Mapping[str, Any], compress: bool = True) -> bytes:
    """Serialise ``arrays`` as npz bytes with fixed timestamps and sorted member names.

    Values are converted with ``np.asarray``; object arrays are refused, since loading them
    would need pickle.
    """
    buf = io.BytesIO()
    method = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    with zipfile.ZipFile(buf, "w", compression=method) as zf:
        for name in sorted(arrays):
            arr = np.asarray(arrays[name])
            if arr.dtype == object:
                raise TypeError(f"field {name!r} is an object array; store plain dtypes only")
            member = io.BytesIO()
            # Not np.ascontiguousarray: it turns 0-d scalars into shape (1,).
            arr = arr if arr.flags.c_contiguous else arr.copy(order="C")
            np.lib.format.write_array(member, arr, allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_EPOCH)
            info.compress_type = method
            info.external_attr = 0o644 << 16
            # zlib level 1: on a detect record 12 % larger than level 6 and 13 % faster.
            zf.writestr(info, member.getvalue(), compress_type=method, compresslevel=1)
    return buf.getvalue()


def write_npz(path: Path, arrays: Mapping[str, Any], compress: bool = True) -> None:
    """Write ``arrays`` to ``path`` atomically and reproducibly."""
    write_bytes_atomic(path, npz_bytes(arrays, compress=compress))


def read_npz(path: Path, fields: tuple[str, ...] | None = None) -> dict[str, np.ndarray]:
    """Load an npz into a dict (all fields, or only ``fields``), never unpickling.

    Raises ``OSError`` on a missing or unreadable file, ``ValueError`` on a corrupt one.
    """
    with open(path, "rb") as fh:
        magic = fh.read(4)
    # np.load takes any file that is not a zip or .npy for a pickle, and says so.
    if magic not in (b"PK\x03\x04", b"PK\x05\x06"):
        raise ValueError(f"{Path(path).name} is not an .npz file (no zip header)")
    try:
        with np.load(path, allow_pickle=False) as data:
            names = data.files if fields is None else [f for f in fields if f in data.files]
            return {name: data[name] for name in names}
    except (zipfile.BadZipFile, EOFError, zlib.error) as err:
        # One exception type for every damaged file, so each reader's ValueError covers it.
        raise ValueError(f"{Path(path).name} is a damaged .npz file ({err})") from err


def json_field(value: Any) -> np.ndarray:
    """Store a small JSON-able value as a 0-d unicode array (readable without pickle)."""
    return np.array(json.dumps(value, sort_keys=True))


def from_json_field(arr: np.ndarray) -> Any:
    """Inverse of :func:`json_field`."""
    return json.loads(str(arr[()]))
