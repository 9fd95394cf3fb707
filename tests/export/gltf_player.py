"""A small glTF player in numpy: what a viewer shows of a monocap .glb at a time.

Shared by the export tests and ``tools/influence_error.py``. It decodes accessors (dense or
sparse), samples the animation at a time (LINEAR: lerp, quaternions slerped), composes
the node tree (translation, rotation, scale), applies the morph targets, then skins the
mesh by every JOINTS/WEIGHTS set (a reader of all sets) or by the first ``sets`` of them,
renormalised as three.js does (a reader of fewer).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

_DTYPES = {5126: np.float32, 5121: np.uint8, 5123: np.uint16, 5125: np.uint32}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


def accessor(doc: dict, blob: bytes, i: int) -> np.ndarray:
    """Decode accessor ``i`` (dense or sparse) into a (count, width) array."""
    acc = doc["accessors"][i]
    width, dtype = _WIDTH[acc["type"]], _DTYPES[acc["componentType"]]
    if "bufferView" in acc:
        view = doc["bufferViews"][acc["bufferView"]]
        start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
        out = np.frombuffer(blob, dtype, acc["count"] * width, start).reshape(-1, width).copy()
    else:
        out = np.zeros((acc["count"], width), dtype)
    if "sparse" in acc:
        sp = acc["sparse"]
        iv = doc["bufferViews"][sp["indices"]["bufferView"]]
        idx = np.frombuffer(
            blob, _DTYPES[sp["indices"]["componentType"]], sp["count"], iv.get("byteOffset", 0)
        )
        vv = doc["bufferViews"][sp["values"]["bufferView"]]
        out[idx] = np.frombuffer(blob, dtype, sp["count"] * width, vv.get("byteOffset", 0)).reshape(
            -1, width
        )
    return out


def _sample(times: np.ndarray, values: np.ndarray, t: float, path: str) -> np.ndarray:
    """A LINEAR sampler's value at time ``t`` (clamped to the keys)."""
    if t <= times[0] or len(times) == 1:
        return values[0]
    if t >= times[-1]:
        return values[-1]
    k = int(np.searchsorted(times, t, side="right")) - 1
    u = (t - times[k]) / (times[k + 1] - times[k])
    if path == "rotation":
        return Slerp([0.0, 1.0], Rotation.from_quat(values[k : k + 2]))(u).as_quat()
    return (1 - u) * values[k] + u * values[k + 1]


def node_worlds(doc: dict, blob: bytes, t: float) -> tuple[dict[int, np.ndarray], np.ndarray]:
    """World matrices (4, 4) of every node at time ``t`` seconds, and the morph weights."""
    anim = doc["animations"][0]
    nodes = doc["nodes"]
    trs = {
        i: [
            np.asarray(n.get("translation", [0, 0, 0]), float),
            np.asarray(n.get("rotation", [0, 0, 0, 1]), float),
            np.asarray(n.get("scale", [1, 1, 1]), float),
        ]
        for i, n in enumerate(nodes)
    }
    weights = np.asarray(doc["meshes"][0].get("weights", []), float)
    slot = {"translation": 0, "rotation": 1, "scale": 2}
    for ch in anim["channels"]:
        sampler = anim["samplers"][ch["sampler"]]
        times = accessor(doc, blob, sampler["input"])[:, 0].astype(float)
        out = accessor(doc, blob, sampler["output"]).astype(float)
        node, path = ch["target"]["node"], ch["target"]["path"]
        if path == "weights":
            weights = _sample(times, out.reshape(len(times), -1), t, path)
        else:
            trs[node][slot[path]] = _sample(times, out, t, path)
    world: dict[int, np.ndarray] = {}

    def visit(i: int, parent: np.ndarray) -> None:
        tr, q, s = trs[i]
        local = np.eye(4)
        local[:3, :3] = Rotation.from_quat(q).as_matrix() * s[None, :]
        local[:3, 3] = tr
        world[i] = parent @ local
        for c in nodes[i].get("children", []):
            visit(c, world[i])

    for root in doc["scenes"][0]["nodes"]:
        visit(root, np.eye(4))
    return world, weights


def skinned_vertices(doc: dict, blob: bytes, t: float, sets: int | None = None) -> np.ndarray:
    """The mesh (V, 3) at ``t`` seconds: morphs, then skinning by all sets (``sets`` None)
    or by the first ``sets`` JOINTS/WEIGHTS sets with their weights renormalised."""
    world, weights = node_worlds(doc, blob, t)
    prim = doc["meshes"][0]["primitives"][0]
    pos = accessor(doc, blob, prim["attributes"]["POSITION"]).astype(float)
    for e, target in enumerate(prim.get("targets", [])):
        pos += weights[e] * accessor(doc, blob, target["POSITION"])
    skin = doc["skins"][0]
    ibm = accessor(doc, blob, skin["inverseBindMatrices"]).reshape(-1, 4, 4).transpose(0, 2, 1)
    joint_mats = np.stack([world[n] for n in skin["joints"]]) @ ibm
    homo = np.concatenate([pos, np.ones((len(pos), 1))], axis=1)
    result = np.zeros_like(pos)
    total = np.zeros((len(pos), 1))
    s = 0
    while f"JOINTS_{s}" in prim["attributes"] and (sets is None or s < sets):
        jn = accessor(doc, blob, prim["attributes"][f"JOINTS_{s}"]).astype(int)
        wt = accessor(doc, blob, prim["attributes"][f"WEIGHTS_{s}"]).astype(float)
        for k in range(4):
            moved = np.einsum("vab,vb->va", joint_mats[jn[:, k], :3], homo)
            result += wt[:, k : k + 1] * moved
        total += wt.sum(axis=1, keepdims=True)
        s += 1
    return result / total if sets is not None else result


def key_times(doc: dict, blob: bytes) -> np.ndarray:
    """The animation's key times (K,) seconds."""
    anim = doc["animations"][0]
    return accessor(doc, blob, anim["samplers"][0]["input"])[:, 0].astype(float)
