"""The claims table ``docs/claims.toml``: the measured numbers README.md and docs/**/*.md
state, read by the tests that hold them (``claim(id)``) and by ``tests/test_claims.py``,
which checks the markdown shows them. See the table's header and docs/testing.md."""

from __future__ import annotations

import math
import re
import tomllib
from functools import cache
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
TABLE = ROOT / "docs" / "claims.toml"
#: The markdown the claims may appear in.
PAGES = ("README.md", "docs/**/*.md")


@cache
def claims() -> dict[str, dict[str, Any]]:
    with TABLE.open("rb") as fh:
        return tomllib.load(fh)


def claim(cid: str) -> list[Any]:
    """The values of claim ``cid`` (a list: one per ``{}`` slot of its text)."""
    return list(claims()[cid]["value"])


def held(cid: str, measured: float, slot: int = 0, factor: float = 3.0) -> None:
    """Fail unless ``measured`` is within ``factor`` of the value claim ``cid`` states (the
    figure in the markdown): the check that ties a measurement to the text."""
    stated = float(claim(cid)[slot])
    assert stated / factor <= measured <= stated * factor, (
        f"{cid}: the docs state {stated:g} (docs/claims.toml), the test measures "
        f"{measured:.3g}: update the claim and the text (python tests/test_claims.py --fix)"
    )


def held_text(cid: str, measured: list[Any]) -> None:
    """Fail unless ``measured``, written as the docs write claim ``cid``, reads as the docs
    do (for ranges and ratios whose shown digits are the claim)."""
    got, want = render(cid, measured), render(cid)
    assert got == want, f"{cid}: the docs say {want!r}, the test measures {got!r}"


def _exp(x: float) -> int:
    return 0 if x == 0 else math.floor(math.log10(abs(x)))


def _sig(x: float, n: int) -> str:
    if x == 0:
        return "0"
    r = round(x, n - 1 - _exp(x))
    return f"{r:.{max(0, n - 1 - _exp(r))}f}"


def fmt_one(x: Any, spec: str) -> str:
    """One value as the markdown writes it (see the table's header)."""
    if isinstance(x, list):  # a range lo-hi
        lo, hi = (float(v) for v in x)
        if spec.startswith("r"):
            n = int(spec[1:])
            e = _exp(float(f"{hi:.{n}e}"))
            return f"{lo / 10**e:.{n}f}-{hi / 10**e:.{n}f}e{e}"
        return f"{fmt_one(lo, spec)}-{fmt_one(hi, spec)}"
    kind, n = spec[0], int(spec[1:] or 0)
    if kind == "d":
        return str(int(x))
    if kind == "f":
        return f"{float(x):.{n}f}"
    if kind == "s":
        return _sig(float(x), n)
    mant, e = f"{float(x):.{n}e}".split("e")
    return f"{mant}e{int(e)}"


def render(cid: str, values: list[Any] | None = None) -> str:
    """Claim ``cid``'s text with ``values`` (default: the table's) written in."""
    c = claims()[cid]
    vals = claim(cid) if values is None else values
    specs = c["fmt"] if isinstance(c["fmt"], list) else [c["fmt"]] * len(vals)
    return c["text"].format(*(fmt_one(v, s) for v, s in zip(vals, specs, strict=True)))


def normalise(text: str) -> str:
    """Whitespace runs as one space, so that re-wrapping a paragraph keeps its claims."""
    return re.sub(r"\s+", " ", text)


def pages() -> dict[Path, str]:
    out: dict[Path, str] = {}
    for pattern in PAGES:
        for path in sorted(ROOT.glob(pattern)):
            out[path] = normalise(path.read_text(encoding="utf-8"))
    return out
