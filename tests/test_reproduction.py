"""What the README says the reproduction shows ("What the reproduction shows"), held by
running the 27 registered cases for their full 10 s in two worker processes (the session's
runs of ``conftest.paper_runs``, which ``test_registered_metrics`` checks too).

* The RMS of every run in the README's table within a factor of 2 of the value given there
  (the table is read from README.md, so the two cannot drift apart).
* Case A at Phi = 0.05 rad/s: TDE + ISMC (sat) below TDE + AFISMC on every axis, by the
  factors the README states.
* The nominal-planned runs BN, C3N, C5N against their plant-planned twins in x: the ratios
  the README states (10 to 1100 times with linear friction, 2.3 to 3.1 times with Stribeck).

A change that moves these numbers on purpose changes the README and this test together.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from spacecoop.experiments.cases import case_names

README = Path(__file__).resolve().parents[1] / "README.md"
AXES = ("x", "y", "z", "rx", "ry", "rz")
#: The README's ratio sentence: x RMS of a nominal-planned run over its plant-planned twin.
LINEAR_RATIOS = (10, 1100)
#: Case A, Phi = 0.05: AFISMC RMS over sat RMS, per axis (the README's range, rounded)
SAT_RATIOS = (7, 60)
STRIBECK_RATIOS = (2.3, 3.1)


@pytest.fixture(scope="module")
def rms(paper_runs: dict[str, Any]) -> dict[str, np.ndarray]:
    out = {}
    for name in case_names():
        status, message, _, r = paper_runs[name]
        assert status == "ok", f"{name}: {message}"
        out[name] = r
    for name, r in out.items():
        print(f"\n{name:24s} " + " ".join(f"{v:.2e}" for v in r), end="")
    return out


def readme_table() -> dict[str, dict[str, float]]:
    """The README's table: run -> {axis: our value} (the first number of each cell)."""
    text = README.read_text(encoding="utf-8")
    section = text.split("## What the reproduction shows", 1)[1]
    rows = {}
    for line in section.splitlines():
        m = re.match(r"\| ([A-C]\d?-\w+)(?: \((\w+)\))? \|(.*)\|\s*$", line)
        if m is None:
            continue
        run, friction, cells = m.group(1), m.group(2) or "none", m.group(3).split("|")
        ours = [float(cell.split("/")[0]) for cell in cells]
        rows[f"{run}-{friction}"] = dict(zip(("x", "z", "rx"), ours, strict=True))
    return rows


@pytest.mark.slow
def test_readme_table_within_factor_two(rms: dict[str, np.ndarray]) -> None:
    table = readme_table()
    assert len(table) == 6 and set(table) <= set(rms)
    for name, values in table.items():
        for axis, stated in values.items():
            got = rms[name][AXES.index(axis)]
            assert stated / 2 <= got <= 2 * stated, (name, axis, got, stated)


@pytest.mark.slow
def test_sat_below_afismc_in_case_a(rms: dict[str, np.ndarray]) -> None:
    text = " ".join(README.read_text(encoding="utf-8").split())
    assert f"the saturated law is {SAT_RATIOS[0]} to {SAT_RATIOS[1]} times" in text
    ratio = rms["A-afismc-none"] / rms["A-ismc_sat-none"]
    print(f"\ncase A, AFISMC / sat RMS per axis: {np.round(ratio, 1)}")
    assert np.all(ratio > 1)  # sat below AFISMC on every axis
    assert SAT_RATIOS[0] / 1.1 <= ratio.min() and ratio.max() <= SAT_RATIOS[1] * 1.1


@pytest.mark.slow
def test_nominal_planning_raises_x_errors_as_stated(rms: dict[str, np.ndarray]) -> None:
    text = " ".join(README.read_text(encoding="utf-8").split())
    assert f"{LINEAR_RATIOS[0]} to {LINEAR_RATIOS[1]} times" in text
    assert f"{STRIBECK_RATIOS[0]} to {STRIBECK_RATIOS[1]} times" in text
    linear, stribeck = [], []
    for code in ("B", "C3", "C5"):
        for run in ("ismc_sign-linear", "ismc_sat-linear", "afismc-linear", "afismc-stribeck"):
            nominal, plant = rms[f"{code}N-{run}"][0], rms[f"{code}-{run}"][0]
            assert 0.8e-4 < nominal < 2e-4  # README: "to ~1.2e-4 m"
            (stribeck if run.endswith("stribeck") else linear).append(nominal / plant)
    print(f"\nx ratios nominal / plant planned: linear {np.round(linear, 1)}, "
          f"Stribeck {np.round(stribeck, 2)}")  # fmt: skip
    # the stated ranges are the measured extremes rounded to two figures
    assert LINEAR_RATIOS[0] / 1.05 <= min(linear) and max(linear) <= LINEAR_RATIOS[1] * 1.05
    assert STRIBECK_RATIOS[0] / 1.05 <= min(stribeck)
    assert max(stribeck) <= STRIBECK_RATIOS[1] * 1.05
