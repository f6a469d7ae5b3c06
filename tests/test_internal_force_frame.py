"""The frame of the internal-force reference (``controller.internal_force.frame``, issue 12).

* "target": the reference the compiled loop used at each sample (logged, and stored as the
  result's ``reference/internal_force``) equals a numpy rebuild from the logged target pose,
  ``blockdiag(R_t(t) R_t(0)^T) f_Id``, and it stays internal at every sample's geometry.
* "inertial" (the default, the paper's runs): the explicit key changes nothing, bit for bit,
  and nothing extra is logged.
* Validation: a bad frame, a target frame with the loop off, a non-internal f_Id (the check
  at t = 0 still applies).
"""

from __future__ import annotations

import numpy as np
import pytest
from _helpers import quat_to_rot

from spacecoop.dynamics import end_effector_poses
from spacecoop.dynamics.closed_chain import internal_part
from spacecoop.dynamics.compiled import compile_system
from spacecoop.experiments.cases import load_case
from spacecoop.experiments.run.runner import RESULT_FILE, run_case, simulate_case
from spacecoop.sim.result import SimulationResult


def _rebuilt(res: SimulationResult, f0: np.ndarray) -> np.ndarray:
    R0 = quat_to_rot(res.target_quaternion[0])
    out = np.empty((res.n_samples, f0.size))
    for k in range(res.n_samples):
        Q = quat_to_rot(res.target_quaternion[k]) @ R0.T
        out[k] = (Q @ f0.reshape(-1, 3).T).T.ravel()  # each arm's force, then its moment
    return out


def test_target_frame_reference_is_the_target_turn() -> None:
    """5 s of LA-pismc-none (frame = "target"; plant and controller model are the same
    system, so the measured target attitude is the result's): the reference used per sample
    is the numpy rebuild from the logged target quaternions, it turns measurably (the free
    base turns), it stays internal at the sample's geometry (Eq. 17-19) and the PI holds
    the squeeze along the grasp line."""
    case = load_case("LA-pismc-none")
    assert case.f_Id_frame == "target"
    res = simulate_case(case, 5.0)
    assert res.status == "ok", res.message
    f0 = case.f_Id
    used = res.reference["internal_force"]
    np.testing.assert_array_equal(used, res.controller["f_Id"])
    np.testing.assert_array_equal(used[0], f0)
    expected = _rebuilt(res, f0)
    np.testing.assert_allclose(used, expected, rtol=0, atol=1e-11 * np.abs(f0).max())
    # the turn is not negligible: 0.13 N off inertial x after 5 s (measured), >> round-off
    assert np.abs(used[-1] - f0).max() > 0.05
    cm = compile_system(case.plant_system)
    q_full = np.concatenate([res.base_position, res.base_quaternion, res.q], axis=1)
    for k in range(0, res.n_samples, 1000):
        pe = np.array([T[:3, 3] for T in end_effector_poses(cm, q_full[k])])
        inner = internal_part(used[k].reshape(-1, 6), pe, res.target_position[k]).ravel()
        np.testing.assert_allclose(inner, used[k], rtol=0, atol=1e-9)
    # the error against the turned reference stays at the level of the first second
    err = np.linalg.norm(used - res.internal_force, axis=1)
    assert np.sqrt(np.mean(err[res.t >= 4.0] ** 2)) <= 0.5


def test_run_folder_stores_the_reference_used(tmp_path) -> None:
    """The streamed result file (run_case) holds the per-sample reference from the log."""
    case = load_case("LB-pismc-linear")
    run_case(case, tmp_path, duration=0.5)
    res = SimulationResult.load(tmp_path / case.run_name / RESULT_FILE)
    used = res.reference["internal_force"]
    assert used.shape == (res.n_samples, 12)
    np.testing.assert_array_equal(used, res.controller["f_Id"])
    np.testing.assert_array_equal(used[0], case.f_Id)
    assert np.abs(used[-1] - used[0]).max() > 0.0  # it turned (a little, in 0.5 s)
    assert res.units["reference/internal_force"] == "N, N m"


def test_inertial_frame_is_unchanged_bit_for_bit() -> None:
    """The default and an explicit "inertial" give the same run to the bit, with a constant
    reference and no extra log; "target" on the same case differs (the reference turned)."""
    case = load_case("A-pismc-none")
    assert case.f_Id_frame == "inertial"
    a = simulate_case(case, 0.3)
    b = simulate_case(case.derive({"controller.internal_force.frame": "inertial"}), 0.3)
    for name in ("q", "qd", "tau", "internal_force", "base_quaternion"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert "f_Id" not in a.controller and "f_Id" not in b.controller
    np.testing.assert_array_equal(a.reference["internal_force"],
                                  np.tile(case.f_Id, (a.n_samples, 1)))  # fmt: skip
    c = simulate_case(case.derive({"controller.internal_force.frame": "target"}), 0.3)
    assert not np.array_equal(a.tau, c.tau)
    np.testing.assert_array_equal(c.reference["internal_force"][0], case.f_Id)


@pytest.mark.parametrize(
    ("changes", "words"),
    [
        ({"controller.internal_force.frame": "body"},
         ["controller.internal_force.frame", "'inertial'", "'target'", "'body'"]),
        ({"controller.internal_force.frame": "target", "controller.internal_force.mode": "off"},
         ["controller.internal_force.frame", "'off'"]),
        ({"controller.internal_force.frame": "target",
          "controller.internal_force.f_Id": [20, 0, 0, 0, 0, 0, -10, 0, 0, 0, 0, 0]},
         ["controller.internal_force.f_Id", "not an internal force", "initial configuration"]),
    ],
)  # fmt: skip
def test_frame_validation(changes: dict, words: list[str]) -> None:
    case = load_case("LA-pismc-none")
    with pytest.raises(ValueError) as info:
        case.derive(changes).build(0.01)
    msg = str(info.value)
    assert msg.startswith(str(case.source)), msg
    for w in words:
        assert w in msg, msg
