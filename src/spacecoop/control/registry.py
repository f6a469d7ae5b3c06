"""Build a controller from its case-file description (the ``[controller]`` table)."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

from ..model.system import System
from ..planning.joint_reference import JointReference, ReferencePlan
from .base import Controller
from .simple import JointPD, ZeroTorque

# the reference: a JointReference, a ReferencePlan (compiled laws plan it window by window)
# or None
Builder = Callable[[Mapping[str, Any], System, Any], Controller]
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
    spec: Mapping[str, Any],
    model: System,
    reference: JointReference | ReferencePlan | None = None,
) -> Controller:
    """A controller from ``spec`` (the case's ``[controller]`` table without ``model``).

    Parameters
    ----------
    spec : mapping
        ``kind`` plus the kind's own keys (gains, options).
    model : System
        The controller's model of the robot.
    reference : JointReference or ReferencePlan, optional
        The planned motion the controller tracks (a plan: planned window by window as a
        compiled law asks).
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
    return JointPD(**_renamed(gains, {"Kp": "kp", "Kd": "kd"}))


def _tuple(v: Any) -> Any:
    return tuple(v) if isinstance(v, list) else v


def _renamed(table: Mapping[str, Any], names: Mapping[str, str]) -> dict[str, Any]:
    """The keys of ``table`` present in ``names``, renamed to the constructor's keywords.

    Only keys the case gives are passed on: every default lives in one place, the
    controller's dataclass, which validates the values once.
    """
    return {names[k]: _tuple(v) for k, v in table.items() if k in names}


def _torque_limit(spec: Mapping[str, Any], model: System) -> Any:
    """``controller.torque_limit``: as given, or ``"urdf"`` for the effort limits of the
    controller's model (one per joint; every joint must have one)."""
    value = spec.get("torque_limit")
    if value != "urdf":
        return _tuple(value)
    out = []
    for arm in model.arms:
        for k, joint in enumerate(arm.joints):
            if not math.isfinite(joint.effort):
                name = joint.name or f"joint {k + 1}"
                raise ValueError(
                    f"controller.torque_limit = 'urdf': {name!r} of arm {arm.name!r} in "
                    f"{model.name!r} has no effort limit; give the limits as a list instead"
                )
            out.append(joint.effort)
    return tuple(out)


def _common(spec: Mapping[str, Any], extra_gains: set[str], model: System):
    from .tde import TDE, SlidingSurface

    _check_keys(
        spec,
        {"kind", "model", "delay_steps", "estimator", "gains", "fuzzy", "internal_force",
         "torque_limit", "tde_torque"},
        "controller",
    )  # fmt: skip
    gains = dict(spec.get("gains", {}))
    _check_keys(gains, {"Hbar", "K1", "K2"} | extra_gains, "controller.gains")
    tde = TDE(**_renamed({**spec, **gains}, {"Hbar": "hbar", "delay_steps": "delay_steps",
                                              "estimator": "estimator"}))  # fmt: skip
    surface = SlidingSurface(**_renamed(gains, {"K1": "k1", "K2": "k2"}))
    return tde, surface, _internal(spec), gains, _torque_limit(spec, model)


def _tde_torque(spec: Mapping[str, Any]) -> dict[str, Any]:
    """``tde_torque`` of the ``[controller]`` table, when given (the default lives in
    :class:`.packed.PackedController`): checked here so that a case file fails when loaded."""
    from .packed import TDE_TORQUES

    if "tde_torque" not in spec:
        return {}
    v = spec["tde_torque"]
    if v not in TDE_TORQUES:
        raise ValueError(f"controller.tde_torque must be one of {list(TDE_TORQUES)}; got {v!r}")
    return {"tde_torque": str(v)}


def _internal(spec: Mapping[str, Any]) -> Any:
    """The PI internal-force loop of a ``[controller.internal_force]`` table (Eq. 39)."""
    from .internal_force import InternalForcePI

    pi = dict(spec.get("internal_force", {}))
    _check_keys(pi, {"mode", "Kp", "Ki", "f_Id", "frame"}, "controller.internal_force")
    names = {"Kp": "kp", "Ki": "ki", "f_Id": "f_id", "mode": "mode", "frame": "frame"}
    return InternalForcePI(**_renamed(pi, names))


def _ismc(switching: str) -> Builder:
    def build(spec: Mapping[str, Any], model: System, ref: JointReference | None) -> Controller:
        from .ismc import TDEISMC

        if ref is None:
            raise ValueError(f"controller ismc_{switching} needs a reference")
        if "fuzzy" in spec:
            raise ValueError("controller: key 'fuzzy' applies to kinds 'afismc' and 'pismc' only")
        extra = {"G", "Phi"} if switching == "sat" else {"G"}
        tde, surface, internal, gains, tmax = _common(spec, extra, model)
        return TDEISMC(
            model=model, reference=ref, internal=internal, tde=tde, surface=surface,
            switching=switching, tau_max=tmax, **_renamed(gains, {"G": "g", "Phi": "phi"}),
            **_tde_torque(spec),
        )  # fmt: skip

    return build


register("ismc_sign")(_ismc("sign"))
register("ismc_sat")(_ismc("sat"))


def _fuzzy_law(kind: str) -> Builder:
    """AFISMC (Eq. 38) and its projected variant (``pismc``): the same keys and gains."""

    def build(spec: Mapping[str, Any], model: System, ref: JointReference | None) -> Controller:
        from .afismc import TDEAFISMC, FuzzySets
        from .pismc import TDEPISMC

        if ref is None:
            raise ValueError(f"controller {kind} needs a reference")
        tde, surface, internal, gains, tmax = _common(spec, {"Lambda1", "Lambda2"}, model)
        fz = dict(spec.get("fuzzy", {}))
        _check_keys(fz, {"sets", "spacing", "width", "r0"}, "controller.fuzzy")
        cls = TDEPISMC if kind == "pismc" else TDEAFISMC
        return cls(
            model=model, reference=ref, internal=internal, tde=tde, surface=surface,
            fuzzy=FuzzySets(**fz), tau_max=tmax,
            **_renamed(gains, {"Lambda1": "lambda1", "Lambda2": "lambda2"}), **_tde_torque(spec),
        )  # fmt: skip

    return build


register("afismc")(_fuzzy_law("afismc"))
register("pismc")(_fuzzy_law("pismc"))


@register("tsismc")
def _tsismc(spec: Mapping[str, Any], model: System, ref: JointReference | None) -> Controller:
    from .tsismc import TDETSISMC

    if ref is None:
        raise ValueError("controller tsismc needs a reference")
    _check_keys(
        spec, {"kind", "model", "delay_steps", "estimator", "gains", "internal_force",
               "torque_limit"}, "controller",
    )  # fmt: skip
    wide = [a for a in model.arms if a.n_joints != 6]
    if wide:
        raise ValueError(
            f"controller tsismc needs 6 joints per arm (it inverts the square GJM); arm "
            f"{wide[0].name!r} of {model.name!r} has {wide[0].n_joints}: use a joint-space law "
            "(afismc, pismc, ismc_*) for it"
        )
    if spec.get("estimator", "velocity") != "velocity":
        raise ValueError(
            "controller.estimator: tsismc offers only 'velocity' (theta_ddot(t - delta) from "
            f"the forward difference of joint rates); got {spec['estimator']!r}"
        )
    gains = dict(spec.get("gains", {}))
    _check_keys(gains, {"Hbar", "K1", "K2", "G", "Phi"}, "controller.gains")
    names = {"Hbar": "hbar", "K1": "k1", "K2": "k2", "G": "g", "Phi": "phi",
             "delay_steps": "delay_steps"}  # fmt: skip
    kw = _renamed({**spec, **gains}, names)
    return TDETSISMC(model=model, reference=ref, internal=_internal(spec),
                     tau_max=_torque_limit(spec, model), **kw)  # fmt: skip


def _baseline(cls_name: str) -> Builder:
    def build(spec: Mapping[str, Any], model: System, ref: JointReference | None) -> Controller:
        from . import baselines

        if ref is None:
            raise ValueError(f"controller {spec.get('kind')} needs a reference")
        _check_keys(spec, {"kind", "model", "gains", "internal_force"}, "controller")
        gains = dict(spec.get("gains", {}))
        _check_keys(gains, {"Kp", "Kd"}, "controller.gains")
        cls = getattr(baselines, cls_name)
        kw = _renamed(gains, {"Kp": "kp", "Kd": "kd"})
        return cls(model=model, reference=ref, internal=_internal(spec), **kw)

    return build


register("ctc")(_baseline("ComputedTorque"))
register("pd_track")(_baseline("TrackingPD"))
