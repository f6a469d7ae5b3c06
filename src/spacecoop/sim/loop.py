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

#: Why a run stopped, per status code of :mod:`.kernels`.
REASONS = {
    K.BAD_TORQUE: "the controller returned a non-finite torque",
    K.BLOWUP: "the state blew up (non-finite or beyond the plant's blow-up bound)",
    K.GRASP_OPEN: "a grasp loop opened beyond the plant's loop tolerance",
    K.SINGULAR: "the grasp constraints became singular (J_c M^-1 J_c^T not invertible)",
    K.NOT_PD: "the mass matrix is not positive definite",
    K.SINGULAR_GJM: "the controller model's GJM or closed chain is singular at the measured state",
    K.BAD_REFERENCE: "the reference could not be planned further",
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
    x = _start_state(model, x0)
    law: CompiledController | None = None
    if compiled and hasattr(controller, "compiled"):
        law = controller.compiled(model, dt_control, np.arange(n_steps) * dt_control)
    else:
        controller.reset(model, dt_control)
    run = _Run(plant, law, sink, n_steps, x, plant_model(plant, dt_control, n_sub, integrator))
    t_wall = time.perf_counter()
    if law is not None:
        run.compiled_periods(law, progress)
    else:
        run.python_periods(controller, dt_control, progress)
    # the sink's writing and the reference planned during the run are reported apart
    planning = float(getattr(law, "reference_seconds", 0.0))
    wall = time.perf_counter() - t_wall - run.writing - planning
    run.close()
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
            "samples": run.done,
            **({"write_time_s": run.writing} if sink is not None else {}),
            **({"reference_time_s": planning} if planning else {}),
        },
        "units": {f"controller/{k}": u for k, (_, _, u) in run.log.items()},
    }
    if run.status != K.OK:
        msg = run.failure(dt_control)
        part = dataclasses.replace(run.res.truncated(run.rows_kept), status="diverged",
                                   message=msg, **fields)  # fmt: skip
        raise SimulationDiverged(msg, part)
    return dataclasses.replace(run.res.truncated(run.rows_kept), **fields)


def _start_state(model: Any, x0: np.ndarray | None) -> np.ndarray:
    """``x0`` as a full state ``[q; nu]`` (a configuration alone starts at rest)."""
    x = model.initial_configuration() if x0 is None else np.array(x0, dtype=float)
    if x.shape == (model.nq,):
        x = np.concatenate([x, np.zeros(model.nv)])
    if x.shape != (model.nq + model.nv,):
        raise ValueError(f"x0 must have shape ({model.nq + model.nv},); got {x.shape}")
    return x


