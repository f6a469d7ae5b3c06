"""Read and write :class:`~spacecoop.model.system.System` as TOML.

File layout (every key shown is allowed; ``#`` marks optional ones)::

    name = "paper"
    description = "..."                 # free text, ignored on load
    [units]                             # all four keys required
    length = "m"                        # "m" or "mm"
    angle = "deg"                       # "deg" or "rad"
    mass = "kg"                         # "kg"
    inertia = "kg mm^2"                 # "kg m^2" or "kg mm^2"
    [base]
    mass = 500.0
    inertia = [[200, 0, 0], [0, 200, 0], [0, 0, 200]]
    com = [0, 0, 0]                     # default zeros
    box = [1.0, 1.0, 0.6]               # edge lengths drawn by viewers; default from inertia
    [target]                            # whole table optional
    mass = 3.0
    inertia = { xx = 0.1, yy = 0.1, zz = 0.1 }   # xy, xz, yz default 0
    com = [0, 0, 0]                     # default zeros
    [[arms]]
    name = "arm1"
    convention = "modified"             # "modified" or "standard"
    mount = { translation = [0, 0, 0], rpy = [0, 0, 0] }   # default identity
    ee = { translation = [0, 0, 0], rotation = [[1, 0, 0], [0, 1, 0], [0, 0, 1]] }
      [[arms.links]]
      alpha = 0.0
      a = 0.5
      d = 0.34
      theta = 0.0                       # joint offset, default 0
      q0 = -85.07                       # initial joint angle, default 0
      mass = 4.86
      com = [0, 0, -0.183]
      inertia = { xx = 32252.69, yy = 37556.12, zz = 14566.83, xy = 60.07, xz = -1157.8 }

An arm is written in one of three forms. Above, DH rows (``convention`` and per-link
``alpha, a, d, theta``; :mod:`.dh`). Second, joint placements, the form
:func:`dumps_system` writes (per link a ``joint`` table: the placement on the parent link
and the axis, as a URDF ``<joint>``; :class:`~.system.Joint`)::

    [[arms]]
    name = "arm1"
    mount = { translation = [0.5, 0, 0], rpy = [0, 0, 0] }
    root_body = { mass = 4.0, inertia = { xx = 0.01, yy = 0.01, zz = 0.01 } }   # optional
      [[arms.links]]
      name = "shoulder"                 # optional
      joint = { translation = [0, 0, 0.089], rpy = [0, 0, 0], axis = [0, 0, 1],
                lower = -180, upper = 180, velocity = 180, effort = 150 }   # limits optional
      q0 = 10.0
      mass = 3.7
      com = [0, 0, 0]
      inertia = { xx = 0.01, yy = 0.01, zz = 0.006 }

Third, a URDF file (:mod:`.urdf`), relative to the system file::

    [[arms]]
    name = "left"
    urdf = "robots/ur5/ur5_robot.urdf"
    root = "base_link"                  # the link fixed to the mount
    tip = "tool0"                       # the last link of the chain
    mount = { translation = [0, 0.3, 0.3], rpy = [-90, 0, 0] }
    ee = { translation = [0, 0, 0.05] } # tip link -> end effector, default identity
    q0 = [0, -90, 90, 0, 90, 0]         # one angle per revolute joint, default zeros

Lengths (a, d, com, box, translation) use ``units.length``; angles (alpha, theta, q0, rpy,
joint ``lower``/``upper``, ``velocity`` in angle per s) use ``units.angle``; inertias use
``units.inertia``; ``effort`` is in N m. A URDF file is always SI. ``rpy = [roll, pitch,
yaw]`` means ``R = Rz(yaw) Ry(pitch) Rx(roll)``; a transform gives either ``rpy`` or
``rotation``. Everything is converted to SI on load. :func:`dumps_system` writes every arm
as placements in SI units, rotations as matrices and floats in full precision, so a
dump/load round trip is bit-exact and needs no URDF file.
"""

from __future__ import annotations

import os
import re
import tomllib
from pathlib import Path
from typing import Any

import tomli_w

from ._arms_toml import _arm, _arm_dict
from ._toml import (
    _ANGLE,
    _INERTIA,
    _LENGTH,
    _MASS,
    _body,
    _body_dict,
    _context,
    _keys,
    _str,
    _Units,
)
from .system import Base, System, Target, ValidationError

__all__ = ["dumps_system", "load_system", "loads_system", "parse_toml", "read_text", "save_system"]

# A multi-line array of plain numbers as tomli_w writes it (one item a line).
_FLAT_ARRAY = re.compile(r"\[\n((?:[ ]+[-+.0-9a-z]+,\n)+)[ ]*\]")

_HEADER = (
    "# spacecoop system model, written by spacecoop.model.io.dumps_system.\n"
    "# SI units; floats are written in full precision so that loading is exact.\n\n"
)


#: TOML integers are 64-bit (the TOML spec: one that does not fit is an error); Python's
#: parser accepts any size, which then fails where a float is made of it.
_INT64 = 2**63


def _check_ints(value: Any, where: str) -> None:
    """ValueError naming the key of an integer outside TOML's 64-bit range."""
    stack = [(value, where)]
    while stack:
        v, at = stack.pop()
        if isinstance(v, dict):
            stack += [(x, f"{at}.{k}" if at else str(k)) for k, x in v.items()]
        elif isinstance(v, list):
            stack += [(x, f"{at}[{i}]") for i, x in enumerate(v)]
        elif isinstance(v, int) and not isinstance(v, bool) and not -_INT64 <= v < _INT64:
            digits = len(str(abs(v)))
            raise ValueError(f"{at}: integer outside TOML's 64-bit range; got {digits} digits")


