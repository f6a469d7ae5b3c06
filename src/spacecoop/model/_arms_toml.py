"""The ``[[arms]]`` tables of a system file (private to :mod:`.io`): DH rows, joint
placements or a URDF chain in, joint placements out (see :mod:`.io` for the layout)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ._toml import (
    _body,
    _body_dict,
    _context,
    _inertia,
    _keys,
    _list,
    _num,
    _nums,
    _str,
    _transform,
    _transform_dict,
    _Units,
)
from .dh import DHLink, dh_arm
from .system import CONVENTIONS, Arm, DHRow, Joint, Link, RootBody, ValidationError
from .urdf import urdf_arm


def _dh_link(table: Any, where: str, units: _Units) -> tuple[DHLink, float]:
    _keys(table, where, ("alpha", "a", "d", "mass", "com", "inertia"), ("theta", "q0"))

    def num(key: str) -> float:
        return _num(table.get(key, 0.0), key, where)

    try:
        row = DHRow(
            alpha=units.angle(num("alpha")),
            a=units.length(num("a")),
            d=units.length(num("d")),
            theta=units.angle(num("theta")),
        )
        link = DHLink(
            row,
            num("mass"),
            units.length(_nums(table["com"], (3,), "com", where)),
            _inertia(table["inertia"], where, units),
        )
        q0 = float(units.angle(num("q0")))
        Link(joint=Joint(), mass=link[1], com=link[2], inertia=link[3])  # errors name the link
    except ValidationError as err:
        raise _context(where, err) from err
    return link, q0


_LIMIT_KEYS = ("lower", "upper", "velocity", "effort")


def _joint(table: Any, where: str, units: _Units) -> Joint:
    here = f"{where}: joint"
    _keys(table, here, (), ("translation", "rpy", "rotation", "axis", "name") + _LIMIT_KEYS)
    T = _transform({k: table[k] for k in ("translation", "rpy", "rotation") if k in table},
                   "joint", where, units)  # fmt: skip
    kwargs: dict[str, Any] = {}
    if "axis" in table:
        kwargs["axis"] = _nums(table["axis"], (3,), "axis", here)
    if "name" in table:
        kwargs["name"] = _str(table, "name", here)
    for key in _LIMIT_KEYS:
        if key in table:
            x = _num(table[key], key, here)
            kwargs[key] = x if key == "effort" else float(units.angle(x))
    try:
        return Joint(rotation=T[:3, :3], translation=T[:3, 3], **kwargs)
    except ValidationError as err:
        raise _context(here, err) from err


def _placed_link(table: Any, where: str, units: _Units) -> tuple[Link, float]:
    _keys(table, where, ("joint", "mass", "com", "inertia"), ("q0", "name"))
    joint = _joint(table["joint"], where, units)
    try:
        link = Link(
            joint=joint,
            mass=_num(table["mass"], "mass", where),
            com=units.length(_nums(table["com"], (3,), "com", where)),
            inertia=_inertia(table["inertia"], where, units),
            name=_str(table, "name", where) if "name" in table else "",
        )
        q0 = float(units.angle(_num(table.get("q0", 0.0), "q0", where)))
    except ValidationError as err:
        raise _context(where, err) from err
    return link, q0


def _arm(table: Any, index: int, source: str, units: _Units, base_dir: Path | None) -> Arm:
    where = f"{source}: arm #{index}"
    if not isinstance(table, dict):
        raise ValueError(f"{where}: expected a table; got {table!r}")
    if "urdf" in table:
        _keys(table, where, ("name", "urdf", "root", "tip"), ("mount", "ee", "q0"))
    elif "convention" in table:
        _keys(table, where, ("name", "convention", "links"), ("mount", "ee"))
    else:
        _keys(table, where, ("name", "links"), ("mount", "ee", "root_body", "source"))
    name = _str(table, "name", where)
    where = f"{source}: arm {name!r}"
    if "urdf" in table:
        return _urdf_arm(table, where, units, base_dir)
    links_t = table["links"]
    if not isinstance(links_t, list) or not links_t:
        raise ValueError(f"{where}: links must be a non-empty array of tables; got {links_t!r}")
    kwargs: dict[str, Any] = {}
    for key in ("mount", "ee"):
        if key in table:
            kwargs[key] = _transform(table[key], key, where, units)
    try:
        if "convention" in table:
            dh = [_dh_link(t, f"{where} link {k}", units) for k, t in enumerate(links_t, 1)]
            return dh_arm(
                name,
                [link for link, _ in dh],
                _str(table, "convention", where, CONVENTIONS),
                q0=np.array([q for _, q in dh]),
                **kwargs,
            )
        placed = [_placed_link(t, f"{where} link {k}", units) for k, t in enumerate(links_t, 1)]
        if "root_body" in table:
            kwargs["root"] = _body(table["root_body"], RootBody, f"{where}: root_body", units)
        return Arm(
            name=name,
            links=tuple(link for link, _ in placed),
            q0=np.array([q for _, q in placed]),
            source=_str(table, "source", where) if "source" in table else "placements",
            **kwargs,
        )
    except ValidationError as err:
        raise _context(where, err) from err


def _urdf_arm(table: Any, where: str, units: _Units, base_dir: Path | None) -> Arm:
    name = table["name"]
    rel = _str(table, "urdf", where)
    if base_dir is None:
        raise ValueError(
            f"{where}: urdf = {rel!r} needs the folder of the system file to resolve it; "
            "load the system with load_system(path) (or pass base_dir to loads_system)"
        )
    path = (base_dir / rel).resolve()
    kwargs: dict[str, Any] = {}
    for key in ("mount", "ee"):
        if key in table:
            kwargs[key] = _transform(table[key], key, where, units)
    if "q0" in table:
        q0 = table["q0"]
        if not isinstance(q0, list):
            raise ValueError(f"{where}: q0 must be a list of joint angles; got {q0!r}")
        kwargs["q0"] = np.asarray(units.angle(_nums(q0, (len(q0),), "q0", where)), dtype=float)
    try:
        return urdf_arm(
            path,
            name=name,
            root=_str(table, "root", where),
            tip=_str(table, "tip", where),
            shown_as=rel,
            **kwargs,
        )
    except ValidationError as err:
        raise _context(where, err) from err
    except ValueError as err:
        raise ValueError(f"{where}: {err}") from err


def _joint_dict(joint: Joint) -> dict[str, Any]:
    out: dict[str, Any] = {
        "translation": _list(joint.translation),
        "rotation": _list(joint.rotation),
        "axis": _list(joint.axis),
    }
    if joint.name:
        out["name"] = joint.name
    for key in _LIMIT_KEYS:
        x = getattr(joint, key)
        if np.isfinite(x):
            out[key] = x
    return out


def _arm_dict(arm: Arm) -> dict[str, Any]:
    out: dict[str, Any] = {"name": arm.name}
    if arm.source:
        out["source"] = arm.source
    for key in ("mount", "ee"):
        mat = getattr(arm, key)
        if not np.array_equal(mat, np.eye(4)):
            out[key] = _transform_dict(mat)
    if arm.root is not None:
        out["root_body"] = _body_dict(arm.root)
    links = []
    for link, q0 in zip(arm.links, arm.q0, strict=True):
        item: dict[str, Any] = {"name": link.name} if link.name else {}
        item.update(
            joint=_joint_dict(link.joint),
            q0=float(q0),
            mass=link.mass,
            com=_list(link.com),
            inertia=_list(link.inertia),
        )
        links.append(item)
    out["links"] = links
    return out
