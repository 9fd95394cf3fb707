"""Exports of a capture: glTF, BVH, per-frame meshes, Live Link Face CSV, JSON / NPZ.

Public API:

- ``load_sequence(work, stage, frames=None) -> StageSequence`` (:mod:`.sequence`): a
  stage's per-frame files stacked ``(F, ...)`` with the frames present and the gaps;
  ``pick_stage(work, None)`` picks refine, else fit; ``parse_frame_range("A:B")``.
- ``export_work(work_dir, target, model, stage=None, frames=None, fps=None) -> ExportResult``
  (:mod:`.target`): the format comes from ``target``'s extension.
- The pieces, for other callers: ``rig.rig_motion`` (local rotations in Y-up axes),
  ``bvh.bvh_text``, ``glb.glb_bytes`` / ``glb.read_glb``, ``mesh.split_at_seams``,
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
