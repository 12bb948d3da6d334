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


def test_pos_info_strings_are_taichis(monkeypatch):
    """Every debug string of a kernel that inlines one func at three call sites equals what
    Taichi's unpatched get_pos_info formats for the same node; the later call sites hit."""
    runtime.init("cpu")
    assert runtime.memoize_frontend() is True
    memo = atu.ASTTransformerContext.get_pos_info
    original = memo.__wrapped__
    pairs = []

    def spy(self, node):
        got = memo(self, node)
        pairs.append((got, original(self, node)))
        return got

    monkeypatch.setattr(atu.ASTTransformerContext, "get_pos_info", spy)
    out = ti.field(ti.f64, shape=4)

    @ti.kernel
    def k():
        for i in range(4):
            out[i] = _twice(1.0 * i) + _twice(-1.0 * i) + _twice(2.0)

    k()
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
