"""Writing the viewer's, animation's and HTML report's files: refuse or replace atomically."""

from __future__ import annotations

import os
import uuid
from collections.abc import Callable
from pathlib import Path


def check_free(path: Path, overwrite: bool) -> None:
    """FileExistsError if ``path`` exists and ``overwrite`` is False (before any work)."""
    if not overwrite and os.path.lexists(path):
        raise FileExistsError(f"{path} already exists; pass --force (overwrite=True) to replace it")


def write_atomic(path: Path, write: Callable[[Path], None], overwrite: bool) -> Path:
    """Call ``write(tmp)`` on a temporary file beside ``path``, then rename it over ``path``,
    so a reader never sees half a file and a failed write leaves the old one in place."""
    check_free(path, overwrite)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{uuid.uuid4().hex}.tmp{path.suffix}")
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path
