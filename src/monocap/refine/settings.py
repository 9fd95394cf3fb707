"""refine's settings: every option that changes its results (all fingerprinted)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from monocap.fit.frame import FitSettings
from monocap.refine.pairs import PairSettings
from monocap.refine.window import WindowWeights


@dataclass(frozen=True)
class RefineSettings:
    """Options of ``monocap refine`` (docs/refine.md explains each choice).

    ``chunk`` frames are solved as one window, with ``overlap`` frames of context on each
    side (read and solved, not written), so a chunk depends only on its own and its
    context's inputs: chunks run as separate jobs (shards are cut at chunk boundaries) and
    give the bytes of one run, and memory stays flat in the video's length.
    ``n_vertices`` surface vertices (farthest-point sampled) carry the texture term;
    ``min_tracked`` correspondences a pair needs to enter the objective; ``max_jump``
    body boxes the projected root may move in one frame before the frames count as two
    people (no smoothing joins them); ``pof_source`` and ``pose_prior`` for fit results
    that do not record theirs (older ones; the fit's defaults): the window's POF and prior
    terms are the fit's, so refine does not pull the pose toward other directions;
    ``hand_*`` / ``face_*`` the velocity and acceleration weights of the finger and
    expression smoothing (:mod:`monocap.refine.smooth`).
    """

    chunk: int = 32
    overlap: int = 8
    n_vertices: int = 800
    min_tracked: int = 30
    max_jump: float = 0.5  # a person switch: the root moves this many body boxes in a frame
    segmentation: bool = True
    pof_source: str = FitSettings().pof_source
    pose_prior: str = FitSettings().pose_prior
    hand_velocity: float = 2.0
    hand_accel: float = 20.0
    face_velocity: float = 2.0
    face_accel: float = 20.0
    pairs: PairSettings = field(default_factory=PairSettings)
    weights: WindowWeights = field(default_factory=WindowWeights)

    def to_dict(self) -> dict:
        return asdict(self)
