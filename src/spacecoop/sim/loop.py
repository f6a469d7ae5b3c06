"""``simulate``: run a controller on a plant and return a :class:`SimulationResult`."""

from __future__ import annotations

import dataclasses
import numbers
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import tomli_w

from .. import __version__
from ..dynamics.layout import Q_BASE, Q_QUAT, V_BASE
from . import kernels as K
from .kernels import INTEGRATORS, PlantData, PlantModel, Samples
from .plant import Plant
from .protocol import CompiledController, Controller, Measurement, config_of
from .result import SimulationResult

#: Status codes the controller side may return (:mod:`spacecoop.control.closed_loop`).
BAD_KIND, SINGULAR_GJM, BAD_REFERENCE = 9, 10, 11
_REASONS = {
    K.BAD_TORQUE: "the controller returned a non-finite torque",
    K.BLOWUP: "the state blew up (non-finite or beyond the plant's blow-up bound)",
    K.LOOP_OPEN: "a grasp loop opened beyond the plant's loop tolerance",
    K.SINGULAR: "the grasp constraints became singular (J_c M^-1 J_c^T not invertible)",
    K.NOT_PD: "the mass matrix is not positive definite",
    BAD_KIND: "unknown compiled control law",
    SINGULAR_GJM: "the controller model's GJM or closed chain is singular at the measured state",
    BAD_REFERENCE: "the reference could not be planned further",
}


class SimulationDiverged(RuntimeError):
    """The run stopped early; ``result`` holds every sample up to the last good one."""

    def __init__(self, message: str, result: SimulationResult) -> None:
        super().__init__(message)
        self.result = result


