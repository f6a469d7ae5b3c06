"""Flat array layout of a compiled system, shared by the numba kernels and the typed layer.

A :class:`~spacecoop.model.system.System` is packed into one float64 array ``mf`` and one
int64 array ``mi`` so that a compiled kernel takes few arguments (numba's dispatch cost grows
with every array argument, ~0.15 us each on the reference machine) and touches no Python
object.

Bodies
------
Body 0 is the base; bodies ``1..nb`` are the links, arm 1's first (base-to-tip), then
arm 2's, and so on. Every link is driven by one revolute joint about the local z axis of its
*kernel frame*: the frame obtained from the parent's kernel frame by the fixed transform
``(R_tree, p_tree)`` followed by ``Rz(q)``. For modified DH the kernel frame is the link's DH
frame; for standard DH the DH frame is the kernel frame times a fixed ``(R_link, p_link)``
(``Tz(d) Tx(a) Rx(alpha)``), which is why that transform is stored per body.

``mi`` (int64)::

    [0] nb        number of links (= joints)
    [1] na        number of arms
    [2] target    1 if the target is merged into arm 1's last body, else 0
    [3] reserved
    [4 : 4+nb]            parent body of each link (0 = base, else 1-based link index)
    [4+nb : 4+nb+na+1]    first link (0-based) of each arm; the last entry is nb

``mf`` (float64)::

    base   : mass, com(3), Icom(9)                                    13
    link k : R_tree(9), p_tree(3), mass, com(3), Icom(9),
             R_link(9), p_link(3)                                     37 each
    arm a  : R_ee(9), p_ee(3)   end-effector frame in its last
             link's kernel frame                                      12 each
    target : mass, com(3), Icom(9), R_g(9), p_g(3)  target frame in
             arm 1's last kernel frame (zeros when there is none)     25

``com`` and ``Icom`` are the body's centre of mass and inertia about it, in the kernel frame.
Rotations are stored row-major.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .._jit import borrowing

#: Stored lengths of a row-major 3x3 matrix and of a 3-vector in ``mf``.
MAT3 = 9
VEC3 = 3

BASE_SIZE = 13
LINK_SIZE = 37
ARM_SIZE = 12
TARGET_SIZE = 25
MI_HEADER = 4

# ``mi`` header entries
MI_NB = 0
MI_NA = 1
MI_TARGET = 2

# offsets inside a body's inertia block (base: at 0; link k: at link_offset(k) + L_MASS;
# target: at target_offset)
B_MASS = 0
B_COM = 1
B_ICOM = 4

# offsets inside an arm block: end-effector frame in the last link's kernel frame
A_REE = 0
A_PEE = 9

# offsets inside the target block (after its inertia block): target frame in arm 1's last
# kernel frame
T_RG = 13
T_PG = 22

# loop-closure block of arm a in ``clf``: rotation (row-major), translation
CLF_SIZE = 12
C_R = 0
C_P = 9

# offsets inside a link block
L_RTREE = 0
L_PTREE = 9
L_MASS = 12
L_COM = 13
L_ICOM = 16
L_RLINK = 25
L_PLINK = 34


# The index functions below are compiled (numba inlines them into the kernels) and also
# callable from Python, so that every offset into ``mf``/``mi`` is written here only.


@borrowing
def m3(o, i, j):
    """Index of entry ``(i, j)`` of the row-major 3x3 matrix stored at ``o``."""
    return o + 3 * i + j


@borrowing
def v3(o, i):
    """Index of entry ``i`` of the 3-vector stored at ``o``."""
    return o + i


@borrowing
def link_offset(k):
    """Offset of link ``k`` (0-based) in ``mf``."""
    return BASE_SIZE + LINK_SIZE * k


@borrowing
def body_inertia_offset(b):
    """Offset of body ``b``'s inertia block (mass, com, Icom) in ``mf``; 0 is the base."""
    return 0 if b == 0 else BASE_SIZE + LINK_SIZE * (b - 1) + L_MASS


@borrowing
def arm_offset(nb, a):
    """Offset of arm ``a`` (0-based) in ``mf``."""
    return BASE_SIZE + LINK_SIZE * nb + ARM_SIZE * a


@borrowing
def target_offset(nb, na):
    """Offset of the target block in ``mf``."""
    return BASE_SIZE + LINK_SIZE * nb + ARM_SIZE * na


@borrowing
def parent(mi, k):
    """Parent body of link ``k`` (0-based): 0 = base, else the 1-based link index."""
    return mi[MI_HEADER + k]


@borrowing
def arm_first(mi, a):
    """First link (0-based) of arm ``a``."""
    return mi[MI_HEADER + mi[MI_NB] + a]


