"""Packing a :class:`~spacecoop.model.system.System` into the arrays the kernels read.

The target, when the system has one, is merged into arm 1's last body: a rigid grasp makes
the target part of that body, and every other grasp closes a 6-D loop (see
:mod:`spacecoop.dynamics.closed_chain`). The grasp is the fixed transform from arm 1's end
effector to the target frame at the system's initial configuration.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field

import numpy as np

from ..model.dh import homogeneous as _hom
from ..model.dh import rot_z
from ..model.system import System
from . import layout as L


def z_to_axis(axis: np.ndarray) -> np.ndarray:
    """A rotation ``R`` with ``R e_z = axis`` (unit ``axis``): the kernels turn every joint
    about its frame's z, so a joint about ``axis`` runs in the frame turned by ``R``."""
    u = np.asarray(axis, dtype=float)
    u = u / np.linalg.norm(u)
    c = float(u[2])
    if c < -0.5:
        # near -z: go through a half turn about x first, then the short way
        return np.diag([1.0, -1.0, -1.0]) @ z_to_axis(np.array([u[0], -u[1], -u[2]]))
    # Rodrigues for the rotation about e_z x u by the angle between them
    k = np.array([-u[1], u[0], 0.0])  # e_z x u, |k| = sin
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + K + K @ K / (1.0 + c)


def _merge_inertia(m1, c1, I1, m2, c2, I2):
    """Mass, CoM and inertia about the CoM of two rigidly joined bodies (same frame)."""
    m = m1 + m2
    c = (m1 * c1 + m2 * c2) / m

    def shift(mass, ci):
        d = ci - c
        return mass * (d @ d * np.eye(3) - np.outer(d, d))

    return m, c, I1 + shift(m1, c1) + I2 + shift(m2, c2)


@dataclass(frozen=True)
class CompiledModel:
    """A system packed for the kernels (see :mod:`.layout`).

    The model is constant: it holds no scratch (see :func:`scratch` and
    :meth:`new_workspace`), so one model serves any number of threads.

    Attributes
    ----------
    system : System
        The description it was built from.
    with_target : bool
        True if the target is merged into arm 1's last body (momentum, dynamics and GJM
        then include it).
    mf : ndarray
        Packed float data.
    mi : ndarray
        Packed int data.
    grasps : ndarray, shape (m, 4, 4)
        Target frame in each end-effector frame (constant; identity rows when no target).
    target_pose0 : ndarray, shape (4, 4)
        Target frame in the inertial frame at the initial configuration.
    clf : ndarray, shape (12 m,)
        Loop closures: arm a's last kernel frame in arm 1's last kernel frame at the grasp
        (rotation row-major, translation), read by the closed-chain kernels.
    arrays : layout.PackedModel
        ``(mf, mi, clf)`` as the kernels take them.
    """

    system: System
    with_target: bool
    mf: np.ndarray
    mi: np.ndarray
    grasps: np.ndarray
    target_pose0: np.ndarray
    clf: np.ndarray

    # sizes are plain ints (read on every wrapper call; indexing ``mi`` costs ~0.2 us each)
    n_joints: int = field(init=False)
    n_arms: int = field(init=False)
    nq: int = field(init=False)
    nv: int = field(init=False)
    ws_size: int = field(init=False)
    arrays: L.PackedModel = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        nb, na = int(self.mi[L.MI_NB]), int(self.mi[L.MI_NA])
        object.__setattr__(self, "n_joints", nb)
        object.__setattr__(self, "n_arms", na)
        # configuration: base position (3), quaternion w x y z (4), joints
        object.__setattr__(self, "nq", int(L.nq_of(nb)))
        # velocity: base [v_b; w] (6), joint rates
        object.__setattr__(self, "nv", int(L.nv_of(nb)))
        # the kernels' views, then the articulated-body algorithm's scratch
        object.__setattr__(self, "ws_size", int(L.ws_size(nb, na)) + L.aba_size(nb))
        object.__setattr__(self, "arrays", L.PackedModel(self.mf, self.mi, self.clf))

    def arm_joints(self, a: int) -> slice:
        """Joint indices (0-based, joints only) of arm ``a``."""
        return slice(int(L.arm_first(self.mi, a)), int(L.arm_end(self.mi, a)))

    def new_workspace(self) -> np.ndarray:
        """A fresh scratch array for the kernels (one per run or thread)."""
        return np.zeros(self.ws_size)

    def initial_configuration(self) -> np.ndarray:
        """Base at the inertial origin, identity attitude, joints at ``system.q0``."""
        q = np.zeros(self.nq)
        q[L.Q_QUAT] = 1.0
        q[L.Q_BASE :] = self.system.q0
        return q


