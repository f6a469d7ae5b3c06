"""Per-call cost of spacecoop's dynamics against Pinocchio, and numba's compile/cache times.

Run as ``python benchmarks/bench_dynamics.py``. System: the ``paper`` preset with the target
merged into arm 1 (``compile_system(system, target=True)``; 2 arms, 12 joints), Pinocchio
model with the same target (``tests/_pinocchio.py``), both driven from Python at one fixed
random state.

Measured, as the median over repeats of the mean time of a loop of calls, in microseconds:

* spacecoop's per-call API (:mod:`spacecoop.dynamics.percall`): ``mass_matrix``, ``bias``,
  ``forward_dynamics`` (articulated-body algorithm), ``gjm`` with ``(model, data, ...)``,
  writing into preallocated ``data`` (debug checks off, the default);
* the raw compiled entries behind it (the state and ``data.buf``), which shows the Python
  layer's overhead;
* for context, the typed wrappers of :mod:`spacecoop.dynamics` that allocate their outputs
  (``forward_dynamics(model, q, v, tau)`` etc.) and the mass-matrix route of forward
  dynamics (CRBA + L^T L, :func:`spacecoop.dynamics.entry.forward_dynamics_entry`);
* Pinocchio's ``crba``, ``nle``, ``aba`` and a GJM assembled from Pinocchio calls:
  ``computeCentroidalMap`` (which also fills ``data.J``), ``getFrameJacobian`` for both end
  effectors, then ``J_m - J_o Ag_b^-1 Ag_m`` with numpy. (The GJM is independent of the
  base parametrization and of the momentum reference point, so Pinocchio's body-frame base
  coordinates and CoM-referred momentum need no conversion.)

Ratios are ours / Pinocchio (below 1: ours is faster). Then two fresh interpreters with an
empty, private ``NUMBA_CACHE_DIR`` import spacecoop and call every public dynamics function
once: the first run compiles everything (``compile_s``), the second loads the cache
(``cached_start_s``); both are whole-process wall times, interpreter start-up included.

The last line is machine-readable; ``fd_us`` and ``gjm_us`` are the per-call API. Targets
(reported, never asserted): ``ratio_fd <= 0.5``, ``ratio_gjm <= 0.5``, ``compile_s <= 30``,
``cached_start_s <= 1``.
"""

from __future__ import annotations

import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pinocchio as pin

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

import _pinocchio as P  # noqa: E402  (test helper: independent Pinocchio builder)

from spacecoop.dynamics import (  # noqa: E402
    bias_forces,
    compile_system,
    entry,
    forward_dynamics,
    gjm,
    mass_matrix,
    percall,
)
from spacecoop.model.presets import load_preset  # noqa: E402

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
REPEATS = 21
TARGET_REPEAT_S = 0.02  # length of one repeat; many short repeats make the median robust


def per_call_us(fn: Callable[[], object]) -> float:
    """Median over ``REPEATS`` of the mean per-call time of ``fn`` in a loop, microseconds.

    The loop length is calibrated so that one repeat takes about ``TARGET_REPEAT_S``; the
    median discards repeats disturbed by other processes.
    """
    for _ in range(200):  # warm-up: caches, branch predictors, lazy allocations
        fn()
    n = 1
    while True:
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        dt = time.perf_counter() - t0
        if dt >= TARGET_REPEAT_S / 4:
            break
        n *= 2
    n = max(1, int(n * TARGET_REPEAT_S / dt))
    samples = []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        samples.append((time.perf_counter() - t0) / n)
    return 1e6 * statistics.median(samples)


def build():
    """Both models at one fixed random state, in each library's own coordinates."""
    system = load_preset("paper")
    model = compile_system(system, target=True)
    pm, _, ee_frames, _ = P.build(system, with_target=True, target_in_ee1=model.grasps[0])
    pd = pm.createData()
    rng = np.random.default_rng(7)
    q = model.initial_configuration()
    q[:3] = rng.uniform(-1.0, 1.0, 3)
    quat = rng.normal(size=4)
    q[3:7] = quat / np.linalg.norm(quat)
    q[7:] += rng.uniform(-0.5, 0.5, model.n_joints)
    v = rng.normal(scale=0.3, size=model.nv)
    tau = rng.normal(size=model.nv)
    T = P.velocity_map(q, model.nv)
    state = {"q": q, "v": v, "tau": tau}
    # tau = T^-T tau_pin and T is orthogonal, so tau_pin = T^T tau
    pstate = {"q": P.q_to_pin(q), "v": T.T @ v, "tau": T.T @ tau, "T": T}
    return model, pm, pd, ee_frames, state, pstate


def pin_gjm(pm, pd, ee_frames, qp):
    """GJM from Pinocchio calls and numpy: ``J_g = J_m - J_o Ag_b^-1 Ag_m``."""
    Ag = pin.computeCentroidalMap(pm, pd, qp)  # also computes data.J and data.oMi
    X = np.linalg.solve(Ag[:, :6], Ag[:, 6:])
    out = []
    for f in ee_frames:
        J = pin.getFrameJacobian(pm, pd, f, LWA)
        out.append(J[:, 6:] - J[:, :6] @ X)
    return np.vstack(out)


