"""PI internal-force loop, Eq. 39: ``tau_I = J_g^T (f_Id + K_p e_f + K_i int e_f)``."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._jit import exact
from .keys import per_joint

PI_OFF, PI_ALGEBRAIC, PI_CAUSAL = 0, 1, 2
MODES = {"off": PI_OFF, "algebraic": PI_ALGEBRAIC, "causal": PI_CAUSAL}
#: Frames of the internal-force reference (:class:`InternalForcePI`'s ``frame``).
FRAMES = ("inertial", "target")


def paper_f_id(n_arms: int = 2) -> tuple[float, ...]:
    """Section 4: f_1I = [20, 0, 0, 0, 0, 0] N, f_2I = [-20, 0, 0, 0, 0, 0] N (2 arms)."""
    if n_arms != 2:
        return (0.0,) * (6 * n_arms)
    return (20.0, 0.0, 0.0, 0.0, 0.0, 0.0, -20.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class InternalForcePI:
    """PI control of the internal force measured by the wrist sensors (Eq. 39).

    Parameters
    ----------
    kp, ki : float or sequence of 6m floats
        Gains (Table 3: K_p = 10, K_i = 100; case C: 5 and 200).
    f_id : sequence of 6m floats
        Internal-force reference [N, N m], stacked per arm (default: the paper's).
    mode : {"algebraic", "causal", "off"}
        With a rigid grasp the internal force responds instantly to ``tau_I = J_g^T u``
        (``f_I = f_I(tau_p) + u``). "algebraic" solves that loop within the step, as a
        block diagram with an algebraic loop would (default for the paper's cases).
        "causal" feeds back the previous sample's measured wrench: the loop then has a pole
        at ``-K_p`` and is stable only for ``K_p < 1`` and ``K_i h < 2 (1 - K_p)``; gains
        outside that bound are refused.
    frame : {"inertial", "target"}
        The frame ``f_id`` is held in. "inertial" (default, the paper's Section 4 and its 10-s
        runs): ``f_id`` is constant in the inertial frame. "target": ``f_id`` is the
        reference at t = 0, in inertial axes, and it turns with the target afterwards,
        ``f_d(t) = blockdiag(R_t(t) R_t(0)^T, ...) f_id`` on each arm's force and moment
        (:func:`.loop.force_reference`). Over minutes the free base, and with it the
        line between the grasps, turns (31 deg in 300 s on the long cases): a squeeze fixed
        in inertial axes then has a net moment on the target that no internal force can
        match, and the error grows with the turn (``docs/long_horizon.md``, part 5). Given
        as the t = 0 value rather than in target-body axes so that one ``f_id`` means the
        same squeeze at t = 0 in both frames (the case's internal check at the initial
        configuration applies unchanged, and the paper's +-20 N along x stays readable).
        The PI and the result's ``reference/internal_force`` use the rotated value of each
        sample. Needs the loop on (``mode`` not "off").
    """

    kp: float | tuple[float, ...] = 10.0
    ki: float | tuple[float, ...] = 100.0
    f_id: tuple[float, ...] | None = None
    mode: str = "algebraic"
    frame: str = "inertial"

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(
                f"controller.internal_force.mode: got {self.mode!r}; want one of {sorted(MODES)}"
            )
        if self.frame not in FRAMES:
            raise ValueError(
                f"controller.internal_force.frame: got {self.frame!r}; want one of {list(FRAMES)}"
            )

    def arrays(self, m: int, dt: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Validated ``(kp, ki, f_id)`` for ``m`` arms; with the control period ``dt`` [s]
        also the causal loop's stability bound."""
        nm = 6 * m
        kp = per_joint(self.kp, nm, "controller.internal_force.Kp", positive=False)
        ki = per_joint(self.ki, nm, "controller.internal_force.Ki", positive=False)
        fd = np.asarray(self.f_id if self.f_id is not None else paper_f_id(m), dtype=float)
        if fd.shape != (nm,) or not np.all(np.isfinite(fd)):
            raise ValueError(
                f"controller.internal_force.f_Id: got {self.f_id!r}; want {nm} finite numbers"
            )
        if self.mode == "causal" and dt is not None:
            bad = (kp >= 1.0) | (ki * dt >= 2.0 * (1.0 - kp))
            if np.any(bad):
                raise ValueError(
                    "controller.internal_force (mode 'causal'): the one-sample-delayed loop is "
                    "stable only for "
                    f"kp < 1 and ki * dt < 2 (1 - kp); got kp = {kp[bad][0]}, ki = {ki[bad][0]}, "
                    f"dt = {dt}: use mode = 'algebraic' or smaller gains"
                )
        return kp, ki, fd


@exact
def pi_update(fp, ls, fd, g, dt, u, ef):
    """Internal-force PI of Eq. 39; ``fd`` the reference ``f_Id`` of this period (6m,)
    (:func:`.loop.force_reference`), ``g`` the internal force the loop sees, ``u``
    the internal wrench to apply (``tau_I = J_g^T u``), ``ef`` the resulting error.

    ``fp`` and ``ls`` are the force PI's parameter and state bundles
    (:class:`.fp.ForcePI`, :class:`.fp.ForcePIState`). Algebraic mode: ``g`` is
    the internal force that ``tau_p`` alone produces; since an internal ``u`` adds to it
    exactly (rigid grasp), the loop ``u = f_Id + Kp e + Ki int e`` with ``e = f_Id - (g +
    u)`` is solved in closed form (backward-Euler integral). Causal mode: ``g`` is the
    previous sample's measured internal force.
    """
    z = ls.z
    for c in range(u.shape[0]):
        kp = fp.kp[c]
        ki = fp.ki[c]
        fc = fd[c]
        zc = z[c]
        if fp.pi_mode == PI_ALGEBRAIC:
            uc = (fc + (kp + ki * dt) * (fc - g[c]) + ki * zc) / (1.0 + kp + ki * dt)
            e = fc - g[c] - uc
            z[c] = zc + dt * e
        else:
            e = fc - g[c]
            z[c] = zc + dt * e
            uc = fc + kp * e + ki * z[c]
        u[c] = uc
        ef[c] = e
