"""What a pipeline call did: one :class:`StageSummary` per stage, a :class:`RunSummary`."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from monocap.stage import StageReport


@dataclass(frozen=True)
class StageSummary:
    """One stage over one work directory: frame counts, failures, wall time, where it wrote."""

    stage: str
    directory: Path
    selected: int
    computed: int
    skipped: int
    failed: dict[int, str] = field(default_factory=dict)  # frame index -> reason
    seconds: float = 0.0  # wall time of the whole call, models and shape included

    @staticmethod
    def of(report: StageReport, directory: Path, seconds: float) -> StageSummary:
        return StageSummary(
            stage=report.stage,
            directory=directory,
            selected=report.selected,
            computed=report.computed,
            skipped=report.skipped,
            failed=dict(report.failed),
            seconds=seconds,
        )

    @property
    def all_failed(self) -> bool:
        """True when frames failed and none is done (the CLI then exits with code 13)."""
        return bool(self.failed) and self.computed == 0 and self.skipped == 0


@dataclass(frozen=True)
class RunSummary:
    """:func:`monocap.pipeline.run`: the stages it ran, in order (it stops after a stage in
    which every frame failed), and the folder of the last."""

    stages: tuple[StageSummary, ...]

    @property
    def results(self) -> Path:
        return self.stages[-1].directory

    def __getitem__(self, stage: str) -> StageSummary:
        for s in self.stages:
            if s.stage == stage:
                return s
        raise KeyError(stage)
