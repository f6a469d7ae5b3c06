"""Control laws of the user's own: a Python file named by the case, or an installed entry point.

``[controller] kind = "laws/my_law.py:super_twisting"`` names a file (relative to the case
file) and the :class:`~.law.Law` in it, by the module attribute of that name or the
``Law.name``; ``kind = "name"`` may also be an entry point of group ``spacecoop.laws``
(``name = "package.module:ATTR"`` in the installing package's metadata), whose module must
be one self-contained file (absolute imports). **A case that names a Python file runs that
file's code**, as importing it would.

How the code is loaded, so that numba's disk cache never runs stale machine code: the file's
bytes are hashed (SHA-256) and copied into a content-addressed store beside the numba cache
(:func:`spacecoop._jit.law_store`, ``<sha16>/<stem>.py``), and imported from there as the
module ``spacecoop_law_<sha16>``. Every class and function of the law then lives in a
module whose name changes with the file's content, and the compiled loop, whose cache entries
are keyed by the types of the law's bundles, gets new entries after an edit instead of the
old machine code. A module finder in :mod:`spacecoop._jit` imports any stored version by
that name, so the cache indexes, which name the bundle classes of every version compiled,
unpickle in any process.

The text travels with the case (:class:`LawSource`): a Dask worker receives the case by value
(``Case.__reduce__``), writes the text into its own store and imports it from there, never
reading the user's file; a run folder keeps a copy (``law/<stem>.py``, its ``case.toml``
names that copy) and its SHA-256 (``complete.toml``), so a saved case re-runs bit for bit
after the original file changed or was deleted.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import importlib.metadata
import importlib.util
import os
import re
from dataclasses import dataclass
from pathlib import Path

from .._jit import LAW_MODULE_PREFIX, law_store
from .law import Law

#: The entry-point group of installed laws.
ENTRY_POINTS = "spacecoop.laws"
_KIND = re.compile(r"(?P<path>.+\.py):(?P<name>[A-Za-z_][A-Za-z0-9_]*)")
#: The folder of a run that holds the copy of its law file.
RUN_LAW_DIR = "law"


@dataclass(frozen=True)
class LawSource:
    """A law's code as loaded: the file it came from, the law's name in it, the text.

    Attributes
    ----------
    origin : str
        The file read (absolute), or ``entry point <name>``.
    name : str
        The law's name in the file (the part of ``kind`` after the colon).
    text : str
        The file's text, as hashed.
    sha256 : str
        Hex SHA-256 of the UTF-8 text.
    stem : str
        The file's name without ``.py``.
    """

    origin: str
    name: str
    text: str
    sha256: str
    stem: str

    @property
    def module(self) -> str:
        """The module the law is imported as."""
        return LAW_MODULE_PREFIX + self.sha256[:16]

    @property
    def run_kind(self) -> str:
        """``controller.kind`` of a run folder's ``case.toml``: its copy of the file."""
        return f"{RUN_LAW_DIR}/{self.stem}.py:{self.name}"


def is_file_kind(kind: str) -> bool:
    """Whether ``controller.kind`` names a Python file (``path.py:name``)."""
    return _KIND.fullmatch(kind) is not None


