"""Binary glTF 2.0 (``.glb``): one skinned mesh, its skeleton, morph targets and an animation.

What the file holds (Y-up metres, subject facing +Z, see :mod:`monocap.export.rig`):

- nodes 0..J-1: the model's joints (rest offsets from the fitted shape, identity rest
  rotations, names made safe for three.js: ``wrist_L``), node J (``capture``): the mesh,
  parent of the root joint (so that Blender makes it the armature and the mesh its child,
  with no empty left behind), bound to the joints by a skin whose inverse bind matrices undo
  the rest heads; by default also helper joints (three nodes each, after the camera, and
  joint copies: :mod:`monocap.export.helpers`) so that JOINTS_0 / WEIGHTS_0 alone are a
  four-influence skinning and all sets together the model's exact one; with ``helpers``
  False all the model's influences as they are, largest first; with ``max_influences``
  the best that many per vertex (:mod:`monocap.export.influences`), no helpers;
- the mesh split at UV seams (TEXCOORD_0, v down as glTF wants), normals, and one morph
  target per expression channel (the 52 ARKit names in ``mesh.extras.targetNames``), stored
  as sparse accessors since each moves only face vertices;
- one animation: per-joint rotations, the root's translation and the morph weights, keyed at
  ``(frame - first frame) / fps`` seconds, so gaps in a sequence are gaps in time that
  players interpolate across;
- the capture camera (node J+1, from the work directory's intrinsics), so the scene can be
  seen through it.
"""

from __future__ import annotations

import io
import json
import logging
import struct
from dataclasses import dataclass, field
from typing import Any, BinaryIO

import cv2
import numpy as np

from monocap import __version__
from monocap.body import BodyModel, rest_vertices
from monocap.export import helpers
from monocap.export.influences import fit_influences, training_poses
from monocap.export.mesh import SplitMesh, split_at_seams
from monocap.export.rig import RigMotion, quaternions_xyzw, rig_motion, sample_times, to_y_up
from monocap.render import vertex_normals

log = logging.getLogger(__name__)

FLOAT, UBYTE, SHORT, USHORT, UINT = 5126, 5121, 5122, 5123, 5125
ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963
_NP = {FLOAT: np.float32, UBYTE: np.uint8, SHORT: np.int16, USHORT: np.uint16, UINT: np.uint32}
# The helpers' rotation keys are normalised 16-bit integers (glTF allows them for rotation
# outputs; three.js and Blender read them): half the bytes of floats, and a rotation off
# by at most about 6e-5 rad (a few hundredths of a millimetre at a helper's vertices).
# The joints' rotations stay floats: errors there add up along the chains.
QUANTIZED_HELPER_CHANNELS = frozenset({"turn", "axes", "inner"})
_SHORT_MAX = 32767
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}
_MAGIC, _JSON, _BIN = 0x46546C67, 0x4E4F534A, 0x004E4942
SKIN_COLOR = [0.80, 0.62, 0.52, 1.0]
MESH_NODE, MESH_NAME, CAMERA_NAME = "capture", "body", "capture_camera"
# Helper joints' node names (docs/export.md): the skin joint, its scaled parent, joint copies.
HELPER_PREFIX = "helper_"
# Helper keys per key interval by default (GlbContent.helper_keys): chosen on the CMU
# validation takes between keys (tools/influence_error.py --between --validation): 1 key
# left the helpers up to 3.5 mm off the interpolated joints' skinning at 30 fps, 2 keep
# them within 1.3 mm (docs/export.md).
HELPER_KEYS = 2
# Capture frames the fitted influences are fitted on besides the generic poses (evenly spaced).
FIT_FRAMES = 64


