"""Arms from URDF files: the chain of links from a root link to a tip link.

The file is parsed by yourdfpy (meshes are neither loaded nor needed, so ``package://``
paths that do not resolve are fine). Along the chain from ``root`` to ``tip``:

* revolute and continuous joints become the arm's :class:`~.system.Joint` placements, with
  their axes and limits (position, velocity, effort; a ``0`` velocity or effort, the common
  placeholder, means no limit);
* a fixed joint merges its child into the parent body: mass added, centre of mass and
  inertia combined about the merged centre of mass (parallel-axis theorem), so the moving
  bodies are the links that follow each revolute joint with everything fixed to them;
* subtrees hanging off a chain link through fixed joints only are merged the same way;
* the root link and what is fixed to it become the arm's root body, carried by the base;
* the tip link's frame, seen from the last moving body, is the start of the end-effector
  transform (``ee`` is applied after it); what hangs below the tip is not part of the arm.

Refused, with the file, the joint or link and what is wrong: a joint of another type
(prismatic, floating, planar), a mimic joint, a moving joint off the chain (a branch
between root and tip), a moving body with no mass (a link without ``<inertial>``, say, that
carries mass downstream), a tip that is not below the root, unknown link names.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from .system import Arm, Joint, Link, RootBody, ValidationError

__all__ = ["urdf_arm"]

_MOVING = ("revolute", "continuous")


class _Mass:
    """Mass, centre of mass and inertia about it, accumulated in one body frame.

    ``link`` is the URDF link whose frame is the body frame; ``names`` the links that
    brought mass to it.
    """

    def __init__(self, link: str) -> None:
        self.link = link
        self.m = 0.0
        self.c = np.zeros(3)
        self.I = np.zeros((3, 3))
        self.names: list[str] = []

    def add(self, m: float, c: np.ndarray, I: np.ndarray, name: str) -> None:
        """Add link ``name``: mass ``m``, centre of mass ``c``, inertia ``I`` about ``c``."""
        if m <= 0.0:
            return
        total = self.m + m
        cn = (self.m * self.c + m * c) / total

        def shift(mass: float, ci: np.ndarray) -> np.ndarray:
            d = ci - cn
            return mass * (float(d @ d) * np.eye(3) - np.outer(d, d))

        self.I = self.I + shift(self.m, self.c) + I + shift(m, c)
        self.m, self.c = total, cn
        self.names.append(name)


def _load(path: Path) -> Any:
    """The yourdfpy model of the URDF file at ``path``, without its meshes."""
    try:
        import yourdfpy
    except ImportError as exc:  # pragma: no cover - a declared dependency
        raise ImportError(f"{path}: reading URDF arms needs yourdfpy ({exc})") from exc
    if not path.is_file():
        raise ValueError(f"{path}: no such URDF file")
    try:
        return yourdfpy.URDF.load(
            str(path),
            build_scene_graph=False,
            build_collision_scene_graph=False,
            load_meshes=False,
            load_collision_meshes=False,
        )
    except Exception as exc:  # yourdfpy raises many kinds for a malformed file
        raise ValueError(f"{path}: not a readable URDF file: {exc}") from exc


def _names(items: list[str], limit: int = 12) -> str:
    """``items`` quoted and comma-separated, the first ``limit`` of them if there are more."""
    shown = ", ".join(repr(n) for n in items[:limit])
    return shown + (f", ... ({len(items)} in all)" if len(items) > limit else "")


def _origin(x: Any) -> np.ndarray:
    """A URDF ``<origin>`` as a 4x4 transform; an absent one is the identity."""
    return np.eye(4) if x is None else np.asarray(x, dtype=float)


def _limit(x: Any) -> float:
    """A URDF velocity or effort limit; absent or ``0`` (the common placeholder) is none."""
    return np.inf if x is None or float(x) == 0.0 else float(x)


@dataclass(frozen=True)
class _File:
    """A parsed URDF file: its links by name, its joints by child link and by parent link."""

    path: Path
    links: dict[str, Any]
    by_child: dict[str, Any]
    children: dict[str, list[Any]]


@dataclass(frozen=True)
class _Chain:
    """The joints from link ``root`` down to link ``tip``, in that order."""

    root: str
    tip: str
    joints: list[Any]

    @property
    def names(self) -> set[str]:
        """The names of the chain's joints."""
        return {j.name for j in self.joints}


def _read(path: Path) -> _File:
    """Parse the URDF file at ``path`` and index its links and joints."""
    robot = _load(path).robot
    children: dict[str, list[Any]] = {}
    for j in robot.joints:
        children.setdefault(j.parent, []).append(j)
    return _File(
        path=path,
        links={lk.name: lk for lk in robot.links},
        by_child={j.child: j for j in robot.joints},
        children=children,
    )


