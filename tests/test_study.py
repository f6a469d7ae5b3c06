"""Studies: study files, Monte Carlo samples, runs.parquet, Dask execution, the report.

* Study files are validated with errors naming the file and the key; registered studies load.
* Monte Carlo samples come from (seed, index) alone, stay physically valid, and a drawn
  joint-rate error is projected onto motions that keep the grasps closed.
* ``runs.parquet`` parts appear atomically and unite columns.
* On a 2-worker LocalCluster: rows equal (bit for bit) those computed in this process, a
  diverging run is a row and does not stop the study, Ctrl-C keeps the finished rows and
  ``resume`` runs only the missing ones, and a worker killed mid-study loses no run and
  duplicates none.
* ``spacecoop study`` / ``study-report`` end to end.
"""

from __future__ import annotations

import dataclasses
import math
import os
import signal
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from spacecoop.cli import main
from spacecoop.dynamics import compile_system, jacobians
from spacecoop.experiments.cases import load_case
from spacecoop.experiments.studies.run import RUNS, run_study
from spacecoop.experiments.studies.samples import sample_plant
from spacecoop.experiments.studies.schema import Perturbation
from spacecoop.experiments.studies.spec import (
    METRICS,
    load_study,
    plan_reference,
    run_spec,
    study_names,
)
from spacecoop.experiments.studies.store import RunStore, read_runs
from spacecoop.planning import consistent_rate_error, initial_state

PD_CASE = """\
name = "pd-hold"
description = "joint PD about the initial posture (a test case)"
[plant]
system = "paper"
[controller]
kind = "pd"
gains = { Kp = 50.0, Kd = 10.0 }
[run]
duration_s = 0.03
"""

MC_STUDY = """\
name = "t-mc"
seed = 11
duration_s = %(duration)s
[methods]
afismc = "BN-afismc-linear"
sat = "BN-ismc_sat-linear"
[monte_carlo]
samples = %(samples)d
mass = 0.2
inertia = { spread = 0.2 }
friction = { spread = 0.1, distribution = "normal" }
joint_rate_error = 0.001
"""

GRID_STUDY = """\
name = "t-grid"
[methods]
pd = "pd.toml"
[grid]
# 1e7 N m/rad at 1 ms is beyond explicit RK4's stability: that run diverges
"controller.gains.Kp" = [50.0, 1e7, 200.0]
"controller.gains.Kd" = [5.0, 10.0]
"""

METRIC_COLUMNS = [*METRICS, "rms_x", "mean_z", "samples"]


def write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


def mc_study(folder: Path, samples: int = 3, duration: float = 0.03) -> Path:
    return write(folder, "mc.toml", MC_STUDY % {"samples": samples, "duration": duration})


def grid_study(folder: Path) -> Path:
    write(folder, "pd.toml", PD_CASE)
    return write(folder, "grid.toml", GRID_STUDY)


# ----------------------------------------------------------------------------- files


def test_registered_studies_load() -> None:
    assert study_names() == ["boundary_layer", "delay", "robustness"]
    rob = load_study("robustness")
    assert rob.kind == "monte_carlo" and rob.n_points == 1000 and len(rob.methods) == 3
    assert all(c.reference["plan_on"] == "controller" for c in rob.methods.values())
    assert load_study("delay").n_points == 24
    bl = load_study("boundary_layer")
    case = bl.case_for("A-afismc", 0)  # width 0.002: spacing and sigma w/2
    assert case.controller["fuzzy"]["spacing"] == pytest.approx(0.001)
    assert bl.case_for("B-ismc_sat", 6).controller["gains"]["Phi"] == pytest.approx(0.2)


