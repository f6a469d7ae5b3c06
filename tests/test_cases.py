"""Experiment cases (``spacecoop.experiments.cases``): Section 4's runs as validated data.

* The registry holds exactly the 27 runs of the reproduction: case A (Tables 4-5), cases B,
  C3, C5 (Tables 6-11) and their N twins planned on the nominal model.
* Each registered file encodes the paper: Table 3 gains for case A, Lambda1 = 400 for case B
  (Section 4.2), the changes of Section 4.3 for case C (../shared/paper/NOTES.md).
* Every registered case loads, builds and runs 0.2 s, starting on its reference.
* Bad files are refused with the file, the key, the expected form and the value.
* A copied and edited case file runs by path, its system path relative to the file.
"""

from __future__ import annotations

import math
import pickle
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import tomli_w
from hypothesis import given, settings
from hypothesis import strategies as st

from spacecoop.experiments.cases import case as C
from spacecoop.experiments.cases import case_names, case_path, load_case, planned_reference
from spacecoop.model.io import save_system
from spacecoop.model.presets import load_preset
from spacecoop.sim import simulate

NAMES = case_names()
EXPECTED = {f"A-{m}-none" for m in ("ismc_sign", "ismc_sat", "afismc")} | {
    f"{code}-{run}"
    for code in ("B", "C3", "C5", "BN", "C3N", "C5N")
    for run in ("ismc_sign-linear", "ismc_sat-linear", "afismc-linear", "afismc-stribeck")
}
# Table 3 of the paper
HBAR = [0.26, 0.57, 0.15, 0.25, 0.02, 0.02] * 2
K1 = [20, 30, 20, 20, 20, 20] * 2
K2 = [25, 35, 25, 25, 25, 25] * 2
LAMBDA1_A = [360, 400, 360, 360, 360, 360] * 2


def test_registry_holds_the_27_runs() -> None:
    assert NAMES == sorted(EXPECTED)
    assert len(NAMES) == 27
    assert set(MAX_ERROR_0_2S) == set(NAMES)


@pytest.mark.parametrize("name", NAMES)
def test_case_file_encodes_the_paper(name: str) -> None:
    case = load_case(name)
    code, method, friction = name.split("-")
    paper = code.rstrip("N")
    assert case.name == name == case.source.stem
    assert case.code == code
    assert dict(case.paper) == {"case": paper, "method": method, "friction": friction}
    assert case.controller["kind"] == method and case.plant["friction"] == friction
    # Section 4.2: sign and sat runs use linear friction only (none in case A)
    if method != "afismc":
        assert friction == ("none" if paper == "A" else "linear")
    assert case.controller["model"] == "paper"
    assert case.plant["system"] == ("paper" if paper == "A" else "paper_uncertain")
    assert case.plant["disturbance"] == ("none" if paper == "A" else "paper")
    assert case.reference["plan_on"] == ("controller" if code.endswith("N") else "plant")
    assert dict(case.run) == {"duration_s": 10.0, "control_period_s": 0.001,
                              "integrator": "rk4", "integrator_step_s": 0.001,
                              "record_every": 1, "compression": "lz4"}  # fmt: skip
    # Section 4.3: delta = 3, 5 ms; Lambda1 = 60, Lambda2 = 0.5, Ki = 200, Kp = 5, K1 and K2 x3
    c = paper.startswith("C")
    assert case.controller["delay_steps"] == {"A": 1, "B": 1, "C3": 3, "C5": 5}[paper]
    gains = case.controller["gains"]
    assert list(gains["Hbar"]) == HBAR
    assert list(gains["K1"]) == [(3 if c else 1) * k for k in K1]
    assert list(gains["K2"]) == [(3 if c else 1) * k for k in K2]
    if method == "afismc":
        lam1 = {"A": LAMBDA1_A, "B": [400] * 12}.get(paper, [60] * 12)
        assert list(gains["Lambda1"]) == lam1
        assert list(gains["Lambda2"]) == [0.5 if c else 3] * 12
        assert "fuzzy" in case.controller
    else:
        assert list(gains["G"]) == [3] * 12
    assert case.phi == (0.05 if method == "ismc_sat" else None)
    force = case.controller["internal_force"]
    assert list(force["Kp"]) == [5 if c else 10] * 12
    assert list(force["Ki"]) == [200 if c else 100] * 12
    np.testing.assert_array_equal(case.f_Id, [20, 0, 0, 0, 0, 0, -20, 0, 0, 0, 0, 0])


