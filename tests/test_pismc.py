"""The compiled projected ISMC (control/pismc.py, issue 12).

* Mechanism (docs/long_horizon.md, part 1): on the same short run of case A, the closure-
  inconsistent part of the paper's per-joint s grows while the projected law's stays at
  round-off.
* The compiled law against a numpy rebuild from the logged signals: the projected integral
  and s over a run, and one period's torque tau_p (Eq. 25, 34-38 on the projected signals),
  with the closure basis from the reference SVD of dynamics/closure.py.
* Targets of issue 12 that are cheap enough: 10-s runs of A, B (linear, Stribeck) and C5
  against AFISMC, and the long cases LA/LB over 60 s (the 300-s numbers are measured in
  docs/long_horizon.md, part 5).
"""

from __future__ import annotations

import numpy as np
import pytest

from spacecoop.control import LawController
from spacecoop.control.laws.afismc import fuzzy_centres
from spacecoop.control.laws.pismc import PISMC
from spacecoop.control.registry import build_controller
from spacecoop.dynamics.closure import closure_basis
from spacecoop.dynamics.compiled import compile_system
from spacecoop.experiments.analysis.metrics import pose_errors
from spacecoop.experiments.analysis.windows import inconsistent_norms, window_metrics
from spacecoop.experiments.cases import load_case
from spacecoop.experiments.run.runner import force_reference, simulate_case, with_reference
from spacecoop.sim.loop import simulate

DT = 1e-3


def _run(name: str, duration: float, changes: dict | None = None):
    case = load_case(name)
    if changes:
        case = case.derive(changes)
    plant, ctl, ref, _, kw = case.build(duration)
    res = simulate(plant, ctl, **kw)
    res = with_reference(res, ref, force_reference(case, res))
    return case, plant, ctl, ref, res


def ctl_dims(res) -> tuple[int, int]:
    """Joints and arms of a result."""
    return res.q.shape[1], res.ee_wrench.shape[1]


def _q_full(res) -> np.ndarray:
    return np.concatenate([res.base_position, res.base_quaternion, res.q], axis=1)


def test_registry_builds_pismc_with_the_case_gains() -> None:
    case = load_case("C5-pismc-linear")
    _, ctl, _, _, _ = case.build(0.01)
    assert isinstance(ctl, LawController) and ctl.law is PISMC
    assert ctl.values["delay_steps"] == 5 and list(ctl.values["gains.Lambda1"]) == [60] * 12
    assert ctl.internal.kp == (5,) * 12 and ctl.internal.mode == "algebraic"
    assert case.method == "pismc" and case.paper["case"] == "C5"
    with pytest.raises(ValueError, match=r"controller\.fuzzy\.centres: unknown key"):
        build_controller({"kind": "pismc", "fuzzy": {"sets": 5, "centres": 1}},
                         case.controller_system, ctl.reference)  # fmt: skip


def test_projected_surface_stays_consistent_per_joint_grows() -> None:
    """The mechanism on 8 s of case A, 2-s windows: |P s| (closure-inconsistent part, SVD
    basis on the plant) of the per-joint AFISMC surface grows in every window (measured
    1.2e-5, 2.3e-5, 3.3e-5, 1.5e-4 rad/s: 5 % of |s| to 24 %); the projected law's stays at
    round-off (measured 1.1-1.4e-19 rad/s, 5e-16 of |s|)."""
    grow = []
    for name in ("A-afismc-none", "A-pismc-none"):
        case, plant, _, _, res = _run(name, 8.0)
        wm = window_metrics(res, plant.model, width=2.0, stride=10)
        grow.append(wm)
        print(name, "|s| RMS", wm.s_rms, "|P s| RMS", wm.s_inconsistent_rms)
    per_joint, projected = grow
    assert np.all(np.diff(per_joint.s_inconsistent_rms) > 0)
    assert per_joint.s_inconsistent_rms[-1] > 5.0 * per_joint.s_inconsistent_rms[0]
    assert projected.s_rms.min() > 1e-5  # same order as the per-joint s: not trivially zero
    assert projected.s_inconsistent_rms.max() < 1e-12 * projected.s_rms.max()


