"""TDE + task-space integral sliding mode (control/tsismc.py, issue 12).

* The compiled law's torque equals a numpy rebuild of one period from the logged signals and
  the recorded state (Eq. 17-19's J_te^{T+} built from its definition with Xi, not from the
  law's closed form), and that torque carries no internal force.
* The sliding variable is a task-space quantity: rebuilt from the *plant's* recorded target
  pose and twist alone it equals the logged s; after an initial joint-rate error the pose
  error and s decay.
* Over the paper's 10 s (slow): against AFISMC on A, B (linear, Stribeck) and C5, pose RMS
  no worse on >= 5 of 6 axes and the internal-force targets of issue 12.
* Long horizon (slow): LA/LB for 60 s (the 300-s figures are in docs/long_horizon.md).
"""

from __future__ import annotations

import numpy as np
import pytest
from _claims import held_text
from _helpers import long_run

from spacecoop.dynamics.closure import grasp_map
from spacecoop.dynamics.compiled import compile_system
from spacecoop.dynamics.kinematics import end_effector_poses, gjm, jacobians, target_pose
from spacecoop.experiments.analysis.metrics import pose_errors, quaternion_error_rotvec
from spacecoop.experiments.analysis.windows import window_metrics
from spacecoop.experiments.cases import load_case
from spacecoop.experiments.run.runner import simulate_case
from spacecoop.planning import perturbed_start
from spacecoop.sim.kernels import rot_to_quat

DT = 1e-3


def _xi_pinv(Jte: np.ndarray) -> np.ndarray:
    """J_te^{T+} = Xi J_te (J_te^T Xi J_te)^-1 of Eq. 17-19, Xi = blockdiag(Theta, ...)."""
    m = Jte.shape[0] // 6
    theta = np.block([[np.zeros((3, 3)), np.eye(3)], [np.eye(3), np.zeros((3, 3))]])
    Xi = np.kron(np.eye(m), theta)
    return Xi @ Jte @ np.linalg.inv(Jte.T @ Xi @ Jte)


