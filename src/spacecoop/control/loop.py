"""The control loop core: its bundles, the law dispatch and the compiled period loop.

One control period of :func:`run` (paper Eq. 22: ``tau = tau_p + tau_I``):

1. the law (a compiled function of its own module, :class:`~.law.Law`) computes the
   trajectory torques ``tau_p`` from the sampled state and its reference rows;
2. with the internal-force PI on, the controller model's GJM at the measured state gives
   ``tau_I = J_g^T u`` with ``u`` from the PI of Eq. 39 (:mod:`.internal_force`), whose
   reference is ``ForcePI.f_d`` or, in the target frame, that turned with the measured
   target attitude (:func:`force_reference`, logged when ``ForcePI.log_f_d`` is set);
3. optional torque limits clip ``tau``; with ``ForcePI.tde_applied`` the law's TDE history
   then receives this applied torque (its hook, :func:`register_law`) instead of ``tau_p``;
4. the plant (:mod:`spacecoop.sim.kernels`) samples its outputs and integrates the period.

Bundles. The loop's state lives in named bundles -- the law's own ``params`` and ``state``
inside :class:`ControlData`, the PI integral and the last measured internal force in
:class:`ForcePIState`, the plant's state in ``x`` -- so a run can be split into segments
(:meth:`.compiled_law.CompiledLaw.run`) with the reference given per segment. The status
codes are the simulator's (:mod:`spacecoop.sim.kernels`); the simulator knows none of this
module: it calls ``CompiledLaw.run``.

A law is ``law(c, k, kg, x, ref, tau, log) -> status`` with ``c`` the :class:`ControlData`
bundle, ``k`` the sample in the segment, ``kg`` the sample of the run, ``ref`` the segment's
:class:`Ref` rows and ``log`` sample k's row of the controller log.

Dispatch. A :class:`~.law.Law` declaration registers its compiled function for the type of
its parameter bundle (:func:`register_law`). :func:`apply_law`, :func:`law_fills_gjm`,
:func:`store_applied` and :func:`law_periods` are numba ``@overload`` functions: when the loop
is compiled for a :class:`ControlData` whose ``params`` is of that type, they resolve to
that law's function, constants and period loop, so there is one compiled loop per law,
cached on disk like any kernel (a law passed in as a function value would make the loop
uncacheable). The periods are compiled twice from one source, :func:`_periods`:

* :data:`periods`, without reference counting (``@exact``), for the laws that only borrow
  arrays (``@exact`` laws): the law is compiled *into* the loop (numba IR inlining, the
  loop's options), since a call would pass the whole :class:`ControlData` bundle, flattened
  into some 500 machine words, every period;
* :data:`periods_counted`, reference-counted (``@kernel``), for a law that allocates (e.g.
  computed torque's least squares): called from there, as numba compiles the callees of a
  function without reference counting without it too.

The law's type selects one of the two, so their cached signatures never overlap.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba.extending import overload

from .._jit import exact, inlined, kernel
from ..dynamics.closed_chain_kernels import grasp_wrenches, internal_force, target_rotation
from ..dynamics.entry import gjm_into, prepare_views
from ..dynamics.layout import Data, PackedModel, nq_of
from ..sim.kernels import (
    BAD_REFERENCE as BAD_REFERENCE,
)
from ..sim.kernels import (
    BAD_TORQUE,
    GRASP_OPEN,
    OK,
    SINGULAR_GJM,
    advance,
    derivative,
    sample,
)
from .internal_force import PI_ALGEBRAIC, PI_OFF, pi_update

#: Zero-width rows: the task-space fields of :class:`Ref` for the laws that do not use them.
_NO_ROWS = np.zeros((0, 0))


class Ref(NamedTuple):
    """Reference rows, one per control sample (a segment of the run or all of it)."""

    q: np.ndarray  # (K, n) theta_d [rad]
    qd: np.ndarray  # (K, n) theta_dot_d [rad/s]
    qdd: np.ndarray  # (K, n) theta_ddot_d [rad/s^2]
    tau_ff: np.ndarray  # (K, n) nominal torques (TDE warm start) [N m]
    # desired target motion, for the task-space laws (:mod:`.tsismc`); zero-width otherwise,
    # so a joint-space law's rows and arithmetic are unchanged
    x_p: np.ndarray = _NO_ROWS  # (K, 3) target position [m]
    x_r: np.ndarray = _NO_ROWS  # (K, 9) target attitude, row-major
    x_v: np.ndarray = _NO_ROWS  # (K, 6) target twist [v of its origin; w] [m/s, rad/s]


class ForcePI(NamedTuple):
    """Parameters of what the loop adds around every law: the internal-force PI (Eq. 39),
    torque limits and the TDE applied-torque option."""

    pi_mode: int  # PI_OFF, PI_ALGEBRAIC or PI_CAUSAL of .internal_force
    kp: np.ndarray  # (6m,) Eq. 39 gains
    ki: np.ndarray  # (6m,)
    f_d: np.ndarray  # (6m,) internal-force reference [N, N m] (at t = 0 if target_frame)
    limit: bool  # clip to +-tau_max
    tau_max: np.ndarray  # (n,) [N m]
    reuse: bool  # the algebraic loop's tau_p evaluation is the first RK4 stage
    log_tau_i: int  # log column of tau_I (n wide), -1: not logged
    log_e_f: int  # log column of e_f (6m wide), -1: not logged
    tde_applied: bool  # the law's TDE history gets the applied torque (see register_law)
    target_frame: bool  # f_d turns with the target (force_reference), else inertial
    log_f_d: int  # log column of the reference used (6m wide), -1: not logged


class ForcePIState(NamedTuple):
    """State of the internal-force PI around the law (carried across segments)."""

    z: np.ndarray  # (6m,) PI integral of e_f
    wi_prev: np.ndarray  # (6m,) last measured internal force
    hits: np.ndarray  # (1,) samples with a clipped torque
    fd: np.ndarray  # (6m,) internal-force reference of this period (ForcePI.target_frame)
    fb: np.ndarray  # (6m,) the reference in target axes, R_t(0)^T f_d(0) per 3-vector
    Rt: np.ndarray  # (3, 3) scratch: target attitude now (controller model)


class ControlData(NamedTuple):
    """Everything the compiled controller needs: its law's bundles, the force loop around
    it, its own model of the robot and scratch (one per run or thread)."""

    params: Any  # the law's parameter bundle (a NamedTuple of its module)
    state: Any  # the law's state bundle
    force: ForcePI
    fstate: ForcePIState
    model: PackedModel  # the controller's model (may differ from the plant's)
    kin: Data  # kinematics and dynamics scratch on the controller's model
    Jg: np.ndarray  # (6m, n) GJM at the measured state
    H1: np.ndarray  # (6, 6) scratch of the GJM
    H2: np.ndarray  # (6, n)
    Jbm: np.ndarray  # (6, n)
    dt: float  # control period [s]


_LAWS: dict[type, Any] = {}
_INLINED: dict[type, Any] = {}
_APPLIED: dict[type, Any] = {}
_FILLS_GJM: set[type] = set()


def _borrows(law: Any) -> bool:
    """Whether the compiled ``law`` runs without reference counting (``@exact``)."""
    return getattr(law, "targetoptions", {}).get("_nrt", True) is False


def register_law(
    params_type: type, law: Any, applied: Any = None, *, fills_gjm: bool = False
) -> None:
    """Bind a law's parameter bundle class to its compiled function (one entry per law).

    ``fills_gjm``: the law itself leaves the controller model's GJM at the measured state in
    ``c.Jg`` (it needs it for ``tau_p``), so :func:`law_step` does not compute it again;
    such a law also leaves the forward kinematics of that state in ``c.kin`` (the GJM needs
    them), which :func:`force_reference` reads.

    ``applied(c, kg, tau)``, optional, is the law's hook for the TDE applied-torque option
    (``ForcePI.tde_applied``): the loop calls it with the torque actually applied at run sample
    ``kg`` (``tau_p + tau_I`` after the torque limit), and the law writes it into its TDE
    history in place of the ``tau_p`` it stored (Eq. 25 then estimates ``N_bar`` from the
    torque the plant received; see ``docs/long_horizon.md``, part 1, stage 2).
    """
    known = _LAWS.get(params_type)
    if known is not None and known is not law:
        raise ValueError(f"parameters {params_type.__qualname__} already name another law: "
                         "give each law a parameter bundle class of its own")  # fmt: skip
    _LAWS[params_type] = law
    # compiled into the loop itself or called from the counted copy: the module docstring
    _INLINED[params_type] = inlined(law.py_func) if _borrows(law) else law
    if applied is not None:
        _APPLIED[params_type] = applied
    if fills_gjm:
        _FILLS_GJM.add(params_type)


def apply_law(c, k, kg, x, ref, tau, log):  # pragma: no cover - compiled code only
    """``c``'s law: the function registered for the type of ``c.params``."""
    raise NotImplementedError("apply_law is only callable from compiled code")


