"""Per-call dynamics for users who write their own loops, as Pinocchio's ``(model, data)``.

>>> from spacecoop.dynamics import compile_system, percall
>>> model = compile_system(system)                  # constant, shared by any number of threads
>>> data = percall.create_data(model)               # outputs and scratch, one per thread
>>> ddq = percall.forward_dynamics(model, data, q, v, tau)   # a view of data.ddq

Every function writes into the preallocated ``data`` and returns a view of it (overwritten by
the next call of the same function: copy what you keep). The hot path checks only what is
free inside the compiled code -- the lengths of ``q``, ``v``, ``tau`` against the model the
data was made for, and the algorithm's own failure (a singular inertia) -- and raises a
:class:`ValueError` or :class:`numpy.linalg.LinAlgError` naming the argument. Everything else
(that ``data`` belongs to ``model``, float64 one-dimensional finite arrays, a nonzero
quaternion) is checked by :func:`validate`, which every call runs first after
``set_debug(True)`` (or with ``SPACECOOP_DEBUG=1`` in the environment). Arrays of another
dtype are not refused on the hot path: numba compiles a version for them on first use.

``data`` carries a copy of the model's packed arrays (:class:`.layout.PerCall`), so each
compiled entry takes only the state and one buffer: numba's dispatch cost grows with every
array argument (~0.1 us each), and carving the kernels' scratch views without reference
counting (:func:`.kernels.views_borrowed`) saves as much again. Forward dynamics is the
articulated-body algorithm (:mod:`.aba`), which carves only its own few buffers; the rest
are the kernels of the typed wrappers (:mod:`.tree`, :mod:`.kinematics`,
:mod:`.closed_chain`), with the same results.
"""

from __future__ import annotations

import os
import threading

import numpy as np

from .._jit import borrowing
from . import layout as L
from .aba import aba
from .closed_chain import BAUMGARTE, ConstraintSingular
from .closed_chain_kernels import constrained_dynamics, grasp_wrenches, internal_force
from .compiled import CompiledModel
from .entry import gjm_into, prepare_views
from .kernels import (
    accelerations,
    body_forces,
    composite_inertias,
    crba,
    project_forces,
    velocities,
    views_borrowed,
)

OK, BAD_Q, BAD_V, BAD_TAU, BAD_BUFFER, SINGULAR, CONSTRAINT_SINGULAR = 0, 1, 2, 3, 4, 5, 6
_ARG = {BAD_Q: "q", BAD_V: "v", BAD_TAU: "tau"}

_DEBUG = os.environ.get("SPACECOOP_DEBUG", "") not in ("", "0")


def set_debug(on: bool) -> None:
    """With ``on``, every per-call function runs :func:`validate` on its arguments first.

    Parameters
    ----------
    on : bool
        Validate on every call (also set by ``SPACECOOP_DEBUG=1``).
    """
    global _DEBUG
    _DEBUG = bool(on)


class DynamicsData:
    """Outputs and scratch of the per-call functions for one :class:`CompiledModel`.

    Attributes (views of one buffer, overwritten by the function that fills them)
    ----------
    ddq : ndarray, shape (nv,)
        :func:`forward_dynamics`, :func:`closed_chain_acceleration`.
    tau : ndarray, shape (nv,)
        :func:`inverse_dynamics`.
    C : ndarray, shape (nv,)
        :func:`bias`.
    M : ndarray, shape (nv, nv)
        :func:`mass_matrix`.
    H1, H2, Jbm, Jg : ndarray
        :func:`gjm`: (6, 6), (6, n), (6, n), (6m, n) (Eq. 7-9).
    lam, W, WI, pe, pt, Vt : ndarray
        :func:`closed_chain_acceleration`: loop forces (6 (m-1),), end-effector wrenches
        (m, 6), their internal part (m, 6, Eq. 17-19), end-effector origins (m, 3), target
        origin (3,) and twist (6,).
    """

    def __init__(self, model: CompiledModel) -> None:
        nb, na, nv = model.n_joints, model.n_arms, model.nv
        lay = L.percall_layout(nb, na)
        buf = np.zeros(lay.end)
        buf[0], buf[1] = nb, na
        buf[lay.mf : lay.mi] = model.mf
        buf[lay.mi : lay.clf].view(np.int64)[:] = model.mi
        buf[lay.clf : lay.ws] = model.clf
        self.model = model
        self.buf = buf
        self.ddq = buf[lay.ddq : lay.tau]
        self.tau = buf[lay.tau : lay.c]
        self.C = buf[lay.c : lay.M]
        self.M = buf[lay.M : lay.H1].reshape(nv, nv)
        self.H1 = buf[lay.H1 : lay.H2].reshape(6, 6)
        self.H2 = buf[lay.H2 : lay.Jbm].reshape(6, nb)
        self.Jbm = buf[lay.Jbm : lay.Jg].reshape(6, nb)
        self.Jg = buf[lay.Jg : lay.lam].reshape(6 * na, nb)
        self.lam = buf[lay.lam : lay.W]
        self.W = buf[lay.W : lay.WI].reshape(na, 6)
        self.WI = buf[lay.WI : lay.pe].reshape(na, 6)
        self.pe = buf[lay.pe : lay.pt].reshape(na, 3)
        self.pt = buf[lay.pt : lay.Vt]
        self.Vt = buf[lay.Vt : lay.end]


