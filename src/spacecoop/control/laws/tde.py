"""Time-delay estimation (Eq. 23-25) and the integral sliding surface (Eq. 29): the parts
shared by the ISMC and AFISMC laws (and any TDE law of the user's own).

The compiled part is :func:`tde_sample` (history of the measured state) and
:func:`tde_joint` (one joint's ``s``, ``N_hat`` and equivalent torque); a law built on them
adds its switching term and calls :func:`tde_store` (see :mod:`.ismc`, :mod:`.afismc`). The
case keys they share are :data:`TDE_KEYS`; :func:`tde_params` and :func:`tde_state_of`
build the bundles from their values.

Time-delay estimation ``N_hat(t) = tau_p(t - delta) - Hbar theta_ddot(t - delta)``, with
``theta_ddot(t - delta)`` estimated from measured samples (accelerations are not
measured), ``controller.estimator``:

* "velocity": the forward difference ``(theta_dot(t-delta+h) - theta_dot(t-delta)) / h`` --
  the mean acceleration over the period in which ``tau_p(t - delta)`` acted under zero-order
  hold, so the pair is consistent (the backward pairing diverges at delta = 5 ms);
* "position": the second difference of the angles centred at ``t - delta``, paired with the
  mean of the two torques that acted around it.

Before delta of history exists, ``N_hat`` starts from the controller's nominal model (its
closed-chain inverse dynamics on the reference). The surface of Eq. 29 is ``s = e_dot + K1 e
+ K2 int e - K1 e(0) - e_dot(0)`` with ``e = theta_d - theta``, so ``s(0) = 0`` and there is
no reaching phase.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..._jit import exact, inlined
from ...dynamics.layout import joint_angle, joint_rate
from ..keys import Choice, Count, Key, PerJoint, Values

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
    :func:`tde_store` put there (the TDE applied-torque option, ``ForcePI.tde_applied``)."""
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
    written by the loop around the law (:class:`..loop.ForcePI`'s log columns)."""
    o_s, o_nhat, o_taup, o_ti, o_ef = _columns(n)
    return {
        "s": (o_s, (n,), "rad/s"),
        "N_hat": (o_nhat, (n,), "N m"),
        "tau_p": (o_taup, (n,), "N m"),
        "tau_I": (o_ti, (n,), "N m"),
        "e_f": (o_ef, (6 * m,), "N, N m"),
    }


#: The case keys of the TDE (Eq. 25) and the surface (Eq. 29), shared by the TDE laws.
TDE_KEYS: dict[str, Key] = {
    "gains.Hbar": PerJoint("kg m^2", HBAR_PAPER, doc="diagonal of Hbar, Eq. 25 (Table 3)"),
    "gains.K1": PerJoint("1/s", K1_PAPER, doc="K1 of the surface, Eq. 29 (Table 3)"),
    "gains.K2": PerJoint("1/s^2", K2_PAPER, doc="K2 of the surface, Eq. 29 (Table 3)"),
    "delay_steps": Count(1, doc="delta of Eq. 25 in control periods (cases A, B: 1; C: 3, 5)"),
    "estimator": Choice(tuple(ESTIMATORS), "velocity", doc=(
        "theta_ddot(t - delta) from the rates' forward difference or the angles' second "
        "difference (module docstring)")),
}  # fmt: skip


def tde_params(v: Values) -> TDEParams:
    """The :class:`TDEParams` bundle of the values of :data:`TDE_KEYS`."""
    return TDEParams(
        np.array(v["gains.Hbar"]), np.array(v["gains.K1"]), np.array(v["gains.K2"]),
        int(v["delay_steps"]), ESTIMATORS[v["estimator"]],
    )  # fmt: skip


def tde_state_of(v: Values) -> tuple[TDEState, int]:
    """A fresh :class:`TDEState` and the warm-start rows (the samples before delta of
    history exists)."""
    d = int(v["delay_steps"])
    return tde_state(v.n, d), d + 2