def _target_twist(model, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Target twist [v of its origin; w] from arm 1's end-effector twist (Eq. 8)."""
    Jo, Jm = jacobians(model, q)
    ve = Jo[0] @ v[:6] + Jm[0] @ v[6:]
    pe = end_effector_poses(model, q)[0, :3, 3]
    pt = target_pose(model, q)[:3, 3]
    return np.concatenate([ve[:3] + np.cross(ve[3:], pt - pe), ve[3:]])


def _rebuild_s(e: np.ndarray, ed: np.ndarray, k1: np.ndarray, k2: np.ndarray) -> np.ndarray:
    """Eq. 29 on the task axes from error series (trapezoidal integral), s(0) = 0."""
    ie = np.concatenate([np.zeros((1, 6)), np.cumsum(0.5 * DT * (e[1:] + e[:-1]), axis=0)])
    return (ed - ed[0]) + k1 * (e - e[0]) + k2 * ie


def _run(name: str, duration: float, rate_error: np.ndarray | None = None):
    case = load_case(name)
    built = case.build(duration)
    if rate_error is not None:
        plant, _, _, x0, kw = built
        kw["x0"] = perturbed_start(plant.model, x0, rate_error)
    return case, built, simulate_case(case, built=built)


def test_compiled_law_matches_a_numpy_rebuild() -> None:
    """tau_p of B-tsismc-linear (controller model != plant) at a warm-start sample and three
    later ones, rebuilt from the recorded state and the previous sample's logged tau_p."""
    case, (plant, ctl, ref, _, _), res = _run("B-tsismc-linear", 0.3)
    assert res.status == "ok"
    law = ctl._law
    cm = law.model
    p = law.bundle.params
    L = res.controller
    hbar = p.hbar
    for k in (0, 1, 137, 299):
        q = np.concatenate([res.base_position[k], res.base_quaternion[k], res.q[k]])
        v = np.concatenate([res.base_twist[k], res.qd[k]])
        T = target_pose(cm, q)
        qt = np.empty(4)
        rot_to_quat(np.ascontiguousarray(T[:3, :3]), qt)
        e = np.concatenate([
            ref.target_position[k] - T[:3, 3],
            quaternion_error_rotvec(ref.target_quaternion[k : k + 1], qt[None])[0],
        ])  # fmt: skip
        np.testing.assert_allclose(L["e"][k], e, rtol=0, atol=1e-13, err_msg=f"e, k={k}")
        ed = _target_twist(cm, ref.configuration(k), ref.velocity(k)) - _target_twist(cm, q, v)
        y = L["s"][k] / p.phi
        a = p.k1 * ed + p.k2 * e + p.g * np.clip(y, -1.0, 1.0)
        Jg = gjm(cm, q)["Jg"]
        Jte = grasp_map(cm, q)
        qdd = ref.qdd[k] + np.linalg.solve(Jg, Jte @ a)
        if k == 0:
            nhat = law.ref.tau_ff[0] - hbar * ref.qdd[0]
        else:  # Eq. 25, delta = 1: the torque of the previous period and what it produced
            nhat = L["tau_p"][k - 1] - hbar * (res.qd[k] - res.qd[k - 1]) / DT
        np.testing.assert_allclose(L["N_hat"][k], nhat, rtol=1e-9, atol=1e-9)
        f = np.linalg.solve(Jg.T, hbar * qdd + nhat)
        F = Jte.T @ f
        fe = _xi_pinv(Jte) @ F
        tau = Jg.T @ fe
        np.testing.assert_allclose(L["F"][k], F, rtol=1e-9, atol=1e-9, err_msg=f"F, k={k}")
        np.testing.assert_allclose(L["tau_p"][k], tau, rtol=1e-9, atol=1e-9, err_msg=f"k={k}")
        # the torque asks the grasp for no internal force (Eq. 17-19 split of J_g^-T tau_p)
        w = np.linalg.solve(Jg.T, L["tau_p"][k])
        internal = w - _xi_pinv(Jte) @ (Jte.T @ w)
        assert np.linalg.norm(internal) < 1e-9 * np.linalg.norm(w)
        print(f"k={k}: |tau_p| = {np.linalg.norm(tau):.4g} N m, |e| = {np.linalg.norm(e):.2e}")


def test_sliding_variable_is_the_task_space_one_and_decays() -> None:
    """s rebuilt from the plant's recorded target pose and twist (nothing of the controller)
    equals the logged s; after a joint-rate error at t = 0 (up to 0.01 rad/s) s decays and the
    pose error follows the surface's own dynamics (Eq. 29 with s = 0) back to zero."""
    err = 0.01 * np.sin(np.arange(1.0, 13.0))
    case, (plant, ctl, ref, _, _), res = _run("A-tsismc-none", 2.0, err)
    assert res.status == "ok"
    p = ctl._law.bundle.params
    s = res.controller["s"]
    assert s.shape == (res.n_samples, 6)
    e = pose_errors(res)
    model = compile_system(case.controller_system)
    vd = np.array([_target_twist(model, ref.configuration(k), ref.velocity(k))
                   for k in range(res.n_samples)])  # fmt: skip
    ed = vd - res.target_twist
    s_plant = _rebuild_s(e, ed, p.k1, p.k2)
    scale = np.abs(s).max()
    np.testing.assert_allclose(s, s_plant, rtol=0, atol=1e-9 * scale)
    # on the surface (s = 0) e obeys e'' + K1 e' + K2 e = 0 from e(0) = 0, e'(0) = ed[0]:
    # e(t) = ed[0] g(t), g = (exp(l1 t) - exp(l2 t)) / (l1 - l2), l the roots (K1 = 20, K2 = 25)
    k1, k2 = p.k1[0], p.k2[0]
    assert np.all(p.k1 == k1) and np.all(p.k2 == k2)
    l1, l2 = np.roots([1.0, k1, k2])
    g = (np.exp(l1 * res.t) - np.exp(l2 * res.t)) / (l1 - l2)
    pred = ed[0] * g[:, None]
    ne, ns = np.linalg.norm(e, axis=1), np.linalg.norm(s, axis=1)
    dev = np.linalg.norm(e - pred, axis=1).max() / ne.max()
    k_peak = int(np.argmax(ne))
    print(f"|e| peak {ne.max():.2e} at {res.t[k_peak]:.3f} s, at 2 s {ne[-1]:.2e}; largest "
          f"departure from the surface's e(t) {dev:.2%}; |s| peak {ns.max():.2e}, at 2 s "
          f"{ns[-1]:.2e}")  # fmt: skip
    assert ne.max() > 1e-4
    assert dev < 0.05  # measured 1.7 %
    assert ne[-1] < 0.1 * ne.max()  # the slow root, l = -1.34 1/s, predicts 0.091
    # s stays deep inside the boundary layer and falls with the error that drives it (the
    # O(|e|) rest of the linearisation; measured: peak 2.4 % of Phi, 2 s: 24 % of the peak)
    assert np.all(np.abs(s).max(axis=0) < 0.1 * p.phi)
    assert ns[-1] < 0.5 * ns.max()


def test_tsismc_gains_are_checked() -> None:
    """Task-space gains are 6 per case file key; bad values name the key."""
    case = load_case("A-tsismc-none")
    with pytest.raises(ValueError, match=r"controller\.gains\.K1: 12 values; want .* list of 6"):
        case.derive({"controller.gains.K1": [20.0] * 12})
    with pytest.raises(ValueError, match="Phi"):
        case.derive({"controller.gains.Phi": [0.0] * 6}).build(0.01)
    with pytest.raises(ValueError, match="estimator"):
        case.derive({"controller.estimator": "position"}).build(0.01)
    with pytest.raises(ValueError, match="Lambda1"):
        case.derive({"controller.gains.Lambda1": [1.0] * 6}).build(0.01)


def _rms_after(res, t0: float = 1.0) -> float:
    ef = np.asarray(res.reference["internal_force"]) - res.internal_force
    return float(np.sqrt(np.mean(ef[res.t >= t0] ** 2, axis=0)).max())


@pytest.mark.slow
@pytest.mark.parametrize(
    ("case", "force_max"),
    [("A-{}-none", 1.0), ("B-{}-linear", 2.0), ("B-{}-stribeck", 2.0), ("C5-{}-linear", 2.0)],
)
def test_ten_seconds_against_afismc(case: str, force_max: float) -> None:
    """Issue 12's 10-s targets: pose RMS no worse than AFISMC's on >= 5 of 6 axes, and the
    internal-force error RMS after 1 s (largest component) <= 1 N in A, 2 N in B and C5.
    Measured (this code): 6 of 6 axes better in all four, 2.5-14x; 0.23, 0.22, 0.75, 0.13 N."""
    ours = simulate_case(load_case(case.format("tsismc")))
    theirs = simulate_case(load_case(case.format("afismc")))
    assert ours.status == "ok"
    r_ours = np.sqrt(np.mean(pose_errors(ours) ** 2, axis=0))
    r_theirs = np.sqrt(np.mean(pose_errors(theirs) ** 2, axis=0))
    print(case, "tsismc", r_ours, "afismc", r_theirs, "f_I err", _rms_after(ours))
    assert np.sum(r_ours <= r_theirs) >= 5
    assert _rms_after(ours) <= force_max


@pytest.mark.slow
@pytest.mark.parametrize("name", ["LA-tsismc-none", "LB-tsismc-linear"])
def test_long_horizon_60_s(name: str) -> None:
    """60 s of the 300-s cases (the whole 300 s is too long for make test; its windows are in
    docs/long_horizon.md): no divergence, loop closure <= 1e-9 m, pose RMS of the last 10-s
    window within 2x that of 1-11 s (per axis), internal-force error RMS there <= 2 N."""
    case = load_case(name)
    res = simulate_case(case, 60.0)
    assert res.status == "ok", res.message
    assert res.loop_closure.max() <= 1e-9
    model = compile_system(case.plant_system)
    wm = window_metrics(res, model, stride=100)
    early = window_metrics(res.truncated(11000), model, stride=100, offset=1.0)
    ratio = wm.pose_rms[-1] / early.pose_rms[0]
    print(name, "last/1-11 s per axis", ratio, "force RMS last", wm.force_rms[-1])
    assert np.all(ratio <= 2.0)
    assert wm.force_rms[-1] <= 2.0


#: Per-axis ratio range of each 300-s run, for the sentence both runs make up.
ranges: dict[str, list[float]] = {}


@pytest.mark.slow
@pytest.mark.long  # two 300-s runs: make test-long (conftest: SPACECOOP_LONG_TESTS=1)
@pytest.mark.parametrize("name", ["LA-tsismc-none", "LB-tsismc-linear"])
def test_three_hundred_seconds(name: str, tmp_path) -> None:
    """The 300-s figures of docs/long_horizon.md, part 6 (after the target-frame reference):
    no divergence; loop closure <= 2.21e-11 m (held: 7e-11 m, 3x); the internal-force error
    RMS flat at 0.428 / 0.429 N (LA) and 0.399 / 0.399 N (LB) in the 1-11 s and last windows
    (held: every 10-s window after the first second within 0.35-0.5 N); the pose RMS per axis
    of the last window over the first 0.94-1.16 (LA) and 0.93-1.15 (LB) (held: 0.85-1.2 on
    every axis, and the range as docs/claims.toml states it)."""
    _, wm, early, loops = long_run(name, tmp_path)
    ratio = wm.pose_rms[-1] / wm.pose_rms[0]
    print(name, "last / first per axis", ratio, "force", early.force_rms, "loops", loops)
    assert wm.divergence_time is None
    assert loops <= 7e-11
    assert np.all((early.force_rms >= 0.35) & (early.force_rms <= 0.5)), early.force_rms
    assert np.all((ratio >= 0.85) & (ratio <= 1.2)), ratio
    ranges[name] = [float(ratio.min()), float(ratio.max())]
    if len(ranges) == 2:  # both runs (one module, one worker): the docs' sentence
        held_text("tsismc_300s_pose_ratio", [ranges["LA-tsismc-none"], ranges["LB-tsismc-linear"]])
