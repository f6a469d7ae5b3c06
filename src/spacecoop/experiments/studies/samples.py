"""Monte Carlo perturbations of a plant, reproducible from (seed, index).

Every quantity of :data:`~spacecoop.experiments.studies.schema.MC_PARAMETERS` draws from its
own random stream, ``SeedSequence(seed, spawn_key=(index, k))`` with ``k`` the quantity's
position in that table: sample ``index`` is the same whichever worker runs it, whichever
method it is run with, and whichever other quantities the study perturbs. Perturbed systems
are rebuilt through the :mod:`spacecoop.model` records, so their validation holds: masses
stay positive and inertias positive definite with the triangle inequality (principal moments
are scaled, then the draw is repeated until the moments form a valid body).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from ...model.system import Arm, System
from ...sim.forces import Friction, LinearFriction, SinusoidalDisturbance, StribeckFriction
from .schema import MC_PARAMETERS, NORMAL_TRUNCATION, Perturbation

__all__ = ["PlantSample", "sample_plant"]

_INERTIA_TRIES = 1000
_STRIBECK = ("fv", "fc", "fcs")


@dataclasses.dataclass(frozen=True)
class PlantSample:
    """One Monte Carlo sample of the plant.

    Attributes
    ----------
    system : System
    friction : NoFriction | LinearFriction | StribeckFriction
    disturbance : SinusoidalDisturbance
    rate_error : ndarray, shape (n,)
        Initial joint-rate error as drawn [rad/s] (zeros if not perturbed); see
        :func:`~spacecoop.planning.consistent_rate_error` for the part that is applied.
    params : dict
        Column name -> value of every drawn quantity (the study's ``mc.*`` columns).
    """

    system: System
    friction: Friction
    disturbance: SinusoidalDisturbance
    rate_error: np.ndarray
    params: dict[str, float]


def _rng(seed: int, index: int, name: str) -> np.random.Generator:
    k = list(MC_PARAMETERS).index(name)
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index, k)))


def _draw(rng: np.random.Generator, p: Perturbation, shape: tuple[int, ...]) -> np.ndarray:
    if p.distribution == "uniform":
        return rng.uniform(-p.spread, p.spread, shape)
    z = rng.standard_normal(shape)
    bad = np.abs(z) > NORMAL_TRUNCATION
    while np.any(bad):  # truncation by redrawing keeps the sample reproducible
        z[bad] = rng.standard_normal(int(bad.sum()))
        bad = np.abs(z) > NORMAL_TRUNCATION
    return p.spread * z


def _apply(value: np.ndarray | float, e: np.ndarray | float, mode: str) -> Any:
    return value * (1.0 + e) if mode == "relative" else value + e


def _inertia(rng: np.random.Generator, p: Perturbation, inertia: np.ndarray) -> tuple[Any, Any]:
    lam, R = np.linalg.eigh(inertia)
    for _ in range(_INERTIA_TRIES):
        f = 1.0 + _draw(rng, p, (3,))
        mom = lam * f
        if np.all(mom > 0) and 2.0 * mom.max() <= mom.sum():  # triangle inequality
            return (R * mom) @ R.T, f
    raise ValueError(
        f"monte_carlo.inertia: no valid inertia in {_INERTIA_TRIES} draws around principal "
        f"moments {lam}; reduce the spread"
    )


def _links(
    arm: Arm,
    name: str,
    pert: dict[str, Perturbation],
    rngs: dict[str, np.random.Generator],
    params: dict[str, float],
) -> Arm:
    links = []
    for k, link in enumerate(arm.links, start=1):
        mass, com, inertia = link.mass, np.array(link.com), np.array(link.inertia)
        tag = f"{name}.{k}"
        if "mass" in pert:
            mass = float(_apply(mass, _draw(rngs["mass"], pert["mass"], ()), pert["mass"].mode))
            if mass <= 0:
                raise ValueError(
                    f"monte_carlo.mass: link {tag} drew mass {mass} kg <= 0; "
                    "reduce the absolute spread"
                )
            params[f"mc.mass.{tag}"] = mass
        if "com" in pert:
            com = _apply(com, _draw(rngs["com"], pert["com"], (3,)), pert["com"].mode)
            params.update({f"mc.com.{tag}.{c}": float(v) for c, v in zip("xyz", com, strict=True)})
        if "inertia" in pert:
            inertia, f = _inertia(rngs["inertia"], pert["inertia"], inertia)
            params.update({f"mc.inertia.{tag}.{i}": float(v) for i, v in enumerate(f, 1)})
        links.append(link.replace(mass=mass, com=com, inertia=inertia))
    ee = np.array(arm.ee)
    if "grasp_offset" in pert:
        off = _draw(rngs["grasp_offset"], pert["grasp_offset"], (3,))
        ee[:3, 3] += off
        params.update(
            {f"mc.grasp_offset.{name}.{c}": float(v) for c, v in zip("xyz", off, strict=True)}
        )
    return arm.replace(links=tuple(links), ee=ee)


def _friction(
    friction: Friction, p: Perturbation, rng: np.random.Generator, n: int, params: dict[str, float]
) -> Friction:
    # three factors per joint whatever the model, so that a sample is the same in the
    # linear and the Stribeck runs of one study
    f = 1.0 + _draw(rng, p, (n, 3))
    for j in range(n):
        params.update(
            {f"mc.friction.j{j + 1}.{c}": float(f[j, i]) for i, c in enumerate(_STRIBECK)}
        )
    if isinstance(friction, LinearFriction):
        c = np.broadcast_to(np.asarray(friction.coefficient, float), (n,))
        return LinearFriction(coefficient=tuple(c * f[:, 0]))
    if isinstance(friction, StribeckFriction):
        vals = {
            k: tuple(np.broadcast_to(np.asarray(getattr(friction, k), float), (n,)) * f[:, i])
            for i, k in enumerate(_STRIBECK)
        }
        return dataclasses.replace(friction, **vals)  # type: ignore[arg-type]
    raise ValueError(
        "monte_carlo.friction: the case's plant has no friction to perturb "
        "(plant.friction = 'none')"
    )


def sample_plant(
    system: System,
    friction: Friction,
    disturbance: SinusoidalDisturbance,
    perturbations: Sequence[Perturbation],
    seed: int,
    index: int,
) -> PlantSample:
    """Sample ``index`` of the study seeded ``seed``: the perturbed plant quantities.

    Parameters
    ----------
    system, friction, disturbance
        The case's nominal plant.
    perturbations : sequence of Perturbation
        What to perturb and how (the study's ``[monte_carlo]`` tables).
    seed, index : int

    Raises
    ------
    ValueError
        A perturbation of something the plant does not have (friction, disturbance), or a
        draw that leaves no valid body.
    """
    pert = {p.name: p for p in perturbations}
    rngs = {name: _rng(seed, index, name) for name in pert}
    params: dict[str, float] = {}
    n = system.n_joints
    if pert.keys() & {"mass", "com", "inertia", "grasp_offset"}:
        arms = tuple(_links(arm, arm.name, pert, rngs, params) for arm in system.arms)
        system = system.replace(arms=arms)
    if "friction" in pert:
        friction = _friction(friction, pert["friction"], rngs["friction"], n, params)
    if pert.keys() & {"disturbance_amplitude", "disturbance_phase"}:
        if not disturbance.frequencies:
            raise ValueError(
                "monte_carlo.disturbance_*: the case's plant has no disturbance "
                "(plant.disturbance = 'none')"
            )
        amp, _, phase = disturbance.pack(n)
        if "disturbance_amplitude" in pert:
            p = pert["disturbance_amplitude"]
            amp = _apply(amp, _draw(rngs[p.name], p, (n,)), p.mode)
            params.update(
                {f"mc.disturbance_amplitude.j{j + 1}": float(a) for j, a in enumerate(amp)}
            )
        if "disturbance_phase" in pert:
            p = pert["disturbance_phase"]
            phase = phase + _draw(rngs[p.name], p, phase.shape)
            params.update({f"mc.disturbance_phase.{i + 1}": float(v) for i, v in enumerate(phase)})
        disturbance = SinusoidalDisturbance(tuple(amp), disturbance.frequencies, tuple(phase))
    rate = np.zeros(n)
    if "joint_rate_error" in pert:
        p = pert["joint_rate_error"]
        rate = _draw(rngs[p.name], p, (n,))
        params.update({f"mc.joint_rate_error.j{j + 1}": float(v) for j, v in enumerate(rate)})
    return PlantSample(system, friction, disturbance, rate, params)
