"""mkdocs hooks of the documentation site (mkdocs.yml ``hooks:``; no plugin to install).

``on_page_content`` drops the Sphinx roles (``:class:``, ``:func:``, ...) some docstrings use.
``on_pre_build`` fails the build (``mkdocs build --strict`` in CI) when a public function,
class or method that a reference page renders (a ``::: module`` directive of docs/reference/,
with its ``members:`` list when it has one) has no docstring: mkdocstrings would silently leave
it out. tests/test_docs_site.py checks this on a fabricated module without one.
"""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_ROLE = re.compile(r":(?:class|func|data|meth|mod|attr|obj):(<code>)~?")
_DIRECTIVE = re.compile(r"^::: ([\w.]+)\n((?:    .*\n)*)", re.M)
_MEMBERS = re.compile(r"members:\s*\[([^\]]*)\]")


def directives(pages) -> list[tuple[str, list[str] | None]]:
    """The ``::: path`` directives of the Markdown files ``pages``: (object path, the names of
    its ``members:`` option or None for all its public members)."""
    out = []
    for page in pages:
        for path, options in _DIRECTIVE.findall(Path(page).read_text()):
            m = _MEMBERS.search(options)
            out.append((path, None if m is None else [x.strip() for x in m.group(1).split(",") if x.strip()]))
    return out


def _exported(obj) -> bool:
    parent = obj.parent
    exported = getattr(parent, "exports", None) if parent is not None and parent.is_module else None
    return exported is not None and obj.name in {str(e) for e in exported}


def _public(obj) -> bool:
    name = obj.name
    if name.startswith("_"):
        return False
    parent = obj.parent
    exported = getattr(parent, "exports", None) if parent is not None and parent.is_module else None
    return exported is None or name in {str(e) for e in exported}


def missing_docstrings(items, search_paths=(ROOT,)) -> list[str]:
    """``module.name (file:line)`` of every function, class and method of ``items`` (from
    :func:`directives`) rendered without a docstring."""
    import griffe

    loader = griffe.GriffeLoader(search_paths=[str(p) for p in search_paths], allow_inspection=False)
    out: list[str] = []
    roots = {path.split(".")[0] for path, _ in items}

    def visit(obj, explicit: bool):
        if obj.is_alias and not (explicit or _exported(obj)):
            return  # an import: rendered only when the page or __all__ names it
        if obj.is_alias:
            if obj.target_path.split(".")[0] not in roots:  # another package's object: not ours
                return
            try:
                obj = obj.final_target
            except (griffe.AliasResolutionError, griffe.CyclicAliasError):
                return
        if not (explicit or _public(obj)) or not (obj.is_function or obj.is_class or obj.is_module):
            return
        if obj.is_function or obj.is_class:
            if not (obj.docstring and obj.docstring.value.strip()) and not obj.name.startswith("__"):
                out.append(f"{obj.path} ({obj.relative_filepath}:{obj.lineno})")
        if obj.is_class:
            for member in obj.members.values():
                if member.is_function and not member.name.startswith("_") and not member.is_alias:
                    visit(member, False)

    packages: dict = {}
    for path, members in items:
        root, *parts = path.split(".")
        try:
            if root not in packages:
                packages[root] = loader.load(root)  # the package once, its modules as members
            obj = packages[root]
            for part in parts:
                obj = obj.members[part]
        except (ImportError, KeyError):
            obj = None
        if obj is None:
            out.append(f"{path} (not found)")
            continue
        if obj.is_module:
            names = members if members is not None else [n for n in obj.members if not n.startswith("_")]
            for name in names:
                member = obj.members.get(name)
                if member is None:
                    out.append(f"{path}.{name} (not found)")
                else:
                    visit(member, members is not None)
        else:
            visit(obj, True)
    return out


def on_pre_build(config, **kwargs):
    from mkdocs.exceptions import PluginError

    pages = sorted((Path(config["docs_dir"]) / "reference").glob("*.md"))
    import sys

    missing = missing_docstrings(directives(pages), search_paths=(ROOT, *(p for p in sys.path if p)))
    if missing:
        raise PluginError(
            f"{len(missing)} public object(s) rendered without a docstring, first: {missing[0]}"
            + (f" (all: {', '.join(missing)})" if len(missing) > 1 else "")
        )


def on_page_content(html, **kwargs):
    """Docstrings written for Sphinx show ``:class:`X``` as the role's text: keep the code only."""
    return _ROLE.sub(r"\1", html)
