"""Rules of the source tree that a reviewer would otherwise check by hand (issue 9)."""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parent.parent / "src" / "spacecoop"
#: Compiled functions take bundles (``NamedTuple``s of arrays), not long argument lists.
MAX_POSITIONAL = 10


def _long_signatures(source: str, where: str = "<string>") -> list[str]:
    """The functions of ``source`` taking more than :data:`MAX_POSITIONAL` positional
    parameters, as ``where:line name (count)``."""
    offenders = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            k = len(node.args.posonlyargs) + len(node.args.args)
            if k > MAX_POSITIONAL:
                offenders.append(f"{where}:{node.lineno} {node.name} ({k})")
    return offenders


def test_no_function_takes_more_than_ten_positional_parameters() -> None:
    offenders = []
    for path in sorted(SRC.rglob("*.py")):
        offenders += _long_signatures(path.read_text(encoding="utf-8"), str(path.relative_to(SRC)))
    assert SRC.is_dir() and not offenders, offenders


def test_the_rule_sees_a_long_signature() -> None:
    # the check above must be able to fail: the same function that scans the tree reports an
    # 11-parameter function (positional-only, plain and in a class alike) and passes a
    # 10-parameter one with keyword-only extras
    src = (
        "def f(a, b, c, d, e, f, g, h, i, j, k, *, l=0): pass\n"
        "class C:\n    async def m(self, a, b, c, d, e, f, g, h, /, i, j=0): pass\n"
        "def ok(a, b, c, d, e, f, g, h, i, j, *args, k=0, **kw): pass\n"
    )
    assert _long_signatures(src, "x.py") == ["x.py:1 f (11)", "x.py:3 m (11)"]


#: The packed model arrays (``dynamics/layout.py``): read through its named offsets only.
PACKED = {"mf", "mi", "clf"}


def _literal_offsets(index: ast.expr) -> list[int]:
    """Integer literals in the arithmetic of an index or slice (arguments of a call, e.g.
    ``m3(o, 1, 0)``, are named accessors and do not count)."""
    if isinstance(index, ast.Slice):
        parts = [p for p in (index.lower, index.upper) if p is not None]
        return [c for p in parts for c in _literal_offsets(p)]
    if isinstance(index, ast.BinOp):
        return _literal_offsets(index.left) + _literal_offsets(index.right)
    if isinstance(index, ast.Constant) and type(index.value) is int:
        return [index.value]
    return []


def _bare_offsets(source: str) -> list[str]:
    """Subscripts of a packed array (a name or attribute in :data:`PACKED`) whose index
    arithmetic holds a number, as ``line: text``."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Subscript):
            v = node.value
            name = (
                v.id if isinstance(v, ast.Name) else v.attr if isinstance(v, ast.Attribute) else ""
            )
            if name in PACKED and _literal_offsets(node.slice):
                found.append(f"{node.lineno}: {ast.unparse(node)}")
    return found


def test_no_bare_offsets_into_the_packed_model_outside_the_layout_module() -> None:
    offenders = [
        f"{path.relative_to(SRC)}:{hit}"
        for path in sorted(SRC.rglob("*.py"))
        if path.name != "layout.py"
        for hit in _bare_offsets(path.read_text(encoding="utf-8"))
    ]
    assert not offenders, offenders


def test_the_offset_rule_sees_a_bare_offset() -> None:
    # main before issue 9d read fk's rotations as mf[o + 3] and grasp_error's as
    # clf[o + C_R + 3 + c]; named accessors and named offsets pass
    src = "a = mf[o + 3]\nb = clf[o + C_R + 3 + c]\nc = mf[m3(o, 1, 0)] + mf[o + B_MASS]\nd = mi[0]"
    assert _bare_offsets(src) == ["1: mf[o + 3]", "2: clf[o + C_R + 3 + c]", "4: mi[0]"]
