"""Tests of spacecoop.model: data classes, validation, TOML I/O and the paper presets."""

from __future__ import annotations

import copy
import dataclasses
import math
import struct
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import tomli_w
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import spacecoop.model
from spacecoop.model import (
    Arm,
    Base,
    DHRow,
    Joint,
    Link,
    RootBody,
    System,
    Target,
    ValidationError,
    dumps_system,
    load_preset,
    load_system,
    loads_system,
    preset_names,
    rigid_transform,
    save_system,
)
from spacecoop.model.dh import DHLink, dh_arm

# --------------------------------------------------------------------------- paper tables
# Li et al., Sensors 2024, 24, 3718. Table 1: alpha_{k-1} (deg), a_{k-1} (m, arm1/arm2),
# d_k (m), initial theta_k (deg, arm1/arm2).
TABLE1 = [
    (0.0, (0.5, -0.5), 0.34, (-85.07, 85.07)),
    (90.0, (0.0, 0.0), 0.0, (-41.45, 41.45)),
    (-90.0, (0.0, 0.0), 0.35, (46.90, -46.90)),
    (90.0, (0.0, 0.0), 0.0, (121.10, -121.10)),
    (-90.0, (0.0, 0.0), 0.32, (118.90, -118.90)),
    (90.0, (0.0, 0.0), 0.0, (-43.63, 43.63)),
]
# Table 2 (both arms), links 1..6. Inertias in kg mm^2; Ixy of links 3-4 printed run
# together as "54.8034107.97" (link 3 = 54.8034, link 4 = 107.97).
T2_MASS = [4.86, 5.81, 4.60, 4.48, 2.88, 3.21]
T2_IXX = [32252.69, 28425.08, 30469.76, 18758.07, 13962.24, 11564.95]
T2_IYY = [37556.12, 67502.04, 34675.90, 45962.17, 16999.11, 27325.70]
T2_IZZ = [14566.83, 50269.06, 12841.42, 33596.43, 6975.97, 19550.87]
T2_IXY = [60.07, 35.11, 54.8034, 107.97, -47.80, 74.16]
T2_IXZ = [-1157.77, -7310.82, -1068.84, -5987.53, -713.73, -3458.24]
T2_IYZ = [22.80, -21.77, 27.89, -4.26, -22.00, -17.96]
T2_PZ = [-0.183, 0.0, -0.178, 0.0, -0.160, 0.0]
# Section 4.2 (case B plant).
B_MASS = [4.5, 5.5, 4.5, 4.0, 3.0, 3.0]
B_PZ = {0: -0.15, 2: -0.18, 4: -0.15}  # links 1, 3, 5 (0-based keys)


def table2_inertia(k: int) -> np.ndarray:
    """Table 2 inertia of link k (0-based) in kg m^2, products taken as tensor entries."""
    ixx, iyy, izz = T2_IXX[k], T2_IYY[k], T2_IZZ[k]
    ixy, ixz, iyz = T2_IXY[k], T2_IXZ[k], T2_IYZ[k]
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]) * 1e-6


