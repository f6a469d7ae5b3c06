"""Closure-inconsistent part of joint-space vectors (experiments/windows.py).

* The basis spans exactly the joint rates the closed chain cannot realise: planned reference
  rates (consistent by construction, Eq. 8-9) have no inconsistent part; a vector built from
  the basis is all inconsistent; the basis is orthonormal with 6 (m - 1) columns.
* The mechanism of the long-horizon failure: the per-joint surface's inconsistent part grows,
  through its integral term (the projected surface's stays at round-off: tests/test_pismc.py).
"""

from __future__ import annotations

import numpy as np
import pytest

from spacecoop.dynamics.compiled import compile_system
from spacecoop.experiments.analysis.windows import closure_basis, inconsistent_norms, window_metrics
from spacecoop.experiments.cases import load_case
from spacecoop.experiments.run.runner import with_reference
from spacecoop.model.presets import load_preset
from spacecoop.planning import plan_joint_reference
from spacecoop.sim.loop import simulate


def test_closure_basis_separates_realisable_rates() -> None:
    system = load_preset("paper")
    model = compile_system(system)
    ref = plan_joint_reference(system, np.arange(400) * 1e-3)
    for k in (0, 399):
        q = ref.configuration(k)
        B = closure_basis(model, q)
        assert B.shape == (12, 6)
        np.testing.assert_allclose(B.T @ B, np.eye(6), atol=1e-12)
        # the planner's rates close the loop to its tolerance: no inconsistent part
        assert np.linalg.norm(B.T @ ref.qd[k]) < 1e-9 * np.linalg.norm(ref.qd[k])
        v = B @ np.arange(1.0, 7.0)
        _, norms = inconsistent_norms(model, q[None, :], v[None, :])
        np.testing.assert_allclose(norms[0], np.linalg.norm(v), rtol=1e-12)


def _inconsistent_growth(case, duration: float = 10.0) -> np.ndarray:
    plant, ctl, ref, _, kw = case.build(duration)
    res = with_reference(simulate(plant, ctl, **kw), ref, case.f_Id)
    wm = window_metrics(res, plant.model, width=2.0, stride=20)
    return np.asarray(wm.s_inconsistent_rms)


@pytest.mark.slow
def test_per_joint_surface_accumulates_an_inconsistent_part() -> None:
    """The mechanism of docs/long_horizon.md on 10 s of A-ismc_sat-none: the closure-
    inconsistent part of the paper's per-joint s grows (5.0e-6 rad/s in 0-2 s to 2.8e-5 in
    8-10 s, measured), and it is the integral term: with K2 -> 1e-9 (no integral) it stays
    within 2x (3.1e-6 to 5.8e-6)."""
    case = load_case("A-ismc_sat-none")
    paper = _inconsistent_growth(case)
    assert paper[-1] > 4.0 * paper[0], paper
    flat = _inconsistent_growth(case.derive({"controller.gains.K2": [1e-9] * 12}))
    assert flat[-1] < 2.5 * flat[0], flat
    assert flat[-1] < 0.5 * paper[-1]


def test_long_cases_are_registered_apart_and_run_with_windows(tmp_path) -> None:
    """The 300-s cases live in the "long" group (apart from the paper's cases) and
    run_long writes per-window CSVs and a summary (here for 0.05 s of one of them)."""
    from spacecoop.experiments.analysis.windows import run_long
    from spacecoop.experiments.cases import case_names

    long = case_names("long")
    methods = ("afismc", "ismc_sat", "ismc_sign", "pismc", "tsismc")
    assert long == sorted(f"{c}-{m}-{f}" for c, f in (("LA", "none"), ("LB", "linear"))
                          for m in methods)  # fmt: skip
    assert not set(long) & set(case_names())
    case = load_case("LB-afismc-linear")
    assert case.run["duration_s"] == 300.0 and case.trajectory.frame == "base"
    assert case.plant["system"] == "paper_uncertain" and case.plant["friction"] == "linear"
    path = run_long(tmp_path, ["LA-ismc_sat-none"], duration=0.05, jobs=1)
    text = path.read_text(encoding="utf-8")
    assert "| LA-ismc_sat-none | ok |" in text
    rows = (tmp_path / "LA-ismc_sat-none" / "windows.csv").read_text().splitlines()
    assert rows[0].startswith("case,t0_s,x,y,z,rx,ry,rz,force_rms") and len(rows) == 2