def test_grid_points_and_list_keys(tmp_path: Path) -> None:
    study = load_study(grid_study(tmp_path))
    assert study.n_points == 6
    assert study.point(3) == {"controller.gains.Kp": 1e7, "controller.gains.Kd": 10.0}
    assert study.case_for("pd", 3).controller["gains"]["Kp"] == 1e7
    lam = load_study("delay").case_for("afismc", 0).controller["gains"]["Lambda1"]
    assert len(lam) == 12  # a list key stays a per-joint list


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        (("[monte_carlo]", "[monte_carlo]\nbogus = 1"), "unknown key 'monte_carlo.bogus'"),
        (("mass = 0.2", "mass = 1.5"), "monte_carlo.mass.spread must be below 1"),
        (("mass = 0.2", "mass = { spread = 0.2, mode = 'sideways' }"), "monte_carlo.mass.mode"),
        (('"BN-ismc_sat-linear"', '"no-such-case"'), "methods.sat"),
        (("samples = 3", "samples = 0"), "monte_carlo.samples must be a whole number >= 1"),
        (("seed = 11", "seed = 11\n[grid]\n'run.duration_s' = [1.0]"), "either [grid]"),
    ],
)
def test_bad_study_files_name_the_key(tmp_path: Path, change: tuple[str, str], needle: str) -> None:
    text = (MC_STUDY % {"samples": 3, "duration": 0.03}).replace(*change)
    path = write(tmp_path, "bad.toml", text)
    with pytest.raises(ValueError, match="bad.toml") as err:
        load_study(path)
    assert needle in str(err.value)


def test_bad_grid_value_names_the_axis(tmp_path: Path) -> None:
    grid_study(tmp_path)
    path = write(tmp_path, "g.toml", GRID_STUDY.replace("[5.0, 10.0]", "[5.0, 'x']"))
    with pytest.raises(ValueError, match="grid"):
        load_study(path)
    short = GRID_STUDY.replace('"controller.gains.Kd" = [5.0, 10.0]', '"run.duration_s" = [0.001]')
    path = write(tmp_path, "h.toml", short)
    with pytest.raises(ValueError, match=r"run.duration_s.*methods.pd"):
        load_study(path)


def test_friction_perturbation_needs_friction(tmp_path: Path) -> None:
    text = (
        (MC_STUDY % {"samples": 3, "duration": 0.03})
        .replace("BN-", "A-")
        .replace("-linear", "-none")
    )
    with pytest.raises(ValueError, match=r"methods.afismc.*plant.friction = 'none'"):
        load_study(write(tmp_path, "a.toml", text))


# ----------------------------------------------------------------------------- samples


def _sample(index: int, names: tuple[str, ...] = ("mass", "inertia", "friction"), seed: int = 3):
    case = load_case("B-afismc-linear")
    pert = [Perturbation(n, 0.2, "relative", "uniform") for n in names]
    return sample_plant(
        case.plant_system, case.friction_model(), case.disturbance_model(), pert, seed, index
    )


def test_samples_depend_on_seed_and_index_only() -> None:
    a, b = _sample(5), _sample(5)
    assert a.params == b.params and a.system == b.system
    assert _sample(6).params != a.params
    assert _sample(5, seed=4).params != a.params
    # a quantity's draws do not depend on which other quantities are perturbed
    only_mass = _sample(5, ("mass",))
    assert {k: v for k, v in a.params.items() if k.startswith("mc.mass")} == only_mass.params


def test_samples_stay_within_the_spread_and_physical() -> None:
    nominal = load_case("B-afismc-linear").plant_system
    for index in range(20):
        s = _sample(index)
        for arm, arm0 in zip(s.system.arms, nominal.arms, strict=True):
            for link, link0 in zip(arm.links, arm0.links, strict=True):
                assert 0.8 * link0.mass <= link.mass <= 1.2 * link0.mass
                lam = np.linalg.eigvalsh(link.inertia)
                lam0 = np.linalg.eigvalsh(link0.inertia)
                assert np.all(lam > 0) and lam[2] <= lam[0] + lam[1]
                assert np.all(lam <= 1.2 * lam0.max() + 1e-15)
        c = np.array(s.friction.coefficient)  # type: ignore[union-attr]
        assert np.all((c >= 0.08) & (c <= 0.12))  # Eq. 52a c = 0.1 N m s/rad, +-20 %