def modified_dh_fk(rows: list[tuple[float, float, float, float]], q0: np.ndarray) -> np.ndarray:
    """Forward kinematics (Craig convention) of ``(alpha, a, d, theta)`` rows in rad and m,
    written independently of the package; mount and ee identity."""
    T = np.eye(4)
    for (al, a, d, th0), q in zip(rows, q0, strict=True):
        th = th0 + q
        ca, sa, ct, st_ = math.cos(al), math.sin(al), math.cos(th), math.sin(th)
        T = T @ np.array(
            [
                [ct, -st_, 0.0, a],
                [st_ * ca, ct * ca, -sa, -sa * d],
                [st_ * sa, ct * sa, ca, ca * d],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
    return T


def paper_rows(i: int) -> list[tuple[float, float, float, float]]:
    """Table 1 rows of arm ``i`` (0-based) in rad and m."""
    return [(math.radians(al), a[i], d, 0.0) for al, a, d, _ in TABLE1]


# --------------------------------------------------------------------------- helpers


def assert_bit_identical(a: Any, b: Any, path: str = "system") -> None:
    """Walk two records field by field; arrays and floats must match bit for bit."""
    assert type(a) is type(b), path
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        for f in dataclasses.fields(a):
            assert_bit_identical(getattr(a, f.name), getattr(b, f.name), f"{path}.{f.name}")
    elif isinstance(a, tuple):
        assert len(a) == len(b), path
        for k, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_bit_identical(x, y, f"{path}[{k}]")
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype == np.float64, path
        assert a.shape == b.shape, path
        assert a.tobytes() == b.tobytes(), path
        assert not a.flags.writeable and not b.flags.writeable, path
    elif isinstance(a, float):
        assert struct.pack("<d", a) == struct.pack("<d", b), path
    else:
        assert a == b, path


def simple_link(mass: float = 1.0) -> Link:
    return Link(
        joint=Joint(translation=[0.1, 0.0, 0.0]),
        mass=mass,
        com=np.array([0.0, 0.0, 0.05]),
        inertia=np.diag([0.01, 0.02, 0.025]),
    )


def simple_system(**changes: Any) -> System:
    arm = Arm(name="left", links=(simple_link(), simple_link(2.0)))
    base = Base(mass=100.0, inertia=np.eye(3) * 10.0)
    kwargs: dict[str, Any] = {"name": "demo", "base": base, "arms": (arm,), "target": None}
    kwargs.update(changes)
    return System(**kwargs)


# --------------------------------------------------------------------------- presets


def test_preset_names() -> None:
    assert preset_names() == ["panda_pair", "paper", "paper3", "paper_uncertain", "ur5_pair"]
    with pytest.raises(ValueError, match="unknown preset 'nope'; available: panda_pair, paper"):
        load_preset("nope")


@pytest.mark.parametrize("name", ["paper", "paper_uncertain"])
def test_presets_load(name: str) -> None:
    system = load_preset(name)
    assert system.name == name
    assert system.n_arms == 2 and system.n_joints == 12
    assert [arm.name for arm in system.arms] == ["arm1", "arm2"]
    assert system.joint_slices == (slice(0, 6), slice(6, 12))
    assert name in system.summary() and "arm2" in system.summary()


def test_paper_matches_tables() -> None:
    s = load_preset("paper")
    # Section 4: base 500 kg, diag(200, 200, 200) kg m^2; target 3 kg, diag(0.1, 0.1, 0.1).
    assert s.base.mass == 500.0
    np.testing.assert_array_equal(s.base.inertia, np.diag([200.0] * 3))
    np.testing.assert_array_equal(s.base.com, np.zeros(3))
    assert s.target is not None and s.target.mass == 3.0
    np.testing.assert_allclose(s.target.inertia, np.diag([0.1] * 3), rtol=1e-15, atol=0)
    np.testing.assert_array_equal(s.target.com, np.zeros(3))
    for i, arm in enumerate(s.arms):
        assert arm.source == "modified DH" and arm.root is None
        np.testing.assert_array_equal(arm.mount, np.eye(4))
        np.testing.assert_array_equal(arm.ee, np.eye(4))
        for k, link in enumerate(arm.links):
            alpha, a, d, theta0 = TABLE1[k]
            # modified DH: placement Rx(alpha) Tx(a) Tz(d), about z (theta = 0)
            al = math.radians(alpha)
            rx = [
                [1.0, 0.0, 0.0],
                [0.0, math.cos(al), -math.sin(al)],
                [0.0, math.sin(al), math.cos(al)],
            ]
            np.testing.assert_array_equal(link.joint.rotation, np.array(rx) + 0.0)
            np.testing.assert_allclose(
                link.joint.translation, [a[i], -math.sin(al) * d, math.cos(al) * d], atol=1e-16
            )
            assert link.joint.z_axis and not link.joint.has_limits
            assert arm.q0[k] == pytest.approx(math.radians(theta0[i]), rel=1e-15)
            # Table 2, converted to SI (kg, m, kg m^2).
            assert link.mass == T2_MASS[k]
            np.testing.assert_array_equal(link.com, [0.0, 0.0, T2_PZ[k]])
            np.testing.assert_allclose(link.inertia, table2_inertia(k), rtol=1e-14, atol=0)
    np.testing.assert_array_equal(s.q0, np.concatenate([s.arms[0].q0, s.arms[1].q0]))
    assert s.total_mass == pytest.approx(500.0 + 3.0 + 2 * sum(T2_MASS))


def test_paper_initial_end_effector_poses() -> None:
    # NOTES.md, System: with Table 1's initial angles both end effectors land at
    # (+-0.2991, 0.0008, 0.6024) m with identity attitude.
    s = load_preset("paper")
    from spacecoop.dynamics import compile_system, end_effector_poses

    model = compile_system(s, target=False)
    ee = end_effector_poses(model, model.initial_configuration())
    for i, (arm, sign) in enumerate(zip(s.arms, (1.0, -1.0), strict=True)):
        T = modified_dh_fk(paper_rows(i), arm.q0)
        np.testing.assert_allclose(T[:3, 3], [sign * 0.2991, 0.0008, 0.6024], atol=6e-5)
        np.testing.assert_allclose(T[:3, :3], np.eye(3), atol=5e-4)
        # the placements the rows became give the same pose as the rows themselves
        np.testing.assert_allclose(ee[i], T, rtol=0, atol=1e-15)


def test_paper_uncertain_differs_exactly_where_it_should() -> None:
    nominal, plant = load_preset("paper"), load_preset("paper_uncertain")
    arms = []
    for arm in nominal.arms:
        links = []
        for k, link in enumerate(arm.links):
            com = np.array(link.com)
            com[2] = B_PZ.get(k, com[2])
            links.append(link.replace(mass=B_MASS[k], com=com))
        arms.append(arm.replace(links=tuple(links)))
    expected = nominal.replace(name="paper_uncertain", arms=tuple(arms))
    assert plant == expected
    assert_bit_identical(plant, expected)
    # ...and the perturbation is real on every mass and on p_z of links 1, 3, 5 only.
    for a_nom, a_pl in zip(nominal.arms, plant.arms, strict=True):
        for k, (l_nom, l_pl) in enumerate(zip(a_nom.links, a_pl.links, strict=True)):
            assert l_nom.mass != l_pl.mass
            assert (l_nom.com[2] != l_pl.com[2]) == (k in B_PZ)
            np.testing.assert_array_equal(l_nom.inertia, l_pl.inertia)


def test_presets_do_not_read_shared_files() -> None:
    pkg = Path(str(spacecoop.model.__file__)).parent
    for path in [*pkg.glob("*.py"), *pkg.glob("presets/*.toml")]:
        assert "/work/shared" not in path.read_text(encoding="utf-8"), path


# --------------------------------------------------------------------------- round trip


@pytest.mark.parametrize("name", ["paper", "paper_uncertain", "paper3", "ur5_pair", "panda_pair"])
def test_preset_round_trip_is_bit_exact(name: str, tmp_path: Path) -> None:
    system = load_preset(name)
    back = load_system(save_system(system, tmp_path / f"{name}.toml"))
    assert back == system and hash(back) == hash(system)
    assert_bit_identical(back, system)


finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)


@st.composite
def rotations(draw: st.DrawFn) -> np.ndarray:
    q = np.array(draw(st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4)))
    assume(np.linalg.norm(q) > 0.1)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


