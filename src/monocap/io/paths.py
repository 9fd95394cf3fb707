"""Paths the user names on the command line: missing is exit 3 (SourceNotFound), everywhere.

Typer's own ``exists=True`` check exits 2 with a usage box; the readers check instead, with
the code docs/cli.md documents for a path that does not exist.
"""

from __future__ import annotations

from pathlib import Path

from monocap.errors import SourceNotFound, UsageError


def existing(path: Path | str, what: str, folder: bool = False) -> Path:
    """``path`` when it exists and is a file (``folder``: a directory); else a user error."""
    p = Path(path).expanduser()
    if not p.exists():
        raise SourceNotFound(f"{what} not found: {p}")
    if folder and not p.is_dir():
        raise UsageError(f"{what} {p} is not a folder")
    if not folder and p.is_dir():
        raise UsageError(f"{what} {p} is a folder, not a file")
    return p