def timings():
    """Per-call times and agreement checks; returns the table rows."""
    model, pm, pd, ee_frames, s, ps = build()
    q, v, tau = s["q"], s["v"], s["tau"]
    qp, vp, taup, T = ps["q"], ps["v"], ps["tau"], ps["T"]
    mf, mi, ws = model.mf, model.mi, model.new_workspace()
    nv = model.nv
    a_out = np.empty(nv)
    data = percall.create_data(model)
    buf = data.buf

    # agreement with Pinocchio at the benchmark state (reported, not asserted)
    Mp = pin.crba(pm, pd, qp)
    Mp = np.triu(Mp) + np.triu(Mp, 1).T
    accel_off = P.accel_offset(q, vp)
    a0 = np.zeros(nv)
    a0[:3] = -np.cross(vp[3:6], vp[:3])  # Pinocchio acceleration for nu_dot = 0
    checks = {
        "M": (percall.mass_matrix(model, data, q).copy(), T @ Mp @ T.T),
        "C": (percall.bias(model, data, q, v).copy(), T @ pin.rnea(pm, pd, qp, vp, a0)),
        "FD": (
            percall.forward_dynamics(model, data, q, v, tau).copy(),
            T @ pin.aba(pm, pd, qp, vp, taup) + accel_off,
        ),
        "GJM": (percall.gjm(model, data, q).copy(), pin_gjm(pm, pd, ee_frames, qp)),
    }
    err = {
        k: float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b)))))
        for k, (a, b) in checks.items()
    }
    # The C row times nle (one RNEA pass at a_pin = 0, gravity zero) but checks against
    # rnea at a0: a_pin = 0 is zero *body-frame* base acceleration, not the zero classical
    # acceleration that defines our C, so nle's value differs by M_pin[:, :3] a0[:3].

    rows = [
        (
            "mass matrix (crba)",
            per_call_us(lambda: percall.mass_matrix(model, data, q)),
            per_call_us(lambda: percall._mass(q, buf)),
            per_call_us(lambda: pin.crba(pm, pd, qp)),
            err["M"],
        ),
        (
            "bias forces (nle)",
            per_call_us(lambda: percall.bias(model, data, q, v)),
            per_call_us(lambda: percall._rnea(q, v, v, buf, True)),
            per_call_us(lambda: pin.nle(pm, pd, qp, vp)),
            err["C"],
        ),
        (
            "forward dyn. (aba)",
            per_call_us(lambda: percall.forward_dynamics(model, data, q, v, tau)),
            per_call_us(lambda: percall._fd(q, v, tau, buf)),
            per_call_us(lambda: pin.aba(pm, pd, qp, vp, taup)),
            err["FD"],
        ),
        (
            "GJM",
            per_call_us(lambda: percall.gjm(model, data, q)),
            per_call_us(lambda: percall._gjm(q, buf)),
            per_call_us(lambda: pin_gjm(pm, pd, ee_frames, qp)),
            err["GJM"],
        ),
    ]
    # context: the Pinocchio calls of the GJM alone, without the numpy assembly, and ABA in
    # Pinocchio's WORLD convention (an alternative implementation of the same algorithm)
    extra = {
        "typed wrappers, allocating: mass_matrix": per_call_us(lambda: mass_matrix(model, q)),
        "typed wrappers, allocating: bias_forces": per_call_us(lambda: bias_forces(model, q, v)),
        "typed wrappers, allocating: forward_dynamics (aba)": per_call_us(
            lambda: forward_dynamics(model, q, v, tau)
        ),
        "typed wrappers, allocating: gjm": per_call_us(lambda: gjm(model, q)),
        "forward dynamics by the mass matrix (CRBA + L^T L entry)": per_call_us(
            lambda: entry.forward_dynamics_entry(mf, mi, q, v, tau, a_out, ws)
        ),
        "GJM, Pinocchio calls alone (computeCentroidalMap + 2 getFrameJacobian)": per_call_us(
            lambda: (
                pin.computeCentroidalMap(pm, pd, qp),
                [pin.getFrameJacobian(pm, pd, f, LWA) for f in ee_frames],
            )
        ),
        "aba with convention=WORLD": per_call_us(
            lambda: pin.aba(pm, pd, qp, vp, taup, pin.Convention.WORLD)
        ),
        "rnea (the C reference)": per_call_us(lambda: pin.rnea(pm, pd, qp, vp, a0)),
    }
    return rows, extra


