"""Systems and states for the tests: random valid systems and random states."""

from __future__ import annotations

import numpy as np

from spacecoop.model.dh import DHLink, dh_arm
from spacecoop.model.system import Base, DHRow, System, Target, rigid_transform


def random_inertia(rng: np.random.Generator, scale: float = 0.05) -> np.ndarray:
    """A random physically valid inertia (principal moments obey the triangle inequality)."""
    a, b, c = rng.uniform(0.2, 1.0, size=3)
    moments = scale * np.array([b + c, a + c, a + b])
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return Q @ np.diag(moments) @ Q.T


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    Q, R = np.linalg.qr(rng.normal(size=(3, 3)))
    Q = Q @ np.diag(np.sign(np.diag(R)))
    if np.linalg.det(Q) < 0:
        Q[:, 0] = -Q[:, 0]
    return Q


def random_system(
    rng: np.random.Generator,
    n_arms: int = 3,
    n_links: int | tuple[int, ...] = 6,
    convention: str = "standard",
    target: bool = True,
) -> System:
    """A random free-floating system with ``n_arms`` arms of random DH rows."""
    counts = (n_links,) * n_arms if isinstance(n_links, int) else n_links
    arms = []
    for a, n in enumerate(counts):
        links = []
        for _ in range(n):
            dh = DHRow(
                alpha=float(rng.uniform(-np.pi, np.pi)),
                a=float(rng.uniform(-0.3, 0.3)),
                d=float(rng.uniform(-0.3, 0.3)),
                theta=float(rng.uniform(-0.5, 0.5)),
            )
            links.append(
                DHLink(
                    dh,
                    float(rng.uniform(1.0, 6.0)),
                    rng.uniform(-0.2, 0.2, size=3),
                    random_inertia(rng),
                )
            )
        mount = rigid_transform(random_rotation(rng), rng.uniform(-0.6, 0.6, size=3))
        ee = rigid_transform(random_rotation(rng), rng.uniform(-0.1, 0.1, size=3))
        arms.append(
            dh_arm(
                f"arm{a + 1}",
                links,
                convention,
                mount=mount,
                ee=ee,
                q0=rng.uniform(-1.0, 1.0, size=n),
            )
        )
    base = Base(
        mass=float(rng.uniform(50, 500)),
        inertia=random_inertia(rng, 20.0),
        com=rng.uniform(-0.1, 0.1, size=3),
    )
    tgt = Target(mass=2.5, inertia=random_inertia(rng, 0.1), com=rng.uniform(-0.05, 0.05, 3))
    return System(name="random", base=base, arms=tuple(arms), target=tgt if target else None)


def random_state(rng: np.random.Generator, nq: int, nv: int) -> tuple[np.ndarray, np.ndarray]:
    """Random configuration (unit quaternion) and velocity."""
    q = np.empty(nq)
    q[:3] = rng.uniform(-1, 1, 3)
    quat = rng.normal(size=4)
    q[3:7] = quat / np.linalg.norm(quat)
    q[7:] = rng.uniform(-np.pi, np.pi, nq - 7)
    v = rng.normal(size=nv)
    return q, v
