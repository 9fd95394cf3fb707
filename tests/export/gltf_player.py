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

_DTYPES = {5126: np.float32, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32}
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
    if acc.get("normalized"):  # glTF's rule for normalised integers
        return np.maximum(out / float(np.iinfo(dtype).max), -1.0)
    return out


def _bracket(times: np.ndarray, t: float) -> tuple[int, int, float]:
    """The keys around ``t`` and the fraction between them (clamped to the keys)."""
    if t <= times[0] or len(times) == 1:
        return 0, 0, 0.0
    if t >= times[-1]:
        return len(times) - 1, len(times) - 1, 0.0
    k = int(np.searchsorted(times, t, side="right")) - 1
    return k, k + 1, float((t - times[k]) / (times[k + 1] - times[k]))


def _slerp(q0: np.ndarray, q1: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Unit quaternions (n, 4) slerped from ``q0`` to ``q1`` by ``u`` (n,), the short way
    round (as three.js and scipy do)."""
    q0 = q0 / np.linalg.norm(q0, axis=1, keepdims=True)
    q1 = q1 / np.linalg.norm(q1, axis=1, keepdims=True)
    dot = np.einsum("nc,nc->n", q0, q1)
    q1 = np.where(dot[:, None] < 0, -q1, q1)
    dot = np.abs(dot)
    omega = np.arccos(np.clip(dot, -1.0, 1.0))
    sin = np.sin(omega)
    close = sin < 1e-8
    a = np.where(close, 1 - u, np.sin((1 - u) * omega) / np.where(close, 1, sin))
    b = np.where(close, u, np.sin(u * omega) / np.where(close, 1, sin))
    out = a[:, None] * q0 + b[:, None] * q1
    return out / np.linalg.norm(out, axis=1, keepdims=True)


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


class Player:
    """One file's decoded animation and skin, played at any time (decoded once)."""

    def __init__(self, doc: dict, blob: bytes) -> None:
        self.doc = doc
        anim = doc["animations"][0]
        self.channels = []
        for ch in anim["channels"]:
            sampler = anim["samplers"][ch["sampler"]]
            times = accessor(doc, blob, sampler["input"])[:, 0].astype(float)
            out = accessor(doc, blob, sampler["output"]).astype(float)
            self.channels.append((ch["target"]["node"], ch["target"]["path"], times, out))
        prim = doc["meshes"][0]["primitives"][0]
        self.pos = accessor(doc, blob, prim["attributes"]["POSITION"]).astype(float)
        self.targets = [accessor(doc, blob, t["POSITION"]) for t in prim.get("targets", [])]
        skin = doc["skins"][0]
        self.skin_joints = skin["joints"]
        ibm = accessor(doc, blob, skin["inverseBindMatrices"]).reshape(-1, 4, 4)
        self.ibm = ibm.transpose(0, 2, 1)
        self.sets = []
        s = 0
        while f"JOINTS_{s}" in prim["attributes"]:
            jn = accessor(doc, blob, prim["attributes"][f"JOINTS_{s}"]).astype(int)
            wt = accessor(doc, blob, prim["attributes"][f"WEIGHTS_{s}"]).astype(float)
            self.sets.append((jn, wt))
            s += 1

    def _trs(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Every node's translation (N, 3), rotation (N, 4) and scale (N, 3) at ``t``, and
        the morph weights: the channels sampled together, one slerp for all rotations."""
        nodes = self.doc["nodes"]
        tr = np.array([n.get("translation", [0, 0, 0]) for n in nodes], float)
        rot = np.array([n.get("rotation", [0, 0, 0, 1]) for n in nodes], float)
        sc = np.array([n.get("scale", [1, 1, 1]) for n in nodes], float)
        weights = np.asarray(self.doc["meshes"][0].get("weights", []), float)
        quats = []
        for node, path, times, out in self.channels:
            if path == "weights":
                weights = _sample(times, out.reshape(len(times), -1), t, path)
            elif path == "rotation":
                quats.append((node, _bracket(times, t), out))
            else:
                (tr if path == "translation" else sc)[node] = _sample(times, out, t, path)
        if quats:
            k0 = np.array([b[0] for _, b, _ in quats])
            k1 = np.array([b[1] for _, b, _ in quats])
            u = np.array([b[2] for _, b, _ in quats])
            q0 = np.stack([o[a] for (_, _, o), a in zip(quats, k0, strict=True)])
            q1 = np.stack([o[a] for (_, _, o), a in zip(quats, k1, strict=True)])
            rot[[n for n, _, _ in quats]] = _slerp(q0, q1, u)
        return tr, rot, sc, weights

    def worlds(self, t: float) -> tuple[dict[int, np.ndarray], np.ndarray]:
        """World matrices (4, 4) of every node at time ``t`` seconds, and the morph weights."""
        nodes = self.doc["nodes"]
        tr, rot, sc, weights = self._trs(t)
        local = np.tile(np.eye(4), (len(nodes), 1, 1))
        local[:, :3, :3] = Rotation.from_quat(rot).as_matrix() * sc[:, None, :]
        local[:, :3, 3] = tr
        world: dict[int, np.ndarray] = {}
        stack = [(r, np.eye(4)) for r in self.doc["scenes"][0]["nodes"]]
        while stack:
            i, parent = stack.pop()
            world[i] = parent @ local[i]
            stack.extend((c, world[i]) for c in nodes[i].get("children", []))
        return world, weights

    def skinned(self, t: float, readers: tuple[int | None, ...] = (None,)) -> list[np.ndarray]:
        """The mesh (V, 3) at ``t`` seconds for each reader: ``None`` skins by all sets, ``n``
        by the first ``n`` JOINTS/WEIGHTS sets with their weights renormalised."""
        world, weights = self.worlds(t)
        pos = self.pos.copy()
        for e, target in enumerate(self.targets):
            pos += weights[e] * target
        joint_mats = np.stack([world[n] for n in self.skin_joints]) @ self.ibm
        homo = np.concatenate([pos, np.ones((len(pos), 1))], axis=1)
        per_set = []
        for jn, wt in self.sets:
            moved = np.zeros_like(pos)
            for k in range(4):
                moved += wt[:, k : k + 1] * np.einsum("vab,vb->va", joint_mats[jn[:, k], :3], homo)
            per_set.append((moved, wt.sum(axis=1, keepdims=True)))
        out = []
        for sets in readers:
            use = per_set if sets is None else per_set[:sets]
            result = sum(m for m, _ in use)
            total = sum(w for _, w in use)
            out.append(result if sets is None else result / total)
        return out


def node_worlds(doc: dict, blob: bytes, t: float) -> tuple[dict[int, np.ndarray], np.ndarray]:
    """World matrices (4, 4) of every node at time ``t`` seconds, and the morph weights."""
    return Player(doc, blob).worlds(t)


def skinned_vertices(doc: dict, blob: bytes, t: float, sets: int | None = None) -> np.ndarray:
    """The mesh (V, 3) at ``t`` seconds: morphs, then skinning by all sets (``sets`` None)
    or by the first ``sets`` JOINTS/WEIGHTS sets with their weights renormalised."""
    return Player(doc, blob).skinned(t, (sets,))[0]


def key_times(doc: dict, blob: bytes) -> np.ndarray:
    """The animation's key times (K,) seconds."""
    anim = doc["animations"][0]
    return accessor(doc, blob, anim["samplers"][0]["input"])[:, 0].astype(float)
