"""The per-call API (:mod:`spacecoop.dynamics.percall`): errors, debug checks, closed chain.

Its results against Pinocchio are in ``test_dynamics_pinocchio.py``; here: the
articulated-body forward dynamics against the mass-matrix route (CRBA + L^T L solve, an
independent algorithm on the same model), the closed-chain call against the typed
:func:`closed_chain_dynamics`, and the errors of bad arguments.
"""

from __future__ import annotations

import numpy as np
import pytest
from _helpers import rel_err
from _systems import random_state, random_system

from spacecoop.dynamics import compile_system, entry, percall
from spacecoop.dynamics.closed_chain import closed_chain_dynamics


@pytest.fixture(scope="module")
def model(system):
    return compile_system(system, target=True)


@pytest.fixture()
def debug():
    percall.set_debug(True)
    yield
    percall.set_debug(False)


def test_aba_agrees_with_the_mass_matrix_route() -> None:
    # two algorithms, one model: round-off only (measured 6.4e-14 relative at most over these
    # 40 states, printing max(rel_err) of this loop); the bound is ~80x that
    rng = np.random.default_rng(11)
    for convention in ("modified", "standard"):
        model = compile_system(random_system(rng, 3, (6, 4, 7), convention, target=True))
        data = percall.create_data(model)
        ws = model.new_workspace()
        out = np.empty(model.nv)
        for _ in range(20):
            q, v = random_state(rng, model.nq, model.nv)
            tau = rng.normal(size=model.nv)
            assert entry.forward_dynamics_entry(model.mf, model.mi, q, v, tau, out, ws)
            assert rel_err(percall.forward_dynamics(model, data, q, v, tau), out) <= 5e-12


def test_closed_chain_call_equals_the_typed_one(model) -> None:
    rng = np.random.default_rng(3)
    data = percall.create_data(model)
    for _ in range(5):
        q, v = random_state(rng, model.nq, model.nv)
        tau = rng.normal(size=model.nv)
        ref = closed_chain_dynamics(model, q, v, tau)
        a = percall.closed_chain_acceleration(model, data, q, v, tau)
        assert np.array_equal(a, ref.nu_dot)
        assert np.array_equal(data.WI, ref.internal)
        assert np.array_equal(data.W, ref.wrenches)
        assert np.array_equal(data.lam, ref.loop_forces)


def test_outputs_are_views_of_data(model) -> None:
    data = percall.create_data(model)
    q = model.initial_configuration()
    v = np.zeros(model.nv)
    tau = np.ones(model.nv)
    a = percall.forward_dynamics(model, data, q, v, tau)
    assert a is data.ddq and np.any(a != 0.0)
    assert percall.mass_matrix(model, data, q) is data.M


def test_wrong_lengths_are_refused_on_the_hot_path(model) -> None:
    data = percall.create_data(model)
    q = model.initial_configuration()
    v = np.zeros(model.nv)
    with pytest.raises(ValueError, match=f"q must have length {model.nq}"):
        percall.forward_dynamics(model, data, q[:-1], v, v)
    with pytest.raises(ValueError, match=f"v must have length {model.nv}"):
        percall.bias(model, data, q, v[:-1])
    with pytest.raises(ValueError, match=f"tau must have length {model.nv}"):
        percall.forward_dynamics(model, data, q, v, np.zeros(model.nv + 1))


def test_validate_names_the_bad_argument(model, system, debug) -> None:
    data = percall.create_data(model)
    other = compile_system(system, target=False)
    q = model.initial_configuration()
    v = np.zeros(model.nv)
    with pytest.raises(ValueError, match="data must come from create_data"):
        percall.forward_dynamics(other, data, q, v, v)
    with pytest.raises(ValueError, match="q must be a float64 array"):
        percall.mass_matrix(model, data, q.astype(np.float32))
    bad = v.copy()
    bad[2] = np.nan
    with pytest.raises(ValueError, match="tau must be finite"):
        percall.forward_dynamics(model, data, q, v, bad)
    q0 = q.copy()
    q0[3:7] = 0.0
    with pytest.raises(ValueError, match="quaternion"):
        percall.gjm(model, data, q0)
    with pytest.raises(ValueError, match="v must be a numpy array"):
        percall.bias(model, data, q, list(v))


def test_one_model_any_number_of_threads(model) -> None:
    """README, "per call": the compiled model is constant and shared; each thread calls with
    its own ``data``. Four threads at once give, bit for bit, the single-thread results."""
    from concurrent.futures import ThreadPoolExecutor

    rng = np.random.default_rng(5)
    states = [random_state(rng, model.nq, model.nv) for _ in range(40)]
    taus = [rng.normal(size=model.nv) for _ in states]
    one = percall.create_data(model)
    want = [
        percall.forward_dynamics(model, one, q, v, t).copy()
        for (q, v), t in zip(states, taus, strict=True)
    ]

    def work(k: int) -> list[tuple[int, np.ndarray]]:
        data = percall.create_data(model)  # one per thread
        order = [(i + 10 * k) % len(states) for i in range(len(states))] * 3  # out of step
        return [
            (i, percall.forward_dynamics(model, data, *states[i], taus[i]).copy()) for i in order
        ]

    with ThreadPoolExecutor(4) as pool:
        results = [r for chunk in pool.map(work, range(4)) for r in chunk]
    assert len(results) == 4 * 3 * len(states)
    for i, a in results:
        assert np.array_equal(a, want[i])


def test_thread_data_keeps_the_last_32_models(system) -> None:
    """The typed wrappers' per-thread scratch (``percall.thread_data``): one ``data`` per
    model and thread, reused while the model is among the last THREAD_DATA_MODELS (32)
    first used, the oldest dropped beyond; another thread gets its own."""
    import threading

    assert percall.THREAD_DATA_MODELS == 32
    percall._local.__dict__.pop("data", None)  # this thread's cache, as a new thread has it
    models = [compile_system(system) for _ in range(33)]
    first = percall.thread_data(models[0])
    assert percall.thread_data(models[0]) is first and first.model is models[0]
    for m in models[1:32]:
        percall.thread_data(m)
    assert percall.thread_data(models[0]) is first  # 32 models: all kept
    percall.thread_data(models[32])  # the 33rd drops the oldest (models[0])
    assert len(percall._local.__dict__["data"]) == 32
    again = percall.thread_data(models[0])
    assert again is not first and again.model is models[0]
    other: list[object] = []
    t = threading.Thread(target=lambda: other.append(percall.thread_data(models[5])))
    t.start()
    t.join()
    assert other[0] is not percall.thread_data(models[5])