_JIT_OPTIONS: Any = {"cache": True, "nogil": True}  # numba's stubs do not list "cache"


@overload(apply_law, jit_options=_JIT_OPTIONS, inline="always")
def _apply_law(c, k, kg, x, ref, tau, log):
    params = c.types[c.fields.index("params")]
    cls = getattr(params, "instance_class", None)
    if cls not in _LAWS:
        raise TypeError(f"no control law registered for parameters {params}")
    law = _INLINED[cls]

    def impl(c, k, kg, x, ref, tau, log):
        return law(c, k, kg, x, ref, tau, log)

    return impl


def law_fills_gjm(c):  # pragma: no cover - compiled code only
    """Whether ``c``'s law leaves the GJM in ``c.Jg`` (a constant of the compiled loop)."""
    raise NotImplementedError("law_fills_gjm is only callable from compiled code")


@overload(law_fills_gjm, jit_options=_JIT_OPTIONS)
def _law_fills_gjm(c):
    params = c.types[c.fields.index("params")]
    fills = getattr(params, "instance_class", None) in _FILLS_GJM

    def impl(c):
        return fills

    return impl


def store_applied(c, kg, tau):  # pragma: no cover - compiled code only
    """Hand ``c``'s law the applied torque of run sample ``kg`` (its registered hook)."""
    raise NotImplementedError("store_applied is only callable from compiled code")


