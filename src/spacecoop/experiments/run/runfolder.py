"""Run folders that are complete or absent: write into a temporary sibling, then rename.

A run folder ``<parent>/<name>/`` appears only once everything in it is written: the files
go into a hidden sibling ``<parent>/.<name>.partial-<pid>-<id>/``, the completion record
:data:`RECORD_FILE` is written last, and the sibling is renamed to ``<name>`` (one atomic
``rename`` on the same file system). A run that fails or is interrupted leaves no folder
under ``<name>`` that could pass for a run or block the next attempt; its partial sibling is
removed (it holds nothing but the failed attempt's files).

The completion record (TOML) holds ``status``, ``message``, the versions of spacecoop,
numpy, numba, h5py and Python, the wall times, the host, the time written, the SHA-256 of
the case file as run (``config_sha256``: resuming compares it) and the files with their
sizes. :func:`read_record` returns it; a folder without one is not a complete run.

:class:`Transaction` is used by :func:`~spacecoop.experiments.run.runner.run_case` and
:func:`~spacecoop.experiments.run.runner.write_failure`; :func:`check_out` by the command line
(before any work) and :func:`~spacecoop.experiments.paper.reproduce.reproduce`.
"""

from __future__ import annotations

import datetime
import hashlib
import os
import platform
import shutil
import socket
import tomllib
import uuid
from pathlib import Path
from types import TracebackType
from typing import Any

import tomli_w

__all__ = [
    "RECORD_FILE",
    "RunFolderError",
    "Transaction",
    "check_out",
    "config_sha256",
    "describe_incomplete",
    "is_partial",
    "move_aside",
    "read_record",
    "stale_partials",
    "versions",
]

#: The completion record, written last into a run folder.
RECORD_FILE = "complete.toml"
_PARTIAL = ".partial-"


class RunFolderError(OSError):
    """A run folder could not be written (disk full, permissions, ...); names the path."""

    def __str__(self) -> str:
        return str(self.strerror)


def versions() -> dict[str, str]:
    """Versions of the software a run depends on (spacecoop, numpy, numba, h5py, Python)."""
    import h5py
    import numba
    import numpy

    from ... import __version__

    return {
        "spacecoop": __version__,
        "numpy": numpy.__version__,
        "numba": numba.__version__,
        "h5py": h5py.__version__,
        "python": platform.python_version(),
    }


def config_sha256(text: str) -> str:
    """SHA-256 (hex) of a case file's text, the identity of a run when resuming."""
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def check_out(out: str | os.PathLike[str], option: str = "--out") -> Path:
    """``out`` as a Path if it is (or can be created as) a writable folder.

    Nothing is created. Raises NotADirectoryError or PermissionError naming ``option``
    and the path, so a run is refused before any planning or simulation.
    """
    path = Path(out)
    probe = path
    while not os.path.lexists(probe) and probe != probe.parent:
        probe = probe.parent
    if os.path.lexists(probe) and not probe.is_dir():
        where = "" if probe == path else f" (its parent {probe} is a file)"
        raise NotADirectoryError(f"{option} {path}: exists and is not a folder{where}")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise PermissionError(f"{option} {path}: folder {probe} is not writable")
    return path


def is_partial(path: Path) -> bool:
    """Whether ``path`` is the temporary sibling of a run folder being written."""
    return path.name.startswith(".") and _PARTIAL in path.name


