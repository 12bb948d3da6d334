"""The documentation site (issue 30 item 3): docs/columns.md is generated from the output
declarations and current; every column a run actually returns (history, summary, envelopes, of
a one-stage and a staged vehicle) is on it with a unit; the site's docstring check fails on a
public function without a docstring; mkdocs.yml keeps every page in the nav, offline."""

import importlib.util
import os
import re
import sys
from pathlib import Path

import pytest

from taichi_launch import api
from taichi_launch.core import finalize, system

REPO = Path(__file__).resolve().parents[1]


def _script(name: str):
    spec = importlib.util.spec_from_file_location(name, REPO / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


columns = _script("make_column_docs")
hooks = _script("docs_hooks")


def test_columns_page_is_generated_from_the_declarations():
    assert (REPO / "docs" / "columns.md").read_text() == columns.page()


def _documented() -> tuple[dict[str, str], list[tuple[re.Pattern, str]]]:
    """{column: unit} of the page's table rows, and (pattern, unit) of its <q>/<k> rows."""
    names, patterns = {}, []
    subst = {"<q>": "(?:" + "|".join(system.QUANTITIES) + ")", "<k>": r"\d+", "<body>": r"\w+"}
    for line in (REPO / "docs" / "columns.md").read_text().splitlines():
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]]
        if len(cells) < 2 or not cells[0].startswith("`"):
            continue
        for name in re.findall(r"`([^`]+)`", cells[0]):
            if "<" in name:
                rx = re.escape(name)
                for k, v in subst.items():
                    rx = rx.replace(re.escape(k), v)
                patterns.append((re.compile(rx + "$"), cells[1]))
            else:
                names[name] = cells[1]
    return names, patterns


def _unit(name: str, names, patterns) -> str | None:
    if name in names:
        return names[name]
    base = name.rsplit("_stage", 1)[0] if re.search(r"_stage\d+$", name) else name
    for rx, unit in patterns:
        if rx.match(name) or rx.match(base):
            return unit
    return None


@pytest.fixture(scope="module")
def runs():
    """A one-stage run with envelopes and a staged (Vega-class) run, 0.5 s on numpy."""
    one = api.simulate(n_members=2, duration=0.5, v0=(50.0, 0.0, 0.0), window_start_q_dyn_pa=0.0)
    target = {"perigee_altitude_m": 200e3, "apogee_altitude_m": 250e3, "inclination_deg": 98.0}
    staged = api.simulate(api.REPO_DATA / "vehicles" / "vega_class.toml", n_members=1, duration=0.5, target=target)
    return one, staged


def test_every_returned_column_is_documented_with_a_unit(runs):
    names, patterns = _documented()
    missing = []
    for res in runs:
        tables = {"history": res.history, "summary": res.summary}
        if res.envelopes is not None:
            tables["envelopes"] = res.envelopes
        for table, df in tables.items():
            for col in df.columns:
                unit = _unit(col, names, patterns)
                if unit is None or not unit:
                    missing.append(f"{table}.{col}")
    assert missing == []
    assert len(names) > 150  # the page documents the columns, not a handful


def test_the_declared_frames_reach_the_page():
    text = (REPO / "docs" / "columns.md").read_text()
    for c in (*system.HISTORY, *system.HISTORY_DERIVED, *system.FINAL, *finalize.FLIGHT):
        assert f"| `{c.name}` | {c.unit} | {c.frame} | {c.doc.replace('|', chr(92) + '|')} |" in text, c.name
    assert sum(bool(c.frame) for c in system.HISTORY) >= 30


FAKE = '''"""A fabricated module for the docs check."""


def documented(x):
    """Twice x.

    Parameters
    ----------
    x : float
        A number.
    """
    return 2 * x


def undocumented(x):
    return x


class Record:
    """A record."""

    def method(self):
        return 1

    def _private(self):
        return 2
'''


def test_the_docs_check_fails_on_a_public_function_without_a_docstring(tmp_path, monkeypatch):
    pkg = tmp_path / "fabricated_docs_mod.py"
    pkg.write_text(FAKE)
    found = hooks.missing_docstrings([("fabricated_docs_mod", None)], search_paths=[tmp_path])
    assert [f.split(" ")[0] for f in found] == ["fabricated_docs_mod.undocumented", "fabricated_docs_mod.Record.method"]
    assert hooks.missing_docstrings([("fabricated_docs_mod", ["documented"])], search_paths=[tmp_path]) == []
    # the mkdocs hook stops the build on it
    from mkdocs.exceptions import PluginError

    (tmp_path / "docs" / "reference").mkdir(parents=True)
    (tmp_path / "docs" / "reference" / "fake.md").write_text("# fake\n\n::: fabricated_docs_mod\n")
    monkeypatch.setattr(sys, "path", [str(tmp_path), *sys.path])
    with pytest.raises(PluginError, match="fabricated_docs_mod.undocumented"):
        hooks.on_pre_build({"docs_dir": str(tmp_path / "docs")})


def test_the_shipped_reference_pages_have_every_docstring():
    pages = sorted((REPO / "docs" / "reference").glob("*.md"))
    items = hooks.directives(pages)
    assert len(items) >= 30 and ("taichi_launch.api", None) not in items
    assert hooks.missing_docstrings(items) == []


def test_mkdocs_config_keeps_every_page_and_works_offline():
    config = (REPO / "mkdocs.yml").read_text()
    pages = {p.relative_to(REPO / "docs").as_posix() for p in (REPO / "docs").rglob("*.md")}
    in_nav = set(re.findall(r"([\w/]+\.md)", config.split("\nnav:", 1)[1]))
    assert pages == in_nav
    assert re.search(r"^\s+font: false", config, re.M)  # no Google fonts
    assert "--strict" in (REPO / ".ci" / "run").read_text()


def test_mkdocs_build_strict_fails_on_a_missing_docstring(tmp_path):
    """A site with this repository's hooks and mkdocstrings settings, whose reference page renders
    the fabricated module: ``mkdocs build --strict`` builds it with the docstring and fails
    without (exit status 1, the hook's message naming the function)."""
    import subprocess

    (tmp_path / "docs" / "reference").mkdir(parents=True)
    (tmp_path / "docs" / "index.md").write_text("# fake\n")
    (tmp_path / "docs" / "reference" / "fake.md").write_text("# fake\n\n::: fabricated_docs_mod\n")
    config = (REPO / "mkdocs.yml").read_text().split("\nnav:", 1)[0]
    config = config.replace("scripts/docs_hooks.py", str(REPO / "scripts" / "docs_hooks.py"))
    (tmp_path / "mkdocs.yml").write_text(config + "\nnav:\n  - index.md\n  - reference/fake.md\n")
    mkdocs = Path(sys.executable).with_name("mkdocs")

    def build(source: str):
        (tmp_path / "fabricated_docs_mod.py").write_text(source)
        env = {**os.environ, "PYTHONPATH": str(tmp_path), "NO_MKDOCS_2_WARNING": "1"}
        return subprocess.run(
            [str(mkdocs), "build", "--strict"], cwd=tmp_path, capture_output=True, text=True, env=env, timeout=600
        )

    good = build(FAKE.replace("    return x\n", '    """Itself."""\n    return x\n', 1).replace(
        "    def method(self):\n", '    def method(self):\n        """One."""\n'
    ))  # fmt: skip
    assert good.returncode == 0, good.stderr[-2000:]
    assert "Twice x" in (tmp_path / "site" / "reference" / "fake" / "index.html").read_text()
    bad = build(FAKE)
    assert bad.returncode == 1 and "fabricated_docs_mod.undocumented" in bad.stderr, bad.stderr[-2000:]