def _steps(total: float, step: float, total_name: str, step_name: str) -> int:
    """Number of ``step`` in ``total``; both positive and ``total`` a whole multiple."""
    for name, value in ((total_name, total), (step_name, step)):
        if not (isinstance(value, numbers.Real) and np.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a positive number of seconds; got {value!r}")
    n = total / step
    if not (n >= 1 and abs(n - round(n)) < 1e-9 * max(1.0, n)):
        raise ValueError(
            f"{total_name} ({total} s) must be a whole number of {step_name} ({step} s)"
        )
    return int(round(n))


def simulate(
    plant: Plant,
    controller: Controller,
    *,
    duration: float,
    dt_control: float = 1e-3,
    dt_integrator: float | None = None,
    integrator: str = "rk4",
    x0: np.ndarray | None = None,
    config: dict[str, Any] | None = None,
    compiled: bool = True,
    progress: Callable[[float], None] | None = None,
    sink: Any = None,
) -> SimulationResult:
    """Simulate ``controller`` on ``plant`` for ``duration`` seconds.

    Parameters
    ----------
    plant : Plant
    controller : Controller
        Any object implementing the protocol; built-in ones with ``compiled`` run entirely in
        compiled code (unless ``compiled=False``).
    duration : float
        Simulated time [s], a whole number of control periods.
    dt_control : float
        Control period [s]: the torque is held constant (zero-order hold) over it.
    dt_integrator : float, optional
        Integrator step [s]; ``dt_control`` divided by a whole number. Default ``dt_control``.
    integrator : {"rk4", "heun"}
        Classic 4th-order Runge-Kutta, or Heun's 2nd-order method (half the cost per step).
    x0 : ndarray, optional
        Initial state ``[q; nu]``; default: the plant's initial configuration at rest.
    config : dict, optional
        Extra run configuration stored (as TOML) in the result.
    progress : callable, optional
        Called with the fraction done, about every 2 % of the run.
    sink : ResultWriter, optional
        Stream the samples: the loop keeps blocks of ``sink.block`` samples and hands each
        finished block to ``sink.append`` (a :class:`~spacecoop.sim.recorder.ResultWriter`),
        so its memory does not grow with the duration; the returned result (and a
        divergence's) then holds no samples, only the configuration, status and metadata.
        Controllers run without ``compiled`` are streamed once, at the end.

    Raises
    ------
    SimulationDiverged
        If the run stops early; its ``result`` holds the samples computed so far.
    """
    model = plant.model
    n_steps = _steps(duration, dt_control, "duration", "dt_control")
    dt_int = dt_control if dt_integrator is None else dt_integrator
    n_sub = _steps(dt_control, dt_int, "dt_control", "dt_integrator")
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator must be one of {sorted(INTEGRATORS)}; got {integrator!r}")
    x = model.initial_configuration() if x0 is None else np.array(x0, dtype=float)
    if x.shape == (model.nq,):
        x = np.concatenate([x, np.zeros(model.nv)])
    if x.shape != (model.nq + model.nv,):
        raise ValueError(f"x0 must have shape ({model.nq + model.nv},); got {x.shape}")
    t = np.arange(n_steps) * dt_control
    law: CompiledController | None = None
    if compiled and hasattr(controller, "compiled"):
        law = controller.compiled(model, dt_control, t)
    else:
        controller.reset(model, dt_control)
    n, m = model.n_joints, model.n_arms
    log = law.log if law is not None else {}
    shapes = {k: s for k, (_, s, _) in log.items()}
    # sample buffers: the whole run, or one block of a streamed run
    rows = n_steps if sink is None or law is None else min(n_steps, int(sink.block))
    if sink is not None:
        sink.declare(shapes, units={f"controller/{k}": u for k, (_, _, u) in log.items()})
    res = SimulationResult.allocate(rows, n, m, controller_shapes=shapes)
    out = Samples(
        res.t, np.zeros((rows, x.size)), res.tau, np.zeros((rows, m, 6)),
        np.zeros((rows, m, 6)), res.target_position, res.target_quaternion,
        res.target_twist, res.momentum, res.loop_closure,
        np.zeros((rows, law.log_size if law is not None else 0)),
    )  # fmt: skip
    off = 0  # run sample index of the buffers' first row
    writing = [0.0]  # wall time spent in the sink [s], not part of the simulation time
    pm = plant_model(plant, dt_control, n_sub, integrator)
    pd = plant_data(plant)
    t_wall = time.perf_counter()

    def segment(k0: int, count: int) -> Samples:
        """Buffer rows of run samples ``k0 .. k0 + count``."""
        return Samples(*(a[k0 - off : k0 - off + count] for a in out))

    done, status = 0, K.OK
    loop_error = float("nan")  # grasp position error of the sample where a loop opened [m]
    if law is not None:
        chunk = max(1, n_steps // 50) if progress else n_steps
        while done < n_steps and status == K.OK:
            count = min(chunk, n_steps - done, rows - (done - off))
            k, status = law.run(pm, pd, x, done, segment(done, count))
            done += k
            if status == K.LOOP_OPEN:  # read before the block is handed to the sink
                loop_error = float(out.lc[done - 1 - off])
            if sink is not None and (done - off == rows or done == n_steps or status != K.OK):
                writing[0] += _flush(sink, res, out, log, model, done - off)
                off = done
            if progress:
                progress(done / n_steps)
    else:
        nq = model.nq
        tau = np.zeros((1, n))
        for k0 in range(n_steps):
            meas = Measurement(
                t=k0 * dt_control, q=x[Q_BASE:nq].copy(), qd=x[nq + V_BASE :].copy(),
                base_position=x[:Q_QUAT].copy(), base_quaternion=x[Q_QUAT:Q_BASE].copy(),
                base_twist=x[nq : nq + V_BASE].copy(), wrenches=out.W[max(k0 - 1, 0)].copy(),
            )  # fmt: skip
            tau[0] = np.asarray(controller.step(meas), dtype=float)
            k, status = K.run_torques(pm, pd, x, k0, tau, segment(k0, 1))
            done += k
            if status == K.LOOP_OPEN:
                loop_error = float(out.lc[done - 1 - off])
            if status != K.OK:
                break
            if progress and k0 % max(1, n_steps // 50) == 0:
                progress(done / n_steps)
    # the sink's writing and the reference planned during the run are reported apart
    planning = float(getattr(law, "reference_seconds", 0.0))
    wall = time.perf_counter() - t_wall - writing[0] - planning
    if sink is not None and done > off:  # the Python path: streamed once, at the end
        writing[0] += _flush(sink, res, out, log, model, done - off)
        off = done
    if sink is not None:
        done_rows = 0
    else:
        done_rows = done
        _fill(res, out.x[:done], out.W[:done], out.WI[:done], out.log[:done], log, model, done)
    cfg = {
        "spacecoop_version": __version__,
        "plant": plant.config(),
        "controller": config_of(controller),
        "run": {"duration_s": duration, "control_period_s": dt_control,
                "integrator_step_s": dt_int, "integrator": integrator},
    }  # fmt: skip
    if config:
        cfg.update(config)
    fields: dict[str, Any] = {
        "config": tomli_w.dumps(_clean(cfg)),
        "meta": {
            "version": __version__,
            "wall_time_s": wall,
            "samples": done,
            **({"write_time_s": writing[0]} if sink is not None else {}),
            **({"reference_time_s": planning} if planning else {}),
        },
        "units": {f"controller/{k}": u for k, (_, _, u) in log.items()},
    }
    if status != K.OK:
        # a loop is found open at the last recorded sample; any other failure happens in the
        # step that would have produced sample ``done``
        k_fail = done - 1 if status == K.LOOP_OPEN else done
        msg = f"{_REASONS.get(status, 'failed')} at t = {k_fail * dt_control:.6g} s"
        if status == K.LOOP_OPEN:
            msg += f"; grasp position error {loop_error:.3g} m > {plant.loop_tolerance:g} m"
        if status == K.SINGULAR:
            msg += f"; joint angles {np.round(x[7 : model.nq], 6).tolist()} rad"
        if status == BAD_REFERENCE:
            msg += f": {getattr(law, 'failure', '') or 'no reason given'}"
        part = dataclasses.replace(res.truncated(done_rows), status="diverged", message=msg,
                                   **fields)  # fmt: skip
        raise SimulationDiverged(msg, part)
    if sink is not None:
        return dataclasses.replace(res.truncated(0), **fields)
    return dataclasses.replace(res, **fields)


def plant_model(plant: Plant, dt: float, n_sub: int, integrator: str) -> PlantModel:
    """The compiled constants of ``plant`` for a run at control period ``dt`` [s] with
    ``n_sub`` integrator steps of ``integrator`` per period."""
    n = plant.model.n_joints
    kind, fp = plant.friction.pack(n)
    amp, dw, dph = plant.disturbance.pack(n)
    alpha, beta = plant.baumgarte
    return PlantModel(
        plant.model.arrays, int(kind), fp, amp, dw, dph, float(alpha), float(beta),
        float(dt), int(n_sub), INTEGRATORS[integrator], float(plant.loop_tolerance),
        float(plant.blowup),
    )  # fmt: skip


def plant_data(plant: Plant) -> PlantData:
    """Fresh compiled scratch for a run of ``plant`` (one per run or thread)."""
    cm = plant.model
    return K.plant_data(cm.n_joints, cm.n_arms, cm.new_workspace())


def _fill(res, X, W, WI, LOG, log, model, done) -> None:
    nq = model.nq
    res.base_position[:done] = X[:, :Q_QUAT]
    res.base_quaternion[:done] = X[:, Q_QUAT:Q_BASE]
    res.base_twist[:done] = X[:, nq : nq + V_BASE]
    res.q[:done] = X[:, Q_BASE:nq]
    res.qd[:done] = X[:, nq + V_BASE :]
    res.ee_wrench[:done] = W
    res.internal_force[:done] = WI.reshape(done, 6 * model.n_arms)
    for name, (o, shape, _) in log.items():
        size = int(np.prod(shape))
        res.controller[name][:done] = LOG[:, o : o + size].reshape((done, *shape))


def _flush(sink, res, out, log, model, k) -> float:
    """Hand the first ``k`` rows of the buffers to ``sink`` as one block; the wall time [s]."""
    t0 = time.perf_counter()
    _fill(res, out.x[:k], out.W[:k], out.WI[:k], out.log[:k], log, model, k)
    sink.append(res.truncated(k))
    return time.perf_counter() - t0


def _clean(d: Any) -> Any:
    if isinstance(d, dict):
        return {str(k): _clean(v) for k, v in d.items() if v is not None}
    if isinstance(d, (list, tuple)):
        return [_clean(v) for v in d]
    if isinstance(d, np.generic):
        return d.item()
    return d