def parse_toml(text: str, source: str) -> dict[str, Any]:
    """``tomllib.loads(text)``, with every failure a one-line ValueError naming ``source``:
    invalid TOML, nesting deeper than the parser's recursion allows, and integers outside
    TOML's 64-bit range (naming the key)."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ValueError(f"{source}: invalid TOML: {err}") from None
    except RecursionError:
        raise ValueError(f"{source}: invalid TOML: arrays or tables nested too deeply") from None
    try:
        _check_ints(doc, "")
    except ValueError as err:
        raise ValueError(f"{source}: {err}") from None
    return doc


def read_text(path: str | os.PathLike[str]) -> str:
    """The UTF-8 text of an input file; a file that is not UTF-8 is a ValueError naming it
    and the offending byte's offset."""
    data = Path(path).read_bytes()
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ValueError(
            f"{path}: not UTF-8 text (byte {err.start}: {data[err.start : err.start + 1]!r}); "
            "input files must be UTF-8"
        ) from None


def loads_system(
    text: str, source: str = "<string>", base_dir: str | os.PathLike[str] | None = None
) -> System:
    """Parse a system from TOML text.

    Parameters
    ----------
    text : str
        TOML document in the layout described in this module's docstring.
    source : str, default "<string>"
        Name used in error messages (usually the file name).
    base_dir : str or path-like, optional
        Folder that ``urdf`` paths are relative to (the system file's folder). Needed only
        by URDF arms.

    Returns
    -------
    System
        The validated system, in SI units.

    Raises
    ------
    ValueError
        Invalid TOML, unknown or missing keys, wrong value types, or invalid model data;
        the message names the source and where in it the problem is.
    """
    doc = parse_toml(text, source)
    _keys(doc, source, ("name", "units", "base", "arms"), ("description", "target"))
    where = f"{source}: units"
    ut = doc["units"]
    _keys(ut, where, ("length", "angle", "mass", "inertia"), ())
    _str(ut, "mass", where, _MASS)
    _str(ut, "angle", where, _ANGLE)
    units = _Units(
        length=_str(ut, "length", where, tuple(_LENGTH)),
        angle=ut["angle"],
        inertia=_str(ut, "inertia", where, tuple(_INERTIA)),
    )
    name = _str(doc, "name", source)
    if "description" in doc:
        _str(doc, "description", source)
    base = _body(doc["base"], Base, f"{source}: base", units)
    target = _body(doc["target"], Target, f"{source}: target", units) if "target" in doc else None
    arms_t = doc["arms"]
    if not isinstance(arms_t, list) or not arms_t:
        raise ValueError(f"{source}: arms must be a non-empty array of tables; got {arms_t!r}")
    bdir = None if base_dir is None else Path(base_dir)
    arms = tuple(_arm(t, k, source, units, bdir) for k, t in enumerate(arms_t, start=1))
    try:
        return System(name=name, base=base, arms=arms, target=target)
    except ValidationError as err:
        raise _context(source, err) from err


def load_system(path: str | os.PathLike[str]) -> System:
    """Load a system from a TOML file (see :func:`loads_system`).

    Parameters
    ----------
    path : str or path-like
        File to read; its path is used in error messages.

    Returns
    -------
    System
    """
    path = Path(path)
    return loads_system(read_text(path), source=str(path), base_dir=path.parent)


def dumps_system(system: System) -> str:
    """Serialise a system to TOML text in SI units (exact round trip with :func:`loads_system`).

    Parameters
    ----------
    system : System

    Returns
    -------
    str
    """
    doc: dict[str, Any] = {
        "name": system.name,
        "units": {"length": "m", "angle": "rad", "mass": "kg", "inertia": "kg m^2"},
        "base": _body_dict(system.base),
    }
    if system.target is not None:
        doc["target"] = _body_dict(system.target)
    doc["arms"] = [_arm_dict(arm) for arm in system.arms]
    text = tomli_w.dumps(doc)
    # tomli_w puts every array item on its own line; write vectors and matrix rows on one.
    compact = _FLAT_ARRAY.sub(_join_items, text)
    if tomllib.loads(compact) != doc:  # pragma: no cover - safety net, never expected
        raise RuntimeError("dumps_system: compacted TOML does not reproduce the data")
    return _HEADER + compact


def _join_items(match: re.Match[str]) -> str:
    return "[" + ", ".join(item.rstrip(",") for item in match.group(1).split()) + "]"


def save_system(system: System, path: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
    """Write a system to a TOML file in SI units.

    Parameters
    ----------
    system : System
    path : str or path-like
        Destination file.
    overwrite : bool, default False
        Replace an existing file. Without it an existing file is an error.

    Returns
    -------
    pathlib.Path
        The path written, so that ``load_system(save_system(s, p)) == s``.

    Raises
    ------
    FileExistsError
        If ``path`` exists and ``overwrite`` is false.
    """
    path = Path(path)
    text = dumps_system(system)
    try:
        with path.open("w" if overwrite else "x", encoding="utf-8") as fh:
            fh.write(text)
    except FileExistsError:
        raise FileExistsError(f"{path} already exists; pass overwrite=True to replace it") from None
    return path
