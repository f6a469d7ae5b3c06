"""Find a control law by ``controller.kind`` and build its controller from a case table.

A kind is a built-in law (:data:`spacecoop.control.laws.BUILTIN`), a law of the user's own
in a Python file (``"laws/my_law.py:name"``, relative to the case file) or an installed
entry point of group ``spacecoop.laws`` (:mod:`.lawfile`).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ..model.system import System
from ..planning.joint_reference import JointReference, ReferencePlan
from . import lawfile
from .law import Law
from .laws import BUILTIN


def controller_kinds() -> list[str]:
    """The built-in kinds and the installed laws' entry-point names."""
    import importlib.metadata

    eps = importlib.metadata.entry_points(group=lawfile.ENTRY_POINTS)
    return sorted({*BUILTIN, *(ep.name for ep in eps)})


def find_law(kind: Any, base: Path | None = None, source: Any = None) -> Law:
    """The law of ``controller.kind``.

    Parameters
    ----------
    kind : str
    base : Path, optional
        The folder a law file's path is relative to (the case file's); default the working
        folder.
    source : LawSource, optional
        The law's code already read (a case sent to a worker carries it): used instead of
        reading the file when its name and law match ``kind``.

    Raises
    ------
    ValueError
        ``controller.kind: ...`` naming the allowed kinds, the missing file, or the file's
        import error.
    """
    if not isinstance(kind, str) or not kind:
        raise ValueError(f"controller.kind: got {kind!r}; want one of {controller_kinds()} "
                         "or 'path/to/law.py:name'")  # fmt: skip
    if kind in BUILTIN:
        return BUILTIN[kind]
    if lawfile.is_file_kind(kind):
        if source is None or not kind.endswith(f"{source.stem}.py:{source.name}"):
            source = lawfile.source_of(kind, base or Path.cwd())
        return lawfile.load(source)
    entry = lawfile.entry_point_source(kind)
    if entry is None:
        raise ValueError(f"controller.kind: got {kind!r}; want one of {controller_kinds()} "
                         "or 'path/to/law.py:name' (a file of your own)")  # fmt: skip
    return lawfile.load(entry)


def build_controller(
    spec: Mapping[str, Any],
    model: System,
    reference: JointReference | ReferencePlan | None = None,
    *,
    base: Path | None = None,
) -> Any:
    """A controller from ``spec`` (a case's ``[controller]`` table: ``kind`` and the law's
    keys), validated against the law's declaration.

    Parameters
    ----------
    spec : mapping
        ``kind`` plus the law's own keys (``gains``, ``internal_force``, ...).
    model : System
        The controller's model of the robot.
    reference : JointReference or ReferencePlan, optional
        The planned motion the controller tracks (a plan is planned window by window as a
        compiled law asks).
    base : Path, optional
        The folder a law file's path is relative to.
    """
    law = find_law(spec.get("kind"), base)
    values = law.validate(spec, model.n_joints, model.n_arms, model)
    return law.controller(model, reference, values)