@st.composite
def inertias(draw: st.DrawFn) -> np.ndarray:
    # Principal moments (y+z, x+z, x+y) with x, y, z > 0 satisfy the triangle inequality.
    x, y, z = draw(st.lists(st.floats(1e-3, 10.0), min_size=3, max_size=3))
    R = draw(rotations())
    inertia = R @ np.diag([y + z, x + z, x + y]) @ R.T
    return 0.5 * (inertia + inertia.T)


vec3 = st.lists(finite, min_size=3, max_size=3).map(np.array)
masses = st.floats(1e-3, 1e4)
transforms = st.builds(rigid_transform, rotations(), vec3)


unit3 = vec3.filter(lambda v: np.linalg.norm(v) > 1e-3).map(lambda v: v / np.linalg.norm(v))
limits = st.floats(-10.0, 10.0)


@st.composite
def joints(draw: st.DrawFn) -> Joint:
    lo, hi = sorted((draw(limits), draw(limits)))
    kwargs: dict[str, Any] = draw(
        st.just({}) | st.just({"lower": lo, "upper": hi, "velocity": 2.5, "effort": 40.0})
    )
    return Joint(
        rotation=draw(rotations()),
        translation=draw(vec3),
        axis=draw(st.just(np.array([0.0, 0.0, 1.0])) | unit3),
        name=draw(st.sampled_from(["", "shoulder"])),
        **kwargs,
    )


@st.composite
def arms(draw: st.DrawFn, name: str) -> Arm:
    n = draw(st.integers(1, 7))
    q0 = np.array(draw(st.lists(finite, min_size=n, max_size=n)))
    mount = draw(st.just(np.eye(4)) | transforms)
    ee = draw(st.just(np.eye(4)) | transforms)
    if draw(st.booleans()):
        rows = [
            DHLink(
                DHRow(alpha=draw(finite), a=draw(finite), d=draw(finite), theta=draw(finite)),
                draw(masses),
                draw(vec3),
                draw(inertias()),
            )
            for _ in range(n)
        ]
        convention = draw(st.sampled_from(["modified", "standard"]))
        return dh_arm(name, rows, convention, mount=mount, ee=ee, q0=q0)
    links = [
        Link(joint=draw(joints()), mass=draw(masses), com=draw(vec3), inertia=draw(inertias()))
        for _ in range(n)
    ]
    root = draw(st.none() | st.builds(RootBody, masses, inertias(), vec3))
    return Arm(
        name=name,
        links=links,  # a list on purpose: must become a tuple
        mount=mount,
        ee=ee,
        q0=q0,
        root=root,
        source="placements",
    )


