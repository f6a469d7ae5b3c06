"""Rules of the source tree that a reviewer would otherwise check by hand (issue 9)."""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parent.parent / "src" / "spacecoop"
#: Compiled functions take bundles (``NamedTuple``s of arrays), not long argument lists.
MAX_POSITIONAL = 10


def test_no_function_takes_more_than_ten_positional_parameters() -> None:
    offenders = []
    for path in sorted(SRC.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                k = len(node.args.posonlyargs) + len(node.args.args)
                if k > MAX_POSITIONAL:
                    offenders.append(f"{path.relative_to(SRC)}:{node.lineno} {node.name} ({k})")
    assert SRC.is_dir() and not offenders, offenders


def test_the_rule_sees_a_long_signature() -> None:
    # the check above must be able to fail: an 11-parameter function is counted as 11
    node = ast.parse("def f(a, b, c, d, e, f, g, h, i, j, k, *, l=0): pass").body[0]
    assert isinstance(node, ast.FunctionDef)
    assert len(node.args.posonlyargs) + len(node.args.args) == MAX_POSITIONAL + 1
