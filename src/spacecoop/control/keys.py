"""The case keys of a control law, declared once in the law's module.

A law lists its keys as ``{"gains.K1": PerJoint(...), "delay_steps": Count(...), ...}``,
each dotted below the case file's ``[controller]`` table. From that one table come the
case-file check (unknown and missing keys, shapes, bounds), the error text, the defaults
``spacecoop show`` prints and the validated :class:`Values` the law builds its compiled
bundles from (:class:`~spacecoop.control.law.Law`). An error names the key and the expected
form, e.g. ``controller.gains.Lambda1: 5 values; want one per joint, 12 (2 arms x 6 joints)``.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "Choice", "Count", "Key", "PerAxis", "PerJoint", "PerWrench", "Scalar", "Values",
    "validate", "per_joint",
]  # fmt: skip

#: What a key's value is sized by: the joints, the 6 task axes (x, y, z, rx, ry, rz, the
#: columns of Eq. 51), the 6m internal-force components, or nothing (one number).
SIZES = ("joint", "axis", "wrench", "scalar", "count", "choice")
_ABSENT = object()


@dataclass(frozen=True)
class Key:
    """One case key of a law.

    Attributes
    ----------
    size : str
        One of :data:`SIZES`.
    unit : str
        SI unit of the value ("" for none).
    default : object
        The value when the case does not give the key; ``None``: the key is optional and
        off when absent (e.g. a torque limit); a callable ``(n, m) -> value`` for a default
        that depends on the system. A list default must fit the system's size.
    low : float, optional
        Lower bound; ``strict`` makes it exclusive (``> low``), else ``>= low``.
    choices : tuple of str
        The allowed values of a ``choice`` key.
    doc : str
        What the key means (one line; cite the equation).
    in_table : object
        The value when the key's own table is given without it (an option switched on by
        its table, e.g. ``[controller.pose_loop]``); None: ``default`` as well.
    named : tuple of (str, str, callable)
        Words the key takes besides numbers, as ``(word, meaning, resolve)``:
        ``resolve(model, name, want)`` gives the value from the controller's model (a
        :class:`~spacecoop.model.system.System`), e.g. ``torque_limit = "urdf"``, the
        joints' effort limits; it raises ValueError naming ``name`` when the model lacks it.
    """

    size: str
    unit: str = ""
    default: Any = None
    low: float | None = None
    strict: bool = True
    choices: tuple[str, ...] = ()
    doc: str = ""
    in_table: Any = None
    named: tuple[tuple[str, str, Callable[[Any, str, str], Any]], ...] = ()

    def __post_init__(self) -> None:
        if self.size not in SIZES:
            raise ValueError(f"Key.size must be one of {SIZES}; got {self.size!r}")
        if self.size == "choice" and not self.choices:
            raise ValueError("a choice key needs its choices")

    def expected(self, n: int, m: int) -> str:
        """The expected form, for an error message."""
        bound = self._bound_text()
        if self.size == "choice":
            return "one of " + ", ".join(map(repr, self.choices))
        if self.size == "count":
            return f"a whole number{bound}"
        if self.size == "scalar":
            return f"a finite number{bound}"
        count, what = self._count(n, m)
        words = "".join(f", or {w!r} ({meaning})" for w, meaning, _ in self.named)
        return f"a finite number{bound} or a list of {count} ({what}){words}"

    def _bound_text(self) -> str:
        if self.low is None:
            return ""
        return f" {'>' if self.strict else '>='} {self.low:g}"

    def _count(self, n: int, m: int) -> tuple[int, str]:
        if self.size == "joint":
            if not m:  # the Python API: joints, whatever the arms
                return n, "one per joint"
            per = f"{m} arms x {n // m} joints" if n % m == 0 else f"{n} joints on {m} arms"
            return n, f"one per joint, {n} ({per})"
        if self.size == "axis":
            return 6, "one per task axis x, y, z, rx, ry, rz"
        return 6 * m, f"one per internal-force component, 6 per arm, {6 * m} ({m} arms)"

    def default_for(self, n: int, m: int) -> Any:
        """The default of a system with ``n`` joints on ``m`` arms."""
        return self.default(n, m) if callable(self.default) else self.default

    def check(self, name: str, value: Any, n: int, m: int, model: Any = None) -> Any:
        """``value`` validated: an (size,) float array, a float, an int or a str.

        ``model``: the controller's model, which a word of :attr:`named` reads (required
        then).

        Raises
        ------
        ValueError
            ``"<name>: <what is wrong>; want <expected form>"``.
        """
        want = self.expected(n, m)
        if isinstance(value, str) and self.named and self.size != "choice":
            resolve = next((r for w, _, r in self.named if w == value), None)
            if resolve is None:
                raise ValueError(f"{name}: got {value!r}; want {want}")
            if model is None:
                raise ValueError(f"{name}: got {value!r}, which reads the controller's model, "
                                 f"and none was given; want {want}")  # fmt: skip
            value = resolve(model, name, want)
        if self.size == "choice":
            if not isinstance(value, str) or value not in self.choices:
                raise ValueError(f"{name}: got {value!r}; want {want}")
            return value
        if self.size == "count":
            ok = isinstance(value, numbers.Integral) and not isinstance(value, bool)
            if not ok or not self._within(float(value)):
                raise ValueError(f"{name}: got {value!r}; want {want}")
            return int(value)
        if self.size == "scalar":
            x = _number(value)
            if x is None or not self._within(x):
                raise ValueError(f"{name}: got {value!r}; want {want}")
            return x
        count, _ = self._count(n, m)
        if isinstance(value, (list, tuple, np.ndarray)):
            seq = list(np.asarray(value).ravel()) if isinstance(value, np.ndarray) else list(value)
            if len(seq) != count:
                raise ValueError(f"{name}: {len(seq)} values; want {want}")
            xs = [_number(v) for v in seq]
            bad = [i for i, x in enumerate(xs) if x is None or not self._within(x)]
            if bad:
                raise ValueError(f"{name}: entry {bad[0]} is {seq[bad[0]]!r}; want {want}")
            arr = np.array(xs, dtype=float)
        else:
            x = _number(value)
            if x is None or not self._within(x):
                raise ValueError(f"{name}: got {value!r}; want {want}")
            arr = np.full(count, x)
        arr.setflags(write=False)
        return arr

    def _within(self, x: float) -> bool:
        if not math.isfinite(x):
            return False
        if self.low is None:
            return True
        return x > self.low if self.strict else x >= self.low


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return None
    return float(value)


def PerJoint(unit: str, default: Any, *, low: float | None = 0.0, strict: bool = True,
             doc: str = "", named: tuple[tuple[str, str, Any], ...] = ()) -> Key:  # fmt: skip
    """A gain with one value per joint (a number is broadcast), ``> 0`` unless told;
    ``named``: words it also takes (:attr:`Key.named`)."""
    return Key("joint", unit, default, low, strict, (), doc, None, tuple(named))


def PerAxis(unit: str, default: Any, *, low: float | None = 0.0, strict: bool = True,
            doc: str = "", in_table: Any = None) -> Key:  # fmt: skip
    """A gain with one value per task axis x, y, z, rx, ry, rz, ``> 0`` unless told."""
    return Key("axis", unit, default, low, strict, (), doc, in_table)


def PerWrench(unit: str, default: Any, *, low: float | None = None, strict: bool = True,
              doc: str = "") -> Key:  # fmt: skip
    """A value per internal-force component (6 per arm: force, then moment)."""
    return Key("wrench", unit, default, low, strict, (), doc)


def Scalar(unit: str, default: Any, *, low: float | None = 0.0, strict: bool = True,
           doc: str = "") -> Key:  # fmt: skip
    """One number, ``> 0`` unless told."""
    return Key("scalar", unit, default, low, strict, (), doc)


def Count(default: int, *, low: int = 1, doc: str = "") -> Key:
    """A whole number ``>= low``."""
    return Key("count", "", default, float(low), False, (), doc)


def Choice(choices: tuple[str, ...], default: str, *, doc: str = "") -> Key:
    """One of a few names."""
    return Key("choice", "", default, None, True, tuple(choices), doc)


class Values(Mapping[str, Any]):
    """The validated values of a law's keys (dotted names, defaults filled in; ``None`` for
    an absent optional key), for a system of ``n`` joints on ``m`` arms."""

    def __init__(self, values: Mapping[str, Any], n: int, m: int) -> None:
        self._v = dict(values)
        self.n = n
        self.m = m

    def __getitem__(self, key: str) -> Any:
        return self._v[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._v)

    def __len__(self) -> int:
        return len(self._v)

    def __repr__(self) -> str:
        return f"Values({self._v!r})"

    def given(self) -> dict[str, Any]:
        """The values as plain lists and numbers (for a config or a case file)."""
        return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in self._v.items()}


def _flatten(table: Mapping[str, Any], subtables: set[str], where: str) -> dict[str, Any]:
    """``{"gains": {"K1": 1}}`` -> ``{"gains.K1": 1}`` for the declared sub-tables."""
    flat: dict[str, Any] = {}
    for key, value in table.items():
        if key in subtables:
            if not isinstance(value, Mapping):
                raise ValueError(f"{where}.{key}: got {value!r}; want a table")
            for sub, v in value.items():
                flat[f"{key}.{sub}"] = v
        else:
            flat[key] = value
    return flat


def validate(
    keys: Mapping[str, Key],
    table: Mapping[str, Any],
    n: int,
    m: int,
    *,
    where: str = "controller",
    ignore: tuple[str, ...] = ("kind", "model"),
    checks: Callable[[dict[str, Any]], None] | None = None,
    model: Any = None,
) -> Values:
    """The values of ``keys`` in ``table`` (a ``[controller]`` table), validated; ``model``
    (the controller's model) for the keys that read it (:attr:`Key.named`).

    Raises
    ------
    ValueError
        An unknown key (with the allowed keys of its table), or a value that does not fit
        its key; the message names the key as ``<where>.<key>``.
    """
    subtables = {k.split(".", 1)[0] for k in keys if "." in k}
    flat = _flatten({k: v for k, v in table.items() if k not in ignore}, subtables, where)
    unknown = sorted(set(flat) - set(keys))
    if unknown:
        bad = unknown[0]
        head = bad.rsplit(".", 1)[0] if "." in bad else ""
        allowed = sorted(k.split(".", 1)[1] if head else k for k in keys
                         if (k.rsplit(".", 1)[0] if "." in k else "") == head)  # fmt: skip
        allowed += sorted(subtables) if not head else []
        allowed += list(ignore) if not head else []
        label = f"[{where}.{head}]" if head else f"[{where}]"
        raise ValueError(f"{where}.{bad}: unknown key; allowed in {label}: "
                         f"{', '.join(sorted(set(allowed)))}")  # fmt: skip
    out: dict[str, Any] = {}
    for name, key in keys.items():
        value = flat.get(name, _ABSENT)
        if value is _ABSENT and key.in_table is not None and name.split(".", 1)[0] in table:
            value = key.in_table
        if value is _ABSENT:
            value = key.default_for(n, m)
            if value is None:
                out[name] = None
                continue
            try:
                out[name] = key.check(f"{where}.{name}", value, n, m, model)
            except ValueError as exc:  # a default sized for the paper's system
                raise ValueError(f"{exc} (the default does not fit this system: give the "
                                 "key)") from None  # fmt: skip
            continue
        out[name] = key.check(f"{where}.{name}", value, n, m, model)
    if checks is not None:
        checks(out)
    return Values(out, n, m)


def per_joint(value: Any, n: int, name: str, *, positive: bool = True) -> np.ndarray:
    """A gain as a writable (n,) array from a number or a list of ``n``, finite and > 0
    (``positive``) or >= 0: the Python API of the simple controllers (case files go through
    :func:`validate`). ValueError naming ``name`` otherwise."""
    return Key("joint", "", None, 0.0, positive).check(name, value, n, 0).copy()