@st.composite
def systems(draw: st.DrawFn) -> System:
    names = draw(st.lists(st.text(min_size=1, max_size=6), min_size=1, max_size=3, unique=True))
    target = draw(st.none() | st.builds(Target, masses, inertias(), vec3))
    return System(
        name=draw(st.text(min_size=1, max_size=10)),
        base=Base(mass=draw(masses), inertia=draw(inertias()), com=draw(vec3)),
        arms=[draw(arms(name)) for name in names],
        target=target,
    )


@settings(derandomize=True, max_examples=60, deadline=None)
@given(systems())
def test_random_system_round_trip_is_bit_exact(system: System) -> None:
    assert isinstance(system.arms, tuple) and isinstance(system.arms[0].links, tuple)
    back = loads_system(dumps_system(system))
    assert back == system
    assert_bit_identical(back, system)
    with tempfile.TemporaryDirectory() as tmp:
        assert_bit_identical(load_system(save_system(system, Path(tmp) / "s.toml")), system)


# --------------------------------------------------------------------------- TOML loading

LINK_DOC: dict[str, Any] = {
    "alpha": 0.0,
    "a": 0.5,
    "d": 0.34,
    "q0": 0.1,
    "mass": 4.86,
    "com": [0.0, 0.0, -0.183],
    "inertia": {"xx": 0.032, "yy": 0.037, "zz": 0.014, "xy": 6e-5, "xz": -0.0011, "yz": 2e-5},
}
DOC: dict[str, Any] = {
    "name": "demo",
    "description": "a test model",
    "units": {"length": "m", "angle": "rad", "mass": "kg", "inertia": "kg m^2"},
    "base": {"mass": 500.0, "inertia": [[200.0, 0, 0], [0, 200.0, 0], [0, 0, 200.0]]},
    "target": {"mass": 3.0, "inertia": {"xx": 0.1, "yy": 0.1, "zz": 0.1}},
    "arms": [
        {
            "name": "left",
            "convention": "modified",
            "mount": {"translation": [0.0, 0.1, 0.0], "rpy": [0.0, 0.0, 0.5]},
            "links": [copy.deepcopy(LINK_DOC), copy.deepcopy(LINK_DOC)],
        }
    ],
}


def load_doc(doc: dict[str, Any]) -> System:
    return loads_system(tomli_w.dumps(doc), source="model.toml")


def test_loads_reference_document() -> None:
    s = load_doc(DOC)
    assert s.name == "demo" and s.arms[0].name == "left"
    np.testing.assert_array_equal(s.arms[0].q0, [0.1, 0.1])
    np.testing.assert_array_equal(s.target.inertia if s.target else None, np.diag([0.1] * 3))
    link = s.arms[0].links[0]
    assert link.inertia[0, 1] == link.inertia[1, 0] == 6e-5
    assert link.inertia[0, 2] == -0.0011 and link.inertia[1, 2] == 2e-5
    c, sn = math.cos(0.5), math.sin(0.5)
    expected = rigid_transform([[c, -sn, 0.0], [sn, c, 0.0], [0.0, 0.0, 1.0]], [0.0, 0.1, 0.0])
    np.testing.assert_allclose(s.arms[0].mount, expected, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(s.arms[0].ee, np.eye(4))


def test_units_mm_deg_kgmm2_convert_to_si() -> None:
    doc = copy.deepcopy(DOC)
    doc["units"] = {"length": "mm", "angle": "deg", "mass": "kg", "inertia": "kg mm^2"}
    doc["base"]["inertia"] = [[200e6, 0, 0], [0, 200e6, 0], [0, 0, 200e6]]
    doc["base"]["com"] = [10.0, 0.0, -5.0]
    doc["target"]["inertia"] = {"xx": 1e5, "yy": 1e5, "zz": 1e5}
    doc["arms"][0]["mount"] = {"translation": [100.0, -250.0, 30.0], "rpy": [30.0, 0.0, 0.0]}
    doc["arms"][0]["ee"] = {"rpy": [10.0, 20.0, 30.0]}
    link = doc["arms"][0]["links"][0]
    link.update(alpha=90.0, a=500.0, d=340.0, theta=-10.0, q0=-85.07, com=[0, 0, -183.0])
    link["inertia"] = {"xx": 32252.69, "yy": 37556.12, "zz": 14566.83, "xy": 60.07}
    s = load_doc(doc)
    np.testing.assert_allclose(s.base.inertia, np.diag([200.0] * 3), rtol=1e-15)
    assert s.base.com.tolist() == [0.01, 0.0, -0.005]
    np.testing.assert_allclose(s.target.inertia if s.target else 0, np.diag([0.1] * 3))
    arm = s.arms[0]
    assert arm.mount[:3, 3].tolist() == [0.1, -0.25, 0.03]
    c, sn = math.cos(math.pi / 6), math.sin(math.pi / 6)  # roll = rotation about x
    rx30 = np.array([[1.0, 0.0, 0.0], [0.0, c, -sn], [0.0, sn, c]])
    np.testing.assert_allclose(arm.mount[:3, :3], rx30, atol=1e-15)
    r, p, y = (math.radians(v) for v in (10.0, 20.0, 30.0))  # R = Rz(yaw) Ry(pitch) Rx(roll)
    rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    np.testing.assert_allclose(arm.ee[:3, :3], rz @ ry @ rx, atol=1e-15)
    first = arm.links[0]
    # alpha 90 deg, a 0.5 m, d 0.34 m, theta -10 deg: placement Rx(alpha) Tx(a) Tz(d) Rz(theta)
    th = math.radians(-10.0)
    rz = np.array([[math.cos(th), -math.sin(th), 0], [math.sin(th), math.cos(th), 0], [0, 0, 1]])
    rx90 = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])
    np.testing.assert_allclose(first.joint.rotation, rx90 @ rz, atol=1e-15)
    np.testing.assert_allclose(first.joint.translation, [0.5, -0.34, 0.0], atol=1e-15)
    assert arm.q0[0] == pytest.approx(math.radians(-85.07), rel=1e-15)
    assert first.com.tolist() == [0.0, 0.0, -0.183]
    expected = np.array(
        [[32252.69, 60.07, 0.0], [60.07, 37556.12, 0.0], [0.0, 0.0, 14566.83]]
    )  # missing products default to 0
    np.testing.assert_allclose(first.inertia, expected * 1e-6, rtol=1e-15)
    assert first.mass == 4.86  # mass is always kg


