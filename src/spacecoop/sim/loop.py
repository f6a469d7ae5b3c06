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
from . import kernels as K
from .kernels import INTEGRATORS, PlantData, PlantModel, Samples
from .plant import Plant
from .protocol import CompiledController, Controller, Measurement, config_of
from .result import SimulationResult

#: Status codes the controller side may return (:mod:`spacecoop.control.closed_loop`).
BAD_KIND, SINGULAR_GJM = 9, 10
_REASONS = {
    K.BAD_TORQUE: "the controller returned a non-finite torque",
    K.BLOWUP: "the state blew up (non-finite or beyond the plant's blow-up bound)",
    K.LOOP_OPEN: "a grasp loop opened beyond the plant's loop tolerance",
    K.SINGULAR: "the grasp constraints became singular (J_c M^-1 J_c^T not invertible)",
    K.NOT_PD: "the mass matrix is not positive definite",
    BAD_KIND: "unknown compiled control law",
    SINGULAR_GJM: "the controller model's GJM or closed chain is singular at the measured state",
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
    res = SimulationResult.allocate(
        n_steps, n, m, controller_shapes={k: s for k, (_, s, _) in log.items()}
    )
    out = Samples(
        res.t, np.zeros((n_steps, x.size)), res.tau, np.zeros((n_steps, m, 6)),
        np.zeros((n_steps, m, 6)), res.target_position, res.target_quaternion,
        res.target_twist, res.momentum, res.loop_closure,
        np.zeros((n_steps, law.log_size if law is not None else 0)),
    )  # fmt: skip
    pm = plant_model(plant, dt_control, n_sub, integrator)
    pd = plant_data(plant)
    t_wall = time.perf_counter()

    def segment(k0: int, count: int) -> Samples:
        return Samples(*(a[k0 : k0 + count] for a in out))

    done, status = 0, K.OK
    if law is not None:
        chunk = max(1, n_steps // 50) if progress else n_steps
        while done < n_steps and status == K.OK:
            count = min(chunk, n_steps - done)
            k, status = law.run(pm, pd, x, done, segment(done, count))
            done += k
            if progress:
                progress(done / n_steps)
    else:
        nq = model.nq
        tau = np.zeros((1, n))
        for k0 in range(n_steps):
            meas = Measurement(
                t=k0 * dt_control, q=x[7:nq].copy(), qd=x[nq + 6 :].copy(),
                base_position=x[:3].copy(), base_quaternion=x[3:7].copy(),
                base_twist=x[nq : nq + 6].copy(), wrenches=out.W[max(k0 - 1, 0)].copy(),
            )  # fmt: skip
            tau[0] = np.asarray(controller.step(meas), dtype=float)
            k, status = K.run_torques(pm, pd, x, k0, tau, segment(k0, 1))
            done += k
            if status != K.OK:
                break
            if progress and k0 % max(1, n_steps // 50) == 0:
                progress(done / n_steps)
    wall = time.perf_counter() - t_wall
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
        "meta": {"version": __version__, "wall_time_s": wall, "samples": done},
        "units": {f"controller/{k}": u for k, (_, _, u) in log.items()},
    }
    if status != K.OK:
        msg = f"{_REASONS.get(status, 'failed')} at t = {done * dt_control:.6g} s"
        if status == K.SINGULAR:
            msg += f"; joint angles {np.round(x[7 : model.nq], 6).tolist()} rad"
        part = dataclasses.replace(res.truncated(done), status="diverged", message=msg, **fields)
        raise SimulationDiverged(msg, part)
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
    res.base_position[:done] = X[:, :3]
    res.base_quaternion[:done] = X[:, 3:7]
    res.base_twist[:done] = X[:, nq : nq + 6]
    res.q[:done] = X[:, 7:nq]
    res.qd[:done] = X[:, nq + 6 :]
    res.ee_wrench[:done] = W
    res.internal_force[:done] = WI.reshape(done, 6 * model.n_arms)
    for name, (o, shape, _) in log.items():
        size = int(np.prod(shape))
        res.controller[name][:done] = LOG[:, o : o + size].reshape((done, *shape))


def _clean(d: Any) -> Any:
    if isinstance(d, dict):
        return {str(k): _clean(v) for k, v in d.items() if v is not None}
    if isinstance(d, (list, tuple)):
        return [_clean(v) for v in d]
    if isinstance(d, np.generic):
        return d.item()
    return d