class _Run:
    """The sample buffers of one :func:`simulate` call and where the run has got to: the
    whole run, or one block of a streamed run handed to ``sink`` when full."""

    def __init__(self, plant: Plant, law: Any, sink: Any, n_steps: int, x: np.ndarray,
                 pm: PlantModel) -> None:  # fmt: skip
        model = plant.model
        self.plant, self.law, self.sink, self.n_steps, self.x, self.pm = (
            plant, law, sink, n_steps, x, pm)  # fmt: skip
        self.pd = plant_data(plant)
        n, m = model.n_joints, model.n_arms
        self.log = law.log if law is not None else {}
        shapes = {k: s for k, (_, s, _) in self.log.items()}
        self.rows = n_steps if sink is None or law is None else min(n_steps, int(sink.block))
        rows = self.rows
        if sink is not None:
            units = {f"controller/{k}": u for k, (_, _, u) in self.log.items()}
            sink.declare(shapes, units=units)
        res = self.res = SimulationResult.allocate(rows, n, m, controller_shapes=shapes)
        self.out = Samples(
            res.t, np.zeros((rows, x.size)), res.tau, np.zeros((rows, m, 6)),
            np.zeros((rows, m, 6)), res.target_position, res.target_quaternion,
            res.target_twist, res.momentum, res.loop_closure,
            np.zeros((rows, law.log_size if law is not None else 0)),
        )  # fmt: skip
        self.off = 0  # run sample index of the buffers' first row
        self.done, self.status = 0, K.OK
        self.writing = 0.0  # wall time spent in the sink [s], not part of the simulation time
        self.grasp_error = float("nan")  # grasp error of the sample where a loop opened [m]

    def segment(self, k0: int, count: int) -> Samples:
        """Buffer rows of run samples ``k0 .. k0 + count``."""
        return Samples(*(a[k0 - self.off : k0 - self.off + count] for a in self.out))

    def _advanced(self, k: int, status: int) -> None:
        self.done += k
        self.status = status
        if status == K.GRASP_OPEN:  # read before the block is handed to the sink
            self.grasp_error = float(self.out.lc[self.done - 1 - self.off])

    def compiled_periods(self, law: Any, progress: Callable[[float], None] | None) -> None:
        """The run in compiled segments (about 2 % of it each when ``progress`` is given)."""
        n_steps = self.n_steps
        chunk = max(1, n_steps // 50) if progress else n_steps
        while self.done < n_steps and self.status == K.OK:
            count = min(chunk, n_steps - self.done, self.rows - (self.done - self.off))
            self._advanced(*law.run(self.pm, self.pd, self.x, self.done,
                                    self.segment(self.done, count)))  # fmt: skip
            full = self.done - self.off == self.rows
            if self.sink is not None and (full or self.done == n_steps or self.status != K.OK):
                self._flush()
            if progress:
                progress(self.done / n_steps)

    def python_periods(self, controller: Controller, dt: float,
                       progress: Callable[[float], None] | None) -> None:  # fmt: skip
        """The run one control period at a time, the controller's ``step`` from Python."""
        x, out, nq = self.x, self.out, self.plant.model.nq
        tau = np.zeros((1, self.plant.model.n_joints))
        for k0 in range(self.n_steps):
            meas = Measurement(
                t=k0 * dt, q=x[Q_BASE:nq].copy(), qd=x[nq + V_BASE :].copy(),
                base_position=x[:Q_QUAT].copy(), base_quaternion=x[Q_QUAT:Q_BASE].copy(),
                base_twist=x[nq : nq + V_BASE].copy(), wrenches=out.W[max(k0 - 1, 0)].copy(),
            )  # fmt: skip
            tau[0] = np.asarray(controller.step(meas), dtype=float)
            self._advanced(*K.run_torques(self.pm, self.pd, x, k0, tau, self.segment(k0, 1)))
            if self.status != K.OK:
                break
            if progress and k0 % max(1, self.n_steps // 50) == 0:
                progress(self.done / self.n_steps)

    def _flush(self) -> None:
        """Hand the buffered rows to the sink as one block."""
        k = self.done - self.off
        t0 = time.perf_counter()
        out = self.out
        _fill(self.res, out.x[:k], out.W[:k], out.WI[:k], out.log[:k], self.log,
              self.plant.model, k)  # fmt: skip
        self.sink.append(self.res.truncated(k))
        self.writing += time.perf_counter() - t0
        self.off = self.done

    def close(self) -> None:
        """The samples not yet handed over: streamed (the Python path streams once, at the
        end), or filled into the result."""
        if self.sink is not None:
            if self.done > self.off:
                self._flush()
            return
        out, done = self.out, self.done
        _fill(self.res, out.x[:done], out.W[:done], out.WI[:done], out.log[:done], self.log,
              self.plant.model, done)  # fmt: skip

    @property
    def rows_kept(self) -> int:
        """Samples the returned result holds (none when streamed)."""
        return 0 if self.sink is not None else self.done

    def failure(self, dt: float) -> str:
        """Why the run stopped, and when."""
        status, done = self.status, self.done
        # a loop is found open at the last recorded sample; any other failure happens in the
        # step that would have produced sample ``done``
        k_fail = done - 1 if status == K.GRASP_OPEN else done
        msg = f"{REASONS.get(status, 'failed')} at t = {k_fail * dt:.6g} s"
        if status == K.GRASP_OPEN:
            msg += (f"; grasp position error {self.grasp_error:.3g} m > "
                    f"{self.plant.loop_tolerance:g} m")  # fmt: skip
        if status == K.SINGULAR:
            joints = np.round(self.x[7 : self.plant.model.nq], 6).tolist()
            msg += f"; joint angles {joints} rad"
        if status == K.BAD_REFERENCE:
            msg += f": {getattr(self.law, 'failure', '') or 'no reason given'}"
        return msg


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


def _clean(d: Any) -> Any:
    if isinstance(d, dict):
        return {str(k): _clean(v) for k, v in d.items() if v is not None}
    if isinstance(d, (list, tuple)):
        return [_clean(v) for v in d]
    if isinstance(d, np.generic):
        return d.item()
    return d
