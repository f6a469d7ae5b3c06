"""reproduce's case groups and the report's long-horizon section and own-controller rows.

* ``--groups`` selects among paper, beyond, robots and long; a bad value is refused naming
  the option and the allowed values; ``--cases`` patterns are checked against the chosen groups; the
  resume command keeps a non-default selection.
* On a tiny selection (0.3 s, windows of 0.1 s) run in this process: a test-only "beyond"
  case (A-ismc_sat-none with its method renamed) gets rows in Tables 4-5 marked as
  spacecoop's own, with no paper value and no ratio; the long section's table equals the
  windows computed here independently from each ``result.h5``; a run that diverges (TDE with
  H̄ three times Table 3's, the loop opens at t = 0.139 s) is shown with its divergence time.
"""

from __future__ import annotations

import csv
import re
import tomllib
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest
import tomli_w
from scipy.spatial.transform import Rotation

from spacecoop.cli import main
from spacecoop.dynamics.closure import closure_basis
from spacecoop.dynamics.compiled import compile_system
from spacecoop.experiments import cases as cases_module
from spacecoop.experiments.analysis import windows
from spacecoop.experiments.cases import case_path, load_case
from spacecoop.experiments.paper import reproduce as reproduce_module
from spacecoop.experiments.paper.reproduce import (
    DEFAULT_GROUPS,
    _resume_command,
    execute_job,
    parse_groups,
    rebuild_report,
    reproduce,
    select_cases,
)

WIDTH = 0.1  # s: three windows in a 0.3-s run


def test_groups_are_parsed_in_order_and_bad_values_name_the_option() -> None:
    assert parse_groups(None) == DEFAULT_GROUPS == ("paper", "beyond", "robots", "long")
    assert parse_groups("long, paper,long") == ("paper", "long")
    for bad, what in (("paper,bogus", "unknown group 'bogus'"), (" , ", "at least one")):
        with pytest.raises(ValueError, match="--groups") as err:
            parse_groups(bad)
        assert what in str(err.value) and "paper, beyond, robots, long" in str(err.value)
    # a pattern that new laws' long cases (LA-pismc-none, ...) do not match
    assert select_cases("LA-ismc*", "long") == ["LA-ismc_sat-none", "LA-ismc_sign-none"]
    with pytest.raises(ValueError, match=r"'LA-\*' matches no registered case of the group"):
        select_cases("LA-*", "paper,beyond")
    cmd = _resume_command(Path("o"), "LA-*", 0.3, 2, ("paper", "long"))
    assert "--groups paper,long" in cmd and "--cases 'LA-*'" in cmd
    assert "--groups" not in _resume_command(Path("o"), None, None, 2, DEFAULT_GROUPS)


def test_cli_refuses_a_bad_group(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["reproduce", "--out", str(tmp_path / "x"), "--groups", "paper,extra"]) == 2
    err = capsys.readouterr().err
    assert "--groups" in err and "'extra'" in err and "paper, beyond, robots, long" in err
    assert not (tmp_path / "x").exists()


def _write_case(src: str, folder: Path, name: str, changes: dict[str, Any]) -> None:
    data = tomllib.loads(case_path(src).read_text(encoding="utf-8"))
    data["name"] = name
    for dotted, value in changes.items():
        *path, last = dotted.split(".")
        node = data
        for part in path:
            node = node[part]
        node[last] = value
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{name}.toml").write_text(tomli_w.dumps(data), encoding="utf-8")


def _serial(jobs: Any, workers: int, display: Any) -> tuple[dict[str, Any], bool]:
    """The local pool replaced by this process, so that the test's case folders (patched
    into ``GROUPS``) are the registry the runs see too."""
    done = {}
    for job in jobs:
        outcome = execute_job(job)
        assert outcome is not None
        display.finish(job.key, outcome)
        done[job.key] = outcome
    return done, False


def _independent_windows(h5: Path, plant_system: Any, stride: int) -> dict[str, np.ndarray]:
    """First-window and whole-run RMS straight from the file: scipy for the attitude error,
    the closure basis for |P s|."""
    with h5py.File(h5, "r") as f:
        t = f["t"][()]
        p_err = f["reference/target_position"][()] - f["target/position"][()]
        qd, q = f["reference/target_quaternion"][()], f["target/quaternion"][()]
        f_err = f["reference/internal_force"][()] - f["force/internal"][()]
        s = f["controller/s"][()]
        q_full = np.concatenate([f["base/position"][()], f["base/quaternion"][()],
                                 f["joints/q"][()]], axis=1)  # fmt: skip
    # R_d R^T as a rotation vector; scipy's quaternions are (x, y, z, w)
    rd = Rotation.from_quat(qd[:, [1, 2, 3, 0]])
    r = Rotation.from_quat(q[:, [1, 2, 3, 0]])
    rot_err = (rd * r.inv()).as_rotvec()
    model = compile_system(plant_system)
    ks = np.arange(0, t.size, stride)
    ps = np.array([np.linalg.norm(closure_basis(model, q_full[k]).T @ s[k]) for k in ks])

    def rms(x: np.ndarray) -> np.ndarray:
        return np.sqrt(np.mean(np.square(x), axis=0))

    first, first_s = t < WIDTH - 1e-12, t[ks] < WIDTH - 1e-12
    out = {}
    for span, sel, sel_s in (("first", first, first_s), ("whole", slice(None), slice(None))):
        out[span] = np.array([
            rms(p_err[sel]).max(), rms(rot_err[sel]).max(),
            float(rms(np.linalg.norm(f_err[sel], axis=1))), float(rms(ps[sel_s])),
        ])  # fmt: skip
    return out


