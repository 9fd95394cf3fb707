"""User-facing errors and their exit codes.

Everything a user can cause (a wrong path, a bad file, a full disk) raises a subclass of
:class:`MonocapError`; the CLI prints its message as one line on stderr and exits with its
``exit_code``. Any other exception is a bug: the CLI prints it as one line and exits with 70
(``monocap --debug`` shows its traceback). A :class:`FrameError` inside a stage fails only
its frame. The codes are listed in ``docs/cli.md``.
"""

from __future__ import annotations


class MonocapError(Exception):
    """Base class: a problem with the user's input or environment, not a bug."""

    exit_code = 1


class UsageError(MonocapError):
    """Options that contradict each other or have a bad value."""

    exit_code = 2


class SourceNotFound(MonocapError):
    """A path given on the command line does not exist."""

    exit_code = 3


class NoFrames(MonocapError):
    """A directory or glob holds no images, or a frame selection is empty."""

    exit_code = 4


class SourceUnreadable(MonocapError):
    """A video that OpenCV cannot open or decode."""

    exit_code = 5


class WorkDirMismatch(MonocapError):
    """The work directory was made from another source (rerun with --force)."""

    exit_code = 6


class PermissionDenied(MonocapError):
    """A file or directory cannot be read or written for lack of permission."""

    exit_code = 7


class DiskFull(MonocapError):
    """No space left on the device while writing results."""

    exit_code = 8


class ModelsMissing(MonocapError):
    """A stage needs the default networks and they have not been fetched."""

    exit_code = 9


class BadModelFile(MonocapError):
    """A model file is corrupt, truncated, of the wrong version, or unsupported."""

    exit_code = 10


class StageInputMissing(MonocapError):
    """A stage needs the output of an earlier stage that is not in the work directory."""

    exit_code = 11


class Incomplete(MonocapError):
    """Reported by ``monocap status`` while frames are missing (for scripts)."""

    exit_code = 12


class FrameError(MonocapError):
    """One frame cannot be processed (unreadable image, no usable input): recorded, run goes on."""

    exit_code = 13


class DownloadFailed(MonocapError):
    """A download (``monocap models fetch``) failed: no network, no pip, or the index refused."""

    exit_code = 14


class BadGroundTruth(MonocapError):
    """A ground-truth file (gt.npz, COCO-WholeBody JSON, joints npz) is unreadable or unusable."""

    exit_code = 15


class MissingExtra(MonocapError):
    """An optional dependency that a command needs is not installed (e.g. bpy for FBX)."""

    exit_code = 16
