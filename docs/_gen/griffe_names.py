"""Griffe extension of the site: numpydoc's ``a, b : type`` entries in Attributes sections.

numpydoc allows several names on one line of an Attributes section (``q, qd : ndarray``);
griffe parses such a line as one item, named ``"q, qd"`` or ``""``, which mkdocstrings cannot
render. This splits every such item into one item per name, sharing the description.
"""

from __future__ import annotations

import re
from typing import Any

import griffe

_NAMES = re.compile(r"^\s*([A-Za-z_]\w*(?:\s*,\s*[A-Za-z_]\w*)+)\s*:?\s*(.*)$")


def _split(obj: Any) -> None:
    doc = obj.docstring
    if doc is None:
        return
    for section in doc.parsed:
        if section.kind.value != "attributes":
            continue
        items = []
        for item in section.value:
            names = [n.strip() for n in item.name.split(",")] if "," in item.name else []
            if not item.name:  # the whole "a, b : type" line ended up in the description
                first, _, rest = item.description.partition("\n")
                m = _NAMES.match(first)
                if m:
                    names = [n.strip() for n in m.group(1).split(",")]
                    item.annotation = m.group(2) or item.annotation
                    item.description = rest.strip()
            if not names:
                items.append(item)
                continue
            for name in names:
                items.append(
                    griffe.DocstringAttribute(
                        name, description=item.description, annotation=item.annotation
                    )
                )
        section.value[:] = items


class SplitNames(griffe.Extension):
    """One item per name in Attributes sections."""

    def on_package(self, *, pkg: Any, **kwargs: Any) -> None:
        stack = [pkg]
        seen = set()
        while stack:
            obj = stack.pop()
            if obj.path in seen:
                continue
            seen.add(obj.path)
            try:
                _split(obj)
            except Exception:  # a docstring griffe cannot parse is reported when rendered
                pass
            stack.extend(m for m in obj.members.values() if not m.is_alias)
