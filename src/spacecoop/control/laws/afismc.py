"""TDE + adaptive fuzzy integral sliding mode control (Eq. 33-38)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from .._jit import exact, inlined
from . import tde  # kernels by module name: ismc.py does not repeat this module's import list
from .closed_loop import register_law
from .gains import per_joint, positive_scalar
from .tde import TDEController, TDEParams, TDEState, tde_log_layout

#: Table 3 (case A); case B uses 400 on every joint, case C 60.
LAMBDA1_PAPER = (360.0, 400.0, 360.0, 360.0, 360.0, 360.0) * 2
LAMBDA2_PAPER = 3.0


@dataclass(frozen=True)
class FuzzySets:
    """Single-input fuzzy system of each joint (Eq. 34-36): Gaussian sets on s_i.

    The paper gives neither the number of sets, their centres and widths nor r(0). Defaults:
    5 sets centred at -2w, -w, 0, w, 2w with w = ``spacing`` = 0.01 rad/s and width
    ``sigma`` = 0.01 rad/s, and r(0) = 0. Why: s has units of rad/s and stays within a few
    1e-3 rad/s when the paper's accuracies are reached, so the sets resolve that range; beyond
    it the normalised basis tends to the outermost set, which makes ``r^T P(s)`` a smooth,
    bounded, sign-like function whose levels the adaptive law learns from r(0) = 0 (no
    prior compensation).
    """

    sets: int = 5
    spacing: float = 0.01
    width: float = 0.01
    r0: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.sets, (int, np.integer)) or self.sets < 1:
            raise ValueError(f"FuzzySets.sets must be a whole number >= 1; got {self.sets!r}")
        positive_scalar(self.spacing, "FuzzySets.spacing")
        positive_scalar(self.width, "FuzzySets.width")
        if not np.isfinite(self.r0):
            raise ValueError(f"FuzzySets.r0 must be finite; got {self.r0!r}")

    def centres(self) -> np.ndarray:
        """Set centres [rad/s], symmetric about 0."""
        return (np.arange(self.sets) - (self.sets - 1) / 2.0) * self.spacing


class AFISMCParams(NamedTuple):
    """Compiled parameters of TDE + AFISMC."""

    tde: TDEParams
    lambda1: np.ndarray  # (n,) Lambda1 [N m s/rad]
    lambda2: np.ndarray  # (n,) Lambda2 [N m s/rad]
    centres: np.ndarray  # (p,) fuzzy set centres [rad/s]
    sigma: float  # fuzzy set width [rad/s]
    log_r: int  # log column of the weights r (n x p)


class AFISMCState(NamedTuple):
    """Compiled state of TDE + AFISMC."""

    tde: TDEState
    r: np.ndarray  # (n, p) fuzzy weights
    P: np.ndarray  # (p,) scratch: the basis at the current s


@inlined
def fuzzy_basis(s, centres, sigma, out):
    """Normalised Gaussian basis of Eq. 35 (memberships) and Eq. 36 (normalisation) for one
    joint's sliding variable ``s``.

    ``mu_l = exp(-(s - c_l)^2 / (2 sigma^2))`` (Eq. 35), ``P_l = mu_l / sum mu`` (Eq. 36).
    The sum is computed relative to the largest membership so that it never underflows to
    zero far outside the centres (there the basis tends to the outermost set, one-hot).
    """
    p = centres.shape[0]
    best = 1e300
    for l in range(p):
        z = (s - centres[l]) / sigma
        q = 0.5 * z * z
        out[l] = q
        if q < best:
            best = q
    tot = 0.0
    for l in range(p):
        out[l] = math.exp(-(out[l] - best))
        tot += out[l]
    for l in range(p):
        out[l] /= tot


@inlined
def fuzzy_term(p, st, j, s, dt, log):
    """Joint ``j``'s switching part of Eq. 38, ``Lambda1 f_hat(s | r) + Lambda2 s`` with
    ``f_hat = r_j^T P(s)`` (Eq. 34); then the adaptive law ``r_j' = s P(s)`` (Eq. 37 / 38b),
    explicit Euler at the period, and ``r_j`` into the log row. ``p``, ``st``: the
    :class:`AFISMCParams` and :class:`AFISMCState` bundles."""
    P = st.P
    npz = p.centres.shape[0]
    fuzzy_basis(s, p.centres, p.sigma, P)
    f = 0.0
    for l in range(npz):
        f += st.r[j, l] * P[l]
    v = p.lambda1[j] * f + p.lambda2[j] * s
    for l in range(npz):
        st.r[j, l] += dt * s * P[l]
        log[p.log_r + j * npz + l] = st.r[j, l]
    return v


@exact
def afismc_law(c, k, kg, x, ref, tau, log):
    """Eq. 38: ``tau_p = Hbar (theta_ddot_d + K1 e_dot + K2 e) + N_hat + Lambda1 f_hat(s | r)
    + Lambda2 s`` with ``f_hat_i = r_i^T P_i(s_i)`` (Eq. 34) and ``r_i' = s_i P_i(s_i)``."""
    p = c.params
    st = c.state
    tde.tde_sample(st.tde, kg, x)
    for j in range(tau.shape[0]):
        s, nhat, u = tde.tde_joint(p.tde, st.tde, k, kg, c.dt, x, ref, j)
        u += fuzzy_term(p, st, j, s, c.dt, log)
        tde.tde_store(st.tde, kg, j, s, nhat, u, tau, log)
    return 0


@exact
def afismc_applied(c, kg, tau):
    """Applied-torque hook (:func:`.closed_loop.register_law`) on the TDE part of the state."""
    tde.tde_store_applied(c.state.tde, kg, tau)


register_law(AFISMCParams, afismc_law, afismc_applied)


@dataclass
class TDEAFISMC(TDEController):
    """TDE-based AFISMC, Eq. 38: ``tau_p = Hbar (theta_ddot_d + K1 e_dot + K2 e) + N_hat +
    Lambda1 f_hat(s | r) + Lambda2 s`` with ``f_hat_i = r_i^T P_i(s_i)`` and ``r_i' = s_i
    P_i(s_i)``; plus the PI internal-force loop (Eq. 39), ``tau = tau_p + tau_I``."""

    lambda1: float | tuple[float, ...] = LAMBDA1_PAPER
    lambda2: float | tuple[float, ...] = LAMBDA2_PAPER
    fuzzy: FuzzySets = field(default_factory=FuzzySets)

    def _bundles(self, n: int, m: int) -> tuple[Any, Any, int]:
        tde, tde_st, warm = self._tde_bundles(n)
        centres = self.fuzzy.centres()
        p = centres.size
        params = AFISMCParams(
            tde, per_joint(self.lambda1, n, "Lambda1"), per_joint(self.lambda2, n, "Lambda2"),
            centres, float(self.fuzzy.width), self._log_r(n, m),
        )  # fmt: skip
        state = AFISMCState(tde_st, np.full((n, p), float(self.fuzzy.r0)), np.zeros(p))
        return params, state, warm

    @staticmethod
    def _log_r(n: int, m: int) -> int:
        col, shape, _ = tde_log_layout(n, m)["e_f"]  # after the TDE law's last columns
        return col + int(np.prod(shape))

    def _logs(self, n: int, m: int) -> dict[str, tuple[int, tuple[int, ...], str]]:
        return {
            **super()._logs(n, m),
            "r": (self._log_r(n, m), (n, self.fuzzy.sets), "N m s/rad"),
        }