@borrowing
def arm_end(mi, a):
    """One past arm ``a``'s last link (0-based) = the last link's body index."""
    return mi[MI_HEADER + mi[MI_NB] + a + 1]


@borrowing
def mf_size(nb, na):
    """Length of ``mf`` for ``nb`` links and ``na`` arms."""
    return target_offset(nb, na) + TARGET_SIZE


@borrowing
def mi_size(nb, na):
    """Length of ``mi`` for ``nb`` links and ``na`` arms."""
    return MI_HEADER + nb + na + 1


@borrowing
def ws_size(nb, na):
    """Length of the scratch array the kernels carve their views from (:class:`Data`)."""
    nv = 6 + nb
    nc = 6 * max(na - 1, 0)
    per_body = 9 + 3 + 6 + 6 + 6 + 6 + 1 + 3 + 9 + 1 + 3 + 9 + 6
    return (nb + 1) * per_body + nv * nv + 2 * nv + nc * nv * 2 + nc * nc + nc + 64


# Per-body record of the articulated-body algorithm's scratch (:mod:`.aba`): one row of an
# (nb+1, AB_SIZE) array, so that one reshape carves them all. Spatial vectors (6) first.
AB_S = 0  # joint motion subspace s (row 0 unused)
AB_V = 6  # velocity
AB_AB = 12  # velocity-product acceleration
AB_PA = 18  # articulated bias force
AB_A = 24  # acceleration
AB_IA = 30  # articulated inertia, lower triangle row by row (21 entries, see :func:`tri`)
AB_U = 51  # U = IA s
AB_DINV = 57  # 1 / D
AB_UU = 58  # u = tau_k - s^T pA
AB_SIZE = 59
#: Entries of a packed symmetric 6x6 (its lower triangle).
TRI6 = 21
#: The base's 6x6 solve (:func:`.factor.chol6_solve`): the matrix, then one right-hand side
#: column, as one (6, 7) block.
AB_BASE = 42


@borrowing
def tri(i, j):
    """Index of entry ``(i, j)``, ``j <= i``, of a packed lower triangle stored row by row."""
    return ((i * (i + 1)) >> 1) + j  # a shift: no floor-division checks in numba


@borrowing
def aba_size(nb):
    """Length of the articulated-body algorithm's scratch, after :func:`ws_size`'s: per
    body the kernel frame (9 + 3) and the record of ``AB_SIZE``, then the base's solve."""
    return (nb + 1) * (9 + 3 + AB_SIZE) + AB_BASE


# State ``x = [q; nu]`` of the plant, ``q = [p_b (3), quaternion (4), theta (n)]``,
# ``nu = [v_b (3), w (3), theta_dot (n)]``: the offsets of the base blocks and the joints.
#: Entries of the base in ``q`` (position, quaternion w x y z) and in ``nu`` (twist).
Q_BASE = 7
V_BASE = 6
#: First entry of the base quaternion in ``q``.
Q_QUAT = 3
#: First entry of the base angular velocity ``w`` in ``nu`` (``v_b`` starts at 0).
V_ANG = 3


@borrowing
def nq_of(nb):
    """Length of ``q`` for ``nb`` joints."""
    return Q_BASE + nb


@borrowing
def nv_of(nb):
    """Length of ``nu`` for ``nb`` joints."""
    return V_BASE + nb


@borrowing
def joint_angle(x, j):
    """``theta_j`` of the state ``x`` (or of a configuration ``q``)."""
    return x[Q_BASE + j]


@borrowing
def joint_rate(x, nb, j):
    """``theta_dot_j`` of the state ``x = [q; nu]`` of a system with ``nb`` joints."""
    return x[Q_BASE + nb + V_BASE + j]


@borrowing
def base_velocity(x, nb, i):
    """Component ``i`` of the base origin's velocity ``v_b`` in the state ``x = [q; nu]``."""
    return x[Q_BASE + nb + i]


@borrowing
def base_angular_velocity(x, nb, i):
    """Component ``i`` of the base angular velocity ``w`` (inertial axes) in the state ``x``."""
    return x[Q_BASE + nb + V_ANG + i]


@borrowing
def base_position(x):
    """The base origin ``p_b = (x, y, z)`` [m] of a configuration or state ``x``."""
    return x[0], x[1], x[2]


@borrowing
def base_quaternion(x):
    """The base attitude quaternion ``(w, x, y, z)`` of a configuration or state ``x``."""
    return x[Q_QUAT], x[Q_QUAT + 1], x[Q_QUAT + 2], x[Q_QUAT + 3]


