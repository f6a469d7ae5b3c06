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
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from .system import Arm, Joint, Link, RootBody, ValidationError

__all__ = ["urdf_arm"]

_MOVING = ("revolute", "continuous")


class _Mass:
    """Mass, centre of mass and inertia about it, accumulated in one body frame."""

    def __init__(self) -> None:
        self.m = 0.0
        self.c = np.zeros(3)
        self.I = np.zeros((3, 3))
        self.names: list[str] = []

    def add(self, m: float, c: np.ndarray, I: np.ndarray, name: str) -> None:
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
    shown = ", ".join(repr(n) for n in items[:limit])
    return shown + (f", ... ({len(items)} in all)" if len(items) > limit else "")


def _origin(x: Any) -> np.ndarray:
    return np.eye(4) if x is None else np.asarray(x, dtype=float)


def _limit(x: Any) -> float:
    return np.inf if x is None or float(x) == 0.0 else float(x)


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
    robot = _load(path).robot
    links = {lk.name: lk for lk in robot.links}
    by_child = {j.child: j for j in robot.joints}
    children: dict[str, list[Any]] = {}
    for j in robot.joints:
        children.setdefault(j.parent, []).append(j)
    for key, link in (("root", root), ("tip", tip)):
        if link not in links:
            raise ValueError(
                f"{path}: {key} link {link!r} is not in the file; links: {_names(list(links))}"
            )
    chain: list[Any] = []  # joints root -> tip
    at = tip
    while at != root:
        j = by_child.get(at)
        if j is None:
            raise ValueError(
                f"{path}: tip link {tip!r} is not below root link {root!r} (going up from the "
                f"tip, {at!r} has no parent joint)"
            )
        chain.append(j)
        at = j.parent
    chain.reverse()
    on_chain = {j.name for j in chain}
    for j in chain:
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
    if not any(j.type in _MOVING for j in chain):
        raise ValueError(f"{path}: no revolute or continuous joint between {root!r} and {tip!r}")

    # bodies[0] is the root body; body k >= 1 moves with the k-th moving joint
    bodies = [_Mass()]

    def add_link(link_name: str, T: np.ndarray) -> None:
        """Add ``link_name``'s inertial, its frame at ``T`` in the current body frame."""
        inertial = links[link_name].inertial
        if inertial is None or inertial.mass is None:
            return
        X = T @ _origin(inertial.origin)
        R = X[:3, :3]
        inertia = np.zeros((3, 3)) if inertial.inertia is None else np.asarray(inertial.inertia)
        bodies[-1].add(float(inertial.mass), X[:3, 3], R @ inertia @ R.T, link_name)

    def add_fixed_subtree(link_name: str, T: np.ndarray) -> None:
        """Merge the chain link's off-chain children, which must hang by fixed joints."""
        for j in children.get(link_name, []):
            if j.name in on_chain:
                continue
            if j.type != "fixed":
                raise ValueError(
                    f"{path}: link {link_name!r} has joint {j.name!r} ({j.type}, to "
                    f"{j.child!r}) off the chain {root!r} -> {tip!r}: a branch between root "
                    "and tip; spacecoop arms are serial chains"
                )
            Tc = T @ _origin(j.origin)
            add_link(j.child, Tc)
            add_fixed_subtree(j.child, Tc)

    T = np.eye(4)  # current chain link's frame in the current body frame
    body_links = [root]
    joints: list[Joint] = []
    add_link(root, T)
    add_fixed_subtree(root, T)
    for j in chain:
        if j.type == "fixed":
            T = T @ _origin(j.origin)
        else:
            place = T @ _origin(j.origin)
            lim = j.limit
            kwargs: dict[str, float] = {}
            if lim is not None:
                kwargs["velocity"] = _limit(lim.velocity)
                kwargs["effort"] = _limit(lim.effort)
                if j.type == "revolute":
                    kwargs["lower"] = -np.inf if lim.lower is None else float(lim.lower)
                    kwargs["upper"] = np.inf if lim.upper is None else float(lim.upper)
            axis = np.array([1.0, 0.0, 0.0] if j.axis is None else j.axis, dtype=float)
            try:
                joints.append(
                    Joint(
                        rotation=place[:3, :3],
                        translation=place[:3, 3],
                        axis=axis,
                        name=j.name,
                        **kwargs,
                    )  # fmt: skip
                )
            except ValidationError as err:
                raise ValueError(f"{path}: joint {j.name!r}: {err.detail}") from err
            bodies.append(_Mass())
            body_links.append(j.child)
            T = np.eye(4)
        add_link(j.child, T)
        if j.child != tip:
            add_fixed_subtree(j.child, T)
    ee_m = T @ (np.eye(4) if ee is None else np.asarray(ee, dtype=float))

    out: list[Link] = []
    for k in range(1, len(bodies)):
        b, lk = bodies[k], body_links[k]
        if b.m <= 0.0:
            down = sum(x.m for x in bodies[k + 1 :])
            what = (
                f"carries {down:.6g} kg downstream" if down > 0 else "and nothing below it has mass"
            )
            raise ValueError(
                f"{path}: link {lk!r} (moved by joint {joints[k - 1].name!r}) has no mass (no "
                f"<inertial>, nor on a link fixed to it) {what}; give it an <inertial>"
            )
        try:
            out.append(Link(joint=joints[k - 1], mass=b.m, com=b.c, inertia=b.I, name=lk))
        except ValidationError as err:
            merged = ", ".join(repr(n) for n in b.names)
            raise ValueError(
                f"{path}: link {lk!r} (with the links fixed to it: {merged}): {err.detail}"
            ) from err
    root_body = None
    if bodies[0].m > 0.0:
        try:
            root_body = RootBody(mass=bodies[0].m, inertia=bodies[0].I, com=bodies[0].c)
        except ValidationError as err:
            raise ValueError(f"{path}: root link {root!r}: {err.detail}") from err
    shown = shown_as if shown_as is not None else path.name
    return Arm(
        name=name,
        links=tuple(out),
        mount=np.eye(4) if mount is None else np.asarray(mount, dtype=float),
        ee=ee_m,
        q0=None if q0 is None else np.asarray(q0, dtype=float),  # type: ignore[arg-type]
        root=root_body,
        source=f"URDF {shown} ({root} -> {tip})",
    )