CHILD = textwrap.dedent(
    """
    import json, time
    t0 = time.perf_counter()
    import numpy as np
    import numba
    from spacecoop import dynamics as D
    from spacecoop.dynamics import entry
    from spacecoop.model.presets import load_preset
    t1 = time.perf_counter()
    model = D.compile_system(load_preset("paper"), target=True)
    q = model.initial_configuration()
    v = np.full(model.nv, 0.1)
    D.link_poses(model, q)
    D.end_effector_poses(model, q)
    D.target_pose(model, q)
    D.jacobians(model, q)
    D.momentum(model, q, v)
    D.gjm(model, q)
    D.mass_matrix(model, q)
    D.bias_forces(model, q, v)
    D.inverse_dynamics(model, q, v, v)
    D.forward_dynamics(model, q, v, v)
    data = D.percall.create_data(model)
    D.percall.forward_dynamics(model, data, q, v, v)
    D.percall.mass_matrix(model, data, q)
    D.percall.bias(model, data, q, v)
    D.percall.gjm(model, data, q)
    t2 = time.perf_counter()
    disp = {k: f for k, f in vars(entry).items() if isinstance(f, numba.core.dispatcher.Dispatcher)}
    uncalled = sorted(k for k, f in disp.items() if not f.signatures)
    print(json.dumps({"import_s": t1 - t0, "calls_s": t2 - t1, "n_dispatchers": len(disp),
                      "uncalled": uncalled}))
    """
)


def run_child(cache_dir: str) -> tuple[float, dict]:
    """Wall time of a fresh interpreter running ``CHILD`` with ``NUMBA_CACHE_DIR=cache_dir``."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    t0 = time.perf_counter()
    res = subprocess.run(
        [sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, check=False
    )
    wall = time.perf_counter() - t0
    if res.returncode != 0:
        print(res.stderr, file=sys.stderr)
        raise SystemExit(f"child process failed with code {res.returncode}")
    return wall, json.loads(res.stdout.strip().splitlines()[-1])


def compile_times() -> tuple[float, dict, float, dict]:
    """First run into an empty private numba cache, then a second run that loads it."""
    cache_dir = tempfile.mkdtemp(prefix="spacecoop-numba-")
    try:
        first = run_child(cache_dir)
        n_files = sum(1 for p in Path(cache_dir).rglob("*") if p.suffix in (".nbi", ".nbc"))
        second = run_child(cache_dir)
    finally:
        shutil.rmtree(cache_dir, ignore_errors=True)
    first[1]["cache_files"] = n_files
    return first[0], first[1], second[0], second[1]


def main() -> None:
    import numba

    print(
        f"spacecoop dynamics benchmark: python {platform.python_version()}, numpy "
        f"{np.__version__}, numba {numba.__version__}, pinocchio {pin.__version__}, "
        f"{platform.machine()}, {os.cpu_count()} CPUs"
    )
    print("system: paper preset, target merged (2 arms, 12 joints, nv = 18)")
    print(f"per-call times: median of {REPEATS} repeats of ~{TARGET_REPEAT_S * 1e3:.0f} ms loops")
    print()
    rows, extra = timings()
    hdr = (
        f"{'quantity (pinocchio)':<21}{'ours us':>9}{'raw us':>9}{'pin us':>9}"
        f"{'ours/pin':>10}{'raw/pin':>9}{'wrap us':>9}{'rel.err':>10}"
    )
    print(hdr)
    print("-" * len(hdr))
    for name, ours, raw, ref, e in rows:
        print(
            f"{name:<21}{ours:>9.2f}{raw:>9.2f}{ref:>9.2f}{ours / ref:>10.3f}{raw / ref:>9.3f}"
            f"{ours - raw:>9.2f}{e:>10.1e}"
        )
    print()
    print("ours = per-call API (model, data, ...), raw = its compiled entry (state, data.buf),")
    print("wrap = wrapper overhead (ours - raw), rel.err = max|ours - pin| / max(|pin|, 1)")
    print("For context (not in the ratios):")
    for label, us in extra.items():
        print(f"  {label}: {us:.2f} us")
    print()

    c_wall, c_info, s_wall, s_info = compile_times()
    print("numba, fresh interpreter, private NUMBA_CACHE_DIR:")
    runs = (("first run (compile)", c_wall, c_info), ("second run (cached)", s_wall, s_info))
    for label, wall, info in runs:
        print(
            f"  {label}: {wall:6.2f} s wall (imports {info['import_s']:.2f} s, "
            f"first calls {info['calls_s']:.2f} s)"
        )
    print(
        f"  cache files written: {c_info['cache_files']}; entry dispatchers: "
        f"{c_info['n_dispatchers']}, never called: {c_info['uncalled'] or 'none'}"
    )
    print()

    by_name = {r[0]: r for r in rows}
    fd = by_name["forward dyn. (aba)"]
    g = by_name["GJM"]
    print(
        f"RESULT fd_us={fd[1]:.2f} fd_pin_us={fd[3]:.2f} ratio_fd={fd[1] / fd[3]:.3f} "
        f"gjm_us={g[1]:.2f} gjm_pin_us={g[3]:.2f} ratio_gjm={g[1] / g[3]:.3f} "
        f"compile_s={c_wall:.2f} cached_start_s={s_wall:.2f}"
    )


if __name__ == "__main__":
    main()
