"""URDF arms: spacecoop's parse (yourdfpy, fixed joints merged) against Pinocchio's own.

Reference: Pinocchio's URDF parser (``pin.buildModelFromXML``) on the same files, each arm's
model appended to a free-flyer base at its mount (``pin.appendModel``; the arm's root link
and what is fixed to it go onto the base, as in spacecoop), the end effector a frame on the
tip link, the target's inertia fixed to arm 1's end effector at the grasp, and one 6-D
``RigidConstraintModel`` per further arm for the closed chain (as in test_closed_chain). So
nothing of spacecoop's URDF reading, fixed-joint merging or joint-axis handling is reused by
the reference. Joint and link names get a per-arm prefix (``a0_``, ``a1_``): appendModel
needs unique names and both arms of a pair come from one file.

Systems: the shipped UR5 pair and Panda pair presets, and a 3-arm system on a random URDF
this module writes (random joint origins, rpy and axes, a continuous joint, fixed joints in
the middle of the chain with mass on both sides, a massless fixed link, a massive fixed
link off the chain, a root link with mass). Conventions between the two libraries are those
of tests/_pinocchio.py (quaternion order, base twist in the base frame, classical base
acceleration). Errors are ``max|ours - ref| / max(max|ref|, 1)``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import _pinocchio as P
import numpy as np
import pinocchio as pin
import pytest
from _helpers import rel_err
from _systems import random_inertia, random_rotation
from test_closed_chain import random_state as closed_state

from spacecoop.dynamics import (
    CompiledModel,
    bias_forces,
    compile_system,
    end_effector_poses,
    gjm,
    jacobians,
    link_poses,
    mass_matrix,
)
from spacecoop.dynamics.closed_chain import closed_chain_dynamics
from spacecoop.model import Joint, load_preset, load_system, loads_system, urdf_arm
from spacecoop.model.io import dumps_system

#: Asked for by the issue; measured worst over the three systems is printed by each test.
RTOL = 1e-12
N_STATES = 20
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
ROBOTS = Path(__file__).parents[1] / "src" / "spacecoop" / "model" / "robots"


# ----------------------------------------------------------------------------- random URDF


def _f(x: float) -> str:
    return repr(float(x))


def _vec(v) -> str:
    return " ".join(_f(x) for x in v)


def _inertial(rng: np.random.Generator, mass: float) -> str:
    I = random_inertia(rng, 0.02)
    rpy = rng.uniform(-math.pi, math.pi, 3)
    return (
        f'<inertial><origin xyz="{_vec(rng.uniform(-0.1, 0.1, 3))}" rpy="{_vec(rpy)}"/>'
        f'<mass value="{_f(mass)}"/><inertia ixx="{_f(I[0, 0])}" ixy="{_f(I[0, 1])}" '
        f'ixz="{_f(I[0, 2])}" iyy="{_f(I[1, 1])}" iyz="{_f(I[1, 2])}" izz="{_f(I[2, 2])}"/>'
        "</inertial>"
    )


def _joint(rng, name, kind, parent, child, axis=True) -> str:
    xyz, rpy = rng.uniform(-0.25, 0.25, 3), rng.uniform(-math.pi, math.pi, 3)
    out = f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
    out += f'<origin xyz="{_vec(xyz)}" rpy="{_vec(rpy)}"/>'
    if axis:
        u = rng.normal(size=3)
        out += f'<axis xyz="{_vec(u / np.linalg.norm(u))}"/>'
    if kind == "revolute":
        out += '<limit lower="-2.5" upper="2.5" velocity="3.0" effort="80.0"/>'
    if kind == "continuous":
        out += '<limit velocity="4.0" effort="20.0"/>'
    return out + "</joint>"


def random_urdf(rng: np.random.Generator) -> str:
    """A 6-revolute chain ``root`` -> ``tool`` with fixed joints in the middle (see the
    module docstring); the 4th moving joint is continuous."""
    parts = ['<?xml version="1.0"?>', '<robot name="random">']
    parts.append(f'<link name="root">{_inertial(rng, 1.5)}</link>')
    parts.append(f'<link name="root_plate">{_inertial(rng, 0.5)}</link>')
    parts.append(_joint(rng, "root_fix", "fixed", "root", "root_plate", axis=False))
    parent = "root"
    for k in range(1, 7):
        kind = "continuous" if k == 4 else "revolute"
        parts.append(f'<link name="l{k}">{_inertial(rng, float(rng.uniform(0.5, 3.0)))}</link>')
        parts.append(_joint(rng, f"j{k}", kind, parent, f"l{k}"))
        parent = f"l{k}"
        if k == 2:  # two fixed links in a row, one massless, then mass again
            parts.append('<link name="m2a"/>')
            parts.append(_joint(rng, "f2a", "fixed", "l2", "m2a", axis=False))
            parts.append(f'<link name="m2b">{_inertial(rng, 0.8)}</link>')
            parts.append(_joint(rng, "f2b", "fixed", "m2a", "m2b", axis=False))
            parent = "m2b"
        if k == 3:  # a massive fixed link off the chain
            parts.append(f'<link name="camera">{_inertial(rng, 0.4)}</link>')
            parts.append(_joint(rng, "cam_fix", "fixed", "l3", "camera", axis=False))
        if k == 5:  # a fixed link with mass inside the chain
            parts.append(f'<link name="m5">{_inertial(rng, 0.6)}</link>')
            parts.append(_joint(rng, "f5", "fixed", "l5", "m5", axis=False))
            parent = "m5"
    parts.append('<link name="tool"/>')
    parts.append(_joint(rng, "tool_fix", "fixed", "l6", "tool", axis=False))
    parts.append("</robot>")
    return "\n".join(parts)


def _mount_toml(T: np.ndarray) -> str:
    rows = ", ".join("[" + ", ".join(_f(x) for x in r) + "]" for r in T[:3, :3])
    return f"{{ translation = [{', '.join(_f(x) for x in T[:3, 3])}], rotation = [{rows}] }}"


def random_urdf_system(tmp: Path) -> tuple[str, Path]:
    """A system file with three arms on one random URDF, random mounts, ee and q0."""
    rng = np.random.default_rng(19)
    (tmp / "random.urdf").write_text(random_urdf(rng), encoding="utf-8")
    lines = [
        'name = "random_urdf"',
        '[units]\nlength = "m"\nangle = "rad"\nmass = "kg"\ninertia = "kg m^2"',
        "[base]\nmass = 120.0\ninertia = { xx = 9.0, yy = 11.0, zz = 13.0, xy = 0.3 }",
        "com = [0.02, -0.01, 0.03]",
        "[target]\nmass = 2.5\ninertia = { xx = 0.05, yy = 0.04, zz = 0.06, xz = 0.004 }",
        "com = [0.01, 0.02, -0.01]",
    ]
    for a in range(3):
        mount = np.eye(4)
        mount[:3, :3] = random_rotation(rng)
        mount[:3, 3] = rng.uniform(-0.5, 0.5, 3)
        ee = np.eye(4)
        ee[:3, :3] = random_rotation(rng)
        ee[:3, 3] = rng.uniform(-0.05, 0.05, 3)
        q0 = ", ".join(_f(x) for x in rng.uniform(-1.0, 1.0, 6))
        lines += [
            f'[[arms]]\nname = "arm{a + 1}"\nurdf = "random.urdf"\nroot = "root"\ntip = "tool"',
            f"mount = {_mount_toml(mount)}\nee = {_mount_toml(ee)}\nq0 = [{q0}]",
        ]
    path = tmp / "random_urdf.toml"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return "random", path


# ----------------------------------------------------------------------------- reference


def _prefixed(xml: str, prefix: str) -> str:
    return re.sub(r'(<(?:link|joint)\s+name=|link=)"([^"]+)"', rf'\1"{prefix}\2"', xml)


@dataclass
class Twin:
    name: str
    model: CompiledModel
    pm: pin.Model
    pd: pin.Data
    link_frames: list[int]
    ee_frames: list[int]
    last_joints: list[int]


def _arm_files(system_path: Path) -> list[tuple[Path, str, str, np.ndarray]]:
    """(urdf, root, tip, user ee) per arm, read from the system file itself."""
    import tomllib

    doc = tomllib.loads(system_path.read_text(encoding="utf-8"))
    out = []
    for t in doc["arms"]:
        ee = np.eye(4)
        if "ee" in t:
            ee[:3, :3] = np.array(t["ee"]["rotation"])
            ee[:3, 3] = t["ee"]["translation"]
        out.append(((system_path.parent / t["urdf"]).resolve(), t["root"], t["tip"], ee))
    return out


def pin_twin(name: str, system_path: Path) -> Twin:
    system = load_system(system_path)
    model = compile_system(system)
    pm = pin.Model()
    pm.gravity = pin.Motion.Zero()
    b = system.base
    base = pm.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "base")
    pm.appendBodyToJoint(base, pin.Inertia(b.mass, b.com.copy(), b.inertia.copy()),
                         pin.SE3.Identity())  # fmt: skip
    fid = pm.addFrame(pin.Frame("base_body", base, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    for a, (arm, (urdf, root, _, _)) in enumerate(zip(system.arms, _arm_files(system_path),
                                                        strict=True)):  # fmt: skip
        am = pin.buildModelFromXML(_prefixed(urdf.read_text(encoding="utf-8"), f"a{a}_"))
        rf = am.frames[am.getFrameId(f"a{a}_{root}")]
        assert rf.parentJoint == 0
        pm = pin.appendModel(pm, am, fid, P._se3(arm.mount) * rf.placement.inverse())
    pm.gravity = pin.Motion.Zero()  # appendModel's result has the default gravity
    ee_frames, last_joints, link_frames = [], [], []
    for a, (arm, (_, _, tip, ee)) in enumerate(zip(system.arms, _arm_files(system_path),
                                                    strict=True)):  # fmt: skip
        tf = pm.frames[pm.getFrameId(f"a{a}_{tip}")]
        ee_frames.append(pm.addFrame(pin.Frame(f"ee{a}", tf.parentJoint, tf.placement * P._se3(ee),
                                               pin.FrameType.OP_FRAME)))  # fmt: skip
        last_joints.append(tf.parentJoint)
        link_frames += [pm.getFrameId(f"a{a}_{lk.name}") for lk in arm.links]
    t = system.target
    assert t is not None
    place = pm.frames[ee_frames[0]].placement * P._se3(model.grasps[0])
    pm.appendBodyToJoint(last_joints[0],
                         place.act(pin.Inertia(t.mass, t.com.copy(), t.inertia.copy())),
                         pin.SE3.Identity())  # fmt: skip
    assert pm.nv == model.nv
    return Twin(name, model, pm, pm.createData(), link_frames, ee_frames, last_joints)


def q_pin(tw: Twin, q: np.ndarray) -> np.ndarray:
    """spacecoop q -> Pinocchio q; a continuous joint is (cos, sin) in Pinocchio."""
    out = np.empty(tw.pm.nq)
    out[:7] = P.q_to_pin(q)[:7]
    for j in range(2, tw.pm.njoints):
        jm = tw.pm.joints[j]
        th = q[7 + jm.idx_v - 6]
        if jm.nq == 2:
            out[jm.idx_q : jm.idx_q + 2] = (math.cos(th), math.sin(th))
        else:
            out[jm.idx_q] = th
    return out


_TWINS: dict[str, Twin] = {}


@pytest.fixture(scope="module", params=["ur5_pair", "panda_pair", "random"])
def twin(request, tmp_path_factory) -> Twin:
    if request.param not in _TWINS:
        presets = ROBOTS.parent / "presets"
        if request.param == "random":
            _, path = random_urdf_system(tmp_path_factory.mktemp("urdf"))
        else:
            path = presets / f"{request.param}.toml"
        _TWINS[request.param] = pin_twin(request.param, path)
    return _TWINS[request.param]


def _open_states(tw: Twin, seed: int):
    from _systems import random_state

    rng = np.random.default_rng(seed)
    return [random_state(rng, tw.model.nq, tw.model.nv) for _ in range(N_STATES)]


# ----------------------------------------------------------------------------- checks


def test_dimensions_and_masses_match_pinocchio(twin: Twin) -> None:
    m = twin.model
    assert twin.pm.nv == m.nv and m.n_joints == twin.pm.nv - 6
    total = sum(i.mass for i in twin.pm.inertias)
    assert total == pytest.approx(m.system.total_mass, rel=1e-14)


def test_poses_jacobians_mass_matrix_bias_gjm(twin: Twin) -> None:
    """Link and EE poses (oMf), EE Jacobians (LWA), M (crba), C (rnea), H1, H2, J_g."""
    tw, m = twin, twin.model
    worst = {k: 0.0 for k in ("links", "ee", "J", "M", "C", "H", "Jg")}
    for q, v in _open_states(tw, 1):
        qp = q_pin(tw, q)
        T = P.velocity_map(q, m.nv)
        Ti = T.T
        vp = Ti @ v
        pin.framesForwardKinematics(tw.pm, tw.pd, qp)
        ref = np.array([tw.pd.oMf[f].homogeneous for f in tw.link_frames])
        worst["links"] = max(worst["links"], rel_err(link_poses(m, q), ref))
        ref = np.array([tw.pd.oMf[f].homogeneous for f in tw.ee_frames])
        worst["ee"] = max(worst["ee"], rel_err(end_effector_poses(m, q), ref))
        Jo, Jm = jacobians(m, q)
        J = np.array([pin.computeFrameJacobian(tw.pm, tw.pd, qp, f, LWA) @ Ti
                      for f in tw.ee_frames])  # fmt: skip
        worst["J"] = max(worst["J"], rel_err(np.concatenate([Jo, Jm], axis=2), J))
        Mp = pin.crba(tw.pm, tw.pd, qp)
        Mp = np.triu(Mp) + np.triu(Mp, 1).T
        worst["M"] = max(worst["M"], rel_err(mass_matrix(m, q), Ti.T @ Mp @ Ti))
        a0 = np.zeros(m.nv)
        a0[:3] = -np.cross(vp[3:6], vp[:3])
        worst["C"] = max(
            worst["C"], rel_err(bias_forces(m, q, v), T @ pin.rnea(tw.pm, tw.pd, qp, vp, a0))
        )
        Ag = pin.computeCentroidalMap(tw.pm, tw.pd, qp).copy()
        c = tw.pd.com[0].copy()
        X = np.eye(6)
        X[3:, :3] = np.array([[0.0, -c[2], c[1]], [c[2], 0.0, -c[0]], [-c[1], c[0], 0.0]])
        H = X @ Ag @ Ti
        g = gjm(m, q)
        worst["H"] = max(worst["H"], rel_err(np.hstack([g["H1"], g["H2"]]), H))
        Jbm = -np.linalg.solve(H[:, :6], H[:, 6:])
        Jg = np.concatenate([J[a, :, 6:] + J[a, :, :6] @ Jbm for a in range(m.n_arms)])
        worst["Jg"] = max(worst["Jg"], rel_err(g["Jg"], Jg))
    print(f"\n{tw.name}: " + ", ".join(f"{k} {e:.1e}" for k, e in worst.items()))
    for key, err in worst.items():
        assert err <= RTOL, (key, err)


def test_closed_chain_acceleration(twin: Twin) -> None:
    """Closed-chain accelerations against ``constraintDynamics`` (6-D grasps, LOCAL)."""
    tw, m = twin, twin.model
    pin.framesForwardKinematics(tw.pm, tw.pd, q_pin(tw, m.initial_configuration()))
    cms, cds = pin.StdVec_RigidConstraintModel(), pin.StdVec_RigidConstraintData()
    lj = tw.last_joints
    for a in range(1, m.n_arms):
        fr = tw.pm.frames[tw.ee_frames[a]].placement
        on1 = tw.pd.oMi[lj[0]].inverse() * tw.pd.oMi[lj[a]] * fr
        cm = pin.RigidConstraintModel(pin.ContactType.CONTACT_6D, tw.pm, lj[a], fr, lj[0], on1,
                                      pin.ReferenceFrame.LOCAL)  # fmt: skip
        cms.append(cm)
        cds.append(cm.createData())
    pin.initConstraintDynamics(tw.pm, tw.pd, cms, cds)
    prox = pin.ProximalSettings(1e-14, 1e-12, 5)
    rng = np.random.default_rng(2)
    worst = 0.0
    for _ in range(N_STATES):
        q, v, tau = closed_state(m, rng, 0.2, False)
        s = closed_chain_dynamics(m, q, v, tau, baumgarte=(0.0, 0.0))
        T = P.velocity_map(q, m.nv)
        vp = T.T @ v
        ap = pin.constraintDynamics(tw.pm, tw.pd, q_pin(tw, q), vp, T.T @ tau, cms, cds, prox)
        worst = max(worst, rel_err(s.nu_dot, T @ ap + P.accel_offset(q, vp)))
    print(f"\n{tw.name}: closed-chain acceleration vs constraintDynamics {worst:.1e}")
    assert worst <= RTOL


# ----------------------------------------------------------------------------- limits, round trip


def test_limits_are_kept() -> None:
    ur5 = load_preset("ur5_pair").arms[0]
    # ur5_robot.urdf: shoulder_pan_joint limit effort 150, +-6.28318530718 rad, 3.15 rad/s;
    # elbow_joint +-3.14159265359; wrist_3_joint effort 28, velocity 3.2
    pan, elbow, w3 = ur5.joints[0], ur5.joints[2], ur5.joints[5]
    assert (pan.name, pan.lower, pan.upper, pan.velocity, pan.effort) == (
        "shoulder_pan_joint", -6.28318530718, 6.28318530718, 3.15, 150.0)  # fmt: skip
    assert (elbow.lower, elbow.upper) == (-3.14159265359, 3.14159265359)
    assert (w3.velocity, w3.effort) == (3.2, 28.0)
    panda = load_preset("panda_pair").arms[0]
    # panda.urdf: joint 4 in [-3.0718, -0.0698] rad, joint 7 effort 12 N m, 2.61 rad/s
    assert (panda.joints[3].lower, panda.joints[3].upper) == (-3.0718, -0.0698)
    assert (panda.joints[6].effort, panda.joints[6].velocity) == (12.0, 2.61)


def test_continuous_joint_has_no_position_limits(tmp_path: Path) -> None:
    _, path = random_urdf_system(tmp_path)
    j4 = load_system(path).arms[0].joints[3]
    assert j4.name == "j4" and (j4.lower, j4.upper) == (-math.inf, math.inf)
    assert (j4.velocity, j4.effort) == (4.0, 20.0)


def test_fixed_links_merge_and_root_goes_to_the_base(tmp_path: Path) -> None:
    _, path = random_urdf_system(tmp_path)
    arm = load_system(path).arms[0]
    # l2 + m2a (massless) + m2b; l3 + camera; l5 + m5; root + root_plate
    assert [lk.name for lk in arm.links] == ["l1", "l2", "l3", "l4", "l5", "l6"]
    text = (tmp_path / "random.urdf").read_text()
    masses = {m.group(1): float(m.group(2)) for m in re.finditer(
        r'<link name="(\w+)"><inertial>.*?<mass value="([^"]+)"', text)}  # fmt: skip
    assert arm.links[1].mass == pytest.approx(masses["l2"] + masses["m2b"], rel=1e-15)
    assert arm.links[2].mass == pytest.approx(masses["l3"] + masses["camera"], rel=1e-15)
    assert arm.links[4].mass == pytest.approx(masses["l5"] + masses["m5"], rel=1e-15)
    assert arm.root is not None
    assert arm.root.mass == pytest.approx(masses["root"] + masses["root_plate"], rel=1e-15)


@pytest.mark.parametrize("name", ["ur5_pair", "panda_pair"])
def test_urdf_system_round_trips_without_the_urdf(name: str) -> None:
    system = load_preset(name)
    back = loads_system(dumps_system(system))  # placements: no file, no base_dir
    assert back == system


# ----------------------------------------------------------------------------- refusals

_GOOD = """<?xml version="1.0"?>
<robot name="r">
  <link name="root"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01"
    ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="a"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01"
    ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="b"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01"
    ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="ja" type="revolute"><parent link="root"/><child link="a"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" velocity="2" effort="10"/></joint>
  <joint name="jb" type="JB_TYPE"><parent link="a"/><child link="b"/>
    <origin xyz="0 0 0.2"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" velocity="2" effort="10"/></joint>
  EXTRA