def create_data(model: CompiledModel) -> DynamicsData:
    """Fresh :class:`DynamicsData` for ``model`` (one per thread: calls write into it).

    Parameters
    ----------
    model : CompiledModel
        The system packed by :func:`~spacecoop.dynamics.compile_system`.

    Returns
    -------
    DynamicsData
        Its buffer holds every output and all scratch of the per-call functions.
    """
    return DynamicsData(model)


_local = threading.local()
#: Models whose data one thread keeps for :func:`thread_data` (the oldest are dropped).
THREAD_DATA_MODELS = 32


def thread_data(model: CompiledModel) -> DynamicsData:
    """This thread's :class:`DynamicsData` for ``model``, made on first use: the scratch of
    the allocating wrappers (:mod:`.tree`, :mod:`.kinematics`).

    Parameters
    ----------
    model : CompiledModel
        The system packed by :func:`~spacecoop.dynamics.compile_system`.

    Returns
    -------
    DynamicsData
        The calling thread's data for ``model``.
    """
    cache = _local.__dict__.setdefault("data", {})
    d = cache.get(id(model))
    if d is None or d.model is not model:
        if len(cache) >= THREAD_DATA_MODELS:
            cache.pop(next(iter(cache)))
        d = cache[id(model)] = DynamicsData(model)
    return d


# ---- compiled entries: (state..., buf) -> status -------------------------------------------


@borrowing
def _check(buf, q, v, tau):
    """Status of the argument lengths against the model in ``buf`` (``v``/``tau`` None:
    not an argument of the call)."""
    if buf.shape[0] < L.PC_HEADER:
        return BAD_BUFFER
    nb = int(buf[0])
    if buf.shape[0] != L.percall_layout(nb, int(buf[1])).end:
        return BAD_BUFFER
    if q.shape[0] != L.nq_of(nb):
        return BAD_Q
    if v is not None and v.shape[0] != L.nv_of(nb):
        return BAD_V
    if tau is not None and tau.shape[0] != L.nv_of(nb):
        return BAD_TAU
    return OK


@borrowing
def _prepared(buf, q, v, tau):
    """Status of the arguments (:func:`_check`), then the model, layout, kernel views and
    the ABA's scratch of the buffer; the views are filled for ``q`` (FK, joint axes, world
    inertias) only when the status is OK. A buffer not made by :class:`DynamicsData` fails
    in the carving (numba's reshape error) or with BAD_BUFFER. Returns unreferenced views:
    ``@borrowing`` callers only (a reference-counted caller would free ``buf`` under them)."""
    s = _check(buf, q, v, tau)
    short = buf.shape[0] < L.PC_HEADER  # then nothing below is read from it
    nb = 0 if short else int(buf[0])
    na = 0 if short else int(buf[1])
    lay = L.percall_layout(nb, na)
    mf = buf[lay.mf : lay.mi]
    mi = buf[lay.mi : lay.clf].view(np.int64)
    ws = buf[lay.ws : lay.ddq]
    kdata = views_borrowed(nb, na, ws)
    if s == OK:
        prepare_views(mf, mi, q, kdata)
    return s, L.PackedModel(mf, mi, buf[lay.clf : lay.ws]), lay, kdata, ws[L.ws_size(nb, na) :]