@dataclass
class _Builder:
    """Accumulates buffer views and accessors into one binary buffer (4-byte aligned)."""

    blob: bytearray = field(default_factory=bytearray)
    views: list[dict[str, Any]] = field(default_factory=list)
    accessors: list[dict[str, Any]] = field(default_factory=list)
    # Views whose bytes come after the blob (the baked helpers, written as they are baked),
    # with offsets relative to the blob's end until finish().
    deferred: list[int] = field(default_factory=list)
    deferred_size: int = 0

    def view(self, data: bytes, target: int | None = None) -> int:
        self.blob.extend(b"\0" * (-len(self.blob) % 4))
        view: dict[str, Any] = {"buffer": 0, "byteOffset": len(self.blob), "byteLength": len(data)}
        if target is not None:
            view["target"] = target
        self.blob.extend(data)
        self.views.append(view)
        return len(self.views) - 1

    def accessor(
        self,
        array: np.ndarray,
        kind: str,
        component: int,
        target: int | None = None,
        minmax: bool = False,
    ) -> int:
        arr = np.ascontiguousarray(
            np.asarray(array).reshape(-1, _WIDTH[kind]), dtype=_NP[component]
        )
        acc: dict[str, Any] = {
            "bufferView": self.view(arr.tobytes(), target),
            "componentType": component,
            "count": int(len(arr)),
            "type": kind,
        }
        if minmax:
            acc["min"] = [float(x) for x in arr.min(axis=0)]
            acc["max"] = [float(x) for x in arr.max(axis=0)]
        self.accessors.append(acc)
        return len(self.accessors) - 1

    def later(self, count: int, kind: str, component: int = FLOAT) -> tuple[int, int]:
        """A float (or normalised ``SHORT``) accessor of ``count`` ``kind`` elements whose
        bytes are written after the blob (:meth:`finish`, then the writer): its index and its
        view's."""
        nbytes = np.dtype(_NP[component]).itemsize * _WIDTH[kind] * count
        self.deferred_size += -self.deferred_size % 4
        self.views.append({"buffer": 0, "byteOffset": self.deferred_size, "byteLength": nbytes})
        self.deferred_size += nbytes
        self.deferred.append(len(self.views) - 1)
        acc: dict[str, Any] = {
            "bufferView": len(self.views) - 1,
            "componentType": component,
            "count": int(count),
            "type": kind,
        }
        if component != FLOAT:
            acc["normalized"] = True
        self.accessors.append(acc)
        return len(self.accessors) - 1, len(self.views) - 1

    def finish(self) -> int:
        """Place the deferred views after the blob; the buffer's length in bytes."""
        self.blob.extend(b"\0" * (-len(self.blob) % 4))
        for v in self.deferred:
            self.views[v]["byteOffset"] += len(self.blob)
        self.deferred = []
        return len(self.blob) + self.deferred_size

    def sparse_vec3(self, count: int, indices: np.ndarray, values: np.ndarray) -> int:
        """A VEC3 float accessor that is zero except ``values`` (n, 3) at ``indices`` (n,)."""
        values = np.asarray(values, np.float32).reshape(-1, 3)
        lo = values.min(axis=0) if len(values) else np.zeros(3, np.float32)
        hi = values.max(axis=0) if len(values) else np.zeros(3, np.float32)
        if len(values) < count:  # the untouched vertices are zeros
            lo, hi = np.minimum(lo, 0.0), np.maximum(hi, 0.0)
        acc: dict[str, Any] = {
            "componentType": FLOAT,
            "count": int(count),
            "type": "VEC3",
            "min": [float(x) for x in lo],
            "max": [float(x) for x in hi],
        }
        if len(values):
            itype = USHORT if count <= 65535 else UINT
            idx = np.asarray(indices, _NP[itype])
            acc["sparse"] = {
                "count": int(len(idx)),
                "indices": {"bufferView": self.view(idx.tobytes()), "componentType": itype},
                "values": {"bufferView": self.view(values.tobytes())},
            }
        self.accessors.append(acc)
        return len(self.accessors) - 1


def base_color_png(size: int = 8) -> bytes:
    """A plain skin-coloured texture: it makes the UVs part of the material, so a user can
    swap in a texture (e.g. one extracted by refine) without touching the mesh."""
    rgb = np.round(np.asarray(SKIN_COLOR[:3]) * 255).astype(np.uint8)
    ok, png = cv2.imencode(".png", np.tile(rgb[::-1], (size, size, 1)))
    if not ok:
        raise RuntimeError("OpenCV could not encode a PNG")
    return png.tobytes()