def test_sat_files_say_the_paper_gives_no_phi() -> None:
    for name in NAMES:
        if "ismc_sat" in name:
            assert "does not give it" in case_path(name).read_text()


#: Largest target position error [m] over the first 0.2 s per registered case, as measured
#: (spacecoop 0.1.0). These are results of the control laws, not round-off: the test allows
#: 3x, so that a change of behaviour shows while bit-level changes of the kernels pass.
#: Plant-planned sat runs sit near 1e-7 m, nominal-planned (N) runs near 1.5e-4 m.
MAX_ERROR_0_2S = {
    "A-afismc-none": 7.73e-07,
    "A-ismc_sat-none": 1.41e-07,
    "A-ismc_sign-none": 3.18e-06,
    "B-afismc-linear": 1.76e-06,
    "B-afismc-stribeck": 7.81e-05,
    "B-ismc_sat-linear": 2.69e-07,
    "B-ismc_sign-linear": 2.14e-05,
    "BN-afismc-linear": 1.51e-04,
    "BN-afismc-stribeck": 1.75e-04,
    "BN-ismc_sat-linear": 1.51e-04,
    "BN-ismc_sign-linear": 1.72e-04,
    "C3-afismc-linear": 4.98e-06,
    "C3-afismc-stribeck": 2.19e-04,
    "C3-ismc_sat-linear": 7.38e-07,
    "C3-ismc_sign-linear": 1.08e-05,
    "C3N-afismc-linear": 1.55e-04,
    "C3N-afismc-stribeck": 1.93e-04,
    "C3N-ismc_sat-linear": 1.51e-04,
    "C3N-ismc_sign-linear": 1.50e-04,
    "C5-afismc-linear": 8.67e-06,
    "C5-afismc-stribeck": 3.65e-04,
    "C5-ismc_sat-linear": 1.21e-06,
    "C5-ismc_sign-linear": 1.55e-05,
    "C5N-afismc-linear": 1.57e-04,
    "C5N-afismc-stribeck": 3.38e-04,
    "C5N-ismc_sat-linear": 1.51e-04,
    "C5N-ismc_sign-linear": 1.47e-04,
}


@pytest.mark.parametrize("name", NAMES)
def test_registered_case_builds_and_runs(name: str) -> None:
    case = load_case(name)
    plant, controller, reference, x0, kwargs = case.build(duration=0.2)
    assert reference.planned_on == (
        case.controller["model"] if case.reference["plan_on"] == "controller" else
        case.plant["system"]
    )  # fmt: skip
    result = simulate(plant, controller, **kwargs)
    assert result.status == "ok" and result.n_samples == 200
    np.testing.assert_allclose(result.target_position[0], reference.target_position[0], atol=1e-9)
    err = np.abs(result.target_position - reference.target_position).max()
    print(f"\n{name}: largest position error {err:.2e} m over 0.2 s")
    assert err < 3 * MAX_ERROR_0_2S[name]
    stored = result.config_dict()["case"]
    assert stored["name"] == name and stored["run"]["duration_s"] == 0.2
    assert stored["code"] == case.code


def test_cases_pickle_by_value() -> None:
    case = load_case("C5N-afismc-stribeck")
    back = pickle.loads(pickle.dumps(case))
    assert back.to_dict() == case.to_dict() and back.source == case.source
    assert back.plant_system == case.plant_system


def test_derive_changes_one_key_and_revalidates() -> None:
    base = load_case("A-ismc_sat-none")
    d = base.derive({"controller.gains.Phi": 0.005}, name="A-sat-phi")
    assert d.phi == 0.005 and d.name == "A-sat-phi" and base.phi == 0.05
    assert d.to_dict()["controller"]["gains"]["K1"] == base.to_dict()["controller"]["gains"]["K1"]
    with pytest.raises(ValueError, match=r"run\.duration_s"):
        base.derive({"run.duration_s": -1.0})


def test_reference_is_planned_once_per_system_and_copied() -> None:
    C._planned.cache_clear()
    uncertain, nominal = load_preset("paper_uncertain"), load_preset("paper")
    a = planned_reference(uncertain, 100, 1e-3)
    b = planned_reference(uncertain, 100, 1e-3)
    assert C._planned.cache_info().misses == 1 and C._planned.cache_info().hits == 1
    assert a.q is not b.q and np.array_equal(a.q, b.q)
    a.q[:] = 0.0  # a caller's copy: the cache is unaffected
    assert not np.array_equal(planned_reference(uncertain, 100, 1e-3).q, a.q)
    c = planned_reference(nominal, 100, 1e-3)
    assert C._planned.cache_info().misses == 2 and c.planned_on == "paper"
    # the free base of the uncertain plant reacts differently: different joint references
    assert not np.allclose(c.q, b.q, atol=1e-9)


