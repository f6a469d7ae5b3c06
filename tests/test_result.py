"""Tests of spacecoop.sim.result: the SimulationResult container and its HDF5 / CSV files."""

from __future__ import annotations

import dataclasses
import hashlib
import os
import pickle
import tempfile
import tomllib
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest
import tomli_w
from hypothesis import given, settings
from hypothesis import strategies as st

import spacecoop.sim.result as result_module
from spacecoop.sim.result import COMPRESSIONS, FORMAT, UNITS, SimulationResult

FIXED = [name for name, *_ in result_module._FIXED]
CONFIG = {
    "case": "paper",
    "run": {"duration_s": 2.5, "control_period_s": 0.001, "integrator": "rk4"},
    "controller": {"gains": [1.0, 2.5e-3, 1e300], "name": "Ω-robust"},
}
SPECIAL = np.array([np.nan, np.inf, -np.inf, -0.0, 5e-324, 1.7976931348623157e308])


def random_result(
    seed: int,
    K: int,
    n: int,
    m: int,
    controller: dict[str, tuple[int, ...]] | None = None,
    reference: dict[str, tuple[int, ...]] | None = None,
) -> SimulationResult:
    """A result whose arrays hold random float64 data, including NaN, inf, -0 and subnormals."""
    rng = np.random.default_rng(seed)
    res = SimulationResult.allocate(K, n, m, controller or {}, reference or {})
    arrays = [getattr(res, name) for name in FIXED] + [*res.controller.values()]
    for a in arrays + [*res.reference.values()]:
        a[...] = rng.normal(scale=10.0 ** rng.integers(-5, 5), size=a.shape)
        if a.size:
            flat = a.reshape(-1)
            flat[rng.integers(0, a.size, size=3)] = rng.choice(SPECIAL, size=3)
    res.units = {f"controller/{k}": "rad" for k in res.controller if rng.random() < 0.5}
    res.units |= {f"reference/{k}": "m" for k in res.reference if rng.random() < 0.5}
    res.config = tomli_w.dumps(CONFIG)
    res.meta = {"version": "0.1.0", "wall_time_s": 12.25, "samples": K, "case": "B", "ok": True}
    return res


def assert_same(a: SimulationResult, b: SimulationResult) -> None:
    """Bit-identical arrays (dtype, shape and bytes) and equal dicts and strings."""

    def same(x: np.ndarray, y: np.ndarray) -> None:
        assert x.dtype == y.dtype and x.shape == y.shape
        assert x.tobytes() == y.tobytes()

    for name in FIXED:
        same(getattr(a, name), getattr(b, name))
    for group in ("reference", "controller"):
        ga, gb = getattr(a, group), getattr(b, group)
        assert list(ga) == list(gb)
        for key in ga:
            same(ga[key], gb[key])
    assert (a.units, a.config, a.status, a.message) == (b.units, b.config, b.status, b.message)
    assert a.meta == b.meta
    assert [type(v) for v in a.meta.values()] == [type(v) for v in b.meta.values()]


def file_state(path: Path) -> tuple[str, int]:
    return hashlib.sha256(path.read_bytes()).hexdigest(), path.stat().st_mtime_ns


shapes = st.dictionaries(
    st.sampled_from(["s", "N_hat", "r", "tau_p", "tau_I", "q", "x"]),
    st.lists(st.integers(0, 4), max_size=2).map(tuple),
    max_size=3,
)


@settings(derandomize=True, max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    K=st.integers(0, 60),
    n=st.integers(1, 14),
    m=st.integers(1, 3),
    controller=st.one_of(st.just({}), shapes),
    reference=st.one_of(st.just({}), shapes),
    status=st.sampled_from(["ok", "diverged", "failed"]),
)
def test_save_load_round_trip_is_exact(
    seed: int,
    K: int,
    n: int,
    m: int,
    controller: dict[str, tuple[int, ...]],
    reference: dict[str, tuple[int, ...]],
    status: str,
) -> None:
    res = random_result(seed, K, n, m, controller, reference)
    res.status, res.message = status, "" if status == "ok" else "blew up at t = 1 s"
    with tempfile.TemporaryDirectory() as tmp:
        path = res.save(Path(tmp) / "run.h5")
        back = SimulationResult.load(path)
        assert os.listdir(tmp) == ["run.h5"]
    assert_same(res, back)
    assert (back.n_samples, back.n_joints, back.n_arms) == (K, n, m)


# h5py's filter pipelines of COMPRESSIONS: Blosc is HDF5 filter 32001 (hdf5plugin), whose
# options end in (clevel, shuffle, compressor code); LZ4 is code 1
_FILTERS = {"lz4": ["32001"], "gzip": ["shuffle", "gzip"], "none": []}


