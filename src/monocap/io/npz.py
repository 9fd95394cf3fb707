"""Atomic, byte-reproducible ``.npz`` files, and a loader that never unpickles.

``numpy.savez_compressed`` stamps each zip member with the current time, so two runs that
compute the same arrays write different bytes. :func:`write_npz` fixes the timestamps and
the member order, writes to a temporary file in the target's folder and renames it into
place (``os.replace``), so a killed process leaves either the old file or the new one.
"""

from __future__ import annotations

import ast
import io
import json
import math
import os
import struct
import tempfile
import threading
import time
import zipfile
import zlib
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass, field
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
    The file's bytes and zip directory are kept in a small cache keyed by the open file's
    identity (device, inode, size, mtime): the stages read the same few records many times
    per frame (fingerprints, freshness checks, the lifter's window), and a rewritten file
    (a new inode, :func:`write_bytes_atomic`) is read anew. A file modified in the last
    :data:`_SETTLE_NS` is not kept: the kernel's file times tick coarsely (about 4 ms), so
    a same-size rewrite in place within a tick would look unchanged. The arrays returned
    are the caller's own (writable, never shared).
    """
    with open(path, "rb") as fh:
        st = os.fstat(fh.fileno())
        key = (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)
        entry = _CACHE.get(key)
        if entry is None:
            blob = fh.read()
            # np.load takes any file that is not a zip or .npy for a pickle, and says so.
            if blob[:4] not in (b"PK\x03\x04", b"PK\x05\x06"):
                raise ValueError(f"{Path(path).name} is not an .npz file (no zip header)")
            entry = _Entry(blob, _directory(blob))
            if time.time_ns() - st.st_mtime_ns > _SETTLE_NS:
                _CACHE.put(key, entry)
    if entry.members is not None:
        try:
            return _members(entry, fields)
        except _Unusual:
            pass  # read by numpy below, which reports what is wrong with the file
    return _numpy_read(path, entry.blob, fields)


def _numpy_read(path: Path, blob: bytes, fields: tuple[str, ...] | None) -> dict[str, np.ndarray]:
    """The general reader (numpy's), for any npz the fast path does not take."""
    try:
        with np.load(io.BytesIO(blob), allow_pickle=False) as data:
            names = data.files if fields is None else [f for f in fields if f in data.files]
            return {name: data[name] for name in names}
    except (zipfile.BadZipFile, EOFError, zlib.error, NotImplementedError) as err:
        # One exception type for every damaged file, so each reader's ValueError covers it
        # (NotImplementedError: zipfile's word for an unknown compression method).
        raise ValueError(f"{Path(path).name} is a damaged .npz file ({err})") from err


class _Unusual(Exception):
    """The fast reader met something it leaves to numpy (damage, zip64, other methods)."""


# A zip member: (method, crc32, compressed size, size, offset of its local header).
_Member = tuple[int, int, int, int, int]


@dataclass(frozen=True)
class _Entry:
    blob: bytes
    members: dict[str, _Member] | None  # array name -> member; None: numpy reads it
    # Small arrays already decoded (read-only), by name: a stage reads the same few fields
    # of a record many times, and each decode (inflate, CRC, header) cost 30 us an array.
    decoded: dict[str, np.ndarray] = field(default_factory=dict, compare=False)


_DECODED_MAX = 16 << 10  # bytes of one array kept decoded (keypoints, not maps)


_EOCD = struct.Struct("<4s4H2LH")  # end of central directory record
_CDIR = struct.Struct("<4s6H3L5H2L")  # central directory file header
_LOCAL = struct.Struct("<4s5H3L2H")  # local file header


def _directory(blob: bytes) -> dict[str, _Member] | None:
    """The ``.npy`` members of a plain zip (ours: one disk, no zip64, no encryption), or
    None for anything else (numpy reads those)."""
    at = blob.rfind(b"PK\x05\x06", max(0, len(blob) - 65557))
    if at < 0 or at + _EOCD.size > len(blob):
        return None
    _, disk, cd_disk, n_here, n_total, cd_size, cd_at, _ = _EOCD.unpack_from(blob, at)
    if disk or cd_disk or n_here != n_total or cd_at + cd_size > at:
        return None
    members: dict[str, _Member] = {}
    pos = cd_at
    try:
        for _ in range(n_total):
            head = _CDIR.unpack_from(blob, pos)
            if head[0] != b"PK\x01\x02":
                return None
            flags, method, crc, csize, usize = head[3], head[4], head[7], head[8], head[9]
            n_name, n_extra, n_comment, offset = head[10], head[11], head[12], head[16]
            raw = blob[pos + _CDIR.size : pos + _CDIR.size + n_name]
            name = _name(raw, flags)
            pos += _CDIR.size + n_name + n_extra + n_comment
            if flags & 0x1 or method not in (0, 8) or not name.endswith(".npy"):
                return None
            if 0xFFFFFFFF in (csize, usize, offset):  # zip64
                return None
            members[name[:-4]] = (method, crc, csize, usize, offset)
    except (struct.error, UnicodeDecodeError):
        return None
    return members


def _name(raw: bytes, flags: int) -> str:
    """A member's name: ASCII (ours, numpy's) decoded fast, else as zip says (UTF-8 when
    flagged, else cp437, whose codec is pure Python and slow)."""
    try:
        return raw.decode("ascii")
    except UnicodeDecodeError:
        return raw.decode("utf-8" if flags & 0x800 else "cp437")


def _members(entry: _Entry, fields: tuple[str, ...] | None) -> dict[str, np.ndarray]:
    members = entry.members or {}
    names = list(members) if fields is None else [f for f in fields if f in members]
    out = {}
    for name in names:
        arr = entry.decoded.get(name)
        if arr is None:
            arr = _array(entry.blob, members[name])
            if arr.nbytes <= _DECODED_MAX:
                entry.decoded[name] = arr
        # A copy: the caller's own writable array, as np.load gives, not the cache's.
        out[name] = arr.copy(order="K")
    return out


def _array(blob: bytes, member: _Member) -> np.ndarray:
    """One member's array (ValueError for object arrays, which would need pickle)."""
    method, crc, compressed, size, offset = member
    try:
        sig, *_, n_name, n_extra = _LOCAL.unpack_from(blob, offset)
    except struct.error as err:
        raise _Unusual from err
    if sig != b"PK\x03\x04":
        raise _Unusual
    start = offset + _LOCAL.size + n_name + n_extra
    raw = blob[start : start + compressed]
    if method == 8:
        try:
            raw = zlib.decompress(raw, -15, max(size, 1))
        except zlib.error as err:
            raise _Unusual from err
    if len(raw) != size or zlib.crc32(raw) != crc:
        raise _Unusual
    dtype, shape, fortran, body = _npy_header(raw)
    count = math.prod(shape)
    if len(raw) - body != count * dtype.itemsize:
        raise _Unusual
    arr = np.frombuffer(raw, dtype=dtype, count=count, offset=body)
    return arr.reshape(shape, order="F" if fortran else "C")  # read-only; _members copies


_HEADERS: dict[bytes, tuple[np.dtype, tuple[int, ...], bool]] = {}


def _npy_header(raw: bytes) -> tuple[np.dtype, tuple[int, ...], bool, int]:
    """dtype, shape, Fortran order and the data's offset of ``.npy`` bytes. Parsed headers
    are remembered: the same few dozen recur in every record of a stage."""
    if raw[:6] != b"\x93NUMPY" or len(raw) < 10:
        raise _Unusual
    if raw[6] == 1:
        (n,) = struct.unpack_from("<H", raw, 8)
        start = 10
    elif raw[6] in (2, 3):
        (n,) = struct.unpack_from("<I", raw, 8)
        start = 12
    else:
        raise _Unusual
    header = raw[start : start + n]
    got = _HEADERS.get(header)
    if got is None:
        try:
            d = ast.literal_eval(header.decode("utf-8" if raw[6] == 3 else "latin1"))
            dtype = np.lib.format.descr_to_dtype(d["descr"])
            shape = tuple(int(x) for x in d["shape"])
            fortran = bool(d["fortran_order"])
        except (SyntaxError, ValueError, TypeError, KeyError, UnicodeDecodeError) as err:
            raise _Unusual from err
        if dtype.hasobject:
            raise ValueError("object arrays cannot be loaded without pickle (refused)")
        got = (dtype, shape, fortran)
        if len(_HEADERS) > 4096:
            _HEADERS.clear()
        _HEADERS[header] = got
    return (*got, start + n)


class _LRU:
    """Least recently used entries up to ``max_bytes`` of file content (thread-safe)."""

    def __init__(self, max_bytes: int) -> None:
        self.max_bytes = max_bytes
        self.bytes = 0
        self.entries: OrderedDict[tuple[int, ...], _Entry] = OrderedDict()
        self.lock = threading.Lock()

    def get(self, key: tuple[int, ...]) -> _Entry | None:
        with self.lock:
            entry = self.entries.get(key)
            if entry is not None:
                self.entries.move_to_end(key)
            return entry

    def put(self, key: tuple[int, ...], entry: _Entry) -> None:
        size = len(entry.blob)
        if size > self.max_bytes // 8:
            return  # large files (an image's maps) are read once, not kept
        with self.lock:
            if key in self.entries:
                return
            self.entries[key] = entry
            self.bytes += size
            while self.bytes > self.max_bytes:
                _, old = self.entries.popitem(last=False)
                self.bytes -= len(old.blob)


_SETTLE_NS = 100_000_000  # 0.1 s, many ticks of the file clock
# 16 MB of records: a few hundred detect records, the windows refine and the lifter read;
# bounded, so memory does not grow with the clip.
_CACHE = _LRU(16 << 20)


def json_field(value: Any) -> np.ndarray:
    """Store a small JSON-able value as a 0-d unicode array (readable without pickle)."""
    return np.array(json.dumps(value, sort_keys=True))


def from_json_field(arr: np.ndarray) -> Any:
    """Inverse of :func:`json_field`."""
    return json.loads(str(arr[()]))