def test_compiled_law_matches_numpy_rebuild() -> None:
    """Eq. 25 and 34-38 on the projected signals, rebuilt with numpy from what the run
    logged (joint states, s, N_hat, tau_p, the consequents r) and the SVD basis."""
    case, plant, ctl, ref, res = _run("A-pismc-none", 0.2)
    model = compile_system(case.controller_system)
    g = case.controller["gains"]
    hbar, k1, k2 = (np.asarray(g[k], dtype=float) for k in ("Hbar", "K1", "K2"))
    l1, l2 = np.asarray(g["Lambda1"], dtype=float), np.asarray(g["Lambda2"], dtype=float)
    log = res.controller
    n = hbar.size
    qf = _q_full(res)
    z = np.zeros(n)
    e_prev = c0 = np.zeros(n)
    worst = 0.0
    for k in range(res.n_samples):
        B = closure_basis(model, qf[k])
        N = np.eye(n) - B @ B.T
        e = N @ (ref.q[k] - res.q[k])
        ed = N @ (ref.qd[k] - res.qd[k])
        if k == 0:
            c0 = ed + k1 * e
        else:
            z = N @ (z + 0.5 * DT * (e + e_prev))
        e_prev = e
        s = N @ (ed + k1 * e + k2 * z - c0)
        worst = max(worst, float(np.abs(s - log["s"][k]).max()))
        if k in (1, 57, 199):
            # Eq. 25, velocity estimator, delta = 1 ms: the tau_p held over the last period
            nhat = log["tau_p"][k - 1] - hbar * (res.qd[k] - res.qd[k - 1]) / DT
            np.testing.assert_allclose(log["N_hat"][k], nhat, rtol=1e-12, atol=1e-9)
            v = PISMC.validate({}, *ctl_dims(res))
            d = 0.5 * ((s[:, None] - fuzzy_centres(v)[None, :]) / v["fuzzy.width"]) ** 2
            mu = np.exp(-(d - d.min(axis=1, keepdims=True)))
            P = mu / mu.sum(axis=1, keepdims=True)  # Eq. 35-36
            fhat = np.sum(log["r"][k - 1] * P, axis=1)  # Eq. 34 with r before its update
            tau_p = N @ (hbar * (ref.qdd[k] + k1 * ed + k2 * e) + nhat + l1 * fhat + l2 * s)
            np.testing.assert_allclose(log["tau_p"][k], tau_p, rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(log["r"][k], log["r"][k - 1] + DT * s[:, None] * P,
                                       rtol=1e-9, atol=1e-15)  # fmt: skip
            # the PI's torque J_g^T u is internal: no component the closed chain realises
            tau_i = log["tau_I"][k]
            assert np.linalg.norm(N @ tau_i) < 1e-10 * np.linalg.norm(tau_i)
    scale = float(np.abs(log["s"]).max())
    assert scale > 1e-8
    assert worst < 1e-10 * scale, (worst, scale)


def test_pismc_applied_torque_option() -> None:
    """The TDE applied-torque option reaches pismc's history: N_hat(k) + Hbar theta_ddot =
    tau(k - 1), the applied torque."""
    case, _, _, _, res = _run("A-pismc-none", 0.05, {"controller.tde_torque": "applied"})
    hbar = np.asarray(case.controller["gains"]["Hbar"], dtype=float)
    lhs = res.controller["N_hat"][1:] + hbar * np.diff(res.qd, axis=0) / DT
    np.testing.assert_allclose(lhs, res.tau[:-1], rtol=0, atol=1e-9)


def _largest_component_rms_after_1s(res, f_id) -> float:
    sel = res.t >= 1.0
    return float(np.sqrt(np.mean((f_id - res.internal_force[sel]) ** 2, axis=0)).max())


# measured on this branch (docs/long_horizon.md, part 5): axes no worse than AFISMC and the
# internal-force error RMS after 1 s (largest component) [N]
TEN_SECOND = [("A", "none", 1.0), ("B", "linear", 2.0), ("B", "stribeck", 2.0),
              ("C5", "linear", 2.0)]  # fmt: skip


@pytest.mark.slow
@pytest.mark.parametrize(("letter", "friction", "force_bound"), TEN_SECOND)
def test_ten_seconds_against_afismc(letter: str, friction: str, force_bound: float) -> None:
    """Issue 12's targets over the paper's 10 s: pose RMS no worse than AFISMC's on at least
    5 of 6 axes; internal-force error RMS after 1 s <= 1 N in A, <= 2 N in B and C5."""
    out = {}
    for method in ("pismc", "afismc"):
        case = load_case(f"{letter}-{method}-{friction}")
        res = simulate_case(case)
        assert res.status == "ok", res.message
        out[method] = (np.sqrt(np.mean(pose_errors(res) ** 2, axis=0)), res, case)
    rms_p, res_p, case_p = out["pismc"]
    rms_a = out["afismc"][0]
    force = _largest_component_rms_after_1s(res_p, case_p.f_Id)
    print(letter, friction, "pismc", rms_p, "afismc", rms_a, "force", force)
    assert np.sum(rms_p <= rms_a) >= 5, (rms_p, rms_a)
    assert force <= force_bound
    assert res_p.loop_closure.max() <= 1e-9


def _internal_part(model, res, err: np.ndarray, k: int) -> np.ndarray:
    """The internal part (Eq. 17-19) of a stacked wrench error at sample ``k``'s geometry."""
    from spacecoop.dynamics.closed_chain_kernels import internal_force
    from spacecoop.dynamics.kinematics import end_effector_poses

    ee = end_effector_poses(model, _q_full(res)[k])
    pe = np.ascontiguousarray(ee[:, :3, 3])
    pt = np.ascontiguousarray((ee[0] @ model.grasps[0])[:3, 3])
    out = np.zeros((model.n_arms, 6))
    internal_force(np.ascontiguousarray(err.reshape(model.n_arms, 6)), pe, pt, out)
    return out.ravel()


@pytest.mark.slow
@pytest.mark.parametrize("name", ["LA-pismc-none", "LB-pismc-linear"])
def test_long_case_sixty_seconds(name: str) -> None:
    """The long-horizon targets, on 60 of the 300 s (AFISMC opens the loop at 18.5-18.7 s
    there): no divergence; pose RMS of the last 10-s window within 2x that of 1-11 s on every
    axis; |f_Id - f_I| RMS there <= 2 N (held: 0.2 N, 3x the measured); loop closure
    <= 1e-9 m throughout.

    The cases hold f_Id in the target frame (controller.internal_force.frame = "target"):
    with the inertial f_Id = (+-20, 0, ...) N the error grew ~0.15 N per 10 s (0.85 N at
    50-60 s, 4.3 N at 290-300 s, docs/long_horizon.md part 5) as the free base, and with it
    the grasp line, turned; against the turned reference it must stay at its 1-11 s level
    (tighter than the issue's 2 N). The error is internal (its non-internal part
    was the whole creep), asserted at every 500th sample against the reference used there.
    """
    case = load_case(name)
    res = simulate_case(case, 60.0)
    assert res.status == "ok", res.message
    model = compile_system(case.plant_system)
    wm = window_metrics(res, model, stride=100)
    early = window_metrics(res.truncated(11000), model, offset=1.0, stride=100)
    p1, pl = early.pose_rms[0], wm.pose_rms[-1]
    print(name, "1-11 s", p1, early.force_rms[0], "last", pl, wm.force_rms[-1])
    # per axis (the largest axis alone let a small one, z, grow unseen): measured last /
    # 1-11 s = 1.14, 0.93, 1.75, 1.00, 1.12, 1.10 (LA) and 1.18, 0.93, 1.48, 0.94, 1.12, 1.11
    # (LB), printed above
    assert np.all(pl <= 2.0 * p1), pl / p1
    # the target is 2 N; measured 0.064 N (LA) and 0.060 N (LB) at 50-60 s, where the
    # inertial reference gave 0.85 N: held at 3x
    assert wm.force_rms[-1] <= 0.2
    assert res.loop_closure.max() <= 1e-9
    f_id = np.asarray(res.reference["internal_force"], dtype=float)
    err = f_id - res.internal_force
    inner = [np.linalg.norm(_internal_part(model, res, err[k], k))
             for k in range(1000, res.n_samples, 500)]  # fmt: skip
    print(name, "internal part of the error, largest", max(inner))
    assert max(inner) <= 0.5
    # the projected s has no inconsistent part beyond round-off over the whole run (on the
    # controller's model, whose closure the law projects onto; LB's plant differs from it)
    cm = compile_system(case.controller_system)
    _, inc = inconsistent_norms(cm, _q_full(res), res.controller["s"], stride=5000)
    assert inc.max() < 1e-12 * np.abs(res.controller["s"]).max()


def test_pismc_cases_are_labelled_beside_the_paper_methods() -> None:
    """The beyond and long cases carry method "pismc", which the figures label (the report
    iterates over the methods a case has)."""
    from spacecoop.experiments.cases import case_names
    from spacecoop.experiments.viz.figures import method_label

    names = [n for n in case_names("beyond") if "-pismc-" in n]  # not tsismc's
    assert {"A-pismc-none", "B-pismc-linear", "B-pismc-stribeck", "C3-pismc-linear",
            "C5-pismc-linear"} <= set(names)  # fmt: skip
    for name in names + ["LA-pismc-none", "LB-pismc-linear"]:
        case = load_case(name)
        twin = load_case(name.replace("pismc", "afismc"))
        assert case.method == "pismc" and case.controller["kind"] == "pismc"
        # the same plant, reference, run settings and gains as the AFISMC twin
        for key in ("plant", "reference", "run"):
            assert getattr(case, key) == getattr(twin, key), (name, key)
        assert case.controller["gains"] == twin.controller["gains"]
        assert case.controller["internal_force"] == twin.controller["internal_force"]
    assert method_label("pismc-linear") == "TDE+PISMC (projected) linear"


def test_three_arms_projected_surface_and_basis() -> None:
    """Three arms (n = 18, r = 12 closure directions): the compiled basis (12 rows) spans the
    SVD's row space, so the projected s has no inconsistent part beyond round-off, and the
    law tracks (0.3 s of the helix; measured pose RMS 2-3e-7 m, 6e-7 rad)."""
    from test_three_arms import _three_arm_paper, three_arm_table

    from spacecoop.planning import initial_state, plan_joint_reference
    from spacecoop.sim import Plant

    system = _three_arm_paper()
    plant = Plant(system)
    ref = plan_joint_reference(system, np.arange(300) * DT)
    f_id = np.zeros(18)
    f_id[0], f_id[6] = 20.0, -20.0
    ctrl = PISMC.controller(system, ref, **three_arm_table(f_id))
    r = simulate(plant, ctrl, duration=0.3, x0=initial_state(plant.model, ref))
    assert r.status == "ok"
    s = r.controller["s"]
    _, inc = inconsistent_norms(plant.model, _q_full(r), s, stride=50)
    assert np.abs(s).max() > 1e-6
    assert inc.max() < 1e-12 * np.abs(s).max(), inc.max()
    rms = np.sqrt(np.mean(pose_errors(with_reference(r, ref, f_id)) ** 2, axis=0))
    print("3 arms pismc: pose RMS", rms)
    assert np.all(rms[:3] < 2e-6) and np.all(rms[3:] < 2.5e-6)
