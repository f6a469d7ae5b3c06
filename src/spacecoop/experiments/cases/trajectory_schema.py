"""The ``[reference]`` table's trajectory keys: which kind takes which keys, their defaults,
and the validated :mod:`spacecoop.planning.trajectories` object (private to the case loader).

Every error names the file, the key, the expected form and the value given.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from typing import Any

from ...planning.trajectories import FRAMES, FigureEight, Hold, PointToPoint, Trajectory
from ...planning.trajectory import PaperHelix

#: Trajectory kinds and their own keys with defaults (None: required).
KINDS: dict[str, dict[str, Any]] = {
    "paper_helix": {"amplitude": 0.1, "omega": 2.0, "rate": 0.01},  # Eq. 50
    "figure_eight": {"amplitude": 0.1, "omega": 1.0},
    "point_to_point": {"displacement": [0.0, 0.0, 0.0], "rotation": [0.0, 0.0, 0.0],
                       "duration_s": None},
    "hold": {},
}  # fmt: skip
#: What each trajectory key means: key -> (unit, meaning), for the documentation site's
#: case-file reference (generated; a key without an entry fails the site's build).
KEY_DOCS: dict[str, tuple[str, str]] = {
    "amplitude": ("m", "radius of the helix (Eq. 50) or half-width of the figure-eight"),
    "omega": ("rad/s", "angular rate along the curve"),
    "rate": ("m/s", "rise of the helix along its axis (Eq. 50; 0 gives a circle)"),
    "displacement": ("m", "point_to_point: the move of the target origin, 3 components"),
    "rotation": ("rad", "point_to_point: the attitude change as a rotation vector, "
                 "R_end = Exp(rotation) R_0"),
    "duration_s": ("s", "point_to_point: the move time (quintic, rest to rest)"),
    "frame": ("", "inertial (Eq. 50 as printed) or base (the curve drawn relative to the "
              "free base)"),
}  # fmt: skip
#: Every trajectory key any kind accepts (the schema of [reference] lists them as optional).
KEYS = sorted({k for keys in KINDS.values() for k in keys} | {"frame"})


def _bad(src: str, key: str, expected: str, value: Any) -> ValueError:
    return ValueError(f"{src}: reference.{key} must be {expected}; got {value!r}")


def _number(src: str, key: str, value: Any, positive: bool = False) -> float:
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or (positive and value <= 0):
        raise _bad(src, key, "a positive finite number" if positive else "a finite number", value)
    return float(value)


def _vector(src: str, key: str, value: Any) -> tuple[float, float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise _bad(src, key, "a list of 3 finite numbers", value)
    x, y, z = (_number(src, key, v) for v in value)
    return (x, y, z)


def trajectory_of(ref: Mapping[str, Any], src: str) -> Trajectory:
    """The trajectory of a ``[reference]`` table (kind ``trajectory``, its keys, ``frame``).

    Raises
    ------
    ValueError
        Unknown kind, a key the kind does not take, or a bad value (naming file and key).
    """
    kind = ref.get("trajectory", "paper_helix")
    if kind not in KINDS:
        raise _bad(src, "trajectory", f"one of {', '.join(map(repr, KINDS))}", kind)
    own = KINDS[kind]
    for key in KEYS:
        if key != "frame" and key in ref and key not in own:
            takes = ", ".join(sorted(own)) or "no parameters"
            raise ValueError(
                f"{src}: reference.{key} is not a parameter of trajectory {kind!r} (it takes "
                f"{takes}, and frame)"
            )
    frame = ref.get("frame", "inertial")
    if frame not in FRAMES:
        raise _bad(src, "frame", f"one of {', '.join(map(repr, FRAMES))}", frame)
    val = {k: ref.get(k, d) for k, d in own.items()}
    if kind == "paper_helix":
        return PaperHelix(
            amplitude=_number(src, "amplitude", val["amplitude"]),
            omega=_number(src, "omega", val["omega"]),
            rate=_number(src, "rate", val["rate"]),
            frame=frame,
        )
    if kind == "figure_eight":
        return FigureEight(
            amplitude=_number(src, "amplitude", val["amplitude"]),
            omega=_number(src, "omega", val["omega"]),
            frame=frame,
        )
    if kind == "point_to_point":
        if val["duration_s"] is None:
            raise ValueError(
                f"{src}: missing required key 'reference.duration_s' for trajectory "
                "'point_to_point' (the move time in seconds)"
            )
        return PointToPoint(
            displacement=_vector(src, "displacement", val["displacement"]),
            rotation=_vector(src, "rotation", val["rotation"]),
            duration=_number(src, "duration_s", val["duration_s"], positive=True),
            frame=frame,
        )
    return Hold(frame=frame)