@overload(store_applied, jit_options=_JIT_OPTIONS)
def _store_applied(c, kg, tau):
    params = c.types[c.fields.index("params")]
    cls = getattr(params, "instance_class", None)
    hook = _APPLIED[cls] if cls in _APPLIED else None
    if hook is None:
        # no hook: such a law has no tde_torque key (Law.all_keys)

        def nothing(c, kg, tau):
            return None

        return nothing

    def impl(c, kg, tau):
        hook(c, kg, tau)

    return impl


@kernel
def feed_applied(c, kg, tau):
    """:func:`store_applied` from Python (the controllers' Python path)."""
    store_applied(c, kg, tau)


def reference_rows(n_samples: int, n: int) -> Ref:
    """A zero :class:`Ref` of ``n_samples`` rows for ``n`` joints (no task-space rows)."""
    q, qd, qdd, tau_ff = (np.zeros((n_samples, n)) for _ in range(4))
    z = np.zeros((n_samples, 0))
    return Ref(q, qd, qdd, tau_ff, z, z, z)


def ref_segment(ref: Ref, k0: int, count: int) -> Ref:
    """Rows ``k0 .. k0 + count`` of ``ref``."""
    return Ref(*(a[k0 : k0 + count] for a in ref))


@exact
def gjm_transpose_times(Jg, u, out, add):
    """``out (+)= J_g^T u`` (Eq. 39's ``tau_I``)."""
    nr, n = Jg.shape
    for j in range(n):
        acc = 0.0
        for r in range(nr):
            acc += Jg[r, j] * u[r]
        out[j] = out[j] + acc if add else acc


@exact
def limit_torques(fp, fs, tau):
    """Clip to +-tau_max when the limit is on; count the clipped samples."""
    if not fp.limit:
        return
    hit = False
    for j in range(tau.shape[0]):
        tm = fp.tau_max[j]
        if tau[j] > tm:
            tau[j] = tm
            hit = True
        elif tau[j] < -tm:
            tau[j] = -tm
            hit = True
    if hit:
        fs.hits[0] += 1.0


@exact
def controller_gjm(c, x, nb):
    """The controller model's GJM at the measured state ``x`` into ``c.Jg`` (for ``tau_I =
    J_g^T u``, Eq. 39); False if the model's composite inertia is singular."""
    mf, mi, _ = c.model
    q = x[: nq_of(nb)]
    prepare_views(mf, mi, q, c.kin)
    return gjm_into(mf, mi, q, c.kin, c.H1, c.H2, c.Jbm, c.Jg)


