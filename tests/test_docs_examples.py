"""The examples of the README and docs/ are tested: every Python block compiles, the complete
ones run, and the doctests (``>>>``) give what they show."""

from __future__ import annotations

import doctest
import os
import re
from pathlib import Path

import pytest

from .conftest import real_frame_dir

REPO = Path(__file__).resolve().parents[1]
DOCUMENTS = [REPO / "README.md", *sorted((REPO / "docs").rglob("*.md"))]
BLOCK = re.compile(r"^```python\n(.*?)^```", re.S | re.M)

#: Every ``python`` block, by (file, index in the file): "run" (a complete example: it runs,
#: from the repository root), or why it only compiles.
BLOCKS = {
    ("README.md", 0): "run",
    ("docs/sampling.md", 0): "run",
    ("docs/errors.md", 0): "run",
    ("docs/errors.md", 1): "a template around the reader's own args and save_weights",
    ("docs/torch.md", 0): "a training loop: ten epochs over 64 full-size frames with worker processes",
    ("docs/torch.md", 1): "a fragment: depth and intrinsics come from the block before",
    ("docs/distributed.md", 0): "needs a Ray cluster ('auto')",
    ("README.md", 1): "a fragment: gs comes from the block before; it writes runs/quick-py",
    ("docs/plugins.md", 0): "needs the example plugin installed and a folder of frames",
    ("docs/plugins.md", 1): "a template around the reader's own network (mylab.nets)",
}


def _blocks():
    for path in DOCUMENTS:
        for index, match in enumerate(BLOCK.finditer(path.read_text())):
            yield str(path.relative_to(REPO)), index, match.group(1)


def test_every_python_block_is_classified():
    found = {(name, index) for name, index, _ in _blocks()}
    assert found == set(BLOCKS), f"new or gone blocks: {sorted(found ^ set(BLOCKS))}; classify them in BLOCKS"


@pytest.mark.parametrize("name, index, code", list(_blocks()), ids=lambda v: str(v)[:30])
def test_every_python_block_compiles_and_the_complete_ones_run(name, index, code, monkeypatch):
    compiled = compile(code, f"{name} block {index}", "exec")
    if BLOCKS.get((name, index)) != "run":
        return
    if "../shared/data/rgbd/tum" in code:
        real_frame_dir("tum")  # skips with a clear message where the real frames are absent
    monkeypatch.chdir(REPO)
    exec(compiled, {"__name__": f"example_{index}"})


@pytest.mark.parametrize("path", [p for p in DOCUMENTS if ">>> " in p.read_text()], ids=lambda p: p.name)
def test_the_doctests_of_the_docs_hold(path):
    if "geosparse.learn" in path.read_text():
        pytest.importorskip("torch")
        pytest.importorskip("safetensors")
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    result = doctest.testfile(str(path), module_relative=False, optionflags=doctest.ELLIPSIS, verbose=False)
    assert result.attempted > 0 and result.failed == 0, (
        f"{result.failed} of {result.attempted} examples failed"
    )


def test_the_learned_usage_is_documented_as_a_doctest():
    text = (REPO / "docs" / "learned.md").read_text()
    assert ">>> model, metadata = load_model(" in text and ">>> depth = predict(model, rgb, sparse)" in text
