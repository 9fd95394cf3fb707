"""tools/accuracy.py's bookkeeping: the cache key, the README block, and the README's
accuracy figures being the ones docs/accuracy.md was generated with."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tools"))

import acc_doc  # noqa: E402
from acc_common import Cache  # noqa: E402


def _bullets(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.startswith("- ")]


def test_readme_figures_are_docs_accuracy_summary():
    readme = (REPO / "README.md").read_text()
    doc = (REPO / "docs" / "accuracy.md").read_text()
    block = readme.split(acc_doc.BEGIN, 1)[1].split(acc_doc.END, 1)[0]
    summary = doc.split("## Summary", 1)[1].split("\n## ", 1)[0]
    assert _bullets(block), "the README's accuracy block is empty: run `make accuracy`"
    assert _bullets(block) == _bullets(summary)


def test_cache_reuses_only_the_same_inputs(tmp_path):
    cache = Cache(tmp_path)
    cache.put("s", "a", {"seed": 1}, {"mpjpe": 50.0})
    assert cache.get("s", "a", {"seed": 1}) == {"mpjpe": 50.0}
    assert cache.get("s", "a", {"seed": 2}) is None
    other_code = Cache(tmp_path)
    other_code.code = "0" * 16  # monocap's code changed: recompute
    assert other_code.get("s", "a", {"seed": 1}) is None
    assert Cache(tmp_path, enabled=False).get("s", "a", {"seed": 1}) is None


def test_readme_block_is_replaced_between_the_markers(tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text(f"intro\n{acc_doc.BEGIN}\nold\n{acc_doc.END}\nend\n")
    acc_doc.update_readme(readme, [acc_doc.BEGIN, "- new", acc_doc.END])
    assert readme.read_text() == f"intro\n{acc_doc.BEGIN}\n- new\n{acc_doc.END}\nend\n"
    readme.write_text("no markers")
    with pytest.raises(SystemExit):
        acc_doc.update_readme(readme, [])


def test_stage_options_parse_as_the_command_does():
    from acc_common import stage_options

    from monocap import pipeline
    from monocap.cli.errors import ClickException

    got = stage_options("fit", ["--pof-source", "mediapipe", "--shape-frames", "3"])
    assert got == pipeline.FitOptions(pof_source="mediapipe", shape_frames=3)
    assert stage_options("refine", []) == pipeline.RefineOptions()
    assert stage_options("eval", ["--stage", "refine"]).stage is pipeline.EvalStage.refine
    with pytest.raises(ClickException, match="integer"):  # the command's own check
        stage_options("refine", ["--chunk", "many"])
