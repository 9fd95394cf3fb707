"""The 2D-to-3D lifting network: body part directions from windows of 2D keypoints.

``normalise`` holds the pure pre/post-processing, ``runtime.Lifter`` the onnxruntime session
of ``monocap/data/lifter.onnx``; docs/lifter.md documents the network's format.
"""

from monocap.lift.runtime import Lifted, Lifter, default_path

__all__ = ["Lifted", "Lifter", "default_path"]
