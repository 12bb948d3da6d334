"""The examples of the docs pages run as written: every ```` ```python ```` block after an
``<!-- example -->`` comment (``<!-- example slow -->``: it compiles the Taichi kernel, slow
tier) on any page of docs/, each written to a file and run in a fresh namespace in a temporary
working folder (docs/guide.md describes the marking)."""

import os
import re
import runpy
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parents[1] / "docs"
EXAMPLE = re.compile(r"^<!-- example( slow)? -->\n```python\n(.*?)^```", re.S | re.M)


def examples(text: str) -> list[tuple[bool, str]]:
    """(slow, code) of each marked example of a page's Markdown text."""
    return [(bool(slow), code) for slow, code in EXAMPLE.findall(text)]


BLOCKS = [
    (page.relative_to(DOCS).as_posix(), i, slow, code)
    for page in sorted(DOCS.rglob("*.md"))
    for i, (slow, code) in enumerate(examples(page.read_text()))
]


def run_example(code: str, folder: Path, name: str = "block") -> None:
    """Run one example as a file (Taichi reads kernel source from it) in ``folder``."""
    path = folder / f"{name}.py"
    path.write_text(code)
    cwd = os.getcwd()
    os.chdir(folder)
    try:
        runpy.run_path(str(path), run_name="__doc_example__")
    finally:
        os.chdir(cwd)


def test_the_pages_have_examples():
    pages = {p for p, *_ in BLOCKS}
    assert len(BLOCKS) >= 20 and {"guide.md", "reference/models.md", "reference/inputs.md"} <= pages
    # every python block of the guide and the reference pages is a marked example
    for page in ("guide.md", "reference/models.md", "reference/inputs.md"):
        text = (DOCS / page).read_text()
        assert text.count("```python\n") == len(examples(text)), page


def test_a_failing_example_fails(tmp_path):
    ((slow, code),) = examples("<!-- example -->\n```python\nassert 1 + 1 == 3, 'wrong sum'\n```\n")
    assert not slow
    with pytest.raises(AssertionError, match="wrong sum"):
        run_example(code, tmp_path)


@pytest.mark.parametrize(
    "page, i, code",
    [pytest.param(p, i, c, marks=[pytest.mark.slow] if s else [], id=f"{p}-{i}") for p, i, s, c in BLOCKS],
)
def test_docs_example_runs(page, i, code, tmp_path, ti_cpu):
    run_example(code, tmp_path, f"{Path(page).stem}{i}")