def test_inertia_matrix_and_table_forms_agree() -> None:
    doc = copy.deepcopy(DOC)
    doc["arms"][0]["links"][1]["inertia"] = [
        [0.032, 6e-5, -0.0011],
        [6e-5, 0.037, 2e-5],
        [-0.0011, 2e-5, 0.014],
    ]
    s = load_doc(doc)
    assert_bit_identical(s.arms[0].links[0].inertia, s.arms[0].links[1].inertia)


def _set(doc: dict[str, Any], path: tuple[Any, ...], value: Any) -> dict[str, Any]:
    doc = copy.deepcopy(doc)
    node = doc
    for key in path[:-1]:
        node = node[key]
    if value is _DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return doc


_DELETE = object()
_LINK2 = ("arms", 0, "links", 1)


@pytest.mark.parametrize(
    ("path", "value", "expected"),
    [
        (("colour",), "red", "model.toml: unknown key(s) 'colour'"),
        (("units", "time"), "s", "model.toml: units: unknown key(s) 'time'"),
        (("base", "volume"), 1.0, "model.toml: base: unknown key(s) 'volume'"),
        (("target", "spin"), 1.0, "model.toml: target: unknown key(s) 'spin'"),
        (("arms", 0, "colour"), "red", "model.toml: arm #1: unknown key(s) 'colour'"),
        ((*_LINK2, "damping"), 0.1, "model.toml: arm 'left' link 2: unknown key(s) 'damping'"),
        ((*_LINK2, "inertia", "xyz"), 0.0, "link 2: inertia: unknown key(s) 'xyz'"),
        (("arms", 0, "mount", "scale"), 2.0, "arm 'left': mount: unknown key(s) 'scale'"),
        (("units",), _DELETE, "model.toml: missing required key(s) 'units'"),
        (("units", "angle"), _DELETE, "units: missing required key(s) 'angle'"),
        ((*_LINK2, "mass"), _DELETE, "arm 'left' link 2: missing required key(s) 'mass'"),
        (("arms", 0, "name"), _DELETE, "arm #1: missing required key(s) 'name'"),
        (("base", "inertia"), _DELETE, "base: missing required key(s) 'inertia'"),
        ((*_LINK2, "inertia", "zz"), _DELETE, "inertia: missing required key(s) 'zz'"),
        (("units", "length"), "cm", "units: length must be one of 'm', 'mm'; got 'cm'"),
        (("units", "angle"), "grad", "units: angle must be one of 'rad', 'deg'; got 'grad'"),
        (("units", "mass"), "g", "units: mass must be one of 'kg'; got 'g'"),
        (("units", "inertia"), "g cm^2", "inertia must be one of 'kg m^2', 'kg mm^2'"),
        ((*_LINK2, "mass"), "heavy", "link 2: mass must be a number; got 'heavy'"),
        ((*_LINK2, "alpha"), True, "link 2: alpha must be a number; got True"),
        ((*_LINK2, "com"), [0.0, 1.0], "link 2: com must be a list of 3 numbers"),
        (("base", "inertia"), [[1.0, 0.0], [0.0, 1.0]], "base: inertia must be a (3, 3) nested"),
        (("arms",), [], "model.toml: arms must be a non-empty array of tables"),
        (("arms", 0, "links"), [], "arm 'left': links must be a non-empty array of tables"),
        (("arms", 0, "mount", "rotation"), np.eye(3).tolist(), "either 'rpy' or 'rotation'"),
        # Errors of the parts, with the file's context added.
        (
            (*_LINK2, "inertia"),
            {"xx": -0.01, "yy": 0.02, "zz": 0.03},
            "model.toml: arm 'left' link 2: inertia must be positive definite; "
            "eigenvalues (-0.01, 0.02, 0.03)",
        ),
        ((*_LINK2, "mass"), 0.0, "model.toml: arm 'left' link 2: mass must be > 0 kg; got 0.0"),
        (("base", "mass"), -1.0, "model.toml: base: mass must be > 0 kg; got -1.0"),
        (("arms", 0, "convention"), "craig", "arm 'left': convention must be one of"),
        (
            ("arms", 0, "ee"),
            {"rotation": [[1.0, 0, 0], [0, 1.0, 0], [0, 0, -1.0]]},
            "model.toml: arm 'left': ee rotation block must have det +1",
        ),
    ],
)
def test_loader_errors_name_key_and_file(path: tuple[Any, ...], value: Any, expected: str) -> None:
    with pytest.raises(ValueError) as info:
        load_doc(_set(DOC, path, value))
    assert expected in str(info.value)
    assert str(info.value).startswith("model.toml: ")


