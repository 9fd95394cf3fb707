"""FBX (Autodesk) through Blender's own exporter: skinned mesh, 52 shape keys, skeleton, motion.

FBX is a closed format whose only complete writers are Autodesk's SDK and Blender's
exporter, so monocap does not write it itself: with the optional ``bpy`` module (Blender as
a Python module, ``pip install 'monocap[blender]'``, Python 3.11) it builds the ``.glb``
(:mod:`monocap.export.glb`), imports it into an empty Blender scene whose frame rate is the
capture's, and lets ``bpy.ops.export_scene.fbx`` write the file:

- armature object ``capture`` with the 104 bones (exported names, ``wrist_L``), the mesh
  ``body`` skinned by all its influences, with 52 shape keys named as ARKit's blendshapes,
  and the capture camera; with ``max_influences`` of four or more (below the model's),
  also the helper joints as bones (:mod:`monocap.export.helpers`) and each vertex skinned
  by its four influences through them, for readers of four (Unity at 4 bones); fewer, the
  best that many of the vertex's own joints;
- the animation baked at every frame from the first to the last exported one (FBX keys
  frames, so gaps are interpolated, as in BVH), no key reduction; with the helper bones
  twice per frame (:data:`HELPER_KEYS`), so that they stay on their blends between frames;
- FBX axes -Z forward, Y up, metres with unit scale applied (what Unity and Unreal read
  without settings), no leaf bones; the frame rate is the file's time mode, which Blender's
  FBX importer and the engines apply.

Without bpy, :func:`require_bpy` raises :class:`MissingExtra` (exit code 16) with the
command that installs it.
"""

from __future__ import annotations

import contextlib
import importlib
import logging
import os
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType

from monocap.errors import MissingExtra

log = logging.getLogger(__name__)

INSTALL_HINT = "pip install 'monocap[blender]' (Blender's bpy module, needs Python 3.11)"

# Keys per frame of the FBX with helper bones (``--max-influences 4``): Blender's importer,
# like the engines, interpolates each bone's curves on its own, so the helpers are keyed
# half-way between frames as well (baked there from the joints as players interpolate
# them), which keeps them on their blends between frames. Chosen on the CMU validation
# takes through Blender (tools/influence_error.py --fbx --validation --helper-keys 1,2):
# keyed once, 3.5 mm off between frames; twice, 1.3 mm (docs/export.md).
HELPER_KEYS = 2


def require_bpy() -> ModuleType:
    """The ``bpy`` module, or MissingExtra with how to install it."""
    try:
        return importlib.import_module("bpy")
    except ImportError as err:
        raise MissingExtra(
            f"FBX export needs Blender's bpy module, which is not installed: {INSTALL_HINT}"
        ) from err


@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Blender's add-ons print progress to the C-level stdout: keep it off the terminal."""
    sys.stdout.flush()
    saved = os.dup(1)
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 1)
        try:
            yield
        finally:
            sys.stdout.flush()
            os.dup2(saved, 1)
            os.close(saved)
            sink.seek(0)
            log.debug("blender: %s", sink.read().decode(errors="replace")[-4000:])


def set_scene_rate(scene, fps: float) -> None:
    """Blender's frame rate is ``fps / fps_base`` with an integer ``fps``."""
    scene.render.fps = max(1, round(fps))
    scene.render.fps_base = scene.render.fps / fps


def glb_to_fbx(
    glb: bytes, target: Path, fps: float, n_frames: int, keys_per_frame: int = 1
) -> None:
    """Write ``target`` from the ``.glb`` bytes of a capture at ``fps`` spanning ``n_frames``
    frames (first to last exported, gaps included), its animation baked ``keys_per_frame``
    times per frame (the file's time mode stays ``fps``; :data:`HELPER_KEYS` where the
    ``.glb`` keys its helpers as often)."""
    if keys_per_frame < 1:
        raise ValueError(f"keys_per_frame must be at least 1, got {keys_per_frame}")
    bpy = require_bpy()
    with tempfile.TemporaryDirectory() as tmp, _quiet_stdout():
        src = Path(tmp) / "capture.glb"
        src.write_bytes(glb)
        bpy.ops.wm.read_factory_settings(use_empty=True)
        scene = bpy.context.scene
        # Blender 4.x's glTF importer keys a time t at frame t * fps * fps_base, so during
        # the import fps_base makes that product the capture's rate; then the real base.
        scene.render.fps = max(1, round(fps))
        scene.render.fps_base = fps / scene.render.fps
        # No bone display shape: it would be one more mesh object in the FBX.
        bpy.ops.import_scene.gltf(filepath=str(src), disable_bone_shape=True)
        set_scene_rate(scene, fps)
        scene.frame_start, scene.frame_end = 0, max(0, n_frames - 1)
        bpy.ops.export_scene.fbx(
            filepath=str(target),
            use_selection=False,
            object_types={"ARMATURE", "MESH", "CAMERA"},
            use_mesh_modifiers=False,  # applying the armature modifier would drop shape keys
            mesh_smooth_type="FACE",
            add_leaf_bones=False,
            bake_anim=True,
            bake_anim_use_all_bones=True,
            bake_anim_use_nla_strips=False,
            bake_anim_use_all_actions=False,
            bake_anim_force_startend_keying=True,
            bake_anim_step=1.0 / keys_per_frame,
            bake_anim_simplify_factor=0.0,
            axis_forward="-Z",
            axis_up="Y",
            apply_unit_scale=True,
            apply_scale_options="FBX_SCALE_NONE",
            path_mode="COPY",
            embed_textures=True,
        )
    if not target.is_file():
        raise RuntimeError(f"Blender's FBX exporter wrote no {target}")
    log.info("wrote %s with Blender %s", target, bpy.app.version_string)