@exact
def force_reference(c, kg):
    """The internal-force reference of run sample ``kg`` in the target frame, into
    ``c.fstate.fd`` (6m,) [N, N m] (``ForcePI.target_frame``; the inertial frame of the paper's
    Section 4 uses ``ForcePI.f_d`` as it is).

    ``f_d(t) = blockdiag(Q, Q, ..., Q) f_d(0)`` with ``Q = R_t(t) R_t(0)^T`` applied to the
    force and the moment of every arm, ``f_d(0) = ForcePI.f_d`` and ``R_t`` the target attitude
    of the controller model's forward kinematics at the measured state (arm 1's last frame
    times its grasp offset, :func:`~spacecoop.dynamics.closed_chain_kernels.
    target_rotation`), read from ``c.kin``: call after :func:`law_step`, which leaves the
    kinematics of ``x`` there. At sample 0 the reference is taken into target axes once
    (``c.fstate.fb = blockdiag(R_t(0)^T) f_d(0)``); afterwards ``f_d = blockdiag(R_t) fb``.
    The grasp points are fixed on the target, so the lever arms ``p_a - p_t`` turn by the
    same ``Q``: a reference internal at t = 0 (Eq. 17-19, checked by the case) stays internal
    at every sample. No allocation.
    """
    fp = c.force
    ls = c.fstate
    mf, mi, _ = c.model
    f0, fd, fb, Rt = fp.f_d, ls.fd, ls.fb, ls.Rt
    target_rotation(mf, mi, c.kin.Rw, Rt)
    first = kg == 0
    for b in range(fd.shape[0] // 3):  # the force, then the moment, of each arm
        o = 3 * b
        for i in range(3):
            if first:
                fd[o + i] = f0[o + i]
                acc = 0.0
                for j in range(3):
                    acc += Rt[j, i] * f0[o + j]
                fb[o + i] = acc
            else:
                acc = 0.0
                for j in range(3):
                    acc += Rt[i, j] * fb[o + j]
                fd[o + i] = acc


@kernel
def law_step(c, k, kg, x, ref, tau, log):
    """``tau_p`` of ``c``'s law at sample ``k`` (run sample ``kg``); with the internal-force
    loop on, the controller model's GJM at ``x`` is left in ``c.Jg``. Returns a status.

    One sample from Python (:meth:`.law.LawController.step`); :func:`run` does the same
    inline, because a reference-counted function that takes the bundle ``c`` increfs and
    decrefs each of its ~40 arrays on every call."""
    s = apply_law(c, k, kg, x, ref, tau, log)
    if s != OK:
        return s
    gjm_needed = c.force.pi_mode != PI_OFF and not law_fills_gjm(c)
    if gjm_needed and not controller_gjm(c, x, tau.shape[0]):
        return SINGULAR_GJM
    return OK


class Scratch(NamedTuple):
    """Work arrays of :func:`periods` (allocated by :func:`run`, once per segment)."""

    tau: np.ndarray  # (n,) torque of the period
    u: np.ndarray  # (6m,) PI output
    ef: np.ndarray  # (6m,) internal-force error
    g: np.ndarray  # (6m,) measured internal force fed to the PI
    Wg: np.ndarray  # (m, 6) grasp wrenches under tau_p
    WIg: np.ndarray  # (m, 6) their internal part
    pe: np.ndarray  # (m, 3) end-effector origins
    pt: np.ndarray  # (3,) target origin
    Vt: np.ndarray  # (6,) target twist


@kernel
def run(c, pm, pd, x, k0, ref, out):
    """Run ``out.t.shape[0]`` control periods from ``x`` (advanced in place), starting at
    run sample ``k0``; ``ref`` holds the segment's reference rows. Returns
    ``(periods done, status)``; every sample before the one that failed is filled.

    Allocates the segment's :class:`Scratch` and hands over to :func:`periods`, which has
    no reference counting, so that the law is compiled into it without an incref/decref
    pair on every array it reads."""
    nb = out.tau.shape[1]
    na = out.W.shape[1]
    nm = 6 * na
    sc = Scratch(
        np.zeros(nb), np.zeros(nm), np.zeros(nm), np.zeros(nm), np.zeros((na, 6)),
        np.zeros((na, 6)), np.zeros((na, 3)), np.zeros(3), np.zeros(6),
    )  # fmt: skip
    return law_periods(c, pm, pd, x, k0, ref, out, sc)


def law_periods(c, pm, pd, x, k0, ref, out, sc):  # pragma: no cover - compiled code only
    """:func:`periods` for ``c``'s law, or :func:`periods_counted` for a law that allocates."""
    raise NotImplementedError("law_periods is only callable from compiled code")


@overload(law_periods, jit_options=_JIT_OPTIONS, inline="always")
def _law_periods(c, pm, pd, x, k0, ref, out, sc):
    params = c.types[c.fields.index("params")]
    law = _LAWS.get(getattr(params, "instance_class", type(None)))
    loop = periods if law is not None and _borrows(law) else periods_counted

    def impl(c, pm, pd, x, k0, ref, out, sc):
        return loop(c, pm, pd, x, k0, ref, out, sc)

    return impl


def _periods(c, pm, pd, x, k0, ref, out, sc):
    """The control periods of :func:`run`, with its work arrays ``sc``; compiled twice below
    from this one source."""
    mf, mi, clf = pm.model
    nb = out.tau.shape[1]
    na = out.W.shape[1]
    nm = 6 * na
    fp = c.force
    ls = c.fstate
    tau, u, ef, g, Wg, WIg, pe, pt, Vt = sc
    n_steps = out.t.shape[0]
    LOG, W, WI, wi_prev, Jg, K0 = out.log, out.W, out.WI, ls.wi_prev, c.Jg, pd.K[0]
    pi_mode, o_ti, o_ef, dt, tol = fp.pi_mode, fp.log_tau_i, fp.log_e_f, pm.dt, pm.grasp_tol
    o_fd, target_frame = fp.log_f_d, fp.target_frame
    fd = ls.fd if target_frame else fp.f_d
    tde_applied = fp.tde_applied
    for k in range(n_steps):
        kg = k0 + k
        t = kg * dt
        log = LOG[k]
        # law_step written out: the law is compiled into this loop (apply_law, inline)
        s = apply_law(c, k, kg, x, ref, tau, log)
        if s != OK:
            return k, s
        # a law registered with fills_gjm has left the GJM at x in c.Jg itself
        if pi_mode != PI_OFF and not law_fills_gjm(c) and not controller_gjm(c, x, nb):
            return k, SINGULAR_GJM
        for j in range(nb):
            if not math.isfinite(tau[j]):
                return k, BAD_TORQUE
        reuse = False
        if pi_mode != PI_OFF:
            if target_frame:
                force_reference(c, kg)
            if o_fd >= 0:
                for i in range(nm):
                    log[o_fd + i] = fd[i]
            if pi_mode == PI_ALGEBRAIC:
                # the internal force tau_p alone would produce at this instant
                s = derivative(pm, pd, x, t, tau, K0)
                if s != OK:
                    return k, s
                grasp_wrenches(
                    mf, mi, x[: nq_of(nb)], pd.kdata.nu_dot, pd.lam, pd.kdata, Wg, pe, pt, Vt
                )
                internal_force(Wg, pe, pt, WIg)
                for a in range(na):
                    for i in range(6):
                        g[6 * a + i] = WIg[a, i]
            else:
                for i in range(nm):
                    g[i] = wi_prev[i]
            pi_update(fp, ls, fd, g, c.dt, u, ef)
            if pi_mode == PI_ALGEBRAIC:
                # keep u internal at the current geometry (pe, pt of the evaluation above):
                # then J_g^T u moves nothing and adds exactly u to the internal force
                for a in range(na):
                    for i in range(6):
                        Wg[a, i] = u[6 * a + i]
                internal_force(Wg, pe, pt, WIg)
                for a in range(na):
                    for i in range(6):
                        u[6 * a + i] = WIg[a, i]
            if o_ti >= 0:
                for j in range(nb):
                    log[o_ti + j] = tau[j]
            gjm_transpose_times(Jg, u, tau, True)  # Eq. 22: tau = tau_p + tau_I
            if o_ti >= 0:
                for j in range(nb):
                    log[o_ti + j] = tau[j] - log[o_ti + j]
            if o_ef >= 0:
                for i in range(nm):
                    log[o_ef + i] = ef[i]
            # with the controller's kinematics equal to the plant's, J_g^T u = J_m^T u is an
            # internal load: accelerations and the other wrenches are those under tau_p, so
            # the evaluation above is the first RK4 stage (saves one derivative per period)
            reuse = fp.reuse
        if not reuse:
            limit_torques(fp, ls, tau)
            s = derivative(pm, pd, x, t, tau, K0)
            if s != OK:
                return k, s
        if tde_applied:
            store_applied(c, kg, tau)
        err = sample(pm, pd, x, t, tau, out, k)
        if reuse:
            for a in range(na):
                for i in range(6):
                    W[k, a, i] += u[6 * a + i]
                    WI[k, a, i] += u[6 * a + i]
        for a in range(na):
            for i in range(6):
                wi_prev[6 * a + i] = WI[k, a, i]
        if not err <= tol:
            return k + 1, GRASP_OPEN
        s = advance(pm, pd, x, t, tau)
        if s != OK:
            return k + 1, s
    return n_steps, OK


#: The loop of the laws without reference counting (``@exact``): the law compiled in.
periods = exact(_periods)
#: The loop of a law that allocates (``@kernel``: computed torque and its least squares): a
#: reference-counted copy, as a call from ``periods`` would compile the law without
#: reference counting (numba's callees inherit it). A law's bundle type selects one of the
#: two, so their cached signatures never overlap (they share the cache index of
#: ``_periods``).
periods_counted = kernel(_periods)