def _chain(f: _File, root: str, tip: str) -> _Chain:
    """The chain from ``root`` to ``tip``; refuses unknown link names, a tip not below the root.

    The walk goes up from the tip: each link has at most one parent joint, so the chain is
    the only path and needs no search.
    """
    for key, link in (("root", root), ("tip", tip)):
        if link not in f.links:
            raise ValueError(
                f"{f.path}: {key} link {link!r} is not in the file; links: {_names(list(f.links))}"
            )
    joints: list[Any] = []
    at = tip
    while at != root:
        j = f.by_child.get(at)
        if j is None:
            raise ValueError(
                f"{f.path}: tip link {tip!r} is not below root link {root!r} (going up from the "
                f"tip, {at!r} has no parent joint)"
            )
        joints.append(j)
        at = j.parent
    joints.reverse()
    return _Chain(root=root, tip=tip, joints=joints)


def _check_joints(path: Path, chain: _Chain) -> None:
    """Refuse joints of another type, mimic joints and a chain that does not move."""
    for j in chain.joints:
        if j.type not in _MOVING + ("fixed",):
            raise ValueError(
                f"{path}: joint {j.name!r} ({j.parent!r} -> {j.child!r}) is {j.type}; spacecoop "
                "arms have revolute and continuous joints (fixed joints are merged)"
            )
        if j.mimic is not None and j.type in _MOVING:
            raise ValueError(
                f"{path}: joint {j.name!r} mimics joint {j.mimic.joint!r}; mimic joints are "
                "not supported (each revolute joint is a degree of freedom)"
            )
    if not any(j.type in _MOVING for j in chain.joints):
        raise ValueError(
            f"{path}: no revolute or continuous joint between {chain.root!r} and {chain.tip!r}"
        )


def _add_link(body: _Mass, link: Any, T: np.ndarray) -> None:
    """Add ``link``'s inertial to ``body``, the link's frame being at ``T`` in the body frame."""
    inertial = link.inertial
    if inertial is None or inertial.mass is None:
        return
    X = T @ _origin(inertial.origin)
    R = X[:3, :3]
    inertia = np.zeros((3, 3)) if inertial.inertia is None else np.asarray(inertial.inertia)
    body.add(float(inertial.mass), X[:3, 3], R @ inertia @ R.T, link.name)


def _merge_fixed(f: _File, chain: _Chain, body: _Mass, link_name: str, T: np.ndarray) -> None:
    """Merge into ``body`` the chain link's off-chain children, which must hang by fixed joints.

    ``T`` is the link's frame in the body frame.
    """
    on_chain = chain.names
    for j in f.children.get(link_name, []):
        if j.name in on_chain:
            continue
        if j.type != "fixed":
            raise ValueError(
                f"{f.path}: link {link_name!r} has joint {j.name!r} ({j.type}, to "
                f"{j.child!r}) off the chain {chain.root!r} -> {chain.tip!r}: a branch between "
                "root and tip; spacecoop arms are serial chains"
            )
        Tc = T @ _origin(j.origin)
        _add_link(body, f.links[j.child], Tc)
        _merge_fixed(f, chain, body, j.child, Tc)


def _joint_of(path: Path, j: Any, place: np.ndarray) -> Joint:
    """The :class:`~.system.Joint` of the moving URDF joint ``j``, placed at ``place``.

    ``place`` is the joint frame in the frame of the body before it.
    """
    lim = j.limit
    kwargs: dict[str, float] = {}
    if lim is not None:
        kwargs["velocity"] = _limit(lim.velocity)
        kwargs["effort"] = _limit(lim.effort)
        # a continuous joint's URDF limit may carry lower/upper, which it has no use for
        if j.type == "revolute":
            kwargs["lower"] = -np.inf if lim.lower is None else float(lim.lower)
            kwargs["upper"] = np.inf if lim.upper is None else float(lim.upper)
    axis = np.array([1.0, 0.0, 0.0] if j.axis is None else j.axis, dtype=float)
    try:
        return Joint(
            rotation=place[:3, :3], translation=place[:3, 3], axis=axis, name=j.name, **kwargs
        )
    except ValidationError as err:
        raise ValueError(f"{path}: joint {j.name!r}: {err.detail}") from err