def test_loader_error_duplicate_arm_names() -> None:
    doc = copy.deepcopy(DOC)
    doc["arms"].append(copy.deepcopy(doc["arms"][0]))
    with pytest.raises(ValueError, match=r"^model.toml: arm names must be unique.*'left'"):
        load_doc(doc)


def test_load_system_names_the_path(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(tomli_w.dumps(_set(DOC, ("extra",), 1)), encoding="utf-8")
    with pytest.raises(ValueError, match="unknown key") as info:
        load_system(path)
    assert str(info.value).startswith(f"{path}: ") and "'extra'" in str(info.value)
    path.write_text("name = [unclosed", encoding="utf-8")
    with pytest.raises(ValueError, match="invalid TOML"):
        load_system(path)


def test_save_refuses_to_overwrite(tmp_path: Path) -> None:
    system = simple_system()
    path = save_system(system, tmp_path / "s.toml")
    before = path.read_text(encoding="utf-8")
    with pytest.raises(FileExistsError, match=str(path).replace("\\", "\\\\")):
        save_system(load_preset("paper"), path)
    assert path.read_text(encoding="utf-8") == before
    save_system(load_preset("paper"), path, overwrite=True)
    assert load_system(path) == load_preset("paper")


# --------------------------------------------------------------------------- validation

GOOD_I = np.diag([0.01, 0.02, 0.025])
ASYM_I = np.array([[0.01, 1e-4, 0.0], [0.0, 0.02, 0.0], [0.0, 0.0, 0.025]])
SCALED = rigid_transform() * np.array([[2.0], [2.0], [2.0], [1.0]])


def _link(**kw: Any) -> Link:
    args: dict[str, Any] = {"joint": Joint(), "mass": 1.0, "com": np.zeros(3)}
    args["inertia"] = GOOD_I
    args.update(kw)
    return Link(**args)


def _arm(**kw: Any) -> Arm:
    args: dict[str, Any] = {"name": "a", "links": (_link(), _link())}
    args.update(kw)
    return Arm(**args)


INVALID: list[tuple[str, Any, tuple[str, ...]]] = [
    ("dh alpha nan", lambda: DHRow(math.nan, 0.0, 0.0), ("DHRow: alpha must be finite", "nan")),
    ("dh a inf", lambda: DHRow(0.0, math.inf, 0.0), ("a must be finite", "inf")),
    ("dh d str", lambda: DHRow(0.0, 0.0, "x"), ("d must be a real number", "'x'")),
    ("dh theta -inf", lambda: DHRow(0.0, 0.0, 0.0, -math.inf), ("theta must be finite",)),
    ("mass 0", lambda: _link(mass=0.0), ("Link: mass must be > 0 kg; got 0.0",)),
    ("mass <0", lambda: _link(mass=-2), ("mass must be > 0 kg; got -2.0",)),
    ("mass nan", lambda: _link(mass=math.nan), ("mass must be finite; got nan",)),
    ("inertia shape", lambda: _link(inertia=np.ones(3)), ("inertia must be a (3, 3) array",)),
    ("inertia nan", lambda: _link(inertia=GOOD_I * math.nan), ("inertia must be finite",)),
    ("inertia asym", lambda: _link(inertia=ASYM_I), ("inertia must be symmetric", "0.0001")),
    (
        "inertia not pd",
        lambda: _link(inertia=np.diag([-0.01, 0.02, 0.03])),
        ("Link: inertia must be positive definite; eigenvalues (-0.01, 0.02, 0.03)",),
    ),
    (
        "inertia triangle",
        lambda: _link(inertia=np.diag([1.0, 1.0, 2.1])),
        ("inertia must satisfy the triangle inequality", "eigenvalues (1, 1, 2.1)"),
    ),
    ("com shape", lambda: _link(com=[0.0, 0.0]), ("com must be a (3,) vector", "shape (2,)")),
    ("com inf", lambda: _link(com=[0.0, math.inf, 0.0]), ("com must be finite", "inf")),
    ("arm no links", lambda: _arm(links=[]), ("Arm 'a': links must contain at least one Link",)),
    (
        "arm convention",
        lambda: dh_arm("a", [DHLink(DHRow(0.0, 0.1, 0.0), 1.0, np.zeros(3), GOOD_I)], "craig"),
        ("Arm 'a': convention must be one of 'modified', 'standard'; got 'craig'",),
    ),
    (
        "joint axis not unit",
        lambda: Joint(axis=[0.0, 0.0, 2.0], name="j1"),
        ("Joint 'j1': axis must be a unit vector", "(0, 0, 2), norm 2"),
    ),
    ("joint axis shape", lambda: Joint(axis=[0.0, 1.0]), ("axis must be a (3,) unit vector",)),
    (
        "joint rotation",
        lambda: Joint(rotation=np.eye(3) * 2.0),
        ("Joint: rotation must be orthonormal",),
    ),
    (
        "joint limits order",
        lambda: Joint(lower=1.0, upper=-1.0, name="j"),
        ("Joint 'j': lower must be <= upper; got lower 1.0, upper -1.0",),
    ),
    ("joint velocity", lambda: Joint(velocity=0.0), ("velocity must be > 0; got 0.0",)),
    ("joint effort", lambda: Joint(effort=-3.0), ("effort must be > 0; got -3.0",)),
    ("joint limit nan", lambda: Joint(upper=math.nan), ("upper must not be nan",)),
    (
        "root body",
        lambda: RootBody(mass=1.0, inertia=np.zeros((3, 3))),
        ("RootBody: inertia must be positive definite",),
    ),
    ("q0 length", lambda: _arm(q0=[0.0]), ("q0 must be a (2,) array", "shape (1,)")),
    ("q0 nan", lambda: _arm(q0=[0.0, math.nan]), ("q0 must be finite", "nan")),
    ("arm name", lambda: _arm(name=""), ("name must be a non-empty string; got ''",)),
    ("mount shape", lambda: _arm(mount=np.eye(3)), ("mount must be a (4, 4) rigid transform",)),
    ("mount nan", lambda: _arm(mount=np.eye(4) * math.nan), ("mount must be finite",)),
    ("mount scaled", lambda: _arm(mount=SCALED), ("mount rotation block must be orthonormal",)),
    (
        "mount reflection",
        lambda: _arm(mount=np.diag([1.0, 1.0, -1.0, 1.0])),
        ("mount rotation block must have det +1", "-1"),
    ),
    (
        "mount last row",
        lambda: _arm(mount=np.vstack([np.eye(4)[:3], [0.0, 0.0, 1.0, 1.0]])),
        ("mount must be a (4, 4) rigid transform with last row [0, 0, 0, 1]", "[0., 0., 1., 1.]"),
    ),
    ("ee shape", lambda: _arm(ee=np.eye(4)[:3]), ("ee must be a (4, 4) rigid transform",)),
    ("ee reflection", lambda: _arm(ee=np.diag([-1.0, 1, 1, 1])), ("ee rotation block", "det")),
    ("base mass", lambda: Base(mass=0.0, inertia=GOOD_I), ("Base: mass must be > 0 kg",)),
    (
        "base inertia",
        lambda: Base(mass=1.0, inertia=-GOOD_I),
        ("Base: inertia must be positive definite",),
    ),
    ("base com", lambda: Base(1.0, GOOD_I, com=np.zeros(4)), ("Base: com must be a (3,)",)),
    ("target mass", lambda: Target(mass=math.inf, inertia=GOOD_I), ("Target: mass must be",)),
    (
        "target triangle",
        lambda: Target(mass=1.0, inertia=np.diag([0.1, 0.1, 0.3])),
        ("Target: inertia must satisfy the triangle inequality",),
    ),
    ("system no arms", lambda: simple_system(arms=[]), ("arms must contain at least one Arm",)),
    (
        "system duplicate names",
        lambda: simple_system(arms=[_arm(), _arm(), _arm(name="b")]),
        ("System 'demo': arm names must be unique; got duplicates ['a']",),
    ),
    ("system name", lambda: simple_system(name=""), ("name must be a non-empty string",)),
    ("replace revalidates", lambda: simple_system().replace(arms=()), ("arms must contain",)),
]


@pytest.mark.parametrize(
    ("factory", "expected"), [c[1:] for c in INVALID], ids=[c[0] for c in INVALID]
)
def test_validation_errors_name_the_field(factory: Any, expected: tuple[str, ...]) -> None:
    with pytest.raises(ValueError) as info:
        factory()
    assert isinstance(info.value, ValidationError)
    for text in expected:
        assert text in str(info.value)


def test_triangle_inequality_equality_case_is_accepted() -> None:
    # A thin plate: Izz = Ixx + Iyy exactly; the tolerance must accept it after rotation.
    R = rigid_transform(np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]))[:3, :3]
    plate = np.diag([0.1, 0.3, 0.4])
    Base(mass=1.0, inertia=R @ plate @ R.T)


