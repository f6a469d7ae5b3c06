"""Immutable, validated description of a free-floating multi-arm space robot.

All quantities are SI (m, rad, kg, kg m^2). Every class is a frozen dataclass whose array
fields are float64, read-only copies of what was passed in; construction validates the data
and raises :class:`ValidationError` (a :class:`ValueError`) naming the field, the expected
form and the value given.

Equality is exact: two records are equal when all their numbers are bit-identical (negative
zeros are normalised to ``+0.0`` on construction, so ``-0.0`` and ``0.0`` compare equal).
Records are hashable and can be used as cache keys.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Self, cast

import numpy as np
import numpy.typing as npt

from ._validate import (
    ValidationError,
    _array,
    _check_rotation,
    _fmt_tuple,
    _inertia,
    _name,
    _positive,
    _scalar,
    _transform,
)

__all__ = ["CONVENTIONS", "Arm", "Base", "DHRow", "Joint", "Link", "RootBody", "System", "Target"]
__all__ += ["ValidationError", "rigid_transform"]

#: DH conventions understood by :class:`Arm`.
CONVENTIONS: tuple[str, ...] = ("modified", "standard")


# --------------------------------------------------------------------------- helpers


def _require(owner: str, name: str, value: Any, cls: type) -> None:
    if not isinstance(value, cls):
        raise TypeError(f"{owner}: {name} must be a {cls.__name__}; got {type(value).__name__}")


def rigid_transform(
    rotation: npt.ArrayLike | None = None, translation: npt.ArrayLike | None = None
) -> np.ndarray:
    """Build a (4, 4) homogeneous transform.

    Parameters
    ----------
    rotation : array_like, shape (3, 3), optional
        Proper rotation matrix (orthonormal within 1e-9, det +1). Identity if omitted.
    translation : array_like, shape (3,), optional
        Translation in m. Zero if omitted.

    Returns
    -------
    numpy.ndarray, shape (4, 4)
        A new, writable array ``[[R, t], [0, 0, 0, 1]]``.

    Raises
    ------
    ValueError
        If the rotation is not a proper rotation or a shape is wrong.
    """
    owner = "rigid_transform"
    mat = np.eye(4)
    if rotation is not None:
        rot = _array(owner, "rotation", rotation, (3, 3), "a (3, 3) rotation matrix")
        _check_rotation(owner, "rotation", rot)
        mat[:3, :3] = rot
    if translation is not None:
        mat[:3, 3] = _array(owner, "translation", translation, (3,), "a (3,) vector in m")
    return mat


# --------------------------------------------------------------------------- records


class _Record:
    """Exact, hashable equality over dataclass fields (arrays compared bit for bit)."""

    def _key(self) -> tuple[Any, ...]:
        out: list[Any] = []
        for f in dataclasses.fields(cast(Any, self)):
            v = getattr(self, f.name)
            out.append((v.shape, v.tobytes()) if isinstance(v, np.ndarray) else v)
        return tuple(out)

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        return self._key() == cast(_Record, other)._key()

    def __hash__(self) -> int:
        return hash((type(self).__name__, self._key()))

    def replace(self, **changes: Any) -> Self:
        """Return a validated copy with the given fields replaced (``dataclasses.replace``)."""
        return cast(Self, dataclasses.replace(cast(Any, self), **changes))


@dataclass(frozen=True, eq=False)
class DHRow(_Record):
    """One row of a Denavit-Hartenberg table: one way to write a :class:`Joint`'s placement.

    :func:`spacecoop.model.dh.dh_arm` turns a table of rows into an :class:`Arm`.

    Parameters
    ----------
    alpha : float
        Link twist in rad (modified DH: alpha_{k-1}; standard DH: alpha_k).
    a : float
        Link length in m (modified DH: a_{k-1}; standard DH: a_k).
    d : float
        Link offset in m.
    theta : float, default 0.0
        Joint angle offset in rad, added to the joint coordinate q.
    """

    alpha: float
    a: float
    d: float
    theta: float = 0.0

    def __post_init__(self) -> None:
        for name in ("alpha", "a", "d", "theta"):
            object.__setattr__(self, name, _scalar("DHRow", name, getattr(self, name)))


_Z = (0.0, 0.0, 1.0)
_AXIS_TOL = 1e-9  # |norm - 1| allowed in a joint axis


@dataclass(frozen=True, eq=False)
class Joint(_Record):
    """A revolute joint: where it sits on its parent body and the axis it turns about.

    The link it drives has the frame ``T_parent(q) = [rotation, translation] Rot(axis, q)``
    in its parent's frame (the previous link, or the arm's root frame for the first joint),
    as a URDF ``<joint>`` with its ``<origin>`` and ``<axis>``.

    Parameters
    ----------
    rotation : array_like, shape (3, 3), default identity
        Parent frame -> joint frame at q = 0, a proper rotation.
    translation : array_like, shape (3,), default zeros
        Joint frame origin in the parent frame, m.
    axis : array_like, shape (3,), default (0, 0, 1)
        Rotation axis in the joint frame; unit length within 1e-9, stored as given (the
        dynamics use ``axis / |axis|``, so a dump/load round trip stays exact).
    name : str, default ""
        The joint's name in its source (a URDF joint name), for messages.
    lower, upper : float, default -inf, +inf
        Position limits in rad, ``lower <= upper``.
    velocity : float, default inf
        Speed limit in rad/s, > 0.
    effort : float, default inf
        Torque limit in N m, > 0.
    """

    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    translation: np.ndarray = field(default_factory=lambda: np.zeros(3))
    axis: np.ndarray = field(default_factory=lambda: np.array(_Z))
    name: str = ""
    lower: float = -math.inf
    upper: float = math.inf
    velocity: float = math.inf
    effort: float = math.inf

    def __post_init__(self) -> None:
        owner = f"Joint {self.name!r}" if self.name else "Joint"
        if not isinstance(self.name, str):
            raise ValidationError(owner, f"name must be a string; got {self.name!r}")
        rot = _array(owner, "rotation", self.rotation, (3, 3), "a (3, 3) rotation matrix")
        _check_rotation(owner, "rotation", rot)
        object.__setattr__(self, "rotation", rot)
        what = "a (3,) vector in m"
        object.__setattr__(
            self, "translation", _array(owner, "translation", self.translation, (3,), what)
        )
        axis = _array(owner, "axis", self.axis, (3,), "a (3,) unit vector")
        norm = float(np.linalg.norm(axis))
        if abs(norm - 1.0) > _AXIS_TOL:
            raise ValidationError(
                owner,
                f"axis must be a unit vector (|norm - 1| <= {_AXIS_TOL:g}); got "
                f"{_fmt_tuple(axis)}, norm {norm:.9g}",
            )
        object.__setattr__(self, "axis", axis)
        for name in ("lower", "upper", "velocity", "effort"):
            object.__setattr__(self, name, _limit(owner, name, getattr(self, name)))
        if not self.lower <= self.upper:
            raise ValidationError(
                owner, f"lower must be <= upper; got lower {self.lower!r}, upper {self.upper!r}"
            )
        for name in ("velocity", "effort"):
            if not getattr(self, name) > 0.0:
                raise ValidationError(owner, f"{name} must be > 0; got {getattr(self, name)!r}")

    @property
    def placement(self) -> np.ndarray:
        """Parent frame -> joint frame at q = 0, a new (4, 4) array."""
        T = np.eye(4)
        T[:3, :3] = self.rotation
        T[:3, 3] = self.translation
        return T

    @property
    def z_axis(self) -> bool:
        """True if the axis is exactly (0, 0, 1) (DH joints)."""
        return bool(np.array_equal(self.axis, _Z))

    @property
    def has_limits(self) -> bool:
        """True if any of the four limits is finite."""
        return any(math.isfinite(x) for x in (self.lower, self.upper, self.velocity, self.effort))


def _limit(owner: str, name: str, value: Any) -> float:
    if isinstance(value, bool):
        raise ValidationError(owner, f"{name} must be a real number; got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValidationError(owner, f"{name} must be a real number; got {value!r}") from None
    if math.isnan(x):
        raise ValidationError(owner, f"{name} must not be nan")
    return x + 0.0


@dataclass(frozen=True, eq=False)
class Link(_Record):
    """A rigid link and the joint that drives it.

    Parameters
    ----------
    joint : Joint
        Placement on the parent body and axis of the joint driving this link.
    mass : float
        Mass in kg, > 0.
    com : array_like, shape (3,)
        Centre of mass in the link frame (the joint frame turned by q), m.
    inertia : array_like, shape (3, 3)
        Inertia tensor about the centre of mass, link-frame axes, kg m^2.
    name : str, default ""
        The link's name in its source (a URDF link name), for messages and viewers.
    """

    joint: Joint
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    name: str = ""

    def __post_init__(self) -> None:
        _require("Link", "joint", self.joint, Joint)
        object.__setattr__(self, "mass", _positive("Link", "mass", self.mass))
        object.__setattr__(self, "com", _array("Link", "com", self.com, (3,), "a (3,) vector in m"))
        object.__setattr__(self, "inertia", _inertia("Link", "inertia", self.inertia))
        if not isinstance(self.name, str):
            raise ValidationError("Link", f"name must be a string; got {self.name!r}")


@dataclass(frozen=True, eq=False)
class Arm(_Record):
    """A serial manipulator of revolute joints mounted on the base.

    Parameters
    ----------
    name : str
        Unique, non-empty arm name.
    links : sequence of Link
        Links from the base to the tip; at least one. Stored as a tuple.
    mount : array_like, shape (4, 4), default identity
        Base frame -> arm root frame (the frame the first joint's placement is given in).
    ee : array_like, shape (4, 4), default identity
        Last link frame -> end-effector frame.
    q0 : array_like, shape (n_joints,), optional
        Initial joint angles in rad; zeros if omitted.
    root : RootBody or None, default None
        Mass fixed to the root frame (a URDF arm's root link and what is fixed to it); the
        base carries it.
    source : str, default ""
        How the arm was written ("modified DH", "standard DH", "placements", a URDF file),
        for summaries; no effect on the model.
    """

    name: str
    links: tuple[Link, ...]
    mount: np.ndarray = field(default_factory=lambda: np.eye(4))
    ee: np.ndarray = field(default_factory=lambda: np.eye(4))
    q0: np.ndarray = None  # type: ignore[assignment]  # None -> zeros(n_joints)
    root: RootBody | None = None
    source: str = ""

    def __post_init__(self) -> None:
        name = _name("Arm", self.name)
        owner = f"Arm {name!r}"
        links = tuple(self.links)
        if not links:
            raise ValidationError(owner, f"links must contain at least one Link; got {links!r}")
        for k, link in enumerate(links):
            _require(owner, f"links[{k}]", link, Link)
        object.__setattr__(self, "links", links)
        object.__setattr__(self, "mount", _transform(owner, "mount", self.mount))
        object.__setattr__(self, "ee", _transform(owner, "ee", self.ee))
        n = len(links)
        q0 = np.zeros(n) if self.q0 is None else self.q0
        what = f"a ({n},) array in rad (one angle per joint)"
        object.__setattr__(self, "q0", _array(owner, "q0", q0, (n,), what))
        if self.root is not None:
            _require(owner, "root", self.root, RootBody)
        if not isinstance(self.source, str):
            raise ValidationError(owner, f"source must be a string; got {self.source!r}")

    @property
    def n_joints(self) -> int:
        """Number of joints (= number of links)."""
        return len(self.links)

    @property
    def joints(self) -> tuple[Joint, ...]:
        """The joints, base to tip."""
        return tuple(link.joint for link in self.links)

    @property
    def mass(self) -> float:
        """Total link mass in kg (the root body included)."""
        root = 0.0 if self.root is None else self.root.mass
        return float(sum(link.mass for link in self.links)) + root


_BODY_DOC = """{title}

    Parameters
    ----------
    mass : float
        Mass in kg, > 0.
    inertia : array_like, shape (3, 3)
        Inertia tensor about the centre of mass, {frame}-frame axes, kg m^2.
    com : array_like, shape (3,), default zeros
        Centre of mass in the {frame} frame, m.
    box : array_like, shape (3,), optional
        Edge lengths (x, y, z) of the box that viewers draw for this body, centred on the
        centre of mass, {frame}-frame axes, m; all > 0. Display only: the dynamics use mass
        and inertia. Default None: viewers draw the uniform box of the same mass and
        principal inertias.
    """


@dataclass(frozen=True, eq=False)
class _Body(_Record):
    mass: float
    inertia: np.ndarray
    com: np.ndarray = field(default_factory=lambda: np.zeros(3))
    box: np.ndarray | None = None

    def __post_init__(self) -> None:
        owner = type(self).__name__
        object.__setattr__(self, "mass", _positive(owner, "mass", self.mass))
        object.__setattr__(self, "inertia", _inertia(owner, "inertia", self.inertia))
        object.__setattr__(self, "com", _array(owner, "com", self.com, (3,), "a (3,) vector in m"))
        if self.box is not None:
            what = "three positive edge lengths in m"
            box = _array(owner, "box", self.box, (3,), what)
            if not np.all(box > 0.0):
                raise ValidationError(owner, f"box must be {what}; got {_fmt_tuple(box)}")
            object.__setattr__(self, "box", box)


@dataclass(frozen=True, eq=False)
class Base(_Body):
    __doc__ = _BODY_DOC.format(title="The free-floating base (spacecraft body).", frame="base")


@dataclass(frozen=True, eq=False)
class RootBody(_Body):
    __doc__ = _BODY_DOC.format(
        title="Mass fixed to an arm's root frame, carried by the base.", frame="arm root"
    )


@dataclass(frozen=True, eq=False)
class Target(_Body):
    __doc__ = _BODY_DOC.format(title="The grasped target (payload).", frame="target")


@dataclass(frozen=True, eq=False)
class System(_Record):
    """A base carrying one or more arms, optionally grasping a common target.

    Parameters
    ----------
    name : str
        Non-empty system name.
    base : Base
        The free-floating base.
    arms : sequence of Arm
        At least one arm, names unique. Stored as a tuple; arm 1 first.
    target : Target or None, default None
        The grasped object, if any.
    """

    name: str
    base: Base
    arms: tuple[Arm, ...]
    target: Target | None = None

    def __post_init__(self) -> None:
        owner = f"System {_name('System', self.name)!r}"
        _require(owner, "base", self.base, Base)
        arms = tuple(self.arms)
        if not arms:
            raise ValidationError(owner, f"arms must contain at least one Arm; got {arms!r}")
        for k, arm in enumerate(arms):
            _require(owner, f"arms[{k}]", arm, Arm)
        names = [arm.name for arm in arms]
        dups = sorted({n for n in names if names.count(n) > 1})
        if dups:
            raise ValidationError(owner, f"arm names must be unique; got duplicates {dups}")
        object.__setattr__(self, "arms", arms)
        if self.target is not None:
            _require(owner, "target", self.target, Target)

    @property
    def n_arms(self) -> int:
        """Number of arms."""
        return len(self.arms)

    @property
    def n_joints(self) -> int:
        """Total number of joints over all arms."""
        return sum(arm.n_joints for arm in self.arms)

    @property
    def q0(self) -> np.ndarray:
        """Initial joint angles of all arms, concatenated (arm 1 first); a new array."""
        return np.concatenate([arm.q0 for arm in self.arms])

    @property
    def joint_slices(self) -> tuple[slice, ...]:
        """Slice of each arm's joints in the concatenated joint vector."""
        out: list[slice] = []
        start = 0
        for arm in self.arms:
            out.append(slice(start, start + arm.n_joints))
            start += arm.n_joints
        return tuple(out)

    @property
    def total_mass(self) -> float:
        """Mass of base, all links and the target, kg."""
        target = 0.0 if self.target is None else self.target.mass
        return self.base.mass + sum(arm.mass for arm in self.arms) + target

    def summary(self) -> str:
        """Short human-readable multi-line description."""
        lines = [
            f"System {self.name!r}: {self.n_arms} arm(s), {self.n_joints} joints, "
            f"total mass {self.total_mass:.6g} kg",
            f"  base: {_body_text(self.base)}",
        ]
        for arm, sl in zip(self.arms, self.joint_slices, strict=True):
            masses = ", ".join(f"{link.mass:.6g}" for link in arm.links)
            how = f", {arm.source}" if arm.source else ""
            if arm.root is not None:
                how += f", root body {arm.root.mass:.6g} kg on the base"
            lines.append(
                f"  arm {arm.name!r}: {arm.n_joints} joints (q[{sl.start}:{sl.stop}]{how}), "
                f"link masses ({masses}) kg, total {arm.mass:.6g} kg"
            )
        lines.append(f"  target: {'none' if self.target is None else _body_text(self.target)}")
        return "\n".join(lines)


def _body_text(b: _Body) -> str:
    diag = _fmt_tuple(np.diag(b.inertia))
    return f"mass {b.mass:.6g} kg, inertia diag {diag} kg m^2, CoM {_fmt_tuple(b.com)} m"
