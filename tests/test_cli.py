"""The ``spacecoop`` command end to end, on short runs into ``tmp_path``.

* ``cases`` lists the registry; ``run`` writes a run folder (result with its reference,
  metrics, figures, the case as run) and refuses to overwrite one without ``--force``,
  which moves the old folder aside instead of deleting it.
* A run that diverges keeps its partial result and metrics; a failing run is recorded and
  never raises out of the worker function.
* ``reproduce`` runs every registered case and the Φ sweep, writes ``metrics.csv`` with
  exactly the paper's columns (27 runs x 2 rows), the case figures and ``report.md``;
  ``report`` rebuilds the report from the folder. Errors print ``spacecoop: error:`` and
  exit 2.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from spacecoop.cli import main
from spacecoop.experiments.cases import case_names, load_case
from spacecoop.experiments.paper import reproduce as reproduce_module
from spacecoop.experiments.paper.reproduce import PHI_SWEEP, Job, execute_job, reproduce
from spacecoop.experiments.run.runner import move_aside
from spacecoop.model.io import save_system
from spacecoop.model.presets import load_preset
from spacecoop.sim import SimulationResult

COLUMNS = ["case", "stat", "method", "friction", "x", "y", "z", "rx", "ry", "rz"]

PD_CASE = """\
name = "{name}"
description = "joint PD about the initial posture (a test case)"
[plant]
system = "paper"
[controller]
kind = "pd"
gains = {{ Kp = {kp}, Kd = {kd} }}
[run]
duration_s = 0.05
"""


def pd_case(folder: Path, name: str = "pd-hold", kp: float = 50.0, kd: float = 10.0) -> Path:
    path = folder / f"{name}.toml"
    path.write_text(PD_CASE.format(name=name, kp=kp, kd=kd), encoding="utf-8")
    return path


def read_csv(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    with path.open(encoding="utf-8", newline="") as fh:
        reader = csv.DictReader(fh)
        return list(reader.fieldnames or []), list(reader)


def test_cases_lists_every_registered_case(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["cases"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == len(case_names()) == 27
    for name, line in zip(case_names(), lines, strict=True):
        assert line.split()[0] == name
        assert load_case(name).description in line


def test_run_writes_the_run_folder_and_refuses_to_overwrite(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path, out = pd_case(tmp_path), tmp_path / "out"
    assert main(["run", str(path), "--out", str(out)]) == 0
    run = out / "pd-hold"
    result = SimulationResult.load(run / "result.h5")
    assert result.status == "ok" and result.n_samples == 50
    shapes = {k: v.shape for k, v in result.reference.items()}
    assert shapes == {"target_position": (50, 3), "target_quaternion": (50, 4), "q": (50, 12),
                      "qd": (50, 12), "internal_force": (50, 12)}  # fmt: skip
    assert result.units["reference/q"] == "rad"
    assert result.units["reference/internal_force"] == "N, N m"
    np.testing.assert_allclose(result.target_position[0], result.reference["target_position"][0],
                               atol=1e-9)  # fmt: skip
    assert result.config_dict()["name"] == "pd-hold"  # the config is the case file as run
    header, rows = read_csv(run / "metrics.csv")
    assert header == COLUMNS and [r["stat"] for r in rows] == ["mean", "rms"]
    assert {(r["case"], r["method"], r["friction"]) for r in rows} == {("pd-hold", "pd", "none")}
    assert list(run.glob("*.png"))
    # the stored case.toml repeats the run
    assert load_case(run / "case.toml").to_dict() == load_case(path).to_dict()

    stamp = (run / "result.h5").stat().st_mtime_ns
    capsys.readouterr()
    assert main(["run", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("spacecoop: error:") and str(run) in err and "--force" in err
    assert (run / "result.h5").stat().st_mtime_ns == stamp

    assert main(["run", str(path), "--out", str(out), "--force", "--duration", "0.02"]) == 0
    (old,) = out.glob("pd-hold.old-*")
    assert (old / "result.h5").stat().st_mtime_ns == stamp  # moved aside, not deleted
    assert SimulationResult.load(run / "result.h5").n_samples == 20


def test_diverged_run_keeps_partial_result_and_metrics(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # explicit integration of a 1e7 N m/rad joint spring at 1 ms is unstable: the grasp
    # loops open within a few milliseconds
    path = pd_case(tmp_path, "pd-stiff", kp=1e7, kd=0.0)
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 1
    assert "diverged" in capsys.readouterr().out
    run = tmp_path / "out" / "pd-stiff"
    result = SimulationResult.load(run / "result.h5")
    assert result.status == "diverged" and 0 < result.n_samples < 50
    assert result.reference["q"].shape == (result.n_samples, 12)
    _, rows = read_csv(run / "metrics.csv")
    assert len(rows) == 2 and all(math.isfinite(float(r["x"])) for r in rows)


def test_worker_records_failures_and_divergence_without_raising(tmp_path: Path) -> None:
    stiff = load_case(pd_case(tmp_path, "pd-stiff", kp=1e7, kd=0.0))
    # a case that loads but cannot run (keys are checked on loading: only a run table
    # changed behind the loader's back gets this far)
    good = load_case(pd_case(tmp_path, "pd-bad"))
    bad = dataclasses.replace(good, run={**good.run, "integrator": "euler"})
    diverged = execute_job(Job("a", stiff, tmp_path / "out", None))
    failed = execute_job(Job("b", bad, tmp_path / "out", None))
    assert diverged.status == "diverged" and len(diverged.rows) == 2
    assert failed.status == "failed" and "integrator" in failed.message and failed.rows == []
    error = (tmp_path / "out" / "pd-bad" / "error.txt").read_text()
    assert error.startswith("ValueError") and "Traceback" in error
    assert (tmp_path / "out" / "pd-bad" / "case.toml").is_file()


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["run", "Z-nothing", "--out", "OUT"], "unknown case 'Z-nothing'"),
        (["run", "A-afismc-none", "--out", "OUT", "--duration", "-1"], "duration must be"),
        (["run", "A-afismc-none", "--out", "OUT", "--duration", "0.0105"], "whole number"),
        (["run", "missing.toml", "--out", "OUT"], "missing.toml"),
        (["reproduce", "--out", "OUT", "--jobs", "0"], "jobs must be"),
        (["reproduce", "--out", "OUT", "--duration", "0"], "duration must be"),
        (["reproduce", "--out", "OUT", "--scheduler", "tcp://h:8786"], "needs executor 'dask'"),
        (["report", "OUT"], "is not a folder"),
    ],
)
def test_errors_exit_2_with_a_message(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], needle: str
) -> None:
    argv = [str(tmp_path / "out") if a == "OUT" else a for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("spacecoop: error:") and needle in err
    assert not (tmp_path / "out").exists()  # nothing was written


def test_bad_case_file_error_names_file_and_key(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = pd_case(tmp_path)
    path.write_text(path.read_text().replace("[run]", "[run]\nspeed = 2"), encoding="utf-8")
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and "'run.speed'" in err


def test_reproduce_refuses_an_existing_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "paper"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert main(["reproduce", "--out", str(out), "--duration", "0.05"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("spacecoop: error:") and str(out) in err and "--force" in err
    assert [p.name for p in tmp_path.iterdir()] == ["paper"]
    assert (out / "notes.txt").read_text() == "mine"


def test_move_aside_never_deletes(tmp_path: Path) -> None:
    empty, full = tmp_path / "empty", tmp_path / "full"
    empty.mkdir()
    assert move_aside(empty) is None and not empty.exists()
    assert move_aside(tmp_path / "absent") is None
    names = []
    for i in range(3):  # several in the same second get distinct names
        full.mkdir()
        (full / "f").write_text(str(i))
        moved = move_aside(full)
        assert moved is not None and moved.name.startswith("full.old-")
        names.append(moved.name)
    assert len(set(names)) == 3
    assert sorted((tmp_path / n / "f").read_text() for n in names) == ["0", "1", "2"]


@pytest.mark.slow
def test_reproduce_end_to_end(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "paper"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    argv = ["reproduce", "--out", str(out), "--duration", "0.05", "--jobs", "2", "--force"]
    assert main(argv) == 0
    (old,) = tmp_path.glob("paper.old-*")
    assert (old / "notes.txt").read_text() == "mine"
    for name in case_names():
        assert SimulationResult.load(out / name / "result.h5").n_samples == 50
        assert (out / name / "metrics.csv").is_file()
    sweep = sorted(p.name for p in (out / "phi_sweep").iterdir())
    assert sweep == sorted(f"A-ismc_sat-none-phi{phi:g}" for phi in PHI_SWEEP)
    # reproduce runs the groups paper, beyond, robots and long by default; the long runs have
    # their own folder and figures, and their Eq. 51 rows join metrics.csv with codes LA and LB
    n_runs = sum(len(case_names(g)) for g in ("paper", "beyond", "robots", "long"))
    for name in case_names("long"):
        assert SimulationResult.load(out / "long" / name / "result.h5").n_samples == 50
    header, rows = read_csv(out / "metrics.csv")
    assert header == COLUMNS and len(rows) == n_runs * 2
    keys = {(r["case"], r["method"], r["friction"], r["stat"]) for r in rows}
    assert len(keys) == n_runs * 2
    codes = {"A", "B", "C3", "C5", "BN", "C3N", "C5N"} | {"R3", "UR5", "PANDA"}
    assert {r["case"] for r in rows} == codes | {"LA", "LB"}
    assert {p.name.split("_")[0] for p in (out / "figures").glob("*.png")} == codes
    assert sorted(p.name for p in (out / "long" / "figures").iterdir()) == [
        "LA_windows.png", "LB_windows.png"]  # fmt: skip
    text = (out / "report.md").read_text()
    assert all(name in text for name in case_names("all"))
    assert "## Long horizon" in text
    assert "boundary layer Φ" in text and "A-ismc_sat-none-phi0.005" in text
    stdout = capsys.readouterr().out
    assert "total wall time" in stdout

    (out / "report.md").unlink()
    assert main(["report", str(out)]) == 0
    rebuilt = (out / "report.md").read_text()
    assert all(name in rebuilt for name in case_names("all")) and "boundary layer Φ" in rebuilt
    assert "## Long horizon" in rebuilt


@pytest.mark.slow
def test_reproduce_on_dask(tmp_path: Path) -> None:
    # the test extras install dask.distributed: a missing one is a failure, not a skip
    names = ["B-afismc-linear", "C3N-ismc_sign-linear"]
    out = reproduce(tmp_path / "dask", jobs=2, duration=0.05, names=names, executor="dask")
    _, rows = read_csv(out / "metrics.csv")
    assert [(r["case"], r["method"], r["stat"]) for r in rows] == [
        ("B", "afismc", "mean"), ("B", "afismc", "rms"),
        ("C3N", "ismc_sign", "mean"), ("C3N", "ismc_sign", "rms"),
    ]  # fmt: skip
    for name in names:
        assert SimulationResult.load(out / name / "result.h5").status == "ok"
    assert (out / "report.md").is_file()


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


@pytest.mark.slow
def test_reproduce_on_a_dask_scheduler(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """``spacecoop reproduce --executor dask --scheduler ADDR`` against a scheduler and two
    single-threaded workers started here on the loopback (separate processes, as on a
    cluster), two cases and the Φ sweep's base left out to keep it short."""
    from distributed import Client

    names = ["A-afismc-none", "C5N-ismc_sat-linear"]
    monkeypatch.setattr(reproduce_module, "case_names",
                        lambda group="paper": list(names) if group == "paper" else [])  # fmt: skip
    addr = f"tcp://127.0.0.1:{_free_port()}"
    log = (tmp_path / "dask.log").open("w")
    dask = str(Path(sys.executable).with_name("dask"))  # the dask CLI of this environment
    procs = [
        subprocess.Popen(
            [dask, "scheduler", "--host", "127.0.0.1", "--port", addr.rsplit(":", 1)[1],
             "--no-dashboard"], stdout=log, stderr=log,
        )
    ]  # fmt: skip
    try:
        with Client(addr, timeout=60) as client:  # waits until the scheduler listens
            procs.append(
                subprocess.Popen(
                    [dask, "worker", addr, "--nworkers", "2", "--nthreads", "1",
                     "--no-dashboard"],
                    stdout=log, stderr=log,
                )
            )  # fmt: skip
            client.wait_for_workers(2, timeout=120)
        out = tmp_path / "on-dask"
        argv = ["reproduce", "--out", str(out), "--duration", "0.05", "--executor", "dask",
                "--scheduler", addr]  # fmt: skip
        assert main(argv) == 0
    finally:
        for proc in reversed(procs):
            proc.terminate()
        for proc in reversed(procs):
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
        log.close()
    _, rows = read_csv(out / "metrics.csv")
    assert [(r["case"], r["method"], r["stat"]) for r in rows] == [
        ("A", "afismc", "mean"), ("A", "afismc", "rms"),
        ("C5N", "ismc_sat", "mean"), ("C5N", "ismc_sat", "rms"),
    ]  # fmt: skip
    for name in names:
        assert SimulationResult.load(out / name / "result.h5").n_samples == 50
    assert "total wall time" in capsys.readouterr().out


def test_systems_lists_the_presets(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["systems"]) == 0
    assert capsys.readouterr().out.split() == [
        "panda_pair", "paper", "paper3", "paper_uncertain", "ur5_pair"]  # fmt: skip


def test_show_a_preset_and_a_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["show", "paper"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("System 'paper': 2 arm(s), 12 joints")
    # Table 1's initial angles put the end effectors at (+-0.2991, 0.0008, 0.6024) m and the
    # target frame at their midpoint
    assert "end effector 1 at t = 0: [0.2991, 0.0008, 0.6024] m" in out
    assert "end effector 2 at t = 0: [-0.2991, 0.0008, 0.6024] m" in out
    assert "target frame at t = 0: [0.0, 0.0008, 0.6024] m" in out
    mine = load_preset("paper_uncertain").replace(name="my_robot")
    path = save_system(mine, tmp_path / "robot.toml")
    assert main(["show", str(path)]) == 0
    assert capsys.readouterr().out.startswith("System 'my_robot': 2 arm(s)")
    assert main(["show", "nope"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("spacecoop: error:") and "'nope'" in err and "paper_uncertain" in err
