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

Lengths (a, d, com, box, translation) use ``units.length``; angles (alpha, theta, q0, rpy) use
``units.angle``; inertias use ``units.inertia``. ``rpy = [roll, pitch, yaw]`` means
``R = Rz(yaw) Ry(pitch) Rx(roll)``; a transform gives either ``rpy`` or ``rotation``.
Everything is converted to SI on load. :func:`dumps_system` writes SI units, rotations as
matrices and floats in full precision, so a dump/load round trip is bit-exact.
"""

from __future__ import annotations

import os
import re
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from .system import Arm, Base, DHRow, Link, System, Target, ValidationError

__all__ = ["dumps_system", "load_system", "loads_system", "parse_toml", "read_text", "save_system"]

_LENGTH = {"m": 1.0, "mm": 1e3}  # divisor to m
_INERTIA = {"kg m^2": 1.0, "kg mm^2": 1e6}  # divisor to kg m^2
_ANGLE = ("rad", "deg")
_MASS = ("kg",)
_INERTIA_KEYS = ("xx", "yy", "zz", "xy", "xz", "yz")

# A multi-line array of plain numbers as tomli_w writes it (one item a line).
_FLAT_ARRAY = re.compile(r"\[\n((?:[ ]+[-+.0-9a-z]+,\n)+)[ ]*\]")

_HEADER = (
    "# spacecoop system model, written by spacecoop.model.io.dumps_system.\n"
    "# SI units; floats are written in full precision so that loading is exact.\n\n"
)


class _Units:
    """Conversion of file values to SI."""

    def __init__(self, length: str, angle: str, inertia: str) -> None:
        self._length = _LENGTH[length]
        self._deg = angle == "deg"
        self._inertia = _INERTIA[inertia]

    def length(self, x: Any) -> Any:
        return x if self._length == 1.0 else np.asarray(x) / self._length

    def angle(self, x: Any) -> Any:
        return np.radians(x) if self._deg else x

    def inertia(self, x: Any) -> Any:
        return x if self._inertia == 1.0 else np.asarray(x) / self._inertia


def _keys(table: Any, where: str, required: tuple[str, ...], optional: tuple[str, ...]) -> None:
    """Check that ``table`` is a table with all required and no unknown keys."""
    if not isinstance(table, dict):
        raise ValueError(f"{where}: expected a table; got {table!r}")
    unknown = [k for k in table if k not in required and k not in optional]
    if unknown:
        allowed = ", ".join(sorted(required + optional))
        names = ", ".join(repr(k) for k in unknown)
        raise ValueError(f"{where}: unknown key(s) {names} (allowed: {allowed})")
    missing = [k for k in required if k not in table]
    if missing:
        raise ValueError(f"{where}: missing required key(s) {', '.join(repr(k) for k in missing)}")


def _num(value: Any, key: str, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{where}: {key} must be a number; got {value!r}")
    return float(value)


def _nums(value: Any, shape: tuple[int, ...], key: str, where: str) -> np.ndarray:
    """Nested list of numbers of the given shape as a float array."""
    form = f"a list of {shape[0]} numbers" if len(shape) == 1 else f"a {shape} nested list"

    def ok(v: Any, dims: tuple[int, ...]) -> bool:
        if not dims:
            return isinstance(v, int | float) and not isinstance(v, bool)
        return isinstance(v, list) and len(v) == dims[0] and all(ok(x, dims[1:]) for x in v)

    if not ok(value, shape):
        raise ValueError(f"{where}: {key} must be {form}; got {value!r}")
    return np.array(value, dtype=np.float64)


def _str(table: dict[str, Any], key: str, where: str, allowed: tuple[str, ...] = ()) -> str:
    value = table[key]
    if not isinstance(value, str) or (allowed and value not in allowed):
        form = "one of " + ", ".join(repr(a) for a in allowed) if allowed else "a string"
        raise ValueError(f"{where}: {key} must be {form}; got {value!r}")
    return value


def _inertia(value: Any, where: str, units: _Units) -> Any:
    if isinstance(value, dict):
        _keys(value, f"{where}: inertia", _INERTIA_KEYS[:3], _INERTIA_KEYS[3:])
        e = {k: _num(value.get(k, 0.0), f"inertia.{k}", where) for k in _INERTIA_KEYS}
        mat = np.array(
            [
                [e["xx"], e["xy"], e["xz"]],
                [e["xy"], e["yy"], e["yz"]],
                [e["xz"], e["yz"], e["zz"]],
            ]
        )
    else:
        mat = _nums(value, (3, 3), "inertia", where)
    return units.inertia(mat)


def _rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    """``Rz(yaw) @ Ry(pitch) @ Rx(roll)`` for ``rpy = (roll, pitch, yaw)`` in rad."""
    (cr, cp, cy), (sr, sp, sy) = np.cos(rpy), np.sin(rpy)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx


def _transform(value: Any, key: str, where: str, units: _Units) -> np.ndarray:
    here = f"{where}: {key}"
    _keys(value, here, (), ("translation", "rpy", "rotation"))
    if "rpy" in value and "rotation" in value:
        raise ValueError(f"{here}: give either 'rpy' or 'rotation', not both")
    mat = np.eye(4)
    if "translation" in value:
        mat[:3, 3] = units.length(_nums(value["translation"], (3,), "translation", here))
    if "rpy" in value:
        mat[:3, :3] = _rpy_matrix(units.angle(_nums(value["rpy"], (3,), "rpy", here)))
    if "rotation" in value:
        mat[:3, :3] = _nums(value["rotation"], (3, 3), "rotation", here)
    return mat


def _context(where: str, err: ValueError) -> ValueError:
    detail = err.detail if isinstance(err, ValidationError) else str(err)
    return ValueError(f"{where}: {detail}")


def _body(table: Any, cls: type[Base] | type[Target], where: str, units: _Units) -> Any:
    _keys(table, where, ("mass", "inertia"), ("com", "box"))
    mass = _num(table["mass"], "mass", where)
    inertia = _inertia(table["inertia"], where, units)
    com = units.length(_nums(table.get("com", [0, 0, 0]), (3,), "com", where))
    box = units.length(_nums(table["box"], (3,), "box", where)) if "box" in table else None
    try:
        return cls(mass=mass, inertia=inertia, com=com, box=box)
    except ValidationError as err:
        raise _context(where, err) from err


def _link(table: Any, where: str, units: _Units) -> tuple[Link, float]:
    _keys(table, where, ("alpha", "a", "d", "mass", "com", "inertia"), ("theta", "q0"))

    def num(key: str) -> float:
        return _num(table.get(key, 0.0), key, where)

    try:
        dh = DHRow(
            alpha=units.angle(num("alpha")),
            a=units.length(num("a")),
            d=units.length(num("d")),
            theta=units.angle(num("theta")),
        )
        link = Link(
            dh=dh,
            mass=num("mass"),
            com=units.length(_nums(table["com"], (3,), "com", where)),
            inertia=_inertia(table["inertia"], where, units),
        )
        q0 = float(units.angle(num("q0")))
    except ValidationError as err:
        raise _context(where, err) from err
    return link, q0


def _arm(table: Any, index: int, source: str, units: _Units) -> Arm:
    where = f"{source}: arm #{index}"
    _keys(table, where, ("name", "convention", "links"), ("mount", "ee"))
    name = _str(table, "name", where)
    where = f"{source}: arm {name!r}"
    links_t = table["links"]
    if not isinstance(links_t, list) or not links_t:
        raise ValueError(f"{where}: links must be a non-empty array of tables; got {links_t!r}")
    parsed = [_link(t, f"{where} link {k}", units) for k, t in enumerate(links_t, start=1)]
    kwargs: dict[str, Any] = {}
    for key in ("mount", "ee"):
        if key in table:
            kwargs[key] = _transform(table[key], key, where, units)
    try:
        return Arm(
            name=name,
            links=tuple(link for link, _ in parsed),
            convention=_str(table, "convention", where),
            q0=np.array([q for _, q in parsed]),
            **kwargs,
        )
    except ValidationError as err:
        raise _context(where, err) from err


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


def loads_system(text: str, source: str = "<string>") -> System:
    """Parse a system from TOML text.

    Parameters
    ----------
    text : str
        TOML document in the layout described in this module's docstring.
    source : str, default "<string>"
        Name used in error messages (usually the file name).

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
    arms = tuple(_arm(t, k, source, units) for k, t in enumerate(arms_t, start=1))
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
    return loads_system(read_text(path), source=str(path))


def _list(arr: np.ndarray) -> Any:
    return arr.tolist()


def _body_dict(body: Base | Target) -> dict[str, Any]:
    out = {"mass": body.mass, "inertia": _list(body.inertia), "com": _list(body.com)}
    if body.box is not None:
        out["box"] = _list(body.box)
    return out


def _transform_dict(mat: np.ndarray) -> dict[str, Any]:
    return {"translation": _list(mat[:3, 3]), "rotation": _list(mat[:3, :3])}


def _arm_dict(arm: Arm) -> dict[str, Any]:
    out: dict[str, Any] = {"name": arm.name, "convention": arm.convention}
    for key in ("mount", "ee"):
        mat = getattr(arm, key)
        if not np.array_equal(mat, np.eye(4)):
            out[key] = _transform_dict(mat)
    out["links"] = [
        {
            "alpha": link.dh.alpha,
            "a": link.dh.a,
            "d": link.dh.d,
            "theta": link.dh.theta,
            "q0": float(q0),
            "mass": link.mass,
            "com": _list(link.com),
            "inertia": _list(link.inertia),
        }
        for link, q0 in zip(arm.links, arm.q0, strict=True)
    ]
    return out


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