def test_normal_draws_are_truncated() -> None:
    case = load_case("B-afismc-linear")
    pert = [Perturbation("mass", 0.3, "relative", "normal")]  # 3 sigma = 0.9 < 1
    for index in range(50):
        s = sample_plant(
            case.plant_system, case.friction_model(), case.disturbance_model(), pert, 1, index
        )
        m0 = [link.mass for arm in case.plant_system.arms for link in arm.links]
        m = [link.mass for arm in s.system.arms for link in arm.links]
        assert np.all(np.abs(np.array(m) / m0 - 1) <= 0.9 + 1e-12)


def test_rate_error_keeps_the_grasps_closed() -> None:
    case = load_case("B-afismc-linear")
    model = compile_system(case.plant_system, target=True)
    ref = plan_reference(case, 0.01)
    x0 = initial_state(model, ref)
    q = x0[: model.nq]
    rng = np.random.default_rng(0)
    raw = rng.uniform(-1e-3, 1e-3, model.n_joints)
    d = consistent_rate_error(model, q, raw)
    assert np.linalg.norm(d) > 0.3 * np.linalg.norm(raw)  # 6 of 12 directions remain
    # independent check with the per-arm Jacobians (Eq. 8) and the base's zero-momentum
    # reaction: both end effectors then move as points of one rigid body
    from spacecoop.dynamics import end_effector_poses, gjm

    vb = gjm(model, q)["Jbm"] @ d
    Jo, Jm = jacobians(model, q)
    V = [Jo[a] @ vb + Jm[a] @ d for a in range(2)]
    p = end_effector_poses(model, q)[:, :3, 3]
    np.testing.assert_allclose(V[1][3:], V[0][3:], atol=1e-12)
    np.testing.assert_allclose(V[1][:3], V[0][:3] + np.cross(V[0][3:], p[1] - p[0]), atol=1e-12)


# ----------------------------------------------------------------------------- store


def test_store_appends_parts_and_unites_columns(tmp_path: Path) -> None:
    store = RunStore(tmp_path / RUNS)
    assert store.append([]) is None and store.keys() == set()
    store.append([{"seed": 0, "index": 0, "method": "a", "x": 1.0}])
    store.append([{"seed": 0, "index": 1, "method": "a", "x": None, "y": "s"}])
    assert store.keys() == {(0, 0, "a"), (0, 1, "a")}
    table = read_runs(tmp_path / RUNS)
    assert table.num_rows == 2 and set(table.column_names) == {"seed", "index", "method", "x", "y"}
    assert sorted(p.name for p in (tmp_path / RUNS).iterdir()) == [
        "part-000000.parquet",
        "part-000001.parquet",
    ]
    assert RunStore(tmp_path / RUNS).append([{"seed": 0, "index": 2, "method": "a"}]).name == (
        "part-000002.parquet"
    )


def test_compaction_neither_loses_nor_doubles_rows(tmp_path: Path) -> None:
    store = RunStore(tmp_path / RUNS)
    for i in range(4):
        store.append([{"seed": 0, "index": i, "method": "a", "x": float(i)}])
    parts = sorted((tmp_path / RUNS).iterdir())
    saved = {p.name: p.read_bytes() for p in parts}
    merged = store.compact()
    assert merged is not None and merged.name == "part-000000-to-000003.parquet"
    assert [p.name for p in (tmp_path / RUNS).iterdir()] == [merged.name]
    # a crash after the merged file was written but before the parts were removed
    for name, data in saved.items():
        (tmp_path / RUNS / name).write_bytes(data)
    rows = read_runs(tmp_path / RUNS).to_pylist()
    assert sorted(r["index"] for r in rows) == [0, 1, 2, 3]
    later = RunStore(tmp_path / RUNS)
    assert later.append([{"seed": 0, "index": 4, "method": "a"}]).name == "part-000004.parquet"
    assert later.keys() == {(0, i, "a") for i in range(5)}
    assert later.compact().name == "part-000000-to-000004.parquet"
    assert len(read_runs(tmp_path / RUNS)) == 5 and len(list((tmp_path / RUNS).iterdir())) == 1