def skin_sets(index: np.ndarray, weight: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Influences ``(V, k)`` sorted strongest first and padded to ``(V, 4n)``, sums = 1."""
    order = np.argsort(-weight, axis=1, kind="stable")
    idx = np.take_along_axis(index, order, axis=1)
    w = np.take_along_axis(weight, order, axis=1).astype(np.float64)
    pad = -idx.shape[1] % 4
    idx = np.pad(idx, ((0, 0), (0, pad)))
    w = np.pad(w, ((0, 0), (0, pad)))
    w = w / w.sum(axis=1, keepdims=True)
    idx = np.where(w > 0, idx, 0)  # unused slots point at joint 0 with weight 0
    return idx, w


@dataclass(frozen=True)
class GlbContent:
    """What goes into a glb besides the model: the motion, its morph weights (F, E)."""

    motion: RigMotion
    morph_weights: np.ndarray
    phi: np.ndarray
    extras: dict[str, Any]
    # The capture camera as (yfov radians, aspect W/H), or None for no camera node.
    camera: tuple[float, float] | None = None
    # Skinning influences kept per vertex (None: all the model has).
    max_influences: int | None = None
    # The capture's poses theta (F, J, 3), used with max_influences: the fitted weights are
    # fitted on (up to FIT_FRAMES of) them as well as on the generic pose set.
    theta: np.ndarray | None = None
    # Without max_influences: helper joints, so that set 0 alone is a good four-influence
    # skinning (monocap.export.helpers); False writes the model's influences as they are.
    helpers: bool = True
    # With max_influences of at least four: the four influences through helper joints
    # (their set 0 alone, exact blends, no other sets) instead of the best of the vertex's
    # own joints; what the FBX for readers of four influences (Unity at 4 bones) carries.
    helper_four: bool = False
    # Helper keys per key interval (1: at the keys only): players interpolate each helper
    # node on its own, so keys between the joints' keys (where the helpers are baked from
    # the joints as players interpolate them) keep the helpers on the blend there too.
    helper_keys: int = HELPER_KEYS


def glb_bytes(model: BodyModel, content: GlbContent) -> bytes:
    """The complete ``.glb`` file for ``content`` (see the module docstring)."""
    out = io.BytesIO()
    write_glb(out, model, content)
    return out.getvalue()


def write_glb(stream: BinaryIO, model: BodyModel, content: GlbContent) -> None:
    """Write the ``.glb`` of ``content`` to the seekable binary ``stream`` (from its start).

    The helper joints' animation is baked :data:`helpers.BAKE_CHUNK` frames at a time and
    written as it is baked, so the memory this takes beyond the file's other parts does not
    grow with the capture's length. Where a helper's blend collapses in some frame, the
    stream is rewritten with the plain influences and a warning says so.
    """
    start = stream.tell()
    try:
        _write(stream, model, content, content.helpers)
    except helpers.BlendCollapse as err:
        log.warning("%s: writing the model's influences without helper joints", err)
        stream.seek(start)
        stream.truncate()
        _write(stream, model, content, False)


def _write(stream: BinaryIO, model: BodyModel, content: GlbContent, use_helpers: bool) -> None:
    b = _Builder()
    split = split_at_seams(model)
    skinning = _skinning(model, content, use_helpers)
    n_j = model.n_joints
    n_skin = n_j + len(skinning.coeff) + len(skinning.copies)
    prim = _primitive(b, model, split, content.phi, (skinning.index, skinning.weight), n_skin)
    names = list(model.expr_names)
    mesh: dict[str, Any] = {"name": MESH_NAME, "primitives": [prim]}
    if names:
        prim["targets"] = _morph_targets(b, model, split)
        mesh["weights"] = [0.0] * len(names)
        mesh["extras"] = {"targetNames": names}
    motion = content.motion
    kids = motion.children
    nodes: list[dict[str, Any]] = []
    for j in range(n_j):
        node: dict[str, Any] = {
            "name": motion.names[j],
            "translation": [float(x) for x in motion.offsets[j]],
        }
        if kids[j]:
            node["children"] = list(kids[j])
        nodes.append(node)
    root = int(np.flatnonzero(motion.parents < 0)[0])
    nodes.append({"name": MESH_NODE, "mesh": 0, "skin": 0, "children": [root]})
    scene_nodes = [n_j]
    cameras = []
    if content.camera is not None:
        # The exported axes are the capture camera's turned about x by a half turn, so the
        # camera sits at the origin looking down -Z with +Y up: glTF's own camera convention.
        yfov, aspect = content.camera
        cameras = [
            {
                "name": CAMERA_NAME,
                "type": "perspective",
                "perspective": {"yfov": float(yfov), "aspectRatio": float(aspect), "znear": 0.01},
            }
        ]
        nodes.append({"name": CAMERA_NAME, "camera": 0})
        scene_nodes.append(len(nodes) - 1)
    joint_nodes, bind_points, pairs = _helper_nodes(nodes, motion, skinning)
    ibm = np.tile(np.eye(4), (len(joint_nodes), 1, 1))
    ibm[:, :3, 3] = -bind_points
    skin = {
        "name": "skeleton",
        "joints": joint_nodes,
        "skeleton": root,
        "inverseBindMatrices": b.accessor(np.transpose(ibm, (0, 2, 1)), "MAT4", FLOAT),
    }
    doc: dict[str, Any] = {
        "asset": {
            "version": "2.0",
            "generator": f"monocap {__version__}",
            "extras": content.extras,
        },
        "scene": 0,
        # Blender's importer makes scene extras custom properties of its scene: the rate
        # to set (Output Properties > Frame Rate) before importing, since it keys glTF
        # seconds at the scene's own rate.
        "scenes": [{"name": "capture", "nodes": scene_nodes, "extras": _scene_extras(content)}],
        "nodes": nodes,
        "meshes": [mesh],
        "skins": [skin],
        "materials": [
            {
                "name": "skin",
                "pbrMetallicRoughness": {
                    "baseColorTexture": {"index": 0, "texCoord": 0},
                    "metallicFactor": 0.0,
                    "roughnessFactor": 0.7,
                },
            }
        ],
        "textures": [{"sampler": 0, "source": 0}],
        "samplers": [{}],
        "images": [
            {"name": "skin", "mimeType": "image/png", "bufferView": b.view(base_color_png())}
        ],
    }
    animation, later = _animation(b, motion, content.morph_weights, root, n_j, skinning, pairs)
    doc["animations"] = [animation]
    if cameras:
        doc["cameras"] = cameras
    doc["accessors"], doc["bufferViews"] = b.accessors, b.views
    n_bin = b.finish()
    doc["buffers"] = [{"byteLength": n_bin}]
    begin = stream.tell()
    head = _head(doc, n_bin)
    stream.write(head)
    stream.write(b.blob)
    if later:
        _write_helpers(stream, begin + len(head), b, skinning, motion, later)
    stream.seek(begin + len(head) + n_bin)


def _write_helpers(
    stream: BinaryIO,
    bin_start: int,
    b: _Builder,
    sk: _Skinning,
    motion: RigMotion,
    later: list[tuple[str, int, int]],
) -> None:
    """Bake the helpers chunk by chunk and write each chunk's keys into the deferred views
    ``later`` ((field, helper, view) per channel) of the buffer starting at ``bin_start``."""
    for part, chunk in helpers.bake_chunks(sk.coeff, sk.rest, motion, per_key=sk.per_key):
        arrays = {
            "translation": chunk.translation,
            "turn": chunk.turn,
            "axes": chunk.axes,
            "scale": chunk.scale,
            "inner": chunk.inner(),
        }
        for name, h, view in later:
            values = np.ascontiguousarray(arrays[name][:, h], np.float32)
            if name in QUANTIZED_HELPER_CHANNELS:
                values = quantize_unit(values)
            stream.seek(bin_start + b.views[view]["byteOffset"] + part.start * values[0].nbytes)
            stream.write(values.tobytes())


def quantize_unit(values: np.ndarray) -> np.ndarray:
    """Components in [-1, 1] as glTF's normalised signed shorts (``c / 32767``), nearest."""
    return np.round(np.clip(values, -1.0, 1.0) * _SHORT_MAX).astype(np.int16)


def _scene_extras(content: GlbContent) -> dict[str, Any]:
    info = content.extras.get("monocap", {})
    out: dict[str, Any] = {}
    if "fps" in info:
        out["monocap_fps"] = info["fps"]
    return out


@dataclass(frozen=True)
class _Skinning:
    """The primitive's influences ``index`` / ``weight`` (V, 4n) over the skin's joints
    (the model's J, then ``coeff``'s H helpers, then ``copies``' copy joints), the helpers'
    blend coefficients ``coeff`` (H, J) and rest anchors ``rest`` (H, 3) Y-up metres, and
    their baked motion (None without helpers)."""

    index: np.ndarray
    weight: np.ndarray
    coeff: np.ndarray
    rest: np.ndarray
    copies: np.ndarray
    parent: np.ndarray | None
    per_key: int = 1


def helper_four_applies(model: BodyModel, max_influences: int | None) -> bool:
    """Whether ``helper_four`` content with ``max_influences`` skins through helper joints
    (at least four influences, fewer than the model's most), unless their bake fails."""
    if max_influences is None:
        return False
    most = int((model.skin_weight > 0).sum(axis=1).max())
    return helpers.N_INFLUENCES <= max_influences < most


def _skinning(model: BodyModel, content: GlbContent, use_helpers: bool) -> _Skinning:
    """All the model's influences, fitted ones (``max_influences``), or helpers and layers."""
    none = np.zeros((0, model.n_joints)), np.zeros((0, 3)), np.zeros(0, np.int64), None
    limit = content.max_influences
    if limit is None and use_helpers:
        found = _with_helpers(model, content, four_only=False)
        if found is not None:
            return found
    if limit is None or limit >= int((model.skin_weight > 0).sum(axis=1).max()):
        return _Skinning(*skin_sets(model.skin_index, model.skin_weight), *none)
    if use_helpers and content.helper_four and helper_four_applies(model, limit):
        found = _with_helpers(model, content, four_only=True)
        if found is not None:
            return found
    poses = None
    if content.theta is not None and len(content.theta):
        pick = np.unique(np.linspace(0, len(content.theta) - 1, FIT_FRAMES).round().astype(int))
        poses = np.concatenate([np.asarray(content.theta, float)[pick], training_poses(model)])
    inf = fit_influences(model, content.phi, limit, poses)
    return _Skinning(*skin_sets(inf.index, inf.weight), *none)


def _with_helpers(model: BodyModel, content: GlbContent, four_only: bool) -> _Skinning | None:
    """Helper joints (baked for the motion as the file is written) and the layered sets,
    or (``four_only``) their four influences alone; None where there is no vertex with more
    than four influences."""
    fit = helpers.helper_table(model)
    if not len(fit.coeff):
        return None
    anchors = to_y_up(rest_vertices(model, content.phi))[fit.anchor]
    n_p = len(training_poses(model))
    poses = rig_motion(
        model, training_poses(model), np.zeros((n_p, 3)), content.phi, np.arange(n_p, dtype=float)
    )
    rest = helpers.pivots(fit.coeff, anchors, poses)
    parent = helpers.helper_parents(fit.coeff)
    if four_only:
        none = np.zeros(0, np.int64)
        return _Skinning(fit.index, fit.weight, fit.coeff, rest, none, parent, content.helper_keys)
    layers = helpers.layered(fit, model.skin_index, model.skin_weight)
    return _Skinning(
        layers.index, layers.weight, fit.coeff, rest, layers.copies, parent, content.helper_keys
    )


def _helper_nodes(
    nodes: list[dict[str, Any]], motion: RigMotion, sk: _Skinning
) -> tuple[list[int], np.ndarray, list[tuple[int, int, int]]]:
    """Append the helper and copy nodes; the skin's joint nodes, their bind points (n, 3)
    and each helper's (outer, inner) node.

    Helper h is three nodes (:class:`helpers.HelperMotion`): ``helper_NNN_turn`` (child of
    the joint its blend leans on most, animated translation and rotation),
    ``helper_NNN_scale`` (its child, animated rotation and scale) and ``helper_NNN`` (its
    child, animated rotation; the skin joint, with the blend in ``extras.monocap_blend``); a
    copy of joint j is ``helper_copy_<name>``, a child of j with no transform. ``pairs``:
    each helper's (turn, scale, skin joint) nodes.
    """
    n_j = len(motion.names)
    joints = list(range(n_j))
    points = [motion.rest_heads]
    pairs: list[tuple[int, int, int]] = []
    if sk.parent is not None:
        for h, p in enumerate(sk.parent):
            outer, middle, inner = len(nodes), len(nodes) + 1, len(nodes) + 2
            blend = {motion.names[j]: float(sk.coeff[h, j]) for j in np.flatnonzero(sk.coeff[h])}
            nodes.append(
                {
                    "name": f"{HELPER_PREFIX}{h:03d}_turn",
                    "translation": [float(x) for x in sk.rest[h] - motion.rest_heads[p]],
                    "children": [middle],
                }
            )
            nodes.append({"name": f"{HELPER_PREFIX}{h:03d}_scale", "children": [inner]})
            nodes.append({"name": f"{HELPER_PREFIX}{h:03d}", "extras": {"monocap_blend": blend}})
            nodes[int(p)].setdefault("children", []).append(outer)
            joints.append(inner)
            pairs.append((outer, middle, inner))
        points.append(sk.rest)
    for j in sk.copies:
        nodes.append({"name": f"{HELPER_PREFIX}copy_{motion.names[j]}"})
        nodes[int(j)].setdefault("children", []).append(len(nodes) - 1)
        joints.append(len(nodes) - 1)
    points.append(motion.rest_heads[sk.copies])
    return joints, np.concatenate(points), pairs


def _primitive(
    b: _Builder,
    model: BodyModel,
    split: SplitMesh,
    phi: np.ndarray,
    influences: tuple[np.ndarray, np.ndarray],
    n_skin: int,
) -> dict[str, Any]:
    rest = to_y_up(rest_vertices(model, phi))
    normals = vertex_normals(rest, model.faces)
    norm = np.linalg.norm(normals, axis=1, keepdims=True)
    # Unreferenced or degenerate vertices have no normal; glTF wants unit length anyway.
    normals = np.where(norm > 1e-12, normals / np.maximum(norm, 1e-12), [0.0, 1.0, 0.0])
    src = split.source
    attrs: dict[str, int] = {
        "POSITION": b.accessor(rest[src], "VEC3", FLOAT, ARRAY_BUFFER, minmax=True),
        "NORMAL": b.accessor(normals[src], "VEC3", FLOAT, ARRAY_BUFFER),
        "TEXCOORD_0": b.accessor(
            np.stack([split.uv[:, 0], 1.0 - split.uv[:, 1]], 1), "VEC2", FLOAT, ARRAY_BUFFER
        ),
    }
    idx, w = influences
    jtype = UBYTE if n_skin <= 256 else USHORT
    for s in range(idx.shape[1] // 4):
        cols = slice(4 * s, 4 * s + 4)
        attrs[f"JOINTS_{s}"] = b.accessor(idx[src, cols], "VEC4", jtype, ARRAY_BUFFER)
        attrs[f"WEIGHTS_{s}"] = b.accessor(w[src, cols], "VEC4", FLOAT, ARRAY_BUFFER)
    itype = USHORT if len(src) <= 65535 else UINT
    faces = b.accessor(split.faces.reshape(-1), "SCALAR", itype, ELEMENT_ARRAY_BUFFER)
    return {"attributes": attrs, "indices": faces, "material": 0, "mode": 4}


def _morph_targets(b: _Builder, model: BodyModel, split: SplitMesh) -> list[dict[str, int]]:
    row = np.full(model.n_vertices, -1, np.int64)
    row[model.expr_vertices] = np.arange(len(model.expr_vertices))
    rows = row[split.source]
    moved = np.flatnonzero(rows >= 0)
    basis = model.expr_basis[rows[moved]]  # (n, 3, E) metres per unit weight
    targets = []
    for e in range(model.n_expr):
        disp = to_y_up(basis[:, :, e])
        nz = np.flatnonzero(np.abs(disp).max(axis=1) > 0)
        targets.append({"POSITION": b.sparse_vec3(len(split.source), moved[nz], disp[nz])})
    return targets


def _animation(
    b: _Builder,
    motion: RigMotion,
    weights: np.ndarray,
    root: int,
    n_j: int,
    sk: _Skinning,
    pairs: list[tuple[int, int, int]],
) -> tuple[dict[str, Any], list[tuple[str, int, int]]]:
    """The animation, and its helper channels whose keys are written later: (field of
    :class:`helpers.HelperMotion`, helper, buffer view) each."""
    times = b.accessor(motion.times, "SCALAR", FLOAT, minmax=True)
    samplers: list[dict[str, Any]] = []
    channels: list[dict[str, Any]] = []

    def add(output: int, node: int, path: str, keys: int = times) -> None:
        samplers.append({"input": keys, "output": output, "interpolation": "LINEAR"})
        channels.append({"sampler": len(samplers) - 1, "target": {"node": node, "path": path}})

    add(b.accessor(motion.root_positions, "VEC3", FLOAT), root, "translation")
    for j in range(n_j):
        add(b.accessor(quaternions_xyzw(motion.rotations[:, j]), "VEC4", FLOAT), j, "rotation")
    if weights.size:
        add(b.accessor(weights.reshape(-1), "SCALAR", FLOAT), n_j, "weights")
    later: list[tuple[str, int, int]] = []
    helper_times = sample_times(motion.times, sk.per_key)
    n_f = len(helper_times)
    helper_keys = times
    if pairs and sk.per_key > 1:
        helper_keys = b.accessor(helper_times, "SCALAR", FLOAT, minmax=True)
    for h, nodes in enumerate(pairs):
        for name, node, path, kind in (
            ("translation", nodes[0], "translation", "VEC3"),
            ("turn", nodes[0], "rotation", "VEC4"),
            ("axes", nodes[1], "rotation", "VEC4"),
            ("scale", nodes[1], "scale", "VEC3"),
            ("inner", nodes[2], "rotation", "VEC4"),
        ):
            short = name in QUANTIZED_HELPER_CHANNELS
            acc, view = b.later(n_f, kind, SHORT if short else FLOAT)
            add(acc, node, path, helper_keys)
            later.append((name, h, view))
    return {"name": "capture", "samplers": samplers, "channels": channels}, later


def pack_glb(doc: dict[str, Any], blob: bytes) -> bytes:
    """The GLB container: 12-byte header, JSON chunk (space-padded), BIN chunk (zero-padded)."""
    blob = blob + b"\0" * (-len(blob) % 4)
    return _head(doc, len(blob)) + blob


def _head(doc: dict[str, Any], n_bin: int) -> bytes:
    """Everything of a GLB before its ``n_bin`` (a multiple of 4) bytes of BIN data: the
    12-byte header, the JSON chunk (space-padded), the BIN chunk's own header."""
    text = json.dumps(doc, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    total = 12 + 8 + len(text) + 8 + n_bin
    return b"".join(
        [
            struct.pack("<III", _MAGIC, 2, total),
            struct.pack("<II", len(text), _JSON),
            text,
            struct.pack("<II", n_bin, _BIN),
        ]
    )


def read_glb(data: bytes) -> tuple[dict[str, Any], bytes]:
    """Split a GLB into its JSON document and binary chunk (for checks and tests)."""
    magic, version, total = struct.unpack_from("<III", data, 0)
    if magic != _MAGIC or version != 2 or total != len(data):
        raise ValueError("not a glTF 2.0 binary file")
    n_json, kind = struct.unpack_from("<II", data, 12)
    if kind != _JSON:
        raise ValueError("GLB's first chunk is not JSON")
    doc = json.loads(data[20 : 20 + n_json])
    off = 20 + n_json
    blob = b""
    if off < len(data):
        n_bin, kind = struct.unpack_from("<II", data, off)
        blob = data[off + 8 : off + 8 + n_bin] if kind == _BIN else b""
    return doc, blob
