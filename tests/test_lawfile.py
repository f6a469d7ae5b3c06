"""A control law of the user's own, in its own file (``controller.kind = "file.py:name"``).

The shipped example, ``examples/laws/super_twisting.py``, runs from a copied case; the run
folder keeps the law's source and its SHA-256 so the saved case re-runs bit for bit (in
another process, after the original file changed and after it was deleted); an edit takes
effect on the next run (no stale machine code from numba's cache); the code reaches Dask
workers with the case; bad law files are refused naming the file.
"""

from __future__ import annotations

import hashlib
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from spacecoop.control import Law
from spacecoop.control.registry import find_law
from spacecoop.experiments.cases import load_case
from spacecoop.experiments.run.runner import run_case
from spacecoop.sim.result import SimulationResult

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "examples" / "laws"
DURATION = 0.3


def copied(tmp_path: Path, case: str = "B-super_twisting-linear") -> Path:
    """The example law and one of its cases copied into ``tmp_path`` (a user's own folder)."""
    (tmp_path / "cases").mkdir(exist_ok=True)
    shutil.copy(EXAMPLE / "super_twisting.py", tmp_path / "super_twisting.py")
    dest = tmp_path / "cases" / f"{case}.toml"
    shutil.copy(EXAMPLE / "cases" / f"{case}.toml", dest)
    return dest


def signature(h5: Path) -> tuple[str, np.ndarray]:
    """A digest of the run's joint angles, torques and internal forces, and the torques."""
    r = SimulationResult.load(h5)
    h = hashlib.sha256()
    for a in (r.q, r.tau, r.internal_force):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest(), r.tau