class PerCall(NamedTuple):
    """Offsets of the blocks of a per-call buffer (:mod:`.percall`), in order; ``end`` its
    length. The buffer carries a copy of the model, so that an entry point takes only the
    state and this one array (numba's dispatch cost grows with every array argument)."""

    mf: int  # model floats (after a header of PC_HEADER entries: nb, na)
    mi: int  # model ints, stored as the bits of int64 in float64 slots
    clf: int  # loop closures
    ws: int  # kernel scratch (ws_size) then the ABA's (aba_size)
    ddq: int  # (nv,) forward or closed-chain dynamics
    tau: int  # (nv,) inverse dynamics
    c: int  # (nv,) bias
    M: int  # (nv, nv) mass matrix
    H1: int  # (6, 6)
    H2: int  # (6, n)
    Jbm: int  # (6, n)
    Jg: int  # (6m, n)
    lam: int  # (6 (m-1),) loop forces
    W: int  # (m, 6) end-effector wrenches
    WI: int  # (m, 6) internal force
    pe: int  # (m, 3) end-effector origins
    pt: int  # (3,) target origin
    Vt: int  # (6,) target twist
    end: int


#: Header of a per-call buffer: ``buf[0] = nb``, ``buf[1] = na``.
PC_HEADER = 2


@borrowing
def percall_layout(nb, na):
    """The :class:`PerCall` offsets for ``nb`` joints and ``na`` arms."""
    nv = 6 + nb
    o_mf = PC_HEADER
    o_mi = o_mf + mf_size(nb, na)
    o_clf = o_mi + mi_size(nb, na)
    o_ws = o_clf + CLF_SIZE * na
    o_ddq = o_ws + ws_size(nb, na) + aba_size(nb)
    o_tau = o_ddq + nv
    o_c = o_tau + nv
    o_M = o_c + nv
    o_H1 = o_M + nv * nv
    o_H2 = o_H1 + 36
    o_Jbm = o_H2 + 6 * nb
    o_Jg = o_Jbm + 6 * nb
    o_lam = o_Jg + 6 * na * nb
    o_W = o_lam + 6 * max(na - 1, 0)
    o_WI = o_W + 6 * na
    o_pe = o_WI + 6 * na
    o_pt = o_pe + 3 * na
    o_Vt = o_pt + 3
    return PerCall(
        o_mf, o_mi, o_clf, o_ws, o_ddq, o_tau, o_c, o_M, o_H1, o_H2, o_Jbm, o_Jg, o_lam,
        o_W, o_WI, o_pe, o_pt, o_Vt, o_Vt + 6,
    )  # fmt: skip


class PackedModel(NamedTuple):
    """A compiled system's constant arrays packed as the kernels take them (never written):
    the third of the three model types, beside :class:`~spacecoop.model.system.System` (the
    description) and :class:`~spacecoop.dynamics.compiled.CompiledModel` (its typed owner)."""

    mf: np.ndarray  # (mf_size,) float64, see the module docstring
    mi: np.ndarray  # (mi_size,) int64
    clf: np.ndarray  # (12 m,) loop closures


class Data(NamedTuple):
    """Scratch of the tree and closed-chain kernels, carved out of one flat array by
    :func:`spacecoop.dynamics.kernels.views` (one per run or thread; nothing here outlives
    a kernel call). Bodies are indexed 0 (base) .. nb; spatial vectors at the origin."""

    Rw: np.ndarray  # (nb+1, 3, 3) kernel-frame attitudes
    pw: np.ndarray  # (nb+1, 3) kernel-frame origins
    S: np.ndarray  # (nb+1, 6) joint motion subspaces (row 0 unused)
    V: np.ndarray  # (nb+1, 6) body velocities
    A: np.ndarray  # (nb+1, 6) body accelerations
    F: np.ndarray  # (nb+1, 6) body forces
    Ab: np.ndarray  # (nb+1, 6) velocity-product accelerations
    Im: np.ndarray  # (nb+1,) masses
    Ih: np.ndarray  # (nb+1, 3) first moments m c
    Ib: np.ndarray  # (nb+1, 3, 3) rotational inertias about the origin
    Cm: np.ndarray  # (nb+1,) composite masses
    Ch: np.ndarray  # (nb+1, 3) composite first moments
    Cb: np.ndarray  # (nb+1, 3, 3) composite rotational inertias
    M: np.ndarray  # (nv, nv) mass matrix, factorised in place as L^T L
    bias: np.ndarray  # (nv,) bias C(q, v) of the last tree-terms call
    nu_dot: np.ndarray  # (nv,) nu_dot of the last closed-chain solve
    Jc: np.ndarray  # (nc, nv) constraint columns (scratch)
    Y: np.ndarray  # (nc, nv) scratch
    Sc: np.ndarray  # (nc, nc) Schur complement
    lam_rhs: np.ndarray  # (nc,) loop right-hand side, then the multipliers
    sc: np.ndarray  # (64,) small scratch
