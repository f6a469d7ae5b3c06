"""Time-delay estimation (Eq. 23-25) and the integral sliding surface (Eq. 29): the parts
shared by the ISMC and AFISMC controllers.

The compiled part is :func:`tde_sample` (history of the measured state) and
:func:`tde_joint` (one joint's ``s``, ``N_hat`` and equivalent torque); a law built on them
adds its switching term and calls :func:`tde_store` (see :mod:`.ismc`, :mod:`.afismc`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from .._jit import exact, inlined
from ..dynamics.layout import joint_angle, joint_rate
from .gains import per_joint
from .packed import PackedController

#: Table 3: Hbar = diag(hbar, hbar), hbar = diag(0.26, 0.57, 0.15, 0.25, 0.02, 0.02).
HBAR_PAPER = (0.26, 0.57, 0.15, 0.25, 0.02, 0.02) * 2
#: Table 3 K1, K2 (velocity and position gains of the sliding surface).
K1_PAPER = (20.0, 30.0, 20.0, 20.0, 20.0, 20.0) * 2
K2_PAPER = (25.0, 35.0, 25.0, 25.0, 25.0, 25.0) * 2
ESTIMATORS = {"velocity": 0, "position": 1}
EST_VELOCITY, EST_POSITION = ESTIMATORS["velocity"], ESTIMATORS["position"]


class TDEParams(NamedTuple):
    """Compiled parameters of TDE + sliding surface (Eq. 25, 29)."""

    hbar: np.ndarray  # (n,) diagonal of Hbar [kg m^2]
    k1: np.ndarray  # (n,) K1 [1/s]
    k2: np.ndarray  # (n,) K2 [1/s^2]
    delay: int  # delta in control periods
    estimator: int  # EST_VELOCITY or EST_POSITION


class TDEState(NamedTuple):
    """Compiled state of TDE + sliding surface; histories are rings of D = delay + 2 rows."""

    int_e: np.ndarray  # (n,) trapezoidal integral of e
    e0: np.ndarray  # (n,) e(0)
    ed0: np.ndarray  # (n,) e_dot(0)
    e_prev: np.ndarray  # (n,) e at the previous sample
    hq: np.ndarray  # (D, n) theta history
    hqd: np.ndarray  # (D, n) theta_dot history
    htau: np.ndarray  # (D, n) tau_p history


def tde_state(n: int, delay: int) -> TDEState:
    """A fresh :class:`TDEState` (no history)."""
    D = delay + 2
    return TDEState(
        np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n),
        np.zeros((D, n)), np.zeros((D, n)), np.zeros((D, n)),
    )  # fmt: skip


@inlined
def tde_sample(st, kg, x):
    """Store the measured ``theta``, ``theta_dot`` of run sample ``kg`` in the histories."""
    n = st.hq.shape[1]
    D = st.hq.shape[0]
    slot = kg % D
    for j in range(n):
        st.hq[slot, j] = joint_angle(x, j)
        st.hqd[slot, j] = joint_rate(x, n, j)


@exact
def tde_joint(p, st, k, kg, dt, x, ref, j):
    """Joint ``j`` at sample ``k`` (run sample ``kg``): ``(s, N_hat, u)`` with the integral
    sliding variable ``s``, the TDE ``N_hat`` and the equivalent torque ``u = Hbar
    (theta_ddot_d + K1 e_dot + K2 e) + N_hat`` (Eq. 30 without its switching term)."""
    n = st.hq.shape[1]
    D = st.hq.shape[0]
    d = p.delay
    est = p.estimator
    have = kg - d >= 0 if est == EST_VELOCITY else kg - d - 1 >= 0
    s1 = (kg - d) % D
    s0 = (kg - d - 1) % D
    s2 = (kg - d + 1) % D
    thd = ref.q[k, j]
    thdd = ref.qd[k, j]
    thddd = ref.qdd[k, j]
    e = thd - joint_angle(x, j)
    ed = thdd - joint_rate(x, n, j)
    if kg == 0:
        st.e0[j] = e
        st.ed0[j] = ed
        st.int_e[j] = 0.0
    else:
        st.int_e[j] += 0.5 * dt * (e + st.e_prev[j])  # trapezoidal integral of e
    st.e_prev[j] = e
    hbar = p.hbar[j]
    k1 = p.k1[j]
    k2 = p.k2[j]
    # Eq. 29 (Eq. 28 integrated: s = s_o + z, z(0) = -Lambda e(0) - e_dot(0)), grouped so
    # that s(0) = 0 exactly, not to round-off
    s = (ed - st.ed0[j]) + k1 * (e - st.e0[j]) + k2 * st.int_e[j]
    if have:
        if est == EST_VELOCITY:
            # forward difference over the period the torque acted (zero-order hold)
            acc = (st.hqd[s2, j] - st.hqd[s1, j]) / dt
            told = st.htau[s1, j]
        else:
            th2 = st.hq[s2, j]
            th1 = st.hq[s1, j]
            th0 = st.hq[s0, j]
            acc = (th2 - 2.0 * th1 + th0) / (dt * dt)
            told = 0.5 * (st.htau[s0, j] + st.htau[s1, j])
        # Eq. 25: N_hat = tau_p(t - delta) - Hbar theta_ddot(t - delta), the delayed N_bar of
        # Eq. 23 (Hbar theta_ddot + N_bar = tau_p, N_bar of Eq. 24); error bounded for Hbar per
        # Eq. 26
        nhat = told - hbar * acc
    else:
        # warm start from the nominal model until delta of history exists
        nhat = ref.tau_ff[k, j] - hbar * thddd
    # Eq. 30 (and 38) without the switching term: Hbar (theta_ddot_d + K1 e_dot + K2 e) + N_hat;
    # with it the loop is Eq. 27, Hbar theta_ddot + N_hat + Delta = tau_p
    u = hbar * (thddd + k1 * ed + k2 * e) + nhat
    return s, nhat, u


@exact
def tde_store(st, kg, j, s, nhat, u, tau, log):
    """Joint ``j``'s torque ``u`` into ``tau`` and the tau_p history; ``s``, ``N_hat`` and
    ``tau_p`` into the log row (columns of :func:`tde_log_layout`)."""
    n = tau.shape[0]
    tau[j] = u
    st.htau[kg % st.htau.shape[0], j] = u
    o_s, o_nhat, o_taup, _, _ = _log_columns(n)
    log[o_s + j] = s
    log[o_nhat + j] = nhat
    log[o_taup + j] = u


@exact
def tde_store_applied(st, kg, tau):
    """The applied torque of run sample ``kg`` into the history, over the ``tau_p`` that
    :func:`tde_store` put there (the TDE applied-torque option, ``Loop.tde_applied``)."""
    slot = kg % st.htau.shape[0]
    for j in range(tau.shape[0]):
        st.htau[slot, j] = tau[j]


def _columns(n: int) -> tuple[int, ...]:
    """First columns of ``s``, ``N_hat``, ``tau_p``, ``tau_I`` and ``e_f`` in a TDE law's log
    row: the one place both :func:`tde_store` (compiled, :func:`_log_columns`) and
    :func:`tde_log_layout` read."""
    return 0, n, 2 * n, 3 * n, 4 * n


_log_columns = inlined(_columns)


def tde_log_layout(n: int, m: int) -> dict[str, tuple[int, tuple[int, ...], str]]:
    """Logged internals of the TDE laws: name -> (column, shape, unit); tau_I and e_f are
    written by the closed loop (:class:`.closed_loop.Loop`'s log columns)."""
    o_s, o_nhat, o_taup, o_ti, o_ef = _columns(n)
    return {
        "s": (o_s, (n,), "rad/s"),
        "N_hat": (o_nhat, (n,), "N m"),
        "tau_p": (o_taup, (n,), "N m"),
        "tau_I": (o_ti, (n,), "N m"),
        "e_f": (o_ef, (6 * m,), "N, N m"),
    }


@dataclass(frozen=True)
class TDE:
    """Time-delay estimation ``N_hat(t) = tau_p(t - delta) - Hbar theta_ddot(t - delta)``.

    Parameters
    ----------
    hbar : sequence of float
        Diagonal of ``Hbar`` [kg m^2] (Table 3 by default).
    delay_steps : int
        ``delta`` in control periods (>= 1; cases A/B: 1, case C: 3 and 5).
    estimator : {"velocity", "position"}
        How ``theta_ddot(t - delta)`` is estimated from measured samples (accelerations are not
        measured). "velocity": the forward difference ``(theta_dot(t-delta+h) -
        theta_dot(t-delta)) / h`` -- the mean acceleration over the period in which
        ``tau_p(t - delta)`` acted under zero-order hold, so the pair is consistent (the
        backward pairing diverges at delta = 5 ms). "position": the second difference of
        the angles centred at ``t - delta``, paired with the mean of the two torques that
        acted around it. Before delta of history exists, ``N_hat`` starts from the
        controller's nominal model (its closed-chain inverse dynamics on the reference).
    """

    hbar: tuple[float, ...] = HBAR_PAPER
    delay_steps: int = 1
    estimator: str = "velocity"

    def __post_init__(self) -> None:
        if not isinstance(self.delay_steps, (int, np.integer)) or self.delay_steps < 1:
            raise ValueError(
                "TDE.delay_steps must be a whole number of control periods >= 1; got "
                f"{self.delay_steps!r}"
            )
        if self.estimator not in ESTIMATORS:
            raise ValueError(
                f"TDE.estimator must be one of {sorted(ESTIMATORS)}; got {self.estimator!r}"
            )

    def hbar_for(self, n: int) -> np.ndarray:
        return per_joint(self.hbar, n, "TDE.hbar")

    def params(self, surface: SlidingSurface, n: int) -> TDEParams:
        """The compiled bundle of this TDE and ``surface`` for ``n`` joints."""
        k1, k2 = surface.gains(n)
        return TDEParams(
            self.hbar_for(n), k1, k2, int(self.delay_steps), ESTIMATORS[self.estimator]
        )


def delay_steps_of(delay_s: float, dt: float) -> int:
    """``delta`` [s] as a whole number of control periods ``dt``, or a ValueError."""
    k = delay_s / dt
    if not (np.isfinite(k) and k >= 1 - 1e-9 and abs(k - round(k)) < 1e-9 * max(1.0, k)):
        raise ValueError(
            f"delay {delay_s} s must be a whole number (>= 1) of control periods of {dt} s"
        )
    return int(round(k))


@dataclass(frozen=True)
class SlidingSurface:
    """Integral sliding surface of Eq. 29: ``s = e_dot + K1 e + K2 int e - K1 e(0) - e_dot(0)``
    with ``e = theta_d - theta``, so ``s(0) = 0`` and there is no reaching phase."""

    k1: tuple[float, ...] = K1_PAPER
    k2: tuple[float, ...] = K2_PAPER

    def gains(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        return per_joint(self.k1, n, "K1"), per_joint(self.k2, n, "K2")


@dataclass
class TDEController(PackedController):
    """Base of the TDE laws (:mod:`.ismc`, :mod:`.afismc`): the time-delay estimation, the
    integral sliding surface and the optional torque limits; a subclass adds its switching
    term's gains and bundles (its ``_bundles`` starts from :meth:`_tde_bundles`)."""

    tde: TDE = field(default_factory=TDE)
    surface: SlidingSurface = field(default_factory=SlidingSurface)
    tau_max: float | tuple[float, ...] | None = None

    def _tde_bundles(self, n: int) -> tuple[TDEParams, TDEState, int]:
        """TDE parameters and a fresh state for ``n`` joints, and the warm-start rows (the
        samples before delta of history exists)."""
        d = self.tde.delay_steps
        return self.tde.params(self.surface, n), tde_state(n, d), d + 2

    def _logs(self, n: int, m: int) -> dict[str, tuple[int, tuple[int, ...], str]]:
        return tde_log_layout(n, m)
