"""The person axis of fit records: pack and unpack, ragged stage lists padded."""

import numpy as np
import pytest

from monocap.track.records import fit_person, fit_persons, pack_fits, person_counts


def _fit(shift: float, stages: tuple[str, ...]) -> dict[str, np.ndarray]:
    return {
        "theta": np.full((3, 3), shift, np.float32),
        "t": np.array([shift, 0, 3], np.float32),
        "stage_names": np.asarray(stages),
        "stage_nfev": np.arange(len(stages), dtype=np.int64) + 1,
        "stage_cost": np.linspace(1, 2, len(stages)),
        "converged": np.asarray(True),
        "joint_names": np.asarray(["a", "b", "c"]),
        "camera": np.array([1.0, 1, 0, 0]),
    }


def test_pack_and_unpack_with_ragged_stage_lists():
    cold = ("torso", "limbs", "body", "hands")
    people = [(1, _fit(0.5, ("body", "hands"))), (4, _fit(1.5, cold)), (6, _fit(2.5, ("body",)))]
    rec = pack_fits(people)
    assert rec["person_ids"].tolist() == [1, 4, 6]
    assert rec["extra_stage_names"].shape == (2, 4) and rec["extra_theta"].shape == (2, 3, 3)
    assert rec["extra_stage_names"][1].tolist() == ["body", "", "", ""]
    assert np.isnan(rec["extra_stage_cost"][1, 1]) and rec["extra_stage_nfev"][1, 1] == 0
    back = fit_persons(rec)
    assert [pid for pid, _ in back] == [1, 4, 6]
    for (_, a), (_, b) in zip(people, back, strict=True):
        for f, v in a.items():
            np.testing.assert_array_equal(np.asarray(v), np.asarray(b[f]))
        assert not any(k.startswith("extra_") for k in b)
    # The flat fields are the first person's.
    np.testing.assert_array_equal(rec["theta"], people[0][1]["theta"])
    assert fit_person(rec, 4)["t"][0] == 1.5 and fit_person(rec, 2) is None
    assert person_counts([rec, pack_fits(people[1:])]) == {1: 1, 4: 2, 6: 2}


def test_one_person_records_and_bad_ids():
    one = _fit(0.0, ("body",))
    assert [pid for pid, _ in fit_persons(one)] == [0]
    assert fit_person(one, 0)["t"][0] == 0.0 and fit_person(one, 1) is None
    assert pack_fits([(3, one)])["extra_theta"].shape == (0, 3, 3)
    with pytest.raises(ValueError):
        pack_fits([(3, one), (2, one)])
    with pytest.raises(ValueError):
        pack_fits([])
