"""kernels/runtime.py: the memoised steps of Taichi's front end give Taichi's own strings."""

import inspect

import taichi as ti
from taichi.lang import kernel_impl
from taichi.lang.ast import ast_transformer_utils as atu

from taichi_launch.kernels import runtime


@ti.func
def _twice(x):
    y = 0.0
    for k in range(2):
        if x > 0.0:
            y += x * k
        else:
            y -= x
    return y


def _pos_info_pairs(monkeypatch, pair, kernel) -> list[tuple[str, str]]:
    """Compile and run ``kernel`` with Taichi's get_pos_info answering pair(self, node)[0]; the
    (answer, reference) pairs of every node."""
    pairs = []

    def spy(self, node):
        pairs.append(pair(self, node))
        return pairs[-1][0]

    monkeypatch.setattr(atu.ASTTransformerContext, "get_pos_info", spy)
    kernel()
    return pairs


def test_pos_info_strings_are_taichis(monkeypatch):
    """Every debug string of a kernel that inlines one func at three call sites equals what
    Taichi's unpatched get_pos_info formats for the same node; the later call sites hit."""
    runtime.init("cpu")
    assert runtime.memoize_frontend() is True
    memo = atu.ASTTransformerContext.get_pos_info
    original = memo.__wrapped__
    out = ti.field(ti.f64, shape=4)

    @ti.kernel
    def k():
        for i in range(4):
            out[i] = _twice(1.0 * i) + _twice(-1.0 * i) + _twice(2.0)

    pairs = _pos_info_pairs(monkeypatch, lambda self, node: (memo(self, node), original(self, node)), k)
    assert out.to_numpy()[3] == 3.0 + 6.0 + 2.0
    assert len(pairs) > 30
    assert all(a == b for a, b in pairs)
    assert all(a.startswith('File "') and "line " in a for a, _ in pairs)
    twice = [a for a, _ in pairs if "in _twice" in a]
    assert len(twice) >= 3 * len(set(twice)) > 0  # the same positions again at each call site


def test_source_lines_are_inspects():
    """The memoised getsourcelines gives inspect's lines and start line, as a new list each time."""
    runtime.init("cpu")
    func = _twice.__wrapped__  # the Python function under ti.func (functools.wraps)
    lines, start = kernel_impl.getsourcelines(func)
    ref_lines, ref_start = inspect.getsourcelines(func)
    assert (lines, start) == (ref_lines, ref_start)
    again, _ = kernel_impl.getsourcelines(func)
    assert again == lines and again is not lines


_CLASS_CHECK_PROBE = r"""
import importlib, json, pkgutil, sys
import taichi_launch.kernels  # applies taichi_launch.kernels.fast_class_check
from taichi.lang import kernel_impl

fast = kernel_impl._inside_class
original = fast.__wrapped__
calls = []


def spy(level_of_class_stackframe):
    got = fast(level_of_class_stackframe + 1)
    want = original(level_of_class_stackframe + 1)
    calls.append((got, want, sys._getframe(level_of_class_stackframe).f_code.co_filename))
    return got


kernel_impl._inside_class = spy
for m in pkgutil.iter_modules(taichi_launch.kernels.__path__):
    importlib.import_module(f"taichi_launch.kernels.{m.name}")
importlib.import_module("taichi_launch.tools.profiling")
print(json.dumps(calls))
"""


def test_class_check_answers_as_taichi_on_every_decoration_of_the_package():
    """Importing every kernels module (and the profiling microkernels) in a fresh process, the
    shortcut answers each @ti.func / @ti.kernel decoration exactly as Taichi's own check:
    module-level functions (importlib's frames, answered at once) False, the Ensemble's and
    Constants' methods True."""
    import json
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _CLASS_CHECK_PROBE], capture_output=True, text=True, check=True)
    calls = json.loads(out.stdout.strip().splitlines()[-1])
    assert len(calls) > 100
    assert all(got == want for got, want, _ in calls), [c for c in calls if c[0] != c[1]]
    frozen = [c for c in calls if c[2].startswith("<frozen ")]
    assert len(frozen) > 50 and not any(c[0] for c in frozen)
    assert sum(c[0] for c in calls) >= 20  # the methods of the data-oriented classes