def _bodies(f: _File, chain: _Chain) -> tuple[list[_Mass], list[Joint], np.ndarray]:
    """Walk the chain, merging each fixed link into the body before it.

    Returns
    -------
    bodies : list of _Mass
        ``bodies[0]`` the root body, ``bodies[k]`` (k >= 1) the body the k-th joint moves.
    joints : list of Joint
        The moving joints, root to tip.
    T : ndarray, shape (4, 4)
        The tip link's frame in the last body's frame.
    """
    bodies = [_Mass(chain.root)]
    joints: list[Joint] = []
    T = np.eye(4)  # the current chain link's frame in the current body frame
    _add_link(bodies[-1], f.links[chain.root], T)
    _merge_fixed(f, chain, bodies[-1], chain.root, T)
    for j in chain.joints:
        if j.type == "fixed":
            T = T @ _origin(j.origin)
        else:
            joints.append(_joint_of(f.path, j, T @ _origin(j.origin)))
            bodies.append(_Mass(j.child))
            T = np.eye(4)
        _add_link(bodies[-1], f.links[j.child], T)
        if j.child != chain.tip:  # what hangs below the tip is not part of the arm
            _merge_fixed(f, chain, bodies[-1], j.child, T)
    return bodies, joints, T


def _links(path: Path, bodies: list[_Mass], joints: list[Joint]) -> tuple[Link, ...]:
    """The arm's links: each moving body with its joint; refuses a moving body with no mass."""
    out: list[Link] = []
    for k in range(1, len(bodies)):
        b = bodies[k]
        if b.m <= 0.0:
            # the mass below says whether the missing <inertial> is an oversight or a dummy tip
            down = sum(x.m for x in bodies[k + 1 :])
            what = (
                f"carries {down:.6g} kg downstream" if down > 0 else "and nothing below it has mass"
            )
            raise ValueError(
                f"{path}: link {b.link!r} (moved by joint {joints[k - 1].name!r}) has no mass (no "
                f"<inertial>, nor on a link fixed to it) {what}; give it an <inertial>"
            )
        try:
            out.append(Link(joint=joints[k - 1], mass=b.m, com=b.c, inertia=b.I, name=b.link))
        except ValidationError as err:
            merged = ", ".join(repr(n) for n in b.names)
            raise ValueError(
                f"{path}: link {b.link!r} (with the links fixed to it: {merged}): {err.detail}"
            ) from err
    return tuple(out)


def _root_body(path: Path, body: _Mass) -> RootBody | None:
    """The root link and what is fixed to it as the arm's root body; none if massless."""
    if body.m <= 0.0:
        return None
    try:
        return RootBody(mass=body.m, inertia=body.I, com=body.c)
    except ValidationError as err:
        raise ValueError(f"{path}: root link {body.link!r}: {err.detail}") from err


def urdf_arm(
    path: str | os.PathLike[str],
    *,
    name: str,
    root: str,
    tip: str,
    mount: npt.ArrayLike | None = None,
    ee: npt.ArrayLike | None = None,
    q0: npt.ArrayLike | None = None,
    shown_as: str | None = None,
) -> Arm:
    """The arm from ``root`` to ``tip`` of a URDF file (see the module docstring).

    Parameters
    ----------
    path : str or path-like
        The URDF file.
    name : str
        Arm name.
    root, tip : str
        URDF link names: the link fixed to the mount, the last link of the chain.
    mount : array_like, shape (4, 4), optional
        Base frame -> root link frame. Identity if omitted.
    ee : array_like, shape (4, 4), optional
        Tip link frame -> end-effector frame. Identity if omitted.
    q0 : array_like, optional
        Initial joint angles in rad, one per revolute or continuous joint. Zeros if omitted.
    shown_as : str, optional
        The path as the system file writes it, for the arm's ``source``.

    Returns
    -------
    Arm

    Raises
    ------
    ValueError
        A missing or unreadable file, or a chain spacecoop refuses; the message names the
        file, the joint or link and what is wrong.
    """
    path = Path(path)
    f = _read(path)
    chain = _chain(f, root, tip)
    _check_joints(path, chain)
    bodies, joints, T_tip = _bodies(f, chain)
    links = _links(path, bodies, joints)
    root_body = _root_body(path, bodies[0])
    shown = shown_as if shown_as is not None else path.name
    return Arm(
        name=name,
        links=links,
        mount=np.eye(4) if mount is None else np.asarray(mount, dtype=float),
        ee=T_tip @ (np.eye(4) if ee is None else np.asarray(ee, dtype=float)),
        q0=None if q0 is None else np.asarray(q0, dtype=float),  # type: ignore[arg-type]
        root=root_body,
        source=f"URDF {shown} ({root} -> {tip})",
    )