def stale_partials(parent: str | os.PathLike[str]) -> list[Path]:
    """Partial siblings in ``parent`` whose writing process no longer runs on this host
    (left by a killed run), sorted. They hold no complete run."""
    out: list[Path] = []
    parent = Path(parent)
    if not parent.is_dir():
        return out
    for p in sorted(parent.iterdir()):
        if not (p.is_dir() and is_partial(p)):
            continue
        try:
            pid = int(p.name.rsplit(_PARTIAL, 1)[1].split("-")[0])
        except ValueError:
            continue
        if not _alive(pid):
            out.append(p)
    return out


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def read_record(run_dir: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The completion record of ``run_dir``, or None if it is not a complete run folder."""
    path = Path(run_dir) / RECORD_FILE
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError):
        return None


class Transaction:
    """Write a run folder into a temporary sibling; :meth:`commit` renames it into place.

    Use as a context manager: leaving the block without :meth:`commit` (an error, Ctrl-C)
    removes the sibling. OSErrors in the block come out as :class:`RunFolderError` naming
    the run folder.

    Parameters
    ----------
    run_dir : path-like
        The run folder to create; its parent is created if missing.
    replace : bool, default False
        On commit, move an existing ``run_dir`` aside (``<name>.old-<time>``, nothing is
        deleted) instead of refusing with FileExistsError.
    """

    def __init__(self, run_dir: str | os.PathLike[str], *, replace: bool = False) -> None:
        self.final = Path(run_dir)
        self.replace = replace
        self.path = self.final.with_name(
            f".{self.final.name}{_PARTIAL}{os.getpid()}-{uuid.uuid4().hex[:8]}"
        )
        self.committed = False

    def __enter__(self) -> Transaction:
        try:
            self.final.parent.mkdir(parents=True, exist_ok=True)
            self.path.mkdir()
        except OSError as exc:
            raise self._error(exc) from None
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if not self.committed:
            shutil.rmtree(self.path, ignore_errors=True)
        if isinstance(exc, OSError) and not isinstance(exc, RunFolderError | FileExistsError):
            raise self._error(exc) from exc

    def _error(self, exc: OSError) -> RunFolderError:
        what = exc.strerror or str(exc)
        name = f" (writing {Path(exc.filename).name})" if exc.filename else ""
        return RunFolderError(
            exc.errno, f"could not write the run folder {self.final}: {what}{name}; nothing was "
            "kept under that name, free space (or fix permissions) and run again"
        )  # fmt: skip

    def commit(self, record: dict[str, Any]) -> Path:
        """Write the completion record and rename the sibling to the run folder.

        ``record`` gets ``written`` (UTC time), ``host``, ``versions`` and ``files`` added.
        """
        files = {p.name: p.stat().st_size for p in sorted(self.path.iterdir()) if p.is_file()}
        full = {
            **record,
            "written": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            "host": socket.gethostname(),
            "platform": f"{platform.system()} {platform.machine()}",
            "versions": versions(),
            "files": files,
        }
        try:
            text = tomli_w.dumps(full)
            with (self.path / RECORD_FILE).open("x", encoding="utf-8") as fh:
                fh.write(text)
                fh.flush()
                os.fsync(fh.fileno())
            if os.path.lexists(self.final):
                if not self.replace:
                    raise FileExistsError(f"{self.final} already exists")
                move_aside(self.final)
            os.rename(self.path, self.final)
        except FileExistsError:
            raise
        except OSError as exc:
            raise self._error(exc) from exc
        self.committed = True
        return self.final


def describe_incomplete(parent: Path) -> list[str]:
    """Names of the folders in ``parent`` that are not complete runs (for the report)."""
    names = []
    for p in sorted(parent.iterdir()) if parent.is_dir() else []:
        if p.is_dir() and not p.name.startswith(".") and ".old-" not in p.name:
            if read_record(p) is None and any(p.iterdir()):
                names.append(p.name)
    return names


def move_aside(path: str | os.PathLike[str]) -> Path | None:
    """Rename an existing ``path`` to ``<path>.old-<YYYYmmdd-HHMMSS>`` (never deletes data).

    An empty folder is simply removed. Returns the new name, or None if nothing was moved.
    """
    path = Path(path)
    if not os.path.lexists(path):
        return None
    if path.is_dir() and not path.is_symlink() and not any(path.iterdir()):
        path.rmdir()
        return None
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    target = path.with_name(f"{path.name}.old-{stamp}")
    i = 1
    while os.path.lexists(target):
        target = path.with_name(f"{path.name}.old-{stamp}-{i}")
        i += 1
    os.rename(path, target)
    return target