@pytest.mark.parametrize("compression", COMPRESSIONS)
def test_round_trip_large_compressed_and_empty_dicts(tmp_path: Path, compression: str) -> None:
    res = random_result(1, 3000, 14, 2)
    assert res.reference == {} and res.controller == {} and res.units == {}
    back = SimulationResult.load(res.save(tmp_path / "big.h5", compression=compression))
    assert_same(res, back)
    with h5py.File(tmp_path / "big.h5") as f:
        assert f.attrs["compression"] == compression
        filters = f["joints/q"]._filters
        assert list(filters) == _FILTERS[compression]
        assert filters.get("32001", (5, 1, 1))[-3:] == (5, 1, 1)
        assert filters.get("gzip", 1) == 1
        assert list(f["reference"]) == [] and list(f["controller"]) == []
    small = random_result(2, 10, 7, 2, {"s": (7,)})
    small.save(tmp_path / "small.h5")
    with h5py.File(tmp_path / "small.h5") as f:
        assert f["joints/q"].compression is None  # 70 elements
        assert f["ee/wrench"].compression is None
        assert f["controller/s"].compression is None


def test_every_dataset_has_units_and_description(tmp_path: Path) -> None:
    res = random_result(3, 20, 7, 2, {"s": (7,), "r": (7, 4)}, {"q": (7,)})
    res.units = {"controller/s": "rad/s", "reference/q": "rad"}
    res.save(tmp_path / "r.h5")
    seen: dict[str, tuple[str, str]] = {}
    with h5py.File(tmp_path / "r.h5") as f:

        def visit(name: str, obj: Any) -> None:
            if isinstance(obj, h5py.Dataset):
                units, description = obj.attrs["units"], obj.attrs["description"]
                assert isinstance(units, str) and isinstance(description, str) and description
                seen[name] = units, description

        f.visititems(visit)
    assert set(seen) == set(UNITS) | {"controller/s", "controller/r", "reference/q"}
    for path, unit in UNITS.items():
        assert seen[path][0] == unit
    assert UNITS["t"] == "s" and UNITS["joints/tau"] == "N m"
    assert UNITS["base/quaternion"] == UNITS["target/quaternion"] == "1"
    assert UNITS["base/twist"] == UNITS["target/twist"] == "m/s, rad/s"
    assert UNITS["ee/wrench"] == UNITS["force/internal"] == "N, N m"
    assert UNITS["invariants/momentum"] == "kg m/s, kg m^2/s"
    assert (seen["controller/s"][0], seen["reference/q"][0], seen["controller/r"][0]) == (
        "rad/s",
        "rad",
        "",
    )


def test_root_attributes(tmp_path: Path) -> None:
    res = random_result(4, 5, 7, 2)
    res.status, res.message = "diverged", "a grasp loop opened"
    res.save(tmp_path / "r.h5")
    with h5py.File(tmp_path / "r.h5") as f:
        attrs = dict(f.attrs)
    assert attrs["format"] == FORMAT == "spacecoop-result"
    assert attrs["format_version"] == 1
    assert tomllib.loads(attrs["config"]) == CONFIG
    assert res.config_dict() == CONFIG
    assert (attrs["status"], attrs["message"]) == ("diverged", "a grasp loop opened")
    assert attrs["meta_version"] == "0.1.0" and attrs["meta_wall_time_s"] == 12.25
    assert attrs["meta_samples"] == 5 and attrs["meta_case"] == "B"


def test_refuses_to_overwrite_and_keeps_the_original(tmp_path: Path) -> None:
    path = tmp_path / "r.h5"
    first = random_result(5, 10, 7, 2)
    first.save(path)
    before = file_state(path)
    second = random_result(6, 12, 6, 2)
    with pytest.raises(FileExistsError, match="r.h5"):
        second.save(path)
    with pytest.raises(FileExistsError, match="r.h5"):
        second.save(str(path), overwrite=False)
    assert file_state(path) == before
    assert sorted(os.listdir(tmp_path)) == ["r.h5"]
    assert_same(SimulationResult.load(path), first)
    second.save(path, overwrite=True)
    assert sorted(os.listdir(tmp_path)) == ["r.h5"]
    assert_same(SimulationResult.load(path), second)


def test_interrupted_save_leaves_no_partial_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    res = random_result(7, 10, 7, 2)
    calls = []

    def broken(parent: Any, name: str, *args: Any) -> None:
        calls.append(name)
        if len(calls) == 5:
            raise KeyboardInterrupt
        original(parent, name, *args)

    original = result_module._write_dataset
    monkeypatch.setattr(result_module, "_write_dataset", broken)
    with pytest.raises(KeyboardInterrupt):
        res.save(tmp_path / "new.h5")
    assert os.listdir(tmp_path) == []
    monkeypatch.setattr(result_module, "_write_dataset", original)
    res.save(tmp_path / "old.h5")
    before = file_state(tmp_path / "old.h5")
    monkeypatch.setattr(result_module, "_write_dataset", broken)
    calls.clear()
    with pytest.raises(KeyboardInterrupt):
        random_result(8, 3, 7, 2).save(tmp_path / "old.h5", overwrite=True)
    assert os.listdir(tmp_path) == ["old.h5"] and file_state(tmp_path / "old.h5") == before


