"""Exports of a capture: glTF, FBX, BVH, per-frame meshes, Live Link Face CSV, JSON / NPZ.

Public API:

- ``load_sequence(work, stage, frames=None) -> StageSequence`` (:mod:`.sequence`): a
  stage's per-frame files stacked ``(F, ...)`` with the frames present and the gaps;
  ``pick_stage(work, None)`` picks refine, else fit; ``parse_frame_range("A:B")``.
- ``export_work(work_dir, target, model, stage=None, frames=None, fps=None,
  max_influences=None, up=None, timecode_start=None, helpers=True) -> ExportResult``
  (:mod:`.target`): the format comes from ``target``'s extension.
- The pieces, for other callers: ``rig.rig_motion`` (local rotations in Y-up axes, names
  made safe by ``rig.export_name``), ``bvh.bvh_text``, ``glb.glb_bytes`` /
  ``glb.read_glb``, ``influences.fit_influences`` (the best N skinning influences per
  vertex), ``helpers.helper_table`` / ``helpers.layered`` / ``helpers.bake`` (the helper
  joints of the default .glb), ``fbx.glb_to_fbx`` (through Blender's bpy), ``mesh.split_at_seams``,
  ``livelink.livelink_csv``, ``data.export_arrays``.

docs/export.md describes every format.
"""

from monocap.export.sequence import (
    FrameRange,
    StageSequence,
    format_ranges,
    load_sequence,
    parse_frame_range,
    pick_stage,
)

__all__ = [
    "FrameRange",
    "StageSequence",
    "format_ranges",
    "load_sequence",
    "parse_frame_range",
    "pick_stage",
]
