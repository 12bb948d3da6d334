"""The python examples of docs/api.md run as written (each in a fresh namespace and a temporary
working folder, as docs/api.md "Checking the examples" describes); blocks tagged ``slow`` compile
the Taichi kernel and carry the slow marker."""

import os
import re
import runpy
from pathlib import Path

import pytest

API_MD = Path(__file__).resolve().parents[1] / "docs" / "api.md"
BLOCKS = re.findall(r"^```python([^\n]*)\n(.*?)^```", API_MD.read_text(), re.S | re.M)


def test_the_page_has_examples():
    assert len(BLOCKS) >= 20


@pytest.mark.parametrize(
    "i",
    [pytest.param(i, marks=[pytest.mark.slow] if tag.strip() == "slow" else []) for i, (tag, _) in enumerate(BLOCKS)],
)
def test_api_example_runs(i, tmp_path, ti_cpu):
    code = BLOCKS[i][1]
    path = tmp_path / f"block{i}.py"
    path.write_text(code)  # a file: Taichi reads kernel source from it
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        runpy.run_path(str(path), run_name="__doc_example__")
    finally:
        os.chdir(cwd)