def test_truncated() -> None:
    res = random_result(9, 30, 7, 2, {"s": (7,), "r": (7, 3)}, {"q": (7,)})
    res.units = {"controller/r": "1"}
    res.status, res.message = "diverged", "blew up"
    for k in (0, 1, 17, 30):
        part = res.truncated(k)
        assert part.n_samples == k and (part.n_joints, part.n_arms) == (7, 2)
        for name in FIXED:
            full, cut = getattr(res, name), getattr(part, name)
            assert cut.shape == (k, *full.shape[1:])
            assert cut.tobytes() == full[:k].tobytes()
            assert not np.shares_memory(cut, full)
        assert part.controller["r"].shape == (k, 7, 3) and part.reference["q"].shape == (k, 7)
        assert part.controller["s"].tobytes() == res.controller["s"][:k].tobytes()
        assert (part.units, part.config, part.meta) == (res.units, res.config, res.meta)
        assert (part.status, part.message) == ("diverged", "blew up")
    part = res.truncated(5)
    part.q[:] = 0.0
    part.meta["extra"] = 1
    assert np.any(res.q[:5] != 0.0) and "extra" not in res.meta
    for k in (-1, 31):
        with pytest.raises(ValueError, match="outside"):
            res.truncated(k)


@pytest.mark.parametrize("field", FIXED)
def test_shape_mismatch_names_the_field(field: str) -> None:
    res = random_result(10, 8, 7, 2)
    fields = {f.name: getattr(res, f.name) for f in dataclasses.fields(res)}
    good = fields[field]
    bad_shapes = [good[:-1], np.zeros((8,) * (good.ndim + 1))]  # wrong K, wrong rank
    if good.ndim > 1:  # wrong trailing size
        bad_shapes.append(np.zeros((*good.shape[:-1], good.shape[-1] + 1)))
    for bad in bad_shapes:
        # t, q and ee_wrench define K, n and m; the message names them too
        with pytest.raises(ValueError, match=rf"\b{field}\b"):
            SimulationResult(**{**fields, field: bad})
    with pytest.raises(TypeError, match=field):
        SimulationResult(**{**fields, field: np.zeros(good.shape, np.float32)})
    with pytest.raises(TypeError, match=field):
        SimulationResult(**{**fields, field: good.tolist()})


def test_other_validation() -> None:
    res = random_result(11, 8, 7, 2, {"s": (7,)})
    fields = {f.name: getattr(res, f.name) for f in dataclasses.fields(res)}
    with pytest.raises(ValueError, match="'s'"):
        SimulationResult(**{**fields, "controller": {"s": np.zeros((7, 7))}})
    with pytest.raises(ValueError, match="'q'"):
        SimulationResult(**{**fields, "reference": {"q": np.zeros(9)}})
    with pytest.raises(ValueError, match="dataset name"):
        SimulationResult(**{**fields, "reference": {"a/b": np.zeros(8)}})
    for key in ("nope", "s", "reference/s", "controller/q"):
        with pytest.raises(ValueError, match=f"units key '{key}'"):
            SimulationResult(**{**fields, "units": {key: "m"}})
    with pytest.raises(ValueError, match="non-empty"):
        SimulationResult(**{**fields, "units": {"controller/s": ""}})
    with pytest.raises(ValueError, match="TOML"):
        SimulationResult(**{**fields, "config": "this is = = not toml"})
    with pytest.raises(ValueError, match="status"):
        SimulationResult(**{**fields, "status": "fine"})
    with pytest.raises(TypeError, match="meta"):
        SimulationResult(**{**fields, "meta": {"x": [1, 2]}})


def test_load_refuses_other_files(tmp_path: Path) -> None:
    with h5py.File(tmp_path / "other.h5", "w") as f:
        f.create_dataset("t", data=np.zeros(3))
    with pytest.raises(ValueError, match="not a spacecoop-result file"):
        SimulationResult.load(tmp_path / "other.h5")
    random_result(12, 4, 7, 2).save(tmp_path / "v2.h5")
    with h5py.File(tmp_path / "v2.h5", "a") as f:
        f.attrs["format_version"] = 2
    with pytest.raises(ValueError, match="format_version 2"):
        SimulationResult.load(tmp_path / "v2.h5")
    random_result(12, 4, 7, 2).save(tmp_path / "cut.h5")
    with h5py.File(tmp_path / "cut.h5", "a") as f:
        del f["joints/qd"]
    with pytest.raises(ValueError, match="joints/qd"):
        SimulationResult.load(tmp_path / "cut.h5")