def _table_row(text: str, name: str) -> list[str]:
    """The cells of ``name``'s row in the long-horizon table."""
    section = text.split("## Long horizon")[1].split("\n## ")[0]
    (line,) = [ln for ln in section.splitlines() if f"| `{name}` |" in ln]
    return [c.strip() for c in line.strip("|").split("|")]


def test_reproduce_shows_beyond_rows_and_the_long_horizon_section(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    beyond, long = tmp_path / "beyond", tmp_path / "long"
    _write_case("A-ismc_sat-none", beyond, "A-ownlaw-none", {"paper.method": "ownlaw"})
    _write_case("LA-ismc_sat-none", long, "LA-ismc_sat-none", {})
    hbar = [3 * h for h in load_case("LA-ismc_sat-none").controller["gains"]["Hbar"]]
    _write_case("LA-ismc_sat-none", long, "LA-hbar3-none",
                {"paper.method": "hbar3", "controller.gains.Hbar": hbar})  # fmt: skip
    # an absolute sub-folder replaces the package's one (Path / absolute = absolute)
    monkeypatch.setitem(cases_module.GROUPS, "beyond", str(beyond))
    monkeypatch.setitem(cases_module.GROUPS, "long", str(long))
    monkeypatch.setattr(reproduce_module, "_run_local", _serial)
    monkeypatch.setattr(windows, "WINDOW_S", WIDTH)
    out = reproduce(tmp_path / "out", duration=0.3, cases="A-ownlaw-none,LA-*")

    text = (out / "report.md").read_text(encoding="utf-8")
    html = (out / "report.html").read_text(encoding="utf-8")
    # the beyond run sits in case A's tables, marked as ours, without paper value or ratio
    table5 = text.split("### Table 5")[1].split("### Table 6")[0]
    own = [ln for ln in table5.splitlines() if ln.startswith("| ownlaw *(spacecoop's own)* |")]
    assert own[0].startswith(
        "| ownlaw *(spacecoop's own)* | none | `A-ownlaw-none` (Φ = 5.00e-02) | ours |"
    )
    assert own[1] == ("| ownlaw *(spacecoop's own)* | none | paper | not in the paper | "
                      + " | ".join(["—"] * 6) + " |")  # fmt: skip
    assert len(own) == 2 and "ours/paper" not in "".join(own)
    assert "| ismc_sat | none | not run" not in table5  # the paper's rows are still listed
    with (out / "metrics.csv").open(encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    assert {(r["case"], r["method"]) for r in rows} == {("A", "ownlaw"), ("LA", "ismc_sat"),
                                                        ("LA", "hbar3")}  # fmt: skip

    # long section: figure, table equal to windows computed here from result.h5
    assert "## Long horizon" in text and "### Case LA" in text and "Long horizon" in html
    assert (out / "long" / "figures" / "LA_windows.png").stat().st_size > 10_000
    assert "![LA_windows](long/figures/LA_windows.png)" in text
    for name in ("LA-ismc_sat-none", "LA-hbar3-none"):
        run = load_case(out / "long" / name / "case.toml")
        ref = _independent_windows(out / "long" / name / "result.h5", run.plant_system,
                                   windows.S_STRIDE)  # fmt: skip
        cells = _table_row(text, name)
        shown = np.array([float(c) for c in cells[3:]])
        # the table prints 3 significant digits
        np.testing.assert_allclose(shown[:4], ref["first"], rtol=6e-3)
        np.testing.assert_allclose(shown[4:], ref["whole"], rtol=6e-3)
    # windows.csv at full precision: the first window again, and three windows per full run
    with (out / "long" / "windows.csv").open(encoding="utf-8") as fh:
        win = list(csv.DictReader(fh))
    sat = [w for w in win if w["case"] == "LA-ismc_sat-none"]
    assert [float(w["t0_s"]) for w in sat] == pytest.approx([0.0, 0.1, 0.2])
    ref = _independent_windows(
        out / "long" / "LA-ismc_sat-none" / "result.h5",
        load_case("LA-ismc_sat-none").plant_system,
        windows.S_STRIDE,
    )
    w0 = sat[0]
    got = [max(float(w0[a]) for a in "xyz"), max(float(w0[a]) for a in ("rx", "ry", "rz")),
           float(w0["force_rms"]), float(w0["s_inconsistent_rms"])]  # fmt: skip
    np.testing.assert_allclose(got, ref["first"], rtol=1e-9)

    # the diverged run: an outcome with its time (the last sample's), not a failure
    with h5py.File(out / "long" / "LA-hbar3-none" / "result.h5", "r") as f:
        t_last = float(f["t"][-1])
        assert f.attrs["status"] == "diverged"
    assert 0.05 < t_last < 0.25  # measured: the loop opens at t = 0.139 s
    cells = _table_row(text, "LA-hbar3-none")
    assert cells[0] == "hbar3 *(spacecoop's own)*"
    assert cells[2].startswith(f"**DIVERGED** at t = {t_last:.4g} s: ")
    assert "loop opened" in cells[2]
    assert f"Diverged: `LA-hbar3-none` at t = {t_last:.4g} s." in text
    assert _table_row(text, "LA-ismc_sat-none")[2] == "ran 0.3 s"
    assert re.search(
        r"\| `LA-hbar3-none` \| LA \| hbar3 \| none \| [^|]* \| \*\*DIVERGED\*\*", text
    )

    # spacecoop report rebuilds the same section from the folders
    (out / "report.md").unlink()
    rebuild_report(out)
    again = (out / "report.md").read_text(encoding="utf-8")
    assert _table_row(again, "LA-hbar3-none") == _table_row(text, "LA-hbar3-none")
    assert "| ownlaw *(spacecoop's own)* | none | `A-ownlaw-none` (Φ = 5.00e-02) | ours |" in again
