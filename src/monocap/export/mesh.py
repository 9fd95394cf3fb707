"""Meshes with UVs for exchange formats, and the per-frame ``.obj`` / ``.ply`` folders.

The model indexes positions and UVs separately (``faces`` into V vertices, ``uv_faces`` into
U texture vertices, seams duplicating texture vertices). OBJ can say that, but glTF and PLY
keep one attribute set per vertex, so :func:`split_at_seams` makes one vertex per distinct
(position, uv) pair. Per-frame meshes are written by trimesh, Y-up or Z-up (:class:`UpAxis`):
Blender's OBJ importer assumes Y up (forward -Z), its PLY importer Z up (forward Y), so each
format's default is the axis its importer expects.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from enum import Enum
from pathlib import Path

import numpy as np
import trimesh

from monocap.body import BodyModel, skin_mesh
from monocap.body.mesh import split_uv_seams
from monocap.export.rig import to_y_up, to_z_up
from monocap.export.sequence import StageSequence
from monocap.io.npz import write_bytes_atomic

log = logging.getLogger(__name__)

MTL_NAME = "body.mtl"


class UpAxis(str, Enum):
    """The vertical axis of per-frame meshes: ``y`` (subject facing +Z) or ``z`` (facing -Y)."""

    y = "y"
    z = "z"


# The axis each format's importers assume (Blender: OBJ Y up, PLY Z up; MeshLab either).
DEFAULT_UP: dict[str, UpAxis] = {"obj": UpAxis.y, "ply": UpAxis.z}


@dataclass(frozen=True)
class SplitMesh:
    """``source`` (V',) int64: model vertex of each split vertex; ``uv`` (V', 2) in [0, 1]
    (v up); ``faces`` (T, 3) int64 into the split vertices, same triangle order as the model."""

    source: np.ndarray
    uv: np.ndarray
    faces: np.ndarray


def split_at_seams(model: BodyModel) -> SplitMesh:
    """One vertex per (model vertex, uv vertex) pair used by a triangle corner."""
    vertex_of, uv_of, faces = split_uv_seams(model.faces, model.uv_faces)
    return SplitMesh(
        source=vertex_of.astype(np.int64),
        uv=model.uv[uv_of].astype(np.float64),
        faces=faces.astype(np.int64),
    )


def frame_vertices(
    model: BodyModel, seq: StageSequence, split: SplitMesh, i: int, up: UpAxis = UpAxis.y
) -> np.ndarray:
    """Posed split vertices ``(V', 3)`` metres of the ``i``-th present frame, ``up`` axes."""
    verts = skin_mesh(model, seq.params(i))
    return (to_z_up(verts) if up is UpAxis.z else to_y_up(verts))[split.source]


def mesh_for_frame(vertices: np.ndarray, split: SplitMesh) -> trimesh.Trimesh:
    """A trimesh with per-vertex UVs; ``process=False`` keeps our vertex order and seams."""
    visual = trimesh.visual.TextureVisuals(uv=split.uv)
    return trimesh.Trimesh(vertices=vertices, faces=split.faces, visual=visual, process=False)


def write_mesh_folder(
    folder: Path, model: BodyModel, seq: StageSequence, suffix: str, up: UpAxis | None = None
) -> list[Path]:
    """Write ``folder/NNNNNN.<suffix>`` for every present frame; returns the paths.

    ``suffix`` is ``"obj"`` or ``"ply"``. OBJ files carry ``vt`` lines, PLY files per-vertex
    ``s``/``t`` texture coordinates (trimesh's exporters). ``up`` defaults to the format's
    :data:`DEFAULT_UP`.
    """
    up = DEFAULT_UP[suffix] if up is None else UpAxis(up)
    split = split_at_seams(model)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for i, index in enumerate(seq.frames):
        mesh = mesh_for_frame(frame_vertices(model, seq, split, i, up), split)
        path = folder / f"{int(index):06d}.{suffix}"
        if suffix == "obj":
            # Every frame shares one material (trimesh's plain default), written once.
            text, extra = trimesh.exchange.obj.export_obj(
                mesh, include_texture=True, return_texture=True, mtl_name=MTL_NAME
            )
            if i == 0:
                for name, blob in extra.items():
                    write_bytes_atomic(folder / name, blob)
            write_bytes_atomic(path, text.encode())
        else:
            write_bytes_atomic(path, trimesh.exchange.ply.export_ply(mesh, encoding="binary"))
        paths.append(path)
    log.info("wrote %d %s files to %s", len(paths), suffix, folder)
    return paths