def test_example_law_runs_and_its_run_folder_repeats_it(tmp_path: Path) -> None:
    """``spacecoop run`` of a copied case: status ok, tracking of the paper's order; the run
    folder holds ``law/super_twisting.py`` (the file's bytes) and ``complete.toml`` its
    SHA-256; its ``case.toml`` re-runs bit for bit in another process, after the original
    file was edited and after it was deleted."""
    path = copied(tmp_path)
    case = load_case(path)
    assert case.law.name == "super_twisting" and case.method == "super_twisting"
    out = run_case(case, tmp_path / "runs", duration=DURATION)
    assert out.status == "ok", out.message
    run = out.directory
    text = (tmp_path / "super_twisting.py").read_text(encoding="utf-8")
    assert (run / "law" / "super_twisting.py").read_text(encoding="utf-8") == text
    record = tomllib.loads((run / "complete.toml").read_text(encoding="utf-8"))
    assert record["law_sha256"] == hashlib.sha256(text.encode()).hexdigest()
    assert record["law_file"] == "law/super_twisting.py"
    saved = tomllib.loads((run / "case.toml").read_text(encoding="utf-8"))
    assert saved["controller"]["kind"] == "law/super_twisting.py:super_twisting"
    rms = next(r for r in out.rows if r["stat"] == "rms")
    print(f"\nsuper-twisting on B, {DURATION} s: pose RMS", [rms[a] for a in "x y z".split()])
    assert max(rms["x"], rms["y"], rms["z"]) < 1e-4
    first, _ = signature(run / "result.h5")
    # the original is edited, then deleted: the saved case runs its own copy
    (tmp_path / "super_twisting.py").write_text(text.replace("k1 |s|", "k1 * |s|"))
    again = subprocess.run(
        [sys.executable, "-m", "spacecoop.cli", "run", str(run / "case.toml"), "--out",
         str(tmp_path / "again")], capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert again.returncode == 0, again.stderr
    (tmp_path / "super_twisting.py").unlink()
    rerun = run_case(load_case(run / "case.toml"), tmp_path / "third")
    for folder in (tmp_path / "again" / case.run_name, rerun.directory):
        assert signature(folder / "result.h5")[0] == first


def test_an_edit_takes_effect_on_the_next_run(tmp_path: Path) -> None:
    """Same keys, other arithmetic: the edited file's law runs, not the cached machine code
    of the first version (the law's module is named after its SHA-256)."""
    path = copied(tmp_path)
    first = run_case(load_case(path), tmp_path / "one", duration=0.05)
    src = tmp_path / "super_twisting.py"
    edited = src.read_text().replace("math.sqrt(abs(s))", "abs(s) ** 0.25")
    assert edited != src.read_text()
    src.write_text(edited)
    case = load_case(path)
    assert case.law.source.sha256 == hashlib.sha256(edited.encode()).hexdigest()
    second = run_case(case, tmp_path / "two", duration=0.05)
    a, tau_a = signature(first.directory / "result.h5")
    b, tau_b = signature(second.directory / "result.h5")
    assert a != b
    assert np.abs(tau_a - tau_b).max() > 1e-9


def test_law_file_errors_name_the_file(tmp_path: Path) -> None:
    path = copied(tmp_path)
    text = path.read_text()
    cases = {
        "missing": (text.replace("../super_twisting.py", "../nowhere.py"), "no such law file"),
        "no law": (text.replace(":super_twisting", ":twisting"), "declares no law 'twisting'"),
        "bad key": (text.replace("k2 = 1.0", "k3 = 1.0"),
                    "controller.gains.k3: unknown key; allowed in [controller.gains]: Hbar, "
                    "K1, K2, k1, k2"),
        "bad value": (text.replace("k2 = 1.0", "k2 = -1.0"), "controller.gains.k2: got -1.0"),
    }  # fmt: skip
    for label, (body, needle) in cases.items():
        bad = tmp_path / "cases" / f"{label.replace(' ', '_')}.toml"
        bad.write_text(body)
        with pytest.raises(ValueError) as info:
            load_case(bad)
        assert str(bad) in str(info.value) and needle in str(info.value), (label, info.value)
    broken = tmp_path / "broken.py"
    broken.write_text("import math\nraise RuntimeError('not a law')\n")
    with pytest.raises(ValueError, match=r"broken\.py failed to load: RuntimeError: not a law"):
        find_law("broken.py:law", tmp_path)


def test_installed_law_by_entry_point(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """An installed package's entry point (group ``spacecoop.laws``) names a law by itself."""
    site = tmp_path / "site"
    (site / "st_laws-0.1.dist-info").mkdir(parents=True)
    shutil.copy(EXAMPLE / "super_twisting.py", site / "st_laws_module.py")
    (site / "st_laws-0.1.dist-info" / "METADATA").write_text(
        "Metadata-Version: 2.1\nName: st-laws\nVersion: 0.1\n"
    )
    (site / "st_laws-0.1.dist-info" / "entry_points.txt").write_text(
        "[spacecoop.laws]\nst = st_laws_module:super_twisting\n"
    )
    monkeypatch.syspath_prepend(str(site))
    law = find_law("st")
    assert isinstance(law, Law) and law.name == "super_twisting"
    assert law.source is not None and law.source.origin == "entry point st"
    with pytest.raises(ValueError, match="controller.kind: got 'stt'; want one of .*'st'"):
        find_law("stt")


def test_study_on_a_local_cluster_ships_the_code(tmp_path: Path, client: Any) -> None:
    """A study of the example law beside AFISMC on 2 worker processes: the law's text goes
    with the pickled case, so the workers run it after the user's file was deleted."""
    from spacecoop.experiments.studies.run import RUNS, run_study
    from spacecoop.experiments.studies.spec import load_study
    from spacecoop.experiments.studies.store import read_runs

    case = copied(tmp_path)
    study_file = tmp_path / "st_study.toml"
    study_file.write_text(
        'name = "st-vs-afismc"\nseed = 3\nduration_s = 0.2\n'
        f'[methods]\nst = "{case.relative_to(tmp_path).as_posix()}"\n'
        'afismc = "B-afismc-linear"\n'
        "[monte_carlo]\nsamples = 2\nmass = { spread = 0.1 }\n"
    )
    study = load_study(study_file)
    (tmp_path / "super_twisting.py").unlink()
    out = run_study(study, tmp_path / "out", client=client)
    assert (out.ran, out.failed) == (4, 0)
    rows = read_runs(tmp_path / "out" / RUNS).to_pylist()
    assert sorted(r["method"] for r in rows) == ["afismc", "afismc", "st", "st"]
    assert all(r["status"] == "ok" for r in rows), [r["message"] for r in rows]


@pytest.mark.parametrize("name", sorted(p.stem for p in (EXAMPLE / "cases").glob("*.toml")))
def test_example_cases_run_short(name: str, tmp_path: Path) -> None:
    """Each of the example's cases (A, B-linear, B-stribeck, C3, C5) runs 0.1 s from a copy
    and tracks to the paper's order."""
    case = load_case(copied(tmp_path, name))
    out = run_case(case, tmp_path / "runs", duration=0.1)
    assert out.status == "ok", out.message
    rms = next(r for r in out.rows if r["stat"] == "rms")
    assert max(rms[a] for a in ("x", "y", "z")) < 1e-4, rms


def test_reproduce_beyond_folder_registers_the_example(monkeypatch: pytest.MonkeyPatch) -> None:
    """``reproduce --beyond examples/laws/cases`` (``make reproduce``): the example's cases
    join group "beyond" as registered cases, keep the paper case's code (their rows go into
    the paper's tables, marked as spacecoop's own) and their method is the law's name."""
    from spacecoop.experiments.cases import BEYOND_ENV, case_names

    assert "A-super_twisting-none" not in case_names("beyond")
    monkeypatch.setenv(BEYOND_ENV, str(EXAMPLE / "cases"))
    names = [n for n in case_names("beyond") if "super_twisting" in n]
    assert len(names) == 5
    case = load_case("C5-super_twisting-linear")
    assert case.registered and case.code == "C5" and case.method == "super_twisting"
