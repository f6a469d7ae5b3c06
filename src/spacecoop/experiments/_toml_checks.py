"""Checks shared by the study and the tuning files: every failure a one-line ValueError
that names the file and the key, with the expected form and the value given."""

from __future__ import annotations

import math
import numbers
import os
import re
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from ..model.io import parse_toml, read_text

__all__ = ["NAME", "bad", "load_named", "name_and_description", "real", "table", "unknown",
           "whole"]  # fmt: skip

#: A file-name-safe name: of a study, a tuning, a case.
NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]*")


def bad(src: str, key: str, expected: str, value: Any) -> ValueError:
    """``"<src>: <key> must be <expected>; got <value>"``."""
    return ValueError(f"{src}: {key} must be {expected}; got {value!r}")


def real(v: Any) -> bool:
    """Whether ``v`` is a finite real number (a bool is not)."""
    return isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(float(v))


def whole(src: str, key: str, value: Any, low: int) -> int:
    """``value`` as a whole number >= ``low``."""
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise bad(src, key, f"a whole number >= {low}", value)
    return int(value)


def unknown(src: str, data: Mapping[str, Any], allowed: set[str], where: str) -> None:
    """Refuse the first key of ``data`` outside ``allowed``, naming the allowed ones."""
    extra = sorted(set(data) - allowed)
    if extra:
        key = f"{where}.{extra[0]}" if where else extra[0]
        raise ValueError(f"{src}: unknown key {key!r}; allowed keys: {', '.join(sorted(allowed))}")


def table(src: str, key: str, value: Any) -> Mapping[str, Any]:
    """``value`` if it is a TOML table."""
    if not isinstance(value, Mapping):
        raise bad(src, key, "a table", value)
    return value


def load_named(
    name_or_path: str | os.PathLike[str],
    names: Callable[[], Sequence[str]],
    folder: Path,
    what: tuple[str, str],
) -> tuple[Path, str, dict[str, Any]]:
    """The path, text and parsed TOML of a shipped file by name, or of a ``.toml`` path.

    ``what`` is ``(kind, listing)``, e.g. ``("study", "registered studies")``, for the
    message that refuses an unknown name. The text must be UTF-8 TOML (:func:`read_text`,
    :func:`parse_toml`: one-line errors naming the file).
    """
    p = Path(name_or_path)
    if isinstance(name_or_path, Path) or p.suffix == ".toml" or p.is_file():
        path = p
    else:
        if str(name_or_path) not in names():
            kind, listing = what
            raise ValueError(
                f"unknown {kind} {str(name_or_path)!r}; {listing}: "
                f"{', '.join(names())} (or give a {kind} .toml path)"
            )
        path = folder / f"{name_or_path}.toml"
    text = read_text(path)
    return path, text, parse_toml(text, str(path))


def name_and_description(src: str, data: Mapping[str, Any]) -> tuple[str, str]:
    """The file's ``name`` (file-name safe, required) and ``description`` (default "")."""
    if "name" not in data:
        raise ValueError(f"{src}: missing required key 'name'")
    name = data["name"]
    if not isinstance(name, str) or not NAME.fullmatch(name):
        raise bad(src, "name", "a file-name-safe name (letters, digits, _ . + -)", name)
    description = data.get("description", "")
    if not isinstance(description, str):
        raise bad(src, "description", "a string", description)
    return name, description
