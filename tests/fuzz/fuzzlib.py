"""Generated bad inputs and the checks every fuzz case makes.

A case passes when the command either does its job (exit 0) or fails the documented way:
the expected exit code, exactly one ``monocap: error: ...`` line, no traceback; and the
files that were good before (other frames, earlier results) are byte-for-byte the same.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from typer.testing import CliRunner, Result

from monocap.cli.app import app

runner = CliRunner()


_COMMANDS: dict[int, Any] = {}


def invoke(*args: Any, command=app) -> Result:
    """Run the CLI in-process. The click command is built once per app: typer builds it
    anew on every call otherwise, which is most of a fast command's time."""
    import typer.main
    import typer.testing

    key = id(command)
    if key not in _COMMANDS:
        _COMMANDS[key] = (command, typer.main.get_command(command))  # keeps the id unique
    built = _COMMANDS[key][1]
    get = typer.testing._get_command
    typer.testing._get_command = lambda _app: built
    # A handler an earlier run bound to its (now closed) captured stderr would print
    # "--- Logging error ---" with a traceback; Python's last-resort handler writes to the
    # current stderr instead (the monocap app sets up its own handler when it runs).
    for handler in list(logging.root.handlers):
        logging.root.removeHandler(handler)
    try:
        return runner.invoke(command, [str(a) for a in args])
    finally:
        typer.testing._get_command = get


def assert_clean_failure(res: Result, code: int, *words: str) -> str:
    """The documented failure: exit ``code``, one error line naming ``words``, no traceback."""
    assert_no_traceback(res)
    assert res.exit_code == code, _why(res)
    errors = [ln for ln in res.output.splitlines() if ln.startswith("monocap: error: ")]
    assert len(errors) == 1, _why(res)
    for w in words:
        assert w in errors[0], _why(res)
    return errors[0]


def assert_no_traceback(res: Result) -> None:
    """No traceback, and no bug either (exit 70: ``monocap: internal error``)."""
    assert isinstance(res.exception, SystemExit | None), _why(res)
    assert "Traceback" not in res.output, _why(res)
    assert res.exit_code != 70 and "internal error" not in res.output, _why(res)


def _why(res: Result) -> str:
    tb = ""
    if res.exc_info is not None and not isinstance(res.exception, SystemExit):
        import traceback

        tb = "".join(traceback.format_exception(*res.exc_info))
    return f"exit {res.exit_code}\n{res.output}\n{tb}"


def snapshot(folder: Path, skip: tuple[str, ...] = ()) -> dict[str, str]:
    """sha256 of every file under ``folder`` (relative path -> digest), ``skip`` left out."""
    out = {}
    for p in sorted(Path(folder).rglob("*")):
        rel = str(p.relative_to(folder))
        if p.is_file() and not any(rel == s or rel.startswith(s + "/") for s in skip):
            out[rel] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


# -- byte-level mutants ---------------------------------------------------------------------


def broken_bytes(good: bytes, seed: int = 0) -> Iterator[tuple[str, bytes]]:
    """Mutants of a file that no reader may accept: empty, cut short, garbage, zeros."""
    rng = np.random.default_rng(seed)
    yield "empty", b""
    for frac in (0.02, 0.5, 0.9):
        yield f"cut at {frac:.0%}", good[: max(1, int(len(good) * frac))]
    yield "last byte cut", good[: len(good.rstrip()) - 1]
    yield "random bytes", rng.integers(0, 256, max(len(good), 64), dtype=np.uint8).tobytes()
    yield "zeros", bytes(max(len(good), 64))
    yield "text", b"hello, this is not the file you are looking for\n" * 4


def flipped_bytes(good: bytes, n: int = 4, seed: int = 0) -> Iterator[tuple[str, bytes]]:
    """Mutants with a few bytes changed: a reader must accept them or refuse them cleanly."""
    rng = np.random.default_rng(seed)
    for k in range(n):
        data = bytearray(good)
        for pos in rng.integers(0, len(data), 1 + k):
            data[pos] ^= int(rng.integers(1, 256))
        yield f"{1 + k} bytes flipped", bytes(data)


# -- structured mutants ---------------------------------------------------------------------

BAD_VALUES: tuple[Any, ...] = (None, "x", -1, 0, 1e300, -1e300, [], {}, True, [1, 2, 3])


def json_leaf_paths(obj: Any, prefix: tuple = ()) -> Iterator[tuple]:
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from json_leaf_paths(v, (*prefix, k))
    elif isinstance(obj, list) and obj and not isinstance(obj[0], dict | list):
        yield prefix
        for i in sorted({0, len(obj) - 1}):  # the first and the last stand for the others
            yield (*prefix, i)
    else:
        yield prefix


def json_replaced(obj: Any, path: tuple, value: Any) -> Any:
    """A deep copy of ``obj`` with the leaf at ``path`` set to ``value`` (or removed: ...)."""
    new = json.loads(json.dumps(obj))
    node = new
    for key in path[:-1]:
        node = node[key]
    if value is Ellipsis:
        if isinstance(node, dict):
            node.pop(path[-1], None)
        else:
            node.pop(path[-1])
    else:
        node[path[-1]] = value
    return new


def json_mutants(obj: Any, per_leaf: int = 3) -> Iterator[tuple[str, Any]]:
    """Every leaf of ``obj`` replaced by ``per_leaf`` of BAD_VALUES (taken in turn, so all are
    used across the leaves), and removed."""
    turn = 0
    for path in json_leaf_paths(obj):
        if not path:
            continue
        values = [BAD_VALUES[(turn + k) % len(BAD_VALUES)] for k in range(per_leaf)]
        turn += per_leaf
        for value in (*values, Ellipsis):
            yield f"{'.'.join(map(str, path))} = {value!r}", json_replaced(obj, path, value)


def array_mutants(arr: np.ndarray) -> Iterator[tuple[str, np.ndarray]]:
    """An array field replaced by one of another shape, dtype, or with non-finite values."""
    a = np.asarray(arr)
    yield "empty", np.zeros((0,), a.dtype if a.dtype.kind != "U" else np.float32)
    yield "scalar", np.float32(1.0)
    yield "a string", np.asarray("not numbers")
    yield "one more row", np.concatenate([a, a[:1]]) if a.ndim and len(a) else np.zeros(3)
    yield "transposed", a.T.copy() if a.ndim >= 2 else a.reshape(-1, 1)
    if a.dtype.kind == "f":
        yield "NaN", np.full_like(a, np.nan)
        yield "inf", np.full_like(a, np.inf)
        yield "huge", np.full_like(a, 1e30 if a.dtype == np.float32 else 1e300)
    yield "booleans", np.ones(a.shape, bool)


def write_npz_plain(path: Path, arrays: dict[str, Any]) -> None:
    """An npz written the plain way (np.savez), as another tool would."""
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)


def is_zip(data: bytes) -> bool:
    try:
        import io

        with zipfile.ZipFile(io.BytesIO(data)) as zf:
            return zf.testzip() is None
    except (zipfile.BadZipFile, ValueError, EOFError, OSError):
        return False


def finite(x: Any) -> bool:
    return isinstance(x, int | float) and math.isfinite(x)


def png_header_only(w: int, h: int) -> bytes:
    """A small PNG whose header claims W x H pixels (its data holds one row)."""
    import struct
    import zlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        crc = zlib.crc32(kind + data) & 0xFFFFFFFF
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", crc)

    ihdr = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    idat = zlib.compress(b"\0" * (1 + 3 * w))
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", idat) + chunk(b"IEND", b"")