def _wrap_cases() -> list[str]:
    """Source lines of this package with caret hints of several lengths, and edge cases."""
    import random
    from pathlib import Path

    import taichi_launch

    lines = []
    for path in sorted(Path(taichi_launch.__file__).parent.rglob("*.py")):
        for line in path.read_text(encoding="utf-8").splitlines():
            lines += [line, " " * (len(line) // 3) + "^" * (len(line) - len(line) // 3), line + "   "]
    edge = ["", " ", " " * 80, " " * 81, "x" * 80, "x" * 81, " " * 79 + "x", "a\tb", "\tx", "x\n", "a\x0bb"]
    edge += ["\x1c", "x \x1c", "é", "ab é  ", "a-b-c " * 13, "a" * 79 + " ", "a" * 80 + " ", " " * 4 + "^" * 76 + "   "]
    rng = random.Random(17)
    alphabet = [" ", " ", "a", "b", "-", "^", "\t", "\x1c", "é", "\n", "x"]
    edge += ["".join(rng.choice(alphabet) for _ in range(rng.randrange(0, 100))) for _ in range(3000)]
    return lines + edge


def test_fast_wrapper_is_textwrap():
    """FastWrapper(width=80) wraps every line of this package, caret hints and edge cases (tabs,
    control characters, non-ASCII, all spaces, 80/81 columns, random texts) into textwrap's lines."""
    import textwrap

    cases = _wrap_cases()
    assert len(cases) > 10_000
    for width in (80, 20):
        fast, ref = runtime.FastWrapper(width=width), textwrap.TextWrapper(width=width)
        assert all(fast.wrap(s) == ref.wrap(s) for s in cases)
    indented = runtime.FastWrapper(width=80, initial_indent="> ")
    assert all(indented.wrap(s) == textwrap.TextWrapper(width=80, initial_indent="> ").wrap(s) for s in cases[:2000])


def test_memo_textwrap_gives_textwraps_strings():
    """The memoised fill and dedent that Taichi's front end calls at each inlined call site
    (runtime.MemoTextwrap, installed in taichi.lang.kernel_impl by init) give textwrap's own
    strings for every line of this package and the edge cases (tabs, control characters,
    non-ASCII), at Taichi's arguments and at others, twice (the second time from the cache),
    and dedent gives textwrap's text for every source file of the package and its indented form."""
    import textwrap
    from pathlib import Path

    from taichi.lang import kernel_impl

    import taichi_launch

    runtime.init("cpu")
    assert kernel_impl.textwrap is runtime.MemoTextwrap
    cases = _wrap_cases()
    for _ in range(2):
        assert all(runtime.MemoTextwrap.fill(s, tabsize=4, width=9999) == textwrap.fill(s, tabsize=4, width=9999)
                   for s in cases)  # fmt: skip
        assert all(runtime.MemoTextwrap.fill(s, width=30) == textwrap.fill(s, width=30) for s in cases[:3000])
    texts = [p.read_text(encoding="utf-8") for p in sorted(Path(taichi_launch.__file__).parent.rglob("*.py"))]
    texts += [textwrap.indent(t, "    ") for t in texts] + ["\t  x\n\t  y", "  a\n\n    b", ""]
    assert all(runtime.MemoTextwrap.dedent(t) == textwrap.dedent(t) for t in texts)


def test_pos_info_same_with_textwrap(monkeypatch):
    """Taichi's get_pos_info gives the same strings with FastWrapper as with textwrap's wrapper,
    for every node of a kernel."""
    import textwrap

    runtime.init("cpu")
    assert atu.TextWrapper is runtime.FastWrapper
    original = atu.ASTTransformerContext.get_pos_info.__wrapped__

    def both(self, node):
        fast = original(self, node)
        monkeypatch.setattr(atu, "TextWrapper", textwrap.TextWrapper)
        ref = original(self, node)
        monkeypatch.setattr(atu, "TextWrapper", runtime.FastWrapper)
        return fast, ref

    out = ti.field(ti.f64, shape=4)

    @ti.kernel
    def k():
        for i in range(4):
            out[i] = _twice(0.5 * i)  # a comment that makes this source line longer than eighty columns

    pairs = _pos_info_pairs(monkeypatch, both, k)
    assert len(pairs) > 20 and all(a == b for a, b in pairs)
    assert any("# a comment that makes this source line\n" in a for a, _ in pairs)  # wrapped by textwrap itself


def test_the_offline_cache_may_hold_the_suites_kernels(ti_cpu):
    """Taichi's own 100 MB limit evicted kernels between two runs of the suite (a warm run
    compiled again: ~40 s for a staged vehicle's kernel instead of ~8 s); init raises it."""
    import os

    from taichi_launch.kernels import runtime

    cfg = ti_cpu.lang.impl.current_cfg()
    assert cfg.offline_cache
    want = int(os.environ.get(runtime.CACHE_SIZE_ENV, runtime.CACHE_MAX_BYTES))
    assert cfg.offline_cache_max_size_of_files == want
    assert runtime.CACHE_MAX_BYTES >= 1 << 30 > 100 * 1024 * 1024