</robot>
"""


def _write(tmp: Path, jb: str = "revolute", extra: str = "", edit=None) -> Path:
    text = _GOOD.replace("JB_TYPE", jb).replace("EXTRA", extra)
    if edit is not None:
        text = edit(text)
    path = tmp / "arm.urdf"
    path.write_text(text, encoding="utf-8")
    return path


def _massless_a(t: str) -> str:
    return t.replace(
        '<link name="a"><inertial><mass value="1"/><inertia ixx="0.01" '
        'iyy="0.01" izz="0.01"\n    ixy="0" ixz="0" iyz="0"/></inertial></link>',
        '<link name="a"/>',
    )


_BRANCH = (
    '<link name="c"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" '
    'ixy="0" ixz="0" iyz="0"/></inertial></link><joint name="jc" type="revolute"><parent '
    'link="a"/><child link="c"/><axis xyz="1 0 0"/><limit lower="-1" upper="1" velocity="1" '
    'effort="1"/></joint>'
)
_MIMIC = '<mimic joint="ja"/>'

REFUSALS = [
    (
        "prismatic",
        {"jb": "prismatic"},
        "b",
        "joint 'jb' ('a' -> 'b') is prismatic; spacecoop "
        "arms have revolute and continuous joints (fixed joints are merged)",
    ),
    ("floating", {"jb": "floating"}, "b", "joint 'jb' ('a' -> 'b') is floating"),
    ("planar", {"jb": "planar"}, "b", "joint 'jb' ('a' -> 'b') is planar"),
    (
        "branch",
        {"extra": _BRANCH},
        "b",
        "link 'a' has joint 'jc' (revolute, to 'c') off the "
        "chain 'root' -> 'b': a branch between root and tip",
    ),
    (
        "massless",
        {"edit": _massless_a},
        "b",
        "link 'a' (moved by joint 'ja') has no mass (no "
        "<inertial>, nor on a link fixed to it) carries 1 kg downstream; give it an <inertial>",
    ),
    (
        "mimic",
        {
            "edit": lambda t: t.replace(
                '<origin xyz="0 0 0.2"/>', '<origin xyz="0 0 0.2"/>' + _MIMIC
            )
        },
        "b",
        "joint 'jb' mimics joint 'ja'; mimic joints are not supported",
    ),
    ("unknown tip", {}, "hand", "tip link 'hand' is not in the file; links: 'root', 'a', 'b'"),
    ("tip above root", {}, "root", "no revolute or continuous joint between 'root' and 'root'"),
]


@pytest.mark.parametrize(("kw", "tip", "expected"), [r[1:] for r in REFUSALS],
                         ids=[r[0] for r in REFUSALS])  # fmt: skip
def test_refusals_name_file_joint_and_problem(tmp_path: Path, kw, tip, expected) -> None:
    path = _write(tmp_path, kw.get("jb", "revolute"), kw.get("extra", ""), kw.get("edit"))
    with pytest.raises(ValueError) as info:
        urdf_arm(path, name="x", root="root", tip=tip)
    msg = str(info.value)
    assert msg.startswith(f"{path}: "), msg
    assert expected in msg, msg


def test_refusal_tip_not_below_root(tmp_path: Path) -> None:
    path = _write(tmp_path)
    with pytest.raises(ValueError, match=r"arm.urdf: tip link 'a' is not below root link 'b'"):
        urdf_arm(path, name="x", root="b", tip="a")


def test_refusals_from_a_system_file_name_it(tmp_path: Path) -> None:
    _write(tmp_path, "prismatic")
    base = ('name = "s"\n[units]\nlength = "m"\nangle = "deg"\nmass = "kg"\ninertia = "kg m^2"'
            '\n[base]\nmass = 10.0\ninertia = { xx = 1.0, yy = 1.0, zz = 1.0 }\n')  # fmt: skip
    sysf = tmp_path / "s.toml"
    sysf.write_text(base + '[[arms]]\nname = "left"\nurdf = "arm.urdf"\nroot = "root"\n'
                    'tip = "b"\n', encoding="utf-8")  # fmt: skip
    with pytest.raises(ValueError) as info:
        load_system(sysf)
    msg = str(info.value)
    assert msg.startswith(f"{sysf}: arm 'left': {tmp_path / 'arm.urdf'}: joint 'jb'"), msg
    _write(tmp_path)
    sysf.write_text(base + '[[arms]]\nname = "left"\nurdf = "arm.urdf"\nroot = "root"\n'
                    'tip = "b"\nq0 = [10.0]\n', encoding="utf-8")  # fmt: skip
    with pytest.raises(ValueError, match=r"s.toml: arm 'left': q0 must be a \(2,\) array"):
        load_system(sysf)
    sysf.write_text(base + '[[arms]]\nname = "left"\nurdf = "nope.urdf"\nroot = "root"\n'
                    'tip = "b"\n', encoding="utf-8")  # fmt: skip
    with pytest.raises(ValueError, match=r"s.toml: arm 'left': .*nope.urdf: no such URDF file"):
        load_system(sysf)
    with pytest.raises(ValueError, match="needs the folder of the system file"):
        loads_system(sysf.read_text(), source="s.toml")


def test_zero_velocity_and_effort_mean_no_limit(tmp_path: Path) -> None:
    path = _write(
        tmp_path,
        edit=lambda t: t.replace(
            'velocity="2" effort="10"/></joint>\n  <j', 'velocity="0" effort="0"/></joint>\n  <j'
        ),
    )
    ja = urdf_arm(path, name="x", root="root", tip="b").joints[0]
    assert (ja.velocity, ja.effort, ja.lower, ja.upper) == (math.inf, math.inf, -1.0, 1.0)
    assert isinstance(ja, Joint)