# ----------------------------------------------------------------------------- bad files


def write(folder: Path, data: dict[str, Any], name: str = "case.toml") -> Path:
    path = folder / name
    path.write_text(tomli_w.dumps(data), encoding="utf-8")
    return path


def registered(name: str = "A-afismc-none") -> dict[str, Any]:
    return load_case(name).to_dict()


def refused(path: Path, *needles: str) -> str:
    with pytest.raises(ValueError) as info:
        load_case(path)
    text = str(info.value)
    assert str(path) in text
    for needle in needles:
        assert needle in text, text
    return text


@pytest.mark.parametrize(
    ("dotted", "value", "needles"),
    [
        ("bogus", 1, ["unknown key 'bogus'"]),
        ("plant.frction", "linear", ["unknown key 'plant.frction'", "friction"]),
        ("run.duraton_s", 1.0, ["unknown key 'run.duraton_s'", "duration_s"]),
        ("reference.plan_onn", "plant", ["'reference.plan_onn'"]),
        ("paper.table", 4, ["'paper.table'"]),
        ("run.duration_s", -1.0, ["run.duration_s", "positive number of seconds", "-1.0"]),
        ("run.duration_s", 0.0105, ["run.duration_s", "whole number", "0.0105"]),
        ("run.duration_s", "10", ["run.duration_s", "'10'"]),
        ("run.control_period_s", 0.0, ["run.control_period_s", "0.0"]),
        ("run.integrator", "euler", ["run.integrator", "'rk4'", "'euler'"]),
        ("run.integrator_step_s", 0.0003, ["run.integrator_step_s", "whole number", "0.0003"]),
        ("plant.friction", "coulomb", ["plant.friction", "'stribeck'", "'coulomb'"]),
        ("plant.disturbance", "wind", ["plant.disturbance", "'paper'", "'wind'"]),
        ("plant.system", "papr", ["plant.system", "preset name", "'papr'"]),
        ("plant.system", "models/none.toml", ["plant.system", "no such system file"]),
        ("controller.model", 3, ["controller.model", "3"]),
        ("reference.plan_on", "base", ["reference.plan_on", "'controller'", "'base'"]),
        ("reference.trajectory", "circle", ["reference.trajectory", "'circle'"]),
        ("controller.gains.K1", [20] * 11, ["controller.gains.K1", "12", "one per joint"]),
        ("controller.gains.Hbar", [0.1] * 11 + [math.nan], ["controller.gains.Hbar", "finite"]),
        ("controller.internal_force.f_Id", [20, 0, 0, 0, 0, 0],
         ["controller.internal_force.f_Id", "12", "6 per arm"]),
        ("name", "a/b", ["name", "'a/b'"]),
        ("paper.friction", "dry", ["paper.friction", "'dry'"]),
    ],
)  # fmt: skip
def test_bad_values_are_refused_naming_key_and_file(
    tmp_path: Path, dotted: str, value: Any, needles: list[str]
) -> None:
    data = registered()
    *parts, last = dotted.split(".")
    node = data
    for part in parts:
        node = node[part]
    node[last] = value
    refused(write(tmp_path, data), *needles)


@pytest.mark.parametrize("dotted", ["name", "plant", "plant.system", "run", "run.duration_s",
                                    "controller", "controller.kind"])  # fmt: skip
def test_missing_required_keys_are_refused(tmp_path: Path, dotted: str) -> None:
    data = registered()
    *parts, last = dotted.split(".")
    node = data
    for part in parts:
        node = node[part]
    del node[last]
    refused(write(tmp_path, data), "missing required key", repr(dotted))


def test_invalid_toml_and_unknown_names(tmp_path: Path) -> None:
    path = tmp_path / "broken.toml"
    path.write_text("name = \n", encoding="utf-8")
    refused(path, "invalid TOML")
    with pytest.raises(ValueError, match="unknown case 'Z-nothing'.*A-afismc-none"):
        load_case("Z-nothing")
    with pytest.raises(FileNotFoundError):
        load_case(tmp_path / "missing.toml")


