"""The body model's ``.npz`` file format (every field in docs/body_model.md).

float32 arrays on disk, float64 in memory; no pickles. ``FORMAT_VERSION`` is checked on read.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from monocap.body.model import BodyModel, KeypointGroup, PriorBlock, validate
from monocap.errors import BadModelFile, SourceNotFound
from monocap.io.npz import read_npz
from monocap.skeleton import KEYPOINT_GROUPS, Group

FORMAT_VERSION = 1


def _strings(values) -> np.ndarray:
    return np.asarray(list(values), dtype=np.str_)


def save_body_model(model: BodyModel, path: Path) -> None:
    """Write a model as a compressed ``.npz`` (float32 arrays, no pickles)."""
    f32 = np.float32
    arrays: dict[str, np.ndarray] = {
        "format_version": np.asarray(FORMAT_VERSION),
        "name": np.asarray(model.name),
        "source": np.asarray(model.source),
        "joint_names": _strings(model.joint_names),
        "parents": model.parents.astype(np.int16),
        "template": model.template.astype(f32),
        "faces": model.faces.astype(np.int32),
        "uv": model.uv.astype(f32),
        "uv_faces": model.uv_faces.astype(np.int32),
        "shape_basis": model.shape_basis.astype(f32),
        "joints_template": model.joints_template.astype(f32),
        "joints_shape_basis": model.joints_shape_basis.astype(f32),
        "expr_names": _strings(model.expr_names),
        "expr_vertices": model.expr_vertices.astype(np.int32),
        "expr_basis": model.expr_basis.astype(f32),
        "skin_index": model.skin_index.astype(np.int16),
        "skin_weight": model.skin_weight.astype(f32),
        "coupling_dst": model.coupling_dst.astype(np.int16),
        "coupling_src": model.coupling_src.astype(np.int16),
        "coupling_matrix": model.coupling_matrix.astype(f32),
        "limit_frames": model.limit_frames.astype(f32),
        "limit_lower": model.limit_lower.astype(f32),
        "limit_upper": model.limit_upper.astype(f32),
        "group_names": _strings(model.joint_groups),
    }
    for gname, joints in model.joint_groups.items():
        arrays[f"group__{gname}"] = np.asarray(joints, dtype=np.int16)
    for kname, kp in model.keypoints.items():
        arrays[f"kp__{kname}__names"] = _strings(kp.names)
        for field in ("vertex_kp", "vertex_index", "joint_kp", "joint_index"):
            arrays[f"kp__{kname}__{field}"] = getattr(kp, field).astype(np.int32)
        arrays[f"kp__{kname}__vertex_weight"] = kp.vertex_weight.astype(f32)
        arrays[f"kp__{kname}__joint_weight"] = kp.joint_weight.astype(f32)
    arrays["prior_names"] = _strings(model.prior)
    for pname, block in model.prior.items():
        arrays[f"prior__{pname}__joints"] = block.joints.astype(np.int16)
        arrays[f"prior__{pname}__mu"] = block.mu.astype(f32)
        arrays[f"prior__{pname}__A"] = block.A.astype(f32)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **arrays)


def _f64(data, key: str) -> np.ndarray:
    return np.asarray(data[key], dtype=np.float64)


def _i64(data, key: str) -> np.ndarray:
    return np.asarray(data[key], dtype=np.int64)


def read_body_model(path: Path) -> BodyModel:
    """Read a model ``.npz`` written by :func:`save_body_model`."""
    path = Path(path)
    if not path.is_file():
        raise SourceNotFound(f"body model file not found: {path}")
    try:
        data = read_npz(path)  # refuses a non-zip file (np.load would call it a pickle)
        version = int(data["format_version"])
        if version != FORMAT_VERSION:
            raise BadModelFile(f"{path}: body model format {version}, expected {FORMAT_VERSION}")
        model = _from_arrays(data)
    except (
        KeyError,
        ValueError,
        TypeError,
        IndexError,
        OSError,
        EOFError,
        zipfile.BadZipFile,
    ) as err:
        raise BadModelFile(f"{path}: not a readable monocap body model ({err})") from err
    validate(model, str(path))
    return model


def _group(name: str) -> Group:
    try:
        return Group.parse(name)
    except ValueError as err:
        raise BadModelFile(f"prior block: {err}") from err


def _from_arrays(data) -> BodyModel:
    keypoints = {}
    for kname in KEYPOINT_GROUPS:
        if f"kp__{kname}__names" not in data:
            continue  # an unknown group's arrays are left unread (docs/body_model.md)
        p = f"kp__{kname}__"
        keypoints[kname] = KeypointGroup(
            names=tuple(str(s) for s in data[p + "names"]),
            vertex_kp=_i64(data, p + "vertex_kp"),
            vertex_index=_i64(data, p + "vertex_index"),
            vertex_weight=_f64(data, p + "vertex_weight"),
            joint_kp=_i64(data, p + "joint_kp"),
            joint_index=_i64(data, p + "joint_index"),
            joint_weight=_f64(data, p + "joint_weight"),
        )
    groups = {str(g): tuple(int(j) for j in data[f"group__{g}"]) for g in data["group_names"]}
    prior = {
        _group(str(n)): PriorBlock(
            joints=_i64(data, f"prior__{n}__joints"),
            mu=_f64(data, f"prior__{n}__mu"),
            A=_f64(data, f"prior__{n}__A"),
        )
        for n in data["prior_names"]
    }
    return BodyModel(
        name=str(data["name"]),
        source=str(data["source"]),
        joint_names=tuple(str(s) for s in data["joint_names"]),
        parents=_i64(data, "parents"),
        template=_f64(data, "template"),
        faces=_i64(data, "faces"),
        uv=_f64(data, "uv"),
        uv_faces=_i64(data, "uv_faces"),
        shape_basis=_f64(data, "shape_basis"),
        joints_template=_f64(data, "joints_template"),
        joints_shape_basis=_f64(data, "joints_shape_basis"),
        expr_names=tuple(str(s) for s in data["expr_names"]),
        expr_vertices=_i64(data, "expr_vertices"),
        expr_basis=_f64(data, "expr_basis"),
        skin_index=_i64(data, "skin_index"),
        skin_weight=_f64(data, "skin_weight"),
        keypoints=keypoints,
        joint_groups=groups,
        coupling_dst=_i64(data, "coupling_dst"),
        coupling_src=_i64(data, "coupling_src"),
        coupling_matrix=_f64(data, "coupling_matrix"),
        prior=prior,
        limit_frames=_f64(data, "limit_frames"),
        limit_lower=_f64(data, "limit_lower"),
        limit_upper=_f64(data, "limit_upper"),
    )