@borrowing
def _fd(q, v, tau, buf):
    """Forward dynamics: the ABA carves its own few buffers out of the scratch and fills
    the kernel frames itself, so none of :func:`_prepared`'s views are made."""
    s = _check(buf, q, v, tau)
    if s != OK:
        return s
    lay = L.percall_layout(int(buf[0]), int(buf[1]))
    mf = buf[lay.mf : lay.mi]
    mi = buf[lay.mi : lay.clf].view(np.int64)
    wa = buf[lay.ws + L.ws_size(mi[L.MI_NB], mi[L.MI_NA]) : lay.ddq]
    return OK if aba(mf, mi, q, v, tau, wa, buf[lay.ddq : lay.tau]) else SINGULAR


@borrowing
def _mass(q, buf):
    s, model, lay, kdata, _ = _prepared(buf, q, None, None)
    if s != OK:
        return s
    mi = model.mi
    nv = L.nv_of(mi[L.MI_NB])
    composite_inertias(mi, kdata.Im, kdata.Ih, kdata.Ib, kdata.Cm, kdata.Ch, kdata.Cb)
    crba(
        mi,
        q,
        kdata.S,
        kdata.Cm,
        kdata.Ch,
        kdata.Cb,
        buf[lay.M : lay.H1].reshape((nv, nv)),
        kdata.sc,
    )
    return OK


@borrowing
def _rnea(q, v, a, buf, bias_only):
    s, model, lay, kdata, _ = _prepared(buf, q, v, a)
    if s != OK:
        return s
    mi = model.mi
    velocities(mi, q, v, kdata.S, kdata.V, kdata.Ab)
    if bias_only:
        body_forces(mi, kdata.V, kdata.Ab, kdata.Im, kdata.Ih, kdata.Ib, kdata.F, kdata.sc)
        project_forces(mi, q, kdata.S, kdata.F, buf[lay.c : lay.M])
    else:
        accelerations(mi, q, a, kdata.S, kdata.Ab, kdata.A)
        body_forces(mi, kdata.V, kdata.A, kdata.Im, kdata.Ih, kdata.Ib, kdata.F, kdata.sc)
        project_forces(mi, q, kdata.S, kdata.F, buf[lay.tau : lay.c])
    return OK


@borrowing
def _gjm(q, buf):
    s, model, lay, kdata, _ = _prepared(buf, q, None, None)
    if s != OK:
        return s
    mf, mi, _ = model
    nb = mi[L.MI_NB]
    na = mi[L.MI_NA]
    H1 = buf[lay.H1 : lay.H2].reshape((6, 6))
    H2 = buf[lay.H2 : lay.Jbm].reshape((6, nb))
    Jbm = buf[lay.Jbm : lay.Jg].reshape((6, nb))
    Jg = buf[lay.Jg : lay.lam].reshape((6 * na, nb))
    return OK if gjm_into(mf, mi, q, kdata, H1, H2, Jbm, Jg) else SINGULAR


@borrowing
def _closed(q, v, tau, alpha, beta, buf):
    s, model, lay, kdata, _ = _prepared(buf, q, v, tau)
    if s != OK:
        return s
    mf, mi, _ = model
    na = mi[L.MI_NA]
    a = buf[lay.ddq : lay.tau]
    lam = buf[lay.lam : lay.W]
    s = constrained_dynamics(model, q, v, tau, alpha, beta, kdata, a, lam)
    if s != 0:
        return SINGULAR if s == 1 else CONSTRAINT_SINGULAR
    W = buf[lay.W : lay.WI].reshape((na, 6))
    pe = buf[lay.pe : lay.pt].reshape((na, 3))
    pt = buf[lay.pt : lay.Vt]
    grasp_wrenches(mf, mi, q, a, lam, kdata, W, pe, pt, buf[lay.Vt : lay.end])
    internal_force(W, pe, pt, buf[lay.WI : lay.pe].reshape((na, 6)))
    return OK


# ---- the Python API ------------------------------------------------------------------------


def _fail(status: int, model: CompiledModel, what: str) -> None:
    if status in _ARG:
        name = _ARG[status]
        n = model.nq if name == "q" else model.nv
        raise ValueError(f"{what}: {name} must have length {n} for this model")
    if status == BAD_BUFFER:
        raise ValueError(f"{what}: data was not made by create_data for a model of this size")
    if status == CONSTRAINT_SINGULAR:
        raise ConstraintSingular(f"{what}: the grasp constraints are singular at this q")
    raise np.linalg.LinAlgError(f"{what}: the inertia is not positive definite at this q")


