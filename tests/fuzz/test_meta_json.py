"""meta.json: every field of a good one replaced by bad values, and its bytes broken."""

from __future__ import annotations

import json
import math
from pathlib import Path

from .fuzzlib import (
    BAD_VALUES,
    assert_clean_failure,
    assert_no_traceback,
    broken_bytes,
    invoke,
    json_mutants,
    snapshot,
)


def test_every_field_of_meta_json(toy_work: Path):
    good = json.loads((toy_work / "meta.json").read_text())
    before = snapshot(toy_work, skip=("meta.json",))
    accepted, refused = [], 0
    for what, bad in json_mutants(good, per_leaf=len(BAD_VALUES)):
        (toy_work / "meta.json").write_text(json.dumps(bad))
        res = invoke("status", toy_work)
        assert_no_traceback(res)
        if res.exit_code in (0, 12):
            # Accepted: only where the value is one the format allows (e.g. a version string).
            accepted.append(what)
        else:
            # 6: corrupt; 4: a well-formed selection that selects nothing.
            assert res.exit_code in (4, 6), (what, res.output)
            assert_clean_failure(res, res.exit_code)
            refused += 1
    assert snapshot(toy_work, skip=("meta.json",)) == before
    # What may pass: values the format allows (a principal point at 0, no end, an older
    # schema, a source path or fingerprint that just does not match, a missing label).
    allowed = ("camera.cx", "camera.cy", "frames.", "schema_version", "source.fingerprint")
    allowed += ("source.fps = 0", "source.path", "camera.origin = 'x'", "versions.monocap = 'x'")
    allowed += ("camera.origin = Ellipsis", "versions.monocap = Ellipsis")
    assert all(w.startswith(allowed) for w in accepted), accepted
    assert refused > 5 * len(accepted)


def test_frame_count_of_1e10_is_refused_at_once(toy_work: Path):
    meta = json.loads((toy_work / "meta.json").read_text())
    meta["source"]["frame_count"] = 10**10
    (toy_work / "meta.json").write_text(json.dumps(meta))
    assert_clean_failure(invoke("status", toy_work), 6, "frame_count")


def test_meta_json_bytes_broken(toy_work: Path):
    good = (toy_work / "meta.json").read_bytes()
    for k, (what, data) in enumerate(broken_bytes(good)):
        (toy_work / "meta.json").write_bytes(data)
        assert_clean_failure(invoke("status", toy_work), 6), what
        if k % 3 == 0:  # the other readers go through the same check
            res = invoke("fit", toy_work, "-q")
            assert_clean_failure(res, 6), what


def test_nan_and_inf_in_meta_json(toy_work: Path):
    meta = json.loads((toy_work / "meta.json").read_text())
    for key in ("fx", "cx"):
        for value in (math.nan, math.inf):
            bad = json.loads(json.dumps(meta))
            bad["camera"][key] = value
            (toy_work / "meta.json").write_text(json.dumps(bad))  # NaN / Infinity tokens
            assert_clean_failure(invoke("status", toy_work), 6, "camera")
