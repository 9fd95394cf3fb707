"""Reading stage records: monocap.io.npz's reader against numpy's, on a detect-like record.

The stages read the same few records many times per frame (fingerprints, freshness checks,
the lifter's window; fit about 6 reads per frame, refine about 55). ``read_npz`` keeps a
file's bytes in a cache keyed by the file's identity and parses the zip directory and the
``.npy`` headers itself. This measures what each part gives, alternating, in one process:
``np.load`` on the path, ``np.load`` on the cached bytes (``BytesIO``: the cache alone),
and ``read_npz`` with a warm cache. CPU time per read (``time.process_time``), the fastest
of the rounds.
"""

from __future__ import annotations

import io
import tempfile
import time
from pathlib import Path

import numpy as np

from monocap.fit.measurements import DETECT_FIELDS
from monocap.io.npz import read_npz, write_npz

N_FILES = 40
ROUNDS = 5


def _record(rng: np.random.Generator) -> dict[str, np.ndarray]:
    """A record with detect's field names, shapes like a one-person detect record's."""
    out: dict[str, np.ndarray] = {"fingerprint": np.asarray("0123456789abcdef" * 4)}
    for name in DETECT_FIELDS:
        out.setdefault(name, rng.random((33, 3)).astype(np.float32))
    for k in range(53 - len(out)):  # detect's other fields (maps' statistics, timings, ...)
        out[f"extra_{k:02d}"] = rng.random((21, 2)).astype(np.float32)
    return out


def _numpy(source, fields: tuple[str, ...]) -> dict[str, np.ndarray]:
    with np.load(source, allow_pickle=False) as data:
        return {f: data[f] for f in fields if f in data.files}


def run() -> list[str]:
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as tmp:
        paths = [Path(tmp) / f"{i:06d}.npz" for i in range(N_FILES)]
        for p in paths:
            write_npz(p, _record(rng))
        time.sleep(0.2)  # past the reader's settle time, so its cache keeps the files
        blobs = [p.read_bytes() for p in paths]
        for p in paths:
            read_npz(p)
        readers = {
            "np.load(path)": lambda i, f: _numpy(paths[i], f),
            "np.load(BytesIO(cached bytes))": lambda i, f: _numpy(io.BytesIO(blobs[i]), f),
            "read_npz (cached)": lambda i, f: read_npz(paths[i], f),
        }
        cases = {"1 field (fingerprint)": ("fingerprint",), "fit's fields": DETECT_FIELDS}
        best = {(r, c): np.inf for r in readers for c in cases}
        for _ in range(ROUNDS):
            for case, fields in cases.items():
                for name, read in readers.items():
                    t0 = time.process_time()
                    for i in range(N_FILES):
                        read(i, fields)
                    ms = 1000 * (time.process_time() - t0) / N_FILES
                    best[name, case] = min(best[name, case], ms)
        size_kb = np.mean([len(b) for b in blobs]) / 1024
    lines = [
        "## Reading stage records (`monocap.io.npz.read_npz`)",
        "",
        f"A detect-like record ({size_kb:.0f} KB, 53 arrays), {N_FILES} files; CPU ms per "
        f"read, the fastest of {ROUNDS} alternating rounds.",
        "",
        "| reader | " + " | ".join(cases) + " |",
        "|---|" + "---:|" * len(cases),
    ]
    for name in readers:
        lines.append(f"| {name} | " + " | ".join(f"{best[name, c]:.3f}" for c in cases) + " |")
    fits = "fit's fields"
    path_ms = best["np.load(path)", fits]
    bytes_x = path_ms / best["np.load(BytesIO(cached bytes))", fits]
    ours_x = path_ms / best["read_npz (cached)", fits]
    lines += [
        "",
        f"fit's fields: numpy's reader on the cached bytes is {bytes_x:.1f}x faster than "
        f"np.load on the path, read_npz {ours_x:.1f}x (numpy parses the zip directory and "
        "every `.npy` header again on each read; read_npz remembers both).",
    ]
    return lines


if __name__ == "__main__":
    print("\n".join(run()))