def _array(value: object, n: int, name: str, where: str) -> None:
    if not isinstance(value, np.ndarray):
        raise ValueError(f"{where}: {name} must be a numpy array; got {type(value).__name__}")
    if value.dtype != np.float64 or value.shape != (n,):
        raise ValueError(
            f"{where}: {name} must be a float64 array of shape ({n},); got {value.dtype} "
            f"{value.shape}"
        )
    if not np.all(np.isfinite(value)):
        raise ValueError(f"{where}: {name} must be finite; got {value.tolist()}")


def validate(
    model: CompiledModel,
    data: DynamicsData,
    q: np.ndarray,
    v: np.ndarray | None = None,
    tau: np.ndarray | None = None,
    *,
    where: str = "validate",
) -> None:
    """Full checks of a per-call function's arguments; raises ValueError naming the first
    bad one: ``data`` made for ``model``, ``q`` (nq), ``v`` and ``tau`` (nv) float64
    one-dimensional and finite, the base quaternion ``q[3:7]`` nonzero.

    Parameters
    ----------
    model : CompiledModel
        The model the call is for.
    data : DynamicsData
        Must have been made for ``model``.
    q : ndarray, shape (nq,)
        Configuration.
    v : ndarray, shape (nv,), optional
        Velocity.
    tau : ndarray, shape (nv,), optional
        Generalized forces (or accelerations).
    where : str
        The function named in the error.
    """
    if not isinstance(model, CompiledModel):
        raise ValueError(f"{where}: model must be a CompiledModel; got {type(model).__name__}")
    if not isinstance(data, DynamicsData) or data.model is not model:
        raise ValueError(f"{where}: data must come from create_data(model) for this model")
    _array(q, model.nq, "q", where)
    if not np.any(q[L.Q_QUAT : L.Q_QUAT + 4]):
        raise ValueError(f"{where}: the base quaternion q[3:7] must be nonzero")
    if v is not None:
        _array(v, model.nv, "v", where)
    if tau is not None:
        _array(tau, model.nv, "tau", where)


def forward_dynamics(
    model: CompiledModel, data: DynamicsData, q: np.ndarray, v: np.ndarray, tau: np.ndarray
) -> np.ndarray:
    """``nu_dot`` of the open tree under generalized forces ``tau`` (Eq. 14 before the base
    is eliminated; articulated-body algorithm, :mod:`.aba`) into ``data.ddq``.

    Parameters
    ----------
    model : CompiledModel
        The system packed by :func:`~spacecoop.dynamics.compile_system`.
    data : DynamicsData
        Outputs and scratch made for ``model`` by :func:`create_data` (one per thread).
    q : ndarray, shape (nq,)
        Configuration ``[p_base, quat_base (w, x, y, z), theta]``.
    v : ndarray, shape (nv,)
        Velocity ``[v_base, w_base, theta_dot]`` (inertial frame).
    tau : ndarray, shape (nv,)
        Generalized forces: base wrench (zero for a free base), then joint torques [N m].

    Returns
    -------
    ndarray, shape (nv,)
        ``data.ddq``, overwritten by the next call: copy what you keep.
    """
    if _DEBUG:
        validate(model, data, q, v, tau, where="forward_dynamics")
    if s := _fd(q, v, tau, data.buf):
        _fail(s, model, "forward_dynamics")
    return data.ddq


def mass_matrix(model: CompiledModel, data: DynamicsData, q: np.ndarray) -> np.ndarray:
    """Joint-space mass matrix ``M(q)`` (CRBA) into ``data.M``.

    Parameters
    ----------
    model : CompiledModel
        The system packed by :func:`~spacecoop.dynamics.compile_system`.
    data : DynamicsData
        Outputs and scratch made for ``model`` by :func:`create_data` (one per thread).
    q : ndarray, shape (nq,)
        Configuration ``[p_base, quat_base (w, x, y, z), theta]``.

    Returns
    -------
    ndarray, shape (nv, nv)
        ``data.M``.
    """
    if _DEBUG:
        validate(model, data, q, where="mass_matrix")
    if s := _mass(q, data.buf):
        _fail(s, model, "mass_matrix")
    return data.M