# ----------------------------------------------------------------------------- in-process


def test_run_spec_rows_ok_diverged_failed(tmp_path: Path) -> None:
    study = load_study(grid_study(tmp_path))
    rows = {s.index: run_spec(s, study.case_for(s.method, s.index)) for s in study.specs()}
    assert rows[0]["status"] == "ok" and rows[0]["message"] == ""
    assert rows[0]["samples"] == 30 and all(math.isfinite(rows[0][m]) for m in METRICS)
    assert rows[3]["status"] == "diverged" and rows[3]["message"]
    assert 0 < rows[3]["samples"] < 30
    assert rows[3]["controller.gains.Kp"] == 1e7
    good = study.case_for("pd", 0)  # loads, then its run table is broken behind the loader
    bad = dataclasses.replace(good, run={**good.run, "integrator": "euler"})
    row = run_spec(study.specs()[0], bad)
    assert row["status"] == "failed" and "integrator" in row["message"]


# ----------------------------------------------------------------------------- on Dask


def _rows(folder: Path) -> list[dict[str, Any]]:
    return sorted(read_runs(folder / RUNS).to_pylist(), key=lambda r: (r["method"], r["index"]))


def _same(a: dict[str, Any], b: dict[str, Any]) -> bool:
    return all(a[k] == b[k] or (a[k] != a[k] and b[k] != b[k]) for k in METRIC_COLUMNS)


@pytest.mark.slow
def test_cluster_rows_equal_in_process_rows(tmp_path: Path, client: Any) -> None:
    study = load_study(mc_study(tmp_path))
    out = run_study(study, tmp_path / "out", client=client)
    assert (out.ran, out.failed, out.interrupted) == (6, 0, False)
    rows = _rows(tmp_path / "out")
    assert [(r["method"], r["index"]) for r in rows] == [
        (m, i) for m in ("afismc", "sat") for i in range(3)
    ]
    assert all(r["status"] == "ok" for r in rows) and "mc.mass.arm1.1" in rows[0]
    # the same samples for every method (paired comparison)
    assert rows[0]["mc.mass.arm2.4"] == rows[3]["mc.mass.arm2.4"]
    for row, spec in zip(
        rows, sorted(study.specs(), key=lambda s: (s.method, s.index)), strict=True
    ):
        local = run_spec(spec, study.case_for(spec.method, spec.index))
        assert _same(row, local), (row, local)
    # nothing is overwritten: the folder is refused without --resume
    with pytest.raises(FileExistsError, match="--resume"):
        run_study(study, tmp_path / "out", client=client)


@pytest.mark.slow
def test_divergence_is_a_row_and_the_study_goes_on(tmp_path: Path, client: Any) -> None:
    study = load_study(grid_study(tmp_path))
    run_study(study, tmp_path / "out", client=client)
    rows = _rows(tmp_path / "out")
    # row-major over (Kp, Kd): points 2 and 3 have Kp = 1e7
    assert [r["status"] for r in rows] == ["ok", "ok", "diverged", "diverged", "ok", "ok"]
    assert rows[3]["message"] and rows[3]["samples"] < 30