def test_wrong_part_types_raise_type_error() -> None:
    with pytest.raises(TypeError, match="joint must be a Joint"):
        Link(joint=(0.0, 0.1, 0.0), mass=1.0, com=np.zeros(3), inertia=GOOD_I)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="root must be a RootBody"):
        _arm(root=Base(1.0, GOOD_I))
    with pytest.raises(TypeError, match=r"links\[1\] must be a Link"):
        _arm(links=[_link(), "link"])
    with pytest.raises(TypeError, match="base must be a Base"):
        simple_system(base=Target(1.0, GOOD_I))
    with pytest.raises(TypeError, match="target must be a Target"):
        simple_system(target=Base(1.0, GOOD_I))


def test_rigid_transform() -> None:
    T = rigid_transform([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]], [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(T @ [1.0, 0.0, 0.0, 1.0], [1.0, 3.0, 3.0, 1.0])
    np.testing.assert_array_equal(rigid_transform(), np.eye(4))
    with pytest.raises(ValueError, match="rotation must be orthonormal"):
        rigid_transform(np.eye(3) * 1.1)
    with pytest.raises(ValueError, match="translation must be a"):
        rigid_transform(translation=[1.0, 2.0])


# --------------------------------------------------------------------------- immutability


def test_arrays_are_read_only_copies() -> None:
    com, inertia, q0, mount = np.zeros(3), GOOD_I.copy(), np.array([0.1, 0.2]), np.eye(4)
    link = Link(joint=Joint(), mass=1, com=com, inertia=inertia)
    arm = Arm(name="a", links=[link, link], q0=q0, mount=mount)
    com[0], inertia[0, 0], q0[0], mount[0, 3] = 9.0, 9.0, 9.0, 9.0
    assert link.com[0] == 0.0 and link.inertia[0, 0] == 0.01
    assert arm.q0[0] == 0.1 and arm.mount[0, 3] == 0.0
    for arr in (link.com, link.inertia, arm.q0, arm.mount, arm.ee):
        assert arr.dtype == np.float64 and not arr.flags.writeable
        with pytest.raises(ValueError, match="read-only"):
            arr[0] = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        link.mass = 2.0  # type: ignore[misc]
    assert type(link.mass) is float and isinstance(arm.links, tuple)
    # Defaults are not shared between instances.
    assert arm.ee is not _arm().ee and Base(1.0, GOOD_I).com is not Base(2.0, GOOD_I).com
    # System.q0 is a fresh concatenation that cannot write back.
    s = simple_system(arms=[arm])
    q = s.q0
    q[0] = 5.0
    assert s.arms[0].q0[0] == 0.1


def test_equality_hash_and_replace() -> None:
    a, b = simple_system(), simple_system()
    assert a == b and hash(a) == hash(b) and a is not b
    assert len({a, b, load_preset("paper")}) == 2
    c = a.replace(name="other")
    assert c != a and c.name == "other" and c.arms == a.arms
    link = a.arms[0].links[0]
    assert link.replace(com=[0.0, 0.0, 0.05]) == link
    assert link.replace(com=[0.0, 0.0, 0.06]) != link
    assert Link(link.joint, link.mass, -link.com * 0.0, link.inertia).com.tobytes() == bytes(24)
    assert a.n_arms == 1 and a.n_joints == 2 and a.q0.tolist() == [0.0, 0.0]
    assert a.joint_slices == (slice(0, 2),)
