"""TOML parsing helpers of the system files (private to :mod:`.io`): units, key checks,
numbers, inertias, transforms and bodies, each error naming the file and the key."""

from __future__ import annotations

from typing import Any

import numpy as np

from .system import Base, RootBody, Target, ValidationError

_LENGTH = {"m": 1.0, "mm": 1e3}  # divisor to m
_INERTIA = {"kg m^2": 1.0, "kg mm^2": 1e6}  # divisor to kg m^2
_ANGLE = ("rad", "deg")
_MASS = ("kg",)
_INERTIA_KEYS = ("xx", "yy", "zz", "xy", "xz", "yz")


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


def _body(
    table: Any, cls: type[Base] | type[Target] | type[RootBody], where: str, units: _Units
) -> Any:
    _keys(table, where, ("mass", "inertia"), ("com", "box"))
    mass = _num(table["mass"], "mass", where)
    inertia = _inertia(table["inertia"], where, units)
    com = units.length(_nums(table.get("com", [0, 0, 0]), (3,), "com", where))
    box = units.length(_nums(table["box"], (3,), "box", where)) if "box" in table else None
    try:
        return cls(mass=mass, inertia=inertia, com=com, box=box)
    except ValidationError as err:
        raise _context(where, err) from err


def _list(arr: np.ndarray) -> Any:
    return arr.tolist()


def _body_dict(body: Base | Target | RootBody) -> dict[str, Any]:
    out = {"mass": body.mass, "inertia": _list(body.inertia), "com": _list(body.com)}
    if body.box is not None:
        out["box"] = _list(body.box)
    return out


def _transform_dict(mat: np.ndarray) -> dict[str, Any]:
    return {"translation": _list(mat[:3, 3]), "rotation": _list(mat[:3, :3])}