@pytest.mark.slow
def test_interrupt_then_resume_runs_only_the_missing(tmp_path: Path, client: Any) -> None:
    study = load_study(mc_study(tmp_path, samples=5))
    seen: list[dict[str, Any]] = []

    def stop(row: dict[str, Any]) -> None:
        seen.append(row)
        if len(seen) == 3:
            raise KeyboardInterrupt

    out = run_study(study, tmp_path / "out", client=client, on_row=stop)
    assert out.interrupted and out.ran == 3
    first = _rows(tmp_path / "out")
    assert len(first) == 3  # the finished rows were written on the way out
    # a resumed study must be the same study
    other = load_study(write(tmp_path, "mc2.toml", study.text.replace("seed = 11", "seed = 12")))
    with pytest.raises(ValueError, match="differs"):
        run_study(other, tmp_path / "out", client=client, resume=True)
    out = run_study(study, tmp_path / "out", client=client, resume=True)
    assert (out.skipped, out.ran) == (3, 7)
    rows = _rows(tmp_path / "out")
    assert sorted((r["method"], r["index"]) for r in rows) == sorted(
        (m, i) for m in ("afismc", "sat") for i in range(5)
    )
    again = run_study(study, tmp_path / "out", client=client, resume=True)
    assert again.ran == 0 and len(_rows(tmp_path / "out")) == 10


@pytest.mark.slow
def test_killed_worker_loses_no_run_and_duplicates_none(tmp_path: Path, client: Any) -> None:
    study = load_study(mc_study(tmp_path, samples=6, duration=0.3))
    pids = client.run(os.getpid)  # worker address -> pid
    killed: list[int] = []
    held: list[int] = []

    def kill(row: dict[str, Any]) -> None:
        if not killed:  # one worker dies with runs in flight: 10 of 12 still to go
            # the victim is a worker the scheduler has a run on right now (processing: the
            # tasks assigned to each worker), so the kill really loses work in flight
            busy = {addr: keys for addr, keys in client.processing().items() if keys}
            addr = sorted(busy or pids)[0]
            held.append(len(busy.get(addr, ())))
            killed.append(pids[addr])
            os.kill(pids[addr], signal.SIGKILL)

    out = run_study(study, tmp_path / "out", client=client, on_row=kill)
    victim = killed[0]
    assert held[0] >= 1 and out.ran == 12
    rows = _rows(tmp_path / "out")
    keys = [(r["method"], r["index"]) for r in rows]
    assert len(keys) == len(set(keys)) == 12
    assert all(r["status"] == "ok" for r in rows), [r["message"] for r in rows]
    assert victim not in client.run(os.getpid).values()  # the nanny started a new worker


@pytest.mark.slow
def test_cli_study_and_report(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = grid_study(tmp_path)
    out = tmp_path / "out"
    assert main(["study", str(path), "--out", str(out), "--workers", "1", "--keep-results"]) == 0
    assert len(_rows(out)) == 6 and (out / "cases" / "pd.toml").is_file()
    assert len(list((out / "results" / "pd").glob("*.h5"))) == 6
    assert main(["study", str(path), "--out", str(out), "--workers", "1"]) == 2
    assert "--resume" in capsys.readouterr().err
    assert main(["study-report", str(out)]) == 0
    text = (out / "study.md").read_text()
    assert "| pd | pd-hold | 6 | 4 | 2 | 0 | 33.3 % |" in text
    assert "## Grid: median `rms_position`" in text
    assert (out / "figures" / "distributions.png").is_file()
    assert (out / "figures" / "grid_rms_position.png").is_file()


@pytest.mark.slow
def test_terminated_client_keeps_its_rows_and_resumes(tmp_path: Path) -> None:
    import subprocess
    import sys
    import time

    path = mc_study(tmp_path, samples=6, duration=1.0)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "spacecoop.cli", "study", str(path), "--out", str(out),
           "--workers", "1"]  # fmt: skip
    env = {**os.environ, "SPACECOOP_STUDY_FLUSH_S": "0"}  # every row on disk at once
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env)
    deadline = time.monotonic() + 300
    while not list((out / RUNS).glob("part-*.parquet")) and time.monotonic() < deadline:
        time.sleep(0.05)  # the first rows are on disk
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=120) == 130, proc.stdout.read().decode()  # type: ignore[union-attr]
    kept = _rows(out)
    assert 0 < len(kept) < 12
    assert main(["study", str(path), "--out", str(out), "--workers", "1", "--resume"]) == 0
    keys = [(r["method"], r["index"]) for r in _rows(out)]
    assert len(keys) == len(set(keys)) == 12