_local = threading.local()


def as_vector(x: np.ndarray, n: int, name: str) -> np.ndarray:
    """``x`` as a contiguous float64 vector of length ``n``, or a ValueError naming it."""
    a = np.ascontiguousarray(x, dtype=np.float64)
    if a.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},); got {a.shape}")
    return a


def scratch(model: CompiledModel) -> np.ndarray:
    """This thread's scratch array of ``model``'s size, reused by the typed wrappers.

    Per thread, so that wrappers called from several threads never share scratch; the
    kernels overwrite it on every call, nothing in it outlives a call.
    """
    pool = _local.__dict__.setdefault("pool", {})
    ws = pool.get(model.ws_size)
    if ws is None:
        ws = pool[model.ws_size] = np.zeros(model.ws_size)
    return ws


def _kernel_frames(system: System):
    """Per link: (R_tree, p_tree, R_link, p_link, mass, com_k, Icom_k); per arm: EE in kernel.

    The kernel frame of a joint is its joint frame turned so that z is the axis
    (:func:`z_to_axis`); the link frame sits ``(R_link, p_link)`` in it. A joint about z
    (every DH joint) has kernel frame = joint frame and skips the products with identity,
    so a DH arm's packed numbers are those of its DH rows.
    """
    links = []
    ees = []
    for arm in system.arms:
        post_prev: np.ndarray | None = np.asarray(arm.mount, dtype=float)
        for link in arm.links:
            joint = link.joint
            A = joint.placement if post_prev is None else post_prev @ joint.placement
            com_k, I_k = np.asarray(link.com), np.asarray(link.inertia)
            if joint.z_axis:
                Rb, pb = np.eye(3), np.zeros(3)
                post_prev = None
            else:
                Ru = z_to_axis(joint.axis)
                A[:3, :3] = A[:3, :3] @ Ru
                Rb, pb = Ru.T, np.zeros(3)
                com_k = Rb @ com_k
                I_k = Rb @ I_k @ Rb.T
                post_prev = _hom(Rb, pb)
            links.append([A[:3, :3], A[:3, 3], Rb, pb, float(link.mass), com_k, I_k])
        ee = np.asarray(arm.ee, dtype=float)
        ees.append(ee if post_prev is None else post_prev @ ee)
    return links, ees


def _kernel_poses(links, system: System, q: np.ndarray) -> list[np.ndarray]:
    """Kernel-frame poses (base at identity) at joint angles ``q`` (numpy, compile time)."""
    poses = []
    k = 0
    for arm in system.arms:
        T = np.eye(4)
        for _ in arm.links:
            R_t, p_t = links[k][0], links[k][1]
            T = T @ _hom(R_t, p_t) @ _hom(rot_z(q[k]), np.zeros(3))
            poses.append(T)
            k += 1
    return poses


def _base_with_roots(system: System):
    """Mass, CoM and inertia of the base with every arm's root body fixed to it."""
    base = system.base
    m, c, Ic = base.mass, np.asarray(base.com), np.asarray(base.inertia)
    for arm in system.arms:
        if arm.root is None:
            continue
        R, p = arm.mount[:3, :3], arm.mount[:3, 3]
        r = arm.root
        m, c, Ic = _merge_inertia(m, c, Ic, r.mass, R @ r.com + p, R @ r.inertia @ R.T)
    return m, c, Ic


