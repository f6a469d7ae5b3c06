"""Build a controller from its case-file description (the ``[controller]`` table)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from ..model.system import System
from ..planning.joint_reference import JointReference
from .base import Controller
from .simple import JointPD, ZeroTorque

Builder = Callable[[Mapping[str, Any], System, JointReference | None], Controller]
_BUILDERS: dict[str, Builder] = {}


def register(kind: str) -> Callable[[Builder], Builder]:
    """Decorator: register a builder for controller ``kind``."""

    def deco(fn: Builder) -> Builder:
        _BUILDERS[kind] = fn
        return fn

    return deco


def controller_kinds() -> list[str]:
    """Names accepted by :func:`build_controller`."""
    return sorted(_BUILDERS)


def build_controller(
    spec: Mapping[str, Any], model: System, reference: JointReference | None = None
) -> Controller:
    """A controller from ``spec`` (the case's ``[controller]`` table without ``model``).

    Parameters
    ----------
    spec : mapping
        ``kind`` plus the kind's own keys (gains, options).
    model : System
        The controller's model of the robot.
    reference : JointReference, optional
        The planned motion the controller tracks.
    """
    kind = spec.get("kind")
    if kind not in _BUILDERS:
        raise ValueError(f"controller kind must be one of {controller_kinds()}; got {kind!r}")
    return _BUILDERS[kind](spec, model, reference)


def _check_keys(spec: Mapping[str, Any], allowed: set[str], where: str) -> None:
    unknown = sorted(set(spec) - allowed)
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown}; allowed: {sorted(allowed)}")


@register("zero")
def _zero(spec: Mapping[str, Any], model: System, ref: JointReference | None) -> Controller:
    _check_keys(spec, {"kind", "model"}, "controller")
    return ZeroTorque()


@register("pd")
def _pd(spec: Mapping[str, Any], model: System, ref: JointReference | None) -> Controller:
    _check_keys(spec, {"kind", "model", "gains"}, "controller")
    gains = dict(spec.get("gains", {}))
    _check_keys(gains, {"Kp", "Kd"}, "controller.gains")
    kp = gains.get("Kp", 50.0)
    kd = gains.get("Kd", 10.0)
    return JointPD(
        kp=tuple(kp) if isinstance(kp, list) else kp, kd=tuple(kd) if isinstance(kd, list) else kd
    )