def source_of(kind: str, base: Path) -> LawSource:
    """The :class:`LawSource` of ``kind`` = ``path.py:name``, the path relative to ``base``.

    Raises
    ------
    ValueError
        Naming the file when it is missing or not UTF-8 text.
    """
    match = _KIND.fullmatch(kind)
    if match is None:
        raise ValueError(f"controller.kind: {kind!r} is not 'path/to/file.py:law_name'")
    path = (base / match["path"]).resolve()
    if not path.is_file():
        raise ValueError(f"controller.kind = {kind!r}: no such law file {path}")
    try:
        text = path.read_bytes().decode("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"controller.kind = {kind!r}: cannot read {path}: {exc}") from None
    return _source(str(path), match["name"], text, path.stem)


def _source(origin: str, name: str, text: str, stem: str) -> LawSource:
    sha = hashlib.sha256(text.encode("utf-8")).hexdigest()
    return LawSource(origin, name, text, sha, stem)


def entry_point_source(kind: str) -> LawSource | None:
    """The source of the installed law ``kind`` (group :data:`ENTRY_POINTS`), or None."""
    eps = importlib.metadata.entry_points(group=ENTRY_POINTS)
    match = [ep for ep in eps if ep.name == kind]
    if not match:
        return None
    module, _, attr = match[0].value.partition(":")
    spec = importlib.util.find_spec(module)
    if spec is None or spec.origin is None or not spec.origin.endswith(".py"):
        raise ValueError(f"controller.kind = {kind!r}: entry point {match[0].value!r} is not "
                         "a Python file")  # fmt: skip
    text = Path(spec.origin).read_text(encoding="utf-8")
    return _source(f"entry point {kind}", attr or kind, text, Path(spec.origin).stem)


def load_law(path: str | os.PathLike[str], name: str) -> Law:
    """The law ``name`` of the Python file ``path``, loaded as a case's ``controller.kind =
    "path.py:name"`` loads it (from the law store, named after its SHA-256): the Python API
    for a law of the user's own, e.g. ``load_law("laws/my_law.py", "my_law").controller(
    system, reference, gains={...})``.

    Parameters
    ----------
    path : str or path-like
        The law's Python file.
    name : str
        The name of its :class:`~spacecoop.control.Law` declaration.

    Returns
    -------
    Law
        The law, its source recorded (a run folder keeps a copy).
    """
    p = Path(path)
    return load(source_of(f"{p.name}:{name}", p.parent))


def load(source: LawSource) -> Law:
    """The :class:`~.law.Law` of ``source``, imported from the store (see the module
    docstring); the law carries its source.

    Raises
    ------
    ValueError
        The file fails to import (its error, with the file), or declares no law of that name.
    """
    _store(source)
    try:
        module = importlib.import_module(source.module)
    except Exception as exc:  # the user's code: any error it raises is a bad law file
        raise ValueError(f"controller.kind: law file {source.origin} failed to load: "
                         f"{type(exc).__name__}: {exc}") from exc  # fmt: skip
    _version_names(module, source)
    law = getattr(module, source.name, None)
    if not isinstance(law, Law):
        found = [v for v in vars(module).values() if isinstance(v, Law) and v.name == source.name]
        if not found:
            names = sorted(v.name for v in vars(module).values() if isinstance(v, Law))
            raise ValueError(f"controller.kind: {source.origin} declares no law "
                             f"{source.name!r} (a spacecoop.control.Law); it declares "
                             f"{names or 'none'}")  # fmt: skip
        law = found[0]
    return dataclasses.replace(law, source=source)


def _version_names(module: object, source: LawSource) -> None:
    """Give the bundle classes of ``module`` names of their version (``STParams`` ->
    ``STParams_<sha8>``, once): numba names a compiled loop's machine code after the type
    names of its arguments, not their modules, so two versions of a law loaded in one process
    (an edit in a notebook, a long-lived Dask worker) would otherwise share the loop compiled
    first. ``__qualname__`` stays, so pickle still finds the class in its module."""
    tag = f"_{source.sha256[:8]}"
    for value in list(vars(module).values()):
        if (
            isinstance(value, type)
            and hasattr(value, "_fields")
            and value.__module__ == source.module
            and not value.__name__.endswith(tag)
        ):
            value.__name__ += tag  # fmt: skip


def _store(source: LawSource) -> Path:
    """The stored copy of ``source`` (written once, atomically: other processes may read it)."""
    folder = law_store() / source.sha256[:16]
    path = folder / f"{source.stem}.py"
    if path.is_file():
        return path
    folder.mkdir(parents=True, exist_ok=True)
    tmp = folder / f".{source.stem}.{os.getpid()}.tmp"
    tmp.write_text(source.text, encoding="utf-8")
    os.replace(tmp, path)
    return path