def test_to_csv(tmp_path: Path) -> None:
    res = random_result(13, 25, 3, 2)
    path = res.to_csv(tmp_path / "r.csv")
    lines = path.read_text(encoding="utf-8").splitlines()
    header = lines[0].split(",")
    assert header[:9] == ["t [s]", "base_x [m]", "base_y [m]", "base_z [m]", "base_qw [1]",
                          "base_qx [1]", "base_qy [1]", "base_qz [1]", "q1 [rad]"]  # fmt: skip
    assert header[8:17] == [f"{s}{i} [{u}]" for s, u in (("q", "rad"), ("qd", "rad/s"),
                            ("tau", "N m")) for i in (1, 2, 3)]  # fmt: skip
    assert header[17:24] == ["target_x [m]", "target_y [m]", "target_z [m]", "target_qw [1]",
                             "target_qx [1]", "target_qy [1]", "target_qz [1]"]  # fmt: skip
    assert header[24:27] == ["fint1_x [N]", "fint1_y [N]", "fint1_z [N]"]
    assert header[27:30] == ["mint1_x [N m]", "mint1_y [N m]", "mint1_z [N m]"]
    assert header[-1] == "mint2_z [N m]" and len(header) == 1 + 7 + 3 * 3 + 7 + 12
    assert len(lines) == 1 + 25
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    expect = np.column_stack([res.t, res.base_position, res.base_quaternion, res.q, res.qd,
                              res.tau, res.target_position, res.target_quaternion,
                              res.internal_force])  # fmt: skip
    assert data.shape == expect.shape
    np.testing.assert_array_equal(data, expect)  # exact, NaN in the same places
    before = file_state(path)
    with pytest.raises(FileExistsError, match="r.csv"):
        random_result(14, 5, 3, 2).to_csv(path)
    assert file_state(path) == before
    random_result(14, 5, 3, 2).to_csv(path, overwrite=True)
    assert len(path.read_text().splitlines()) == 6
    random_result(15, 0, 3, 2).to_csv(tmp_path / "empty.csv")
    assert (tmp_path / "empty.csv").read_text().splitlines() == [lines[0]]


def test_allocate_fills_in_place_without_copies() -> None:
    res = SimulationResult.allocate(50, 14, 2, {"s": (14,), "r": (14, 3), "x": ()}, {"q": (14,)})
    assert res.q.shape == (50, 14) and res.ee_wrench.shape == (50, 2, 6)
    assert res.internal_force.shape == (50, 12) and res.loop_closure.shape == (50,)
    assert res.controller["r"].shape == (50, 14, 3) and res.controller["x"].shape == (50,)
    assert res.reference["q"].shape == (50, 14)
    for name in FIXED:
        a = getattr(res, name)
        assert a.dtype == np.float64 and a.flags.writeable and not a.any()
    res.q[3] = 1.5
    res.controller["s"][:, 0] = 2.0
    assert res.q[3, 0] == 1.5 and res.controller["s"][7, 0] == 2.0
    assert (res.status, res.message, res.config, res.meta, res.units) == ("ok", "", "", {}, {})
    fields = {f.name: getattr(res, f.name) for f in dataclasses.fields(res)}
    again = SimulationResult(**fields)
    assert all(getattr(again, name) is fields[name] for name in FIXED)
    assert again.controller is fields["controller"]
    empty = SimulationResult.allocate(0, 7, 2)
    assert empty.n_samples == 0 and empty.duration == 0.0 and empty.controller == {}


def test_assignment_rules_and_properties() -> None:
    res = SimulationResult.allocate(11, 7, 2, {"s": (7,)})
    res.t[:] = 0.5 + 0.01 * np.arange(11)
    assert (res.n_samples, res.n_joints, res.n_arms) == (11, 7, 2)
    assert res.duration == pytest.approx(0.1)
    assert "K=11, n=7, m=2" in repr(res)
    res.config = tomli_w.dumps(CONFIG)
    res.meta = {"version": "0.1.0", "wall_time_s": 1.0, "samples": 11}
    res.units = {"controller/s": "rad/s"}
    res.status, res.message = "diverged", "a grasp loop opened"
    with pytest.raises(ValueError, match="status"):
        res.status = "weird"
    with pytest.raises(ValueError, match="units"):
        res.units = {"missing": "m"}
    assert (res.status, res.units) == ("diverged", {"controller/s": "rad/s"})  # reverted
    for name in ("q", "t", "controller", "reference", "stauts"):
        with pytest.raises(AttributeError, match=name):
            setattr(res, name, None)
    copy = pickle.loads(pickle.dumps(res))
    assert_same(copy, res)
    replaced = dataclasses.replace(res, status="ok", message="")
    assert replaced.status == "ok" and replaced.q is res.q