def bias(model: CompiledModel, data: DynamicsData, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Coriolis and centrifugal forces ``C(q, nu)`` (RNEA at zero acceleration) into
    ``data.C``.

    Parameters
    ----------
    model : CompiledModel
        The system packed by :func:`~spacecoop.dynamics.compile_system`.
    data : DynamicsData
        Outputs and scratch made for ``model`` by :func:`create_data` (one per thread).
    q : ndarray, shape (nq,)
        Configuration ``[p_base, quat_base (w, x, y, z), theta]``.
    v : ndarray, shape (nv,)
        Velocity ``[v_base, w_base, theta_dot]`` (inertial frame).

    Returns
    -------
    ndarray, shape (nv,)
        ``data.C``.
    """
    if _DEBUG:
        validate(model, data, q, v, where="bias")
    if s := _rnea(q, v, v, data.buf, True):
        _fail(s, model, "bias")
    return data.C


def inverse_dynamics(
    model: CompiledModel, data: DynamicsData, q: np.ndarray, v: np.ndarray, a: np.ndarray
) -> np.ndarray:
    """Generalized forces ``M a + C`` (RNEA) into ``data.tau``; ``a`` has length nv.

    Parameters
    ----------
    model : CompiledModel
        The system packed by :func:`~spacecoop.dynamics.compile_system`.
    data : DynamicsData
        Outputs and scratch made for ``model`` by :func:`create_data` (one per thread).
    q : ndarray, shape (nq,)
        Configuration ``[p_base, quat_base (w, x, y, z), theta]``.
    v : ndarray, shape (nv,)
        Velocity ``[v_base, w_base, theta_dot]`` (inertial frame).
    a : ndarray, shape (nv,)
        Generalized acceleration.

    Returns
    -------
    ndarray, shape (nv,)
        ``data.tau``.
    """
    if _DEBUG:
        validate(model, data, q, v, a, where="inverse_dynamics")
    if s := _rnea(q, v, a, data.buf, False):
        _fail(s, model, "inverse_dynamics")
    return data.tau


def gjm(model: CompiledModel, data: DynamicsData, q: np.ndarray) -> np.ndarray:
    """GJM ``J_g = J_m - J_o H1^-1 H2`` (Eq. 9) into ``data.Jg``; also fills ``data.H1``,
    ``data.H2`` (Eq. 7) and ``data.Jbm = -H1^-1 H2`` (Eq. 8).

    Parameters
    ----------
    model : CompiledModel
        The system packed by :func:`~spacecoop.dynamics.compile_system`.
    data : DynamicsData
        Outputs and scratch made for ``model`` by :func:`create_data` (one per thread).
    q : ndarray, shape (nq,)
        Configuration ``[p_base, quat_base (w, x, y, z), theta]``.

    Returns
    -------
    ndarray, shape (6m, n)
        ``data.Jg``.
    """
    if _DEBUG:
        validate(model, data, q, where="gjm")
    if s := _gjm(q, data.buf):
        _fail(s, model, "gjm")
    return data.Jg


def closed_chain_acceleration(
    model: CompiledModel,
    data: DynamicsData,
    q: np.ndarray,
    v: np.ndarray,
    tau: np.ndarray,
    alpha: float = BAUMGARTE[0],
    beta: float = BAUMGARTE[1],
) -> np.ndarray:
    """Accelerations of the closed chain (every arm holding the target, Eq. 14-16) into
    ``data.ddq``; also the loop forces, grasp wrenches and internal force (Eq. 17-19) into
    ``data.lam``, ``data.W``, ``data.WI`` (see :func:`.closed_chain.closed_chain_dynamics`;
    ``alpha``, ``beta`` its Baumgarte gains [1/s], default
    :data:`.closed_chain.BAUMGARTE`).

    Parameters
    ----------
    model : CompiledModel
        The system packed by :func:`~spacecoop.dynamics.compile_system`, with its target.
    data : DynamicsData
        Outputs and scratch made for ``model`` by :func:`create_data`.
    q : ndarray, shape (nq,)
        Configuration ``[p_base, quat_base (w, x, y, z), theta]``.
    v : ndarray, shape (nv,)
        Velocity ``[v_base, w_base, theta_dot]``.
    tau : ndarray, shape (nv,)
        Generalized forces [N m].
    alpha : float
        Baumgarte velocity gain [1/s].
    beta : float
        Baumgarte position gain [1/s].

    Returns
    -------
    ndarray, shape (nv,)
        ``data.ddq``.
    """
    if _DEBUG:
        validate(model, data, q, v, tau, where="closed_chain_acceleration")
    if s := _closed(q, v, tau, float(alpha), float(beta), data.buf):
        _fail(s, model, "closed_chain_acceleration")
    return data.ddq
