"""Joint friction (paper Eq. 52a, 52b) and disturbance (Eq. 53) torques, alone and in the plant.

The kernels are called directly (they are numba functions taking numpy arrays) and compared
with the equations evaluated by hand; then the plant is checked to apply them as Eq. 20 says
(``tau - tau_f(theta_dot) - tau_d(t)``), friction to dissipate energy and the disturbance,
like every joint torque, to leave the momentum unchanged.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_plant import (
    LOOP_M,
    ConstantTorque,
    joint_momentum_scale,
    kinetic_energy,
    momentum_drift,
    moving_state,
    states,
)

from spacecoop.control import JointPD, ZeroTorque
from spacecoop.dynamics.closed_chain import closed_chain_dynamics
from spacecoop.model.system import System
from spacecoop.sim import (
    LinearFriction,
    NoFriction,
    Plant,
    SinusoidalDisturbance,
    StribeckFriction,
    simulate,
)
from spacecoop.sim.kernels import disturbance_torque, friction_torque

# Paper Section 4.2 (after its ref. [44]): Eq. 52b constants.
FV, FC, FCS, ALPHA, BETA = 0.00986, 0.743, 3.99, 3.24, 0.799
N = 12  # joints of the paper system


def eq52b(w: float) -> float:
    """``f_v w + (f_c + f_cs sech(beta w)) tanh(alpha w)``, by hand."""
    return FV * w + (FC + FCS / math.cosh(BETA * w)) * math.tanh(ALPHA * w)


def friction(fr, qd: np.ndarray) -> np.ndarray:
    kind, fp = fr.pack(qd.size)
    out = np.full(qd.size, np.nan)
    friction_torque(kind, fp, np.ascontiguousarray(qd, dtype=float), out)
    return out


def disturbance(d: SinusoidalDisturbance, t: float, n: int = N) -> np.ndarray:
    amp, w, ph = d.pack(n)
    out = np.full(n, np.nan)
    disturbance_torque(t, amp, w, ph, out)
    return out


# ----------------------------------------------------------------------------- friction


def test_stribeck_packs_paper_constants() -> None:
    kind, fp = StribeckFriction().pack(N)
    assert kind == 2 and fp.shape == (N, 5)
    np.testing.assert_array_equal(fp, np.tile([FV, FC, FCS, ALPHA, BETA], (N, 1)))


def test_stribeck_matches_eq52b() -> None:
    qd = np.array([-3.0, -1.0, -0.5, -0.05, -1e-4, 0.0, 1e-4, 0.05, 0.1, 0.5, 1.0, 2.0])
    got = friction(StribeckFriction(), qd)
    np.testing.assert_allclose(got, [eq52b(w) for w in qd], rtol=1e-14, atol=1e-16)
    # Literal values (Eq. 52b at the paper's constants, worked out once to 12 digits):
    # w = 1: 0.00986 + (0.743 + 3.99 / cosh 0.799) tanh 3.24 = 3.72674402458.
    np.testing.assert_allclose(
        got[[10, 8, 11, 2]], [3.72674402458, 1.47900208036, 2.31359789533, -4.10515812328],
        rtol=1e-11,
    )  # fmt: skip


def test_stribeck_continuous_and_odd_at_zero() -> None:
    w = np.logspace(-12, 1, 60)
    pos, neg = friction(StribeckFriction(), w), friction(StribeckFriction(), -w)
    np.testing.assert_array_equal(neg, -pos)  # odd: tau_f(-w) = -tau_f(w)
    assert friction(StribeckFriction(), np.zeros(3)).tolist() == [0.0, 0.0, 0.0]
    # Continuous through zero (tanh replaces sign): the slope at 0 is f_v + (f_c + f_cs) alpha
    # = 15.34478 N m s/rad, so tau_f(w) -> 0 linearly.
    slope = FV + (FC + FCS) * ALPHA
    small = w < 1e-6
    np.testing.assert_allclose(pos[small] / w[small], slope, rtol=1e-10)
    # Dissipative everywhere: tau_f(w) w > 0 for w != 0 (the plant loses tau_f . theta_dot).
    assert np.all(pos * w > 0)


def test_linear_and_none_match_eq52a() -> None:
    qd = np.linspace(-2.0, 2.0, N)
    np.testing.assert_array_equal(friction(LinearFriction(), qd), 0.1 * qd)  # paper: c = 0.1
    c = tuple(0.01 * (j + 1) for j in range(N))
    np.testing.assert_allclose(friction(LinearFriction(c), qd), np.array(c) * qd, rtol=1e-15)
    np.testing.assert_array_equal(friction(NoFriction(), qd), np.zeros(N))


# ----------------------------------------------------------------------------- disturbance


def test_paper_disturbance_parameters() -> None:
    d = SinusoidalDisturbance.paper()
    assert d.amplitudes == (0.03, 0.03, 0.03, 0.02, 0.02, 0.02) * 2
    assert d.frequencies == (2 * math.pi, 0.5 * math.pi)
    amp, w, ph = d.pack(N)
    np.testing.assert_array_equal(ph, [0.0, 0.0])
    assert SinusoidalDisturbance.paper(n_arms=1).amplitudes == (0.03,) * 3 + (0.02,) * 3
    assert len(SinusoidalDisturbance.paper(n_arms=3).amplitudes) == 18
    assert not np.any(disturbance(SinusoidalDisturbance(), 0.7))  # default: none


@pytest.mark.parametrize(
    "t, s",
    [
        (0.0, 0.0),
        (0.25, 1.0 + math.sin(math.pi / 8)),  # sin(pi/2) + sin(pi/8)
        (0.5, math.sqrt(0.5)),  # sin(pi) + sin(pi/4)
        (1.0, 1.0),  # sin(2 pi) + sin(pi/2)
        (3.0, -1.0),  # sin(6 pi) + sin(3 pi/2)
        (1.7, math.sin(3.4 * math.pi) + math.sin(0.85 * math.pi)),
    ],
)
def test_paper_disturbance_eq53(t: float, s: float) -> None:
    # Eq. 53: tau_d = A_j (sin(2 pi t) + sin(0.5 pi t)), A = 0.03 (joints 1-3), 0.02 (4-6).
    d = SinusoidalDisturbance.paper()
    want = np.array([0.03, 0.03, 0.03, 0.02, 0.02, 0.02] * 2) * s
    np.testing.assert_allclose(disturbance(d, t), want, rtol=1e-13, atol=1e-17)
    np.testing.assert_allclose(d.torque(t, N), want, rtol=1e-13, atol=1e-17)


def test_disturbance_phases() -> None:
    d = SinusoidalDisturbance(amplitudes=(2.0,) * N, frequencies=(1.0, 3.0), phases=(0.5, -1.0))
    t = 0.3
    np.testing.assert_allclose(
        disturbance(d, t), 2.0 * (math.sin(t + 0.5) + math.sin(3 * t - 1.0)), rtol=1e-14
    )


# ----------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: LinearFriction(coefficient=-0.1).pack(N), "LinearFriction.coefficient"),
        (lambda: LinearFriction(coefficient=np.nan).pack(N), "LinearFriction.coefficient"),
        (lambda: LinearFriction(coefficient=(0.1,) * 11 + (-1.0,)).pack(N), "coefficient"),
        (lambda: StribeckFriction(fc=-0.743).pack(N), "StribeckFriction.fc"),
        (lambda: StribeckFriction(fcs=np.nan).pack(N), "StribeckFriction.fcs"),
        (lambda: StribeckFriction(alpha=np.inf).pack(N), "StribeckFriction.alpha"),
        (lambda: StribeckFriction(beta=-0.8).pack(N), "StribeckFriction.beta"),
        (lambda: StribeckFriction(fv=-1e-3).pack(N), "StribeckFriction.fv"),
        (lambda: SinusoidalDisturbance(amplitudes=(np.nan,)), "SinusoidalDisturbance.amplitudes"),
        (lambda: SinusoidalDisturbance(frequencies=(np.inf,)), "SinusoidalDisturbance.frequen"),
        (lambda: SinusoidalDisturbance(phases=(np.nan,)), "SinusoidalDisturbance.phases"),
        (
            lambda: SinusoidalDisturbance(frequencies=(1.0, 2.0), phases=(0.0,)),
            "SinusoidalDisturbance.phases",
        ),
        (lambda: SinusoidalDisturbance.paper(n_arms=1).pack(N), "SinusoidalDisturbance.amplit"),
    ],
)
def test_invalid_inputs_name_the_field(make, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        make()


def test_wrong_length_coefficients_name_the_field() -> None:
    with pytest.raises(ValueError, match="LinearFriction.coefficient"):
        LinearFriction(coefficient=(0.1, 0.2)).pack(N)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"friction": LinearFriction(coefficient=-0.1)}, "LinearFriction.coefficient"),
        ({"disturbance": SinusoidalDisturbance.paper(n_arms=1)}, "amplitudes"),
    ],
)
def test_invalid_forces_are_refused_by_simulate(system: System, kwargs, match: str) -> None:
    # Friction and disturbance are validated when the Plant is built (before any run).
    with pytest.raises(ValueError, match=match):
        simulate(Plant(system, **kwargs), ZeroTorque(), duration=0.01)


# ----------------------------------------------------------------------------- in the plant


def test_plant_applies_eq20_signs(system: System) -> None:
    # Eq. 20: the plant is driven by tau - tau_f(theta_dot) - tau_d(t). The wrenches of sample
    # 0 come from the derivative at x0, so they must equal the closed-chain solution under
    # those generalized forces (and not under + tau_f or + tau_d).
    d = SinusoidalDisturbance(amplitudes=(0.5,) * N, frequencies=(1.0, 2.0), phases=(1.0, 0.3))
    plant = Plant(system, friction=StribeckFriction(), disturbance=d)
    model = plant.model
    x0 = moving_state(model, seed=3, joint_scale=0.3, base_scale=0.01)
    q, v = x0[: model.nq], x0[model.nq :]
    r = simulate(plant, ZeroTorque(), duration=0.002, x0=x0)
    tau_f = np.array([eq52b(w) for w in v[6:]])
    tau_d = 0.5 * (math.sin(1.0) + math.sin(0.3))

    def wrenches(joint_torque: np.ndarray) -> np.ndarray:
        g = np.concatenate([np.zeros(6), joint_torque])
        return closed_chain_dynamics(model, q, v, g, baumgarte=plant.baumgarte).wrenches

    want = wrenches(-tau_f - tau_d)
    np.testing.assert_allclose(r.ee_wrench[0], want, rtol=0, atol=1e-12 * np.abs(want).max())
    for wrong in (tau_f - tau_d, -tau_f + tau_d, np.zeros(N)):
        assert np.abs(wrenches(wrong) - want).max() > 1e-3


def test_constant_disturbance_is_a_negative_joint_torque(system: System) -> None:
    # A disturbance of frequency 0 and phase pi/2 is the constant A_j; by Eq. 20 it acts as
    # the joint torque -A_j, here over a whole run (every integrator stage).
    a = 0.02
    d = SinusoidalDisturbance(amplitudes=(a,) * N, frequencies=(0.0,), phases=(math.pi / 2,))
    r1 = simulate(Plant(system, disturbance=d), ZeroTorque(), duration=0.5)
    r2 = simulate(Plant(system), ConstantTorque(-a), duration=0.5, compiled=False)
    assert np.abs(r1.qd).max() > 1e-3
    for name in ("q", "qd", "base_twist", "ee_wrench", "momentum"):
        x, y = getattr(r1, name), getattr(r2, name)
        assert np.abs(x - y).max() <= 1e-12 * max(1.0, np.abs(y).max()), name


@pytest.mark.parametrize(
    "fr", [LinearFriction(0.1), StribeckFriction()], ids=["linear", "stribeck"]
)
def test_friction_dissipates_energy(system: System, fr) -> None:
    # No control, no disturbance: dT/dt = -tau_f(theta_dot) . theta_dot <= 0 (the constraint
    # forces do no work on loop-consistent velocities), so the kinetic energy falls at every
    # sample, at the rate the friction power gives.
    plant = Plant(system, friction=fr)
    model = plant.model
    x0 = moving_state(model, seed=0, joint_scale=0.3, base_scale=0.01)
    dt = 1e-3
    r = simulate(plant, ZeroTorque(), duration=2.0, dt_control=dt, x0=x0)
    Q, V = states(r)
    energy = np.array([kinetic_energy(model, Q[k], V[k]) for k in range(r.n_samples)])
    power = np.array([friction(fr, qd) @ qd for qd in r.qd])
    assert np.all(power > 0)
    assert np.all(np.diff(energy) < 0)  # strictly monotone decrease
    assert energy[-1] < 0.9 * energy[0]
    # Power balance dT/dt = -P_f, by 4th-order central differences (Stribeck friction damps
    # the light joints within ~20 ms, too fast for the 2nd-order difference at 1 ms).
    rate = (energy[:-4] - 8 * energy[1:-3] + 8 * energy[3:-1] - energy[4:]) / (12 * dt)
    np.testing.assert_allclose(rate, -power[2:-2], rtol=0, atol=1e-5 * power.max())


@pytest.mark.parametrize(
    "friction_, dt_integrator, max_drift",
    [
        # momentum drift measured 2.9e-13, 2.6e-13 and 1.2e-11 (RK4 truncation, above): 100x
        (NoFriction(), 1e-3, 3e-11),
        (LinearFriction(), 1e-3, 3e-11),
        (StribeckFriction(), 2.5e-4, 1.2e-9),
    ],
    ids=["none", "linear", "stribeck"],
)
def test_disturbance_and_friction_conserve_momentum(
    system: System, friction_, dt_integrator: float, max_drift: float
) -> None:
    # Friction and disturbance are joint torques (Eq. 20): internal, in equal and opposite
    # pairs on the two bodies of each joint, so the momentum stays zero (see test_plant).
    #
    # Stribeck at dt_integrator = 1 ms drifts by 3.4e-9 of the exchanged momentum (1e-10
    # absolute in 5 s), then 2.0e-10 at 0.5 ms and 1.2e-11 at 0.25 ms: a 16x fall per halving,
    # so RK4 truncation error, not a non-internal force (RK4 does not keep the quadratic
    # invariant r x p exactly). The cause is the steep friction at low speed, slope
    # (f_c + f_cs) alpha = 15.3 N m s/rad on the light wrist joints; the PD run has small
    # joint rates, where Eq. 52b is steepest. Linear friction and the disturbance alone drift
    # by ~3e-13.
    posture = tuple(system.q0 + 0.05)
    plant = Plant(system, friction=friction_, disturbance=SinusoidalDisturbance.paper())
    r = simulate(plant, JointPD(posture=posture), duration=5.0, dt_integrator=dt_integrator)
    base = simulate(Plant(system), JointPD(posture=posture), duration=5.0)
    assert np.abs(r.q - base.q).max() > 1e-4  # the forces did act
    scale = joint_momentum_scale(plant.model, r)
    assert scale > 1e-2
    rel = momentum_drift(r) / scale
    print(f"\nmomentum drift {rel:.2e} of {scale:.3g}, loops {r.loop_closure.max():.2e} m")
    assert rel <= max_drift
    assert r.loop_closure.max() <= LOOP_M
