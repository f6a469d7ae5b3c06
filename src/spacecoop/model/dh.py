"""Denavit-Hartenberg tables as one way to write an arm's joint placements.

A DH row gives the transform from link frame k-1 to link frame k,

* modified (Craig): ``T = Rx(alpha) Tx(a) Rz(theta + q) Tz(d)``;
* standard: ``T = Rz(theta + q) Tz(d) Tx(a) Rx(alpha)``.

Both split as ``T(q) = pre Rz(q) post``. In the modified form ``Tz(d)`` commutes with
``Rz(q)``, so ``pre = Rx(alpha) Tx(a) Tz(d) Rz(theta)`` and ``post = E``: the joint frame
is the DH link frame. In the standard form ``pre = Rz(theta)`` and
``post = Tz(d) Tx(a) Rx(alpha)``: the DH link frame sits ``post`` beyond the joint frame.

:func:`dh_arm` turns a table into an :class:`~spacecoop.model.system.Arm` of
:class:`~spacecoop.model.system.Joint` placements (link frame = joint frame, as in URDF):
joint k's placement is ``post_{k-1} pre_k``, the link's centre of mass and inertia, given
in the DH frame, are carried through ``post_k``, and the last ``post`` goes into ``ee``.
A modified table therefore maps to placements with no arithmetic beyond ``pre``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from .system import CONVENTIONS, Arm, DHRow, Joint, Link, ValidationError

__all__ = ["DHLink", "dh_arm", "dh_split"]


def rot_x(a: float) -> np.ndarray:
    """Rotation about x by ``a`` rad."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_z(a: float) -> np.ndarray:
    """Rotation about z by ``a`` rad."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def homogeneous(R: np.ndarray, p: np.ndarray | list[float]) -> np.ndarray:
    """The 4x4 transform of rotation ``R`` and translation ``p``."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def dh_split(convention: str, row: DHRow) -> tuple[np.ndarray, np.ndarray]:
    """``(pre, post)``, each (4, 4), with ``T(q) = pre Rz(q) post`` for ``row``.

    Parameters
    ----------
    convention : {"modified", "standard"}
    row : DHRow

    Raises
    ------
    ValueError
        For another convention.
    """
    if convention == "modified":
        pre = homogeneous(rot_x(row.alpha), np.zeros(3)) @ homogeneous(
            np.eye(3), [row.a, 0.0, row.d]
        )
        return pre @ homogeneous(rot_z(row.theta), np.zeros(3)), np.eye(4)
    if convention == "standard":
        post = homogeneous(np.eye(3), [row.a, 0.0, row.d]) @ homogeneous(
            rot_x(row.alpha), np.zeros(3)
        )
        return homogeneous(rot_z(row.theta), np.zeros(3)), post
    allowed = ", ".join(repr(c) for c in CONVENTIONS)
    raise ValueError(f"convention must be one of {allowed}; got {convention!r}")


class DHLink(tuple):
    """``(row, mass, com, inertia)``: a DH row and the link it moves, com and inertia in
    the DH link frame (a plain tuple; :class:`~spacecoop.model.system.Link` validates)."""

    __slots__ = ()

    def __new__(cls, row: DHRow, mass: float, com: npt.ArrayLike, inertia: npt.ArrayLike) -> DHLink:
        return super().__new__(cls, (row, mass, com, inertia))


def dh_arm(
    name: str,
    links: Sequence[tuple[DHRow, float, npt.ArrayLike, npt.ArrayLike]],
    convention: str = "modified",
    *,
    mount: npt.ArrayLike | None = None,
    ee: npt.ArrayLike | None = None,
    q0: npt.ArrayLike | None = None,
) -> Arm:
    """An arm written as a DH table.

    Parameters
    ----------
    name : str
        Arm name.
    links : sequence of (DHRow, mass, com, inertia)
        Per link: its DH row, mass in kg, centre of mass in m and inertia about it in
        kg m^2, both in the DH link frame.
    convention : {"modified", "standard"}, default "modified"
    mount, ee : array_like, shape (4, 4), optional
        Base -> arm root frame; last DH link frame -> end effector. Identity if omitted.
    q0 : array_like, optional
        Initial joint angles in rad.

    Returns
    -------
    Arm
        Joints as placements (see the module docstring), ``source`` naming the convention.

    Raises
    ------
    ValueError
        An unknown convention (naming the arm) or invalid link data.
    """
    if convention not in CONVENTIONS:
        allowed = ", ".join(repr(c) for c in CONVENTIONS)
        raise ValidationError(
            f"Arm {name!r}", f"convention must be one of {allowed}; got {convention!r}"
        )
    out: list[Link] = []
    post_prev: np.ndarray | None = None
    for k, item in enumerate(links):
        row, mass, com, inertia = item
        if not isinstance(row, DHRow):
            raise TypeError(
                f"Arm {name!r}: links[{k}] row must be a DHRow; got {type(row).__name__}"
            )
        pre, post = dh_split(convention, row)
        place = pre if post_prev is None else post_prev @ pre
        com_a = np.asarray(com, dtype=float)
        inertia_a = np.asarray(inertia, dtype=float)
        if convention == "standard":
            # the DH frame sits `post` beyond the joint frame: re-express com and inertia
            Rb, pb = post[:3, :3], post[:3, 3]
            com_a = Rb @ com_a + pb
            inertia_a = Rb @ inertia_a @ Rb.T
            post_prev = post
        out.append(
            Link(
                joint=Joint(rotation=place[:3, :3], translation=place[:3, 3]),
                mass=mass,
                com=com_a,
                inertia=inertia_a,
            )
        )
    ee_m = np.eye(4) if ee is None else np.asarray(ee, dtype=float)
    if post_prev is not None:
        ee_m = post_prev @ ee_m
    return Arm(
        name=name,
        links=tuple(out),
        mount=np.eye(4) if mount is None else np.asarray(mount, dtype=float),
        ee=ee_m,
        q0=None if q0 is None else np.asarray(q0, dtype=float),  # type: ignore[arg-type]
        source=f"{convention} DH",
    )
