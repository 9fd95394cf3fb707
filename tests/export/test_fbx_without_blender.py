"""Without Blender's bpy module, ``--to X.fbx`` answers in one line with exit code 16."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest
from typer.testing import CliRunner

from monocap.cli.app import app


@pytest.mark.skipif(
    importlib.util.find_spec("bpy") is not None,
    reason="bpy is installed here: tests/blender exercises the FBX export instead",
)
def test_fbx_without_bpy_says_how_to_install_it(work, tmp_path: Path) -> None:
    out = tmp_path / "capture.fbx"
    res = CliRunner().invoke(app, ["export", str(work.root), "--to", str(out)])
    assert res.exit_code == 16, res.output
    lines = [line for line in res.output.splitlines() if line.strip()]
    assert len(lines) == 1 and "pip install 'monocap[blender]'" in lines[0]
    assert "Traceback" not in res.output and not out.exists()