@pytest.mark.parametrize("duration", [-0.1, 0.0, 0.0005, 0.0015, 0.002, math.inf])
def test_bad_duration_override_is_refused(duration: float) -> None:
    with pytest.raises(ValueError, match="duration must be a positive number of seconds"):
        load_case("A-afismc-none").build(duration=duration)


def test_bad_controller_keys_name_the_file(tmp_path: Path) -> None:
    data = registered()
    data["controller"] = {"kind": "pd", "gainz": {"Kp": 1.0}}
    path = write(tmp_path, data)
    with pytest.raises(ValueError) as info:  # the law's declared keys, checked on loading
        load_case(path)
    assert str(info.value) == (f"{path}: controller.gainz: unknown key; allowed in "
                               "[controller]: gains, kind, model")  # fmt: skip


_CORRUPTIONS = st.one_of(
    st.tuples(st.just("run.duration_s"),
              st.floats(max_value=0.0) | st.sampled_from([math.nan, math.inf])),
    st.tuples(st.sampled_from(["plant.friction", "plant.disturbance", "reference.plan_on",
                               "run.integrator"]),
              st.text(min_size=1, max_size=8).filter(
                  lambda s: s not in ("none", "linear", "stribeck", "paper", "plant",
                                      "controller", "rk4", "heun"))),
    st.tuples(st.sampled_from(["controller.gains.K1", "controller.gains.K2",
                               "controller.gains.Hbar", "controller.internal_force.Kp"]),
              st.lists(st.integers(0, 100), max_size=20).filter(lambda v: len(v) != 12)),
    st.tuples(st.sampled_from(["", "plant.", "run.", "reference.", "paper."])
              .flatmap(lambda t: st.from_regex(r"[a-z]{3,9}", fullmatch=True)
                       .filter(lambda k: k not in C._SCHEMA[t.rstrip(".")])
                       .map(lambda k: t + k)), st.just(1)),
)  # fmt: skip


@settings(derandomize=True, max_examples=60, deadline=None)
@given(name=st.sampled_from(NAMES), corruption=_CORRUPTIONS)
def test_any_corrupted_registered_case_names_key_and_file(
    name: str, corruption: tuple[str, Any]
) -> None:
    dotted, value = corruption
    data = registered(name)
    *parts, last = dotted.split(".")
    node = data
    for part in parts:
        node = node[part]
    node[last] = value
    with tempfile.TemporaryDirectory() as tmp:
        path = write(Path(tmp), data)
        text = refused(path, dotted)
    # the case schema's "must be ...; got ..." or a law key's "got ...; want ..."
    assert "unknown key" in text or "must be" in text or "; want " in text


# ----------------------------------------------------------------------------- user files


def test_copied_and_edited_case_file_runs_by_path(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # a user copies a registered file, points the plant at their own model (a path relative
    # to the case file) and shortens the run
    (tmp_path / "models").mkdir()
    robot = load_preset("paper_uncertain").replace(name="my_robot")
    save_system(robot, tmp_path / "models" / "robot.toml")
    text = case_path("B-afismc-linear").read_text(encoding="utf-8")
    edits = {'name = "B-afismc-linear"': 'name = "my-run"',
             'system = "paper_uncertain"': 'system = "models/robot.toml"',
             "duration_s = 10.0": "duration_s = 0.05"}  # fmt: skip
    for old, new in edits.items():
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / "mine" / "my-run.toml"
    path.parent.mkdir()
    path.write_text(text.replace('system = "models/', 'system = "../models/'), encoding="utf-8")
    monkeypatch.chdir(tmp_path.parent)  # the path is relative to the file, not the cwd
    case = load_case(str(path))
    assert case.name == "my-run" and case.plant_system.name == "my_robot"
    assert case.plant_system == robot.replace(name="my_robot")
    plant, controller, reference, x0, kwargs = case.build()
    result = simulate(plant, controller, **kwargs)
    assert result.status == "ok" and result.n_samples == 50
    # the dumped copy embeds the system's parameters: it loads from anywhere, without the
    # system file, and describes the same run
    copy = tmp_path / "copy.toml"
    copy.write_text(case.dumps(), encoding="utf-8")
    (tmp_path / "models" / "robot.toml").unlink()
    loaded = load_case(copy)
    assert loaded.plant_system == case.plant_system
    assert loaded.controller_system == case.controller_system
    again, mine = loaded.to_dict(), case.to_dict()
    for d in (again, mine):
        d["plant"].pop("system")
    assert again == mine