def compile_system(
    system: System, *, target: bool = True, target_pose: np.ndarray | None = None
) -> CompiledModel:
    """Pack ``system`` for the kernels.

    Parameters
    ----------
    system : System
        The description.
    target : bool
        Merge the system's target (if any) into arm 1's last body. With ``False`` the model
        is the open tree of base and arms only.
    target_pose : ndarray, shape (4, 4), optional
        Target frame in the base frame at the initial configuration. Default: at the mean
        of the end-effector origins with the base frame's attitude (paper Section 4: the
        target starts between the two grippers, aligned with the inertial frame).
    """
    links, ees = _kernel_frames(system)
    nb = len(links)
    na = system.n_arms
    mf = np.zeros(L.mf_size(nb, na))
    mi = np.zeros(L.mi_size(nb, na), dtype=np.int64)
    mi[L.MI_NB], mi[L.MI_NA] = nb, na
    b_mass, b_com, b_inertia = _base_with_roots(system)
    mf[L.B_MASS] = b_mass
    mf[L.B_COM : L.B_COM + L.VEC3] = b_com
    mf[L.B_ICOM : L.B_ICOM + L.MAT3] = np.asarray(b_inertia).ravel()
    starts = [0]
    for arm in system.arms:
        starts.append(starts[-1] + len(arm.links))
    for a in range(na):
        for k in range(starts[a], starts[a + 1]):
            # parent body (1-based link k-1 -> k)
            mi[L.MI_HEADER + k] = 0 if k == starts[a] else k
    mi[L.MI_HEADER + nb : L.mi_size(nb, na)] = starts  # arm_first, arm_end

    poses = _kernel_poses(links, system, np.asarray(system.q0, dtype=float))
    ee_poses = [poses[starts[a + 1] - 1] @ ees[a] for a in range(na)]
    has_target = target and system.target is not None
    if target_pose is None:
        target_pose = np.eye(4)
        target_pose[:3, 3] = np.mean([T[:3, 3] for T in ee_poses], axis=0)
    grasps = np.array([np.linalg.inv(T) @ target_pose for T in ee_poses])

    if has_target:
        assert system.target is not None
        tgt = system.target
        last = starts[1] - 1
        T_g = np.linalg.inv(poses[last]) @ target_pose  # target frame in arm 1's kernel frame
        R_g, p_g = T_g[:3, :3], T_g[:3, 3]
        c_t = R_g @ np.asarray(tgt.com) + p_g
        I_t = R_g @ np.asarray(tgt.inertia) @ R_g.T
        m, c, Ic = _merge_inertia(
            links[last][4], links[last][5], links[last][6], tgt.mass, c_t, I_t
        )
        links[last][4:7] = [m, c, Ic]
        o = L.target_offset(nb, na)
        mf[o + L.B_MASS] = tgt.mass
        mf[o + L.B_COM : o + L.B_COM + L.VEC3] = tgt.com
        mf[o + L.B_ICOM : o + L.B_ICOM + L.MAT3] = np.asarray(tgt.inertia).ravel()
        mf[o + L.T_RG : o + L.T_RG + L.MAT3] = R_g.ravel()
        mf[o + L.T_PG : o + L.T_PG + L.VEC3] = p_g
        mi[L.MI_TARGET] = 1
    elif system.target is None:
        # no payload: the "target" frame is still the point the planner, the task-space law
        # and the metrics follow (the kernels read it from here), held by arm 1's last body
        T_g = np.linalg.inv(poses[starts[1] - 1]) @ target_pose
        o = L.target_offset(nb, na)
        mf[o + L.T_RG : o + L.T_RG + L.MAT3] = T_g[:3, :3].ravel()
        mf[o + L.T_PG : o + L.T_PG + L.VEC3] = T_g[:3, 3]

    for k, (R_t, p_t, R_b, p_b, m, c, Ic) in enumerate(links):
        o = L.link_offset(k)
        mf[o + L.L_RTREE : o + L.L_RTREE + L.MAT3] = R_t.ravel()
        mf[o + L.L_PTREE : o + L.L_PTREE + L.VEC3] = p_t
        mf[o + L.L_MASS] = m
        mf[o + L.L_COM : o + L.L_COM + L.VEC3] = c
        mf[o + L.L_ICOM : o + L.L_ICOM + L.MAT3] = Ic.ravel()
        mf[o + L.L_RLINK : o + L.L_RLINK + L.MAT3] = R_b.ravel()
        mf[o + L.L_PLINK : o + L.L_PLINK + L.VEC3] = p_b
    for a, T in enumerate(ees):
        o = L.arm_offset(nb, a)
        mf[o + L.A_REE : o + L.A_REE + L.MAT3] = T[:3, :3].ravel()
        mf[o + L.A_PEE : o + L.A_PEE + L.VEC3] = T[:3, 3]
    clf = np.zeros(L.CLF_SIZE * na)
    T0inv = np.linalg.inv(poses[starts[1] - 1])
    for a in range(na):
        C = T0inv @ poses[starts[a + 1] - 1]
        o = L.CLF_SIZE * a
        clf[o + L.C_R : o + L.C_R + L.MAT3] = C[:3, :3].ravel()
        clf[o + L.C_P : o + L.C_P + L.VEC3] = C[:3, 3]
    clf.setflags(write=False)
    mf.setflags(write=False)
    mi.setflags(write=False)
    return CompiledModel(
        system=system,
        with_target=has_target,
        mf=mf,
        mi=mi,
        grasps=grasps,
        target_pose0=target_pose,
        clf=clf,
    )
