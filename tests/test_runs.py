"""Runs you can trust (issue 10): each fault a new user met, and what must happen instead.

* A run folder is complete (with ``complete.toml``) or absent: a write that fails in the
  middle of a run (an injected failing writer; a full tmpfs) ends with one error naming
  the path, leaves nothing under the run's name and does not block the next attempt.
* A saved ``config`` is a case file that re-runs bit for bit, embedding a custom system.
* An edited copy of a registered case is never labelled as the paper's case.
* Errors name the file and the key before anything runs; a non-internal ``f_Id`` is refused.
* ``--out`` naming a file, or a duration whose file would not fit, is refused up front.
* ``reproduce --cases`` selects, Ctrl-C stops cleanly and ``--resume`` completes to the
  metrics of an uninterrupted run.
"""

from __future__ import annotations

import csv
import dataclasses
import errno
import os
import shlex
import shutil
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

from spacecoop.cli import main
from spacecoop.experiments.analysis.metrics import metrics_rows
from spacecoop.experiments.cases import case_names, case_path, load_case, modified_from_paper
from spacecoop.experiments.paper.report import write_report
from spacecoop.experiments.paper.reproduce import PHI_SWEEP, rebuild_report, select_cases
from spacecoop.experiments.run import runner
from spacecoop.experiments.run.runfolder import RECORD_FILE, RunFolderError, read_record
from spacecoop.model.io import save_system
from spacecoop.model.presets import load_preset
from spacecoop.sim import SimulationResult, simulate
from spacecoop.sim.recorder import ResultWriter

SPACECOOP = [sys.executable, "-m", "spacecoop.cli"]

PD_CASE = """\
name = "{name}"
description = "joint PD about the initial posture (a test case)"
[plant]
system = "{system}"
[controller]
kind = "pd"
gains = {{ Kp = 50.0, Kd = 10.0 }}
[run]
duration_s = {duration}
"""


def pd_case(folder: Path, name: str = "pd-hold", system: str = "paper", duration=0.05) -> Path:
    path = folder / f"{name}.toml"
    path.write_text(PD_CASE.format(name=name, system=system, duration=duration), "utf-8")
    return path


def siblings(parent: Path) -> list[str]:
    return sorted(p.name for p in parent.iterdir()) if parent.is_dir() else []


def edited_copy(folder: Path, file_name: str, edits: dict[str, str]) -> Path:
    text = case_path("B-afismc-linear").read_text(encoding="utf-8")
    for old, new in edits.items():
        assert old in text
        text = text.replace(old, new)
    path = folder / file_name
    path.write_text(text, encoding="utf-8")
    return path


# ----------------------------------------------------------------------- complete or absent


def test_failed_write_leaves_nothing_and_does_not_block_a_rerun(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # 10 s = 10000 samples: three blocks streamed to result.h5, the disk "fills" at the second
    case = load_case(pd_case(tmp_path, duration=10.0))
    out = tmp_path / "out"
    append = ResultWriter.append
    calls = []

    def full_disk(self: ResultWriter, block: SimulationResult) -> None:
        calls.append(block.n_samples)
        if len(calls) % 2 == 0:
            raise OSError(errno.ENOSPC, "No space left on device", str(self._tmp))
        append(self, block)

    with monkeypatch.context() as mp:
        mp.setattr(ResultWriter, "append", full_disk)
        with pytest.raises(RunFolderError, match="No space left on device") as info:
            runner.run_case(case, out)
        assert calls == [4096, 4096]  # it failed in the middle of the run
        assert str(out / "pd-hold") in str(info.value)
        assert siblings(out) == []  # no run folder, no partial sibling
        capsys.readouterr()
        assert main(["run", str(case.source), "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("spacecoop: error: could not write the run folder")
        assert "Traceback" not in err and siblings(out) == []
    outcome = runner.run_case(case, out)  # the next attempt is not blocked
    assert outcome.status == "ok" and siblings(out) == ["pd-hold"]
    record = read_record(out / "pd-hold")
    assert record is not None and record["status"] == "ok"
    assert set(record["versions"]) == {"spacecoop", "numpy", "numba", "h5py", "python"}
    assert record["files"]["result.h5"] == (out / "pd-hold" / "result.h5").stat().st_size
    assert {"host", "written", "simulation_time_s", "total_time_s"} <= set(record)


def _mount_tmpfs(path: Path, size: str) -> bool:
    path.mkdir()
    if os.geteuid() != 0 or shutil.which("mount") is None:
        return False
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                          capture_output=True)  # fmt: skip
    return done.returncode == 0


def test_full_filesystem_gives_one_clear_error(tmp_path: Path) -> None:
    # a real disk that fills up during the run: 200 kB pass the up-front estimate for
    # result.h5 (103 kB) but not the result and its four figures (~300 kB)
    disk = tmp_path / "disk"
    if not _mount_tmpfs(disk, "200k"):
        pytest.skip("cannot mount a tmpfs here (not root); the injected writer test covers it")
    try:
        case = pd_case(tmp_path)
        done = subprocess.run([*SPACECOOP, "run", str(case), "--out", str(disk / "out")],
                              capture_output=True, text=True, timeout=600)  # fmt: skip
        assert done.returncode == 2, done.stderr  # not a segfault (139)
        assert "could not write the run folder" in done.stderr
        assert str(disk / "out" / "pd-hold") in done.stderr
        assert "No space left on device" in done.stderr and "Traceback" not in done.stderr
        assert siblings(disk / "out") == []
    finally:
        subprocess.run(["umount", str(disk)], check=False)


def test_report_reads_only_complete_runs_and_lists_the_others(tmp_path: Path) -> None:
    out = tmp_path / "out"
    runner.run_case(load_case(pd_case(tmp_path)), out)
    shutil.copytree(out / "pd-hold", out / "pd-cut")
    (out / "pd-cut" / RECORD_FILE).unlink()  # as an interrupted run (or an old version) left it
    text = rebuild_report(out).read_text(encoding="utf-8")
    head, incomplete = text.split("## Incomplete run folders")
    assert "`pd-hold`" in head and "pd-cut" not in head
    assert "`pd-cut`" in incomplete


# ----------------------------------------------------------------------------- provenance


def test_saved_config_reruns_bit_for_bit_with_the_system_embedded(tmp_path: Path) -> None:
    robot = load_preset("paper_uncertain").replace(name="my_robot")
    save_system(robot, tmp_path / "robot.toml")
    case = load_case(pd_case(tmp_path, "mine", system="robot.toml", duration=0.1))
    first = runner.run_case(case, tmp_path / "a", duration=0.03)
    a = SimulationResult.load(first.directory / "result.h5")
    assert a.config == (first.directory / "case.toml").read_text(encoding="utf-8")
    cfg = tomllib.loads(a.config)
    assert cfg["run"]["duration_s"] == 0.03  # what ran, not the file's 0.1 s
    assert cfg["plant"]["system"]["name"] == "my_robot"  # the parameters, not a path
    saved = tmp_path / "elsewhere" / "config.toml"
    saved.parent.mkdir()
    saved.write_text(a.config, encoding="utf-8")
    (tmp_path / "robot.toml").unlink()  # the re-run needs no other file
    assert main(["run", str(saved), "--out", str(tmp_path / "b")]) == 0
    b = SimulationResult.load(tmp_path / "b" / "mine" / "result.h5")
    assert b.config == a.config and b.n_samples == a.n_samples == 30
    for name in ("t", "q", "qd", "tau", "target_position", "ee_wrench", "internal_force"):
        np.testing.assert_array_equal(getattr(b, name), getattr(a, name), err_msg=name)
    for key, value in a.controller.items():
        np.testing.assert_array_equal(b.controller[key], value, err_msg=key)


def _datasets(path: Path) -> dict[str, np.ndarray]:
    import h5py

    out: dict[str, np.ndarray] = {}
    with h5py.File(path, "r") as f:
        f.visititems(
            lambda name, obj: out.__setitem__(name, obj[()]) if hasattr(obj, "shape") else None
        )
    return out


@pytest.mark.slow
def test_registered_tde_case_reruns_bit_for_bit_in_another_process(tmp_path: Path) -> None:
    """README: ``spacecoop run runs/A-afismc-none/case.toml --out again`` repeats a run bit for
    bit. A registered TDE case (AFISMC, 60 samples) in one process, its saved ``case.toml`` in
    a second: every dataset of ``result.h5`` equal, ``reference/``, ``invariants/momentum`` and
    ``invariants/loop_closure`` included."""
    cmd = [sys.executable, "-m", "spacecoop.cli", "run"]
    subprocess.run([*cmd, "A-afismc-none", "--out", str(tmp_path / "a"), "--duration", "0.06"],
                   check=True, capture_output=True)  # fmt: skip
    saved = tmp_path / "a" / "A-afismc-none" / "case.toml"
    subprocess.run([*cmd, str(saved), "--out", str(tmp_path / "b")], check=True,
                   capture_output=True)  # fmt: skip
    (b_dir,) = (tmp_path / "b").iterdir()
    a = _datasets(saved.parent / "result.h5")
    b = _datasets(b_dir / "result.h5")
    assert a.keys() == b.keys()
    for key in ("reference/target_position", "invariants/momentum", "invariants/loop_closure"):
        assert key in a, sorted(a)
    assert a["t"].size == 60
    for key, value in a.items():
        np.testing.assert_array_equal(b[key], value, err_msg=key)


def test_an_edited_copy_is_not_labelled_as_the_paper_case(tmp_path: Path) -> None:
    edits = {"delay_steps = 1": "delay_steps = 2", "duration_s = 10.0": "duration_s = 0.03"}
    named = load_case(edited_copy(tmp_path, "my-copy.toml", edits))
    same = load_case(edited_copy(tmp_path, "B-afismc-linear.toml", edits))
    assert named.name == same.name == "B-afismc-linear"
    assert not named.registered and named.run_name == named.code == "my-copy"
    assert same.run_name == same.code == "B-afismc-linear-modified"
    short = {"duration_s = 10.0": "duration_s = 0.03"}
    shorter = load_case(edited_copy(tmp_path, "short.toml", short))
    assert shorter.registered and (shorter.run_name, shorter.code) == ("B-afismc-linear", "B")
    assert load_case("BN-afismc-linear").code == "BN"
    text = named.dumps()
    assert 'name = "my-copy"' in text and "delay_steps = 2" in text


def test_a_registered_case_with_another_duration_is_kept_out_of_the_comparison(
    tmp_path: Path,
) -> None:
    # `spacecoop run A-afismc-none --duration 0.03`: the registered settings, so the paper's
    # name and code, but not the paper's 10-s run: marked, and no ratio to the paper's value
    case = load_case("A-afismc-none")
    assert modified_from_paper(case.dumps()) == ""
    assert modified_from_paper(case.dumps(0.03)) == "duration 0.03 s"
    assert modified_from_paper(pd_case(tmp_path).read_text(encoding="utf-8")) == ""
    out = tmp_path / "out"
    runner.run_case(case, out, duration=0.03)
    table4 = rebuild_report(out).read_text(encoding="utf-8").split("### Table 4:")[1]
    table4 = table4.split("### Table 5:")[0]
    ours = [ln for ln in table4.splitlines() if "A-afismc-none" in ln]
    assert ours and all("`A-afismc-none` (modified: duration 0.03 s)" in ln for ln in ours)
    assert not any("ours/paper" in ln for ln in ours)
    assert "Runs marked *modified* were not run as the paper ran them (duration 0.03 s" in (
        out / "report.md"
    ).read_text(encoding="utf-8")
    # the same run of the paper's duration keeps its ratios (report from its record alone)
    record = runner.read_outcome(out / "A-afismc-none")
    assert record is not None
    paper_like = dataclasses.replace(record, config=case.dumps()).record(out)
    assert paper_like.modified == ""
    text = write_report(tmp_path / "r", [paper_like]).read_text(encoding="utf-8")
    assert any("A-afismc-none" in ln and "ours/paper" in ln for ln in text.splitlines())


# ------------------------------------------------------------------------- errors up front


@pytest.mark.parametrize(
    ("edit", "key"),
    [
        ("Lambda1 = [", "controller.gains.Lambda1: got -1; want a finite number > 0"),
        ("Kp = [", "controller.internal_force.Kp: got -1; want a finite number >= 0"),
    ],
)
def test_controller_errors_name_file_and_key(tmp_path: Path, edit: str, key: str) -> None:
    text = case_path("B-afismc-linear").read_text(encoding="utf-8")
    lines = [line.split("=")[0] + "= -1" if line.startswith(edit) else line
             for line in text.splitlines()]  # fmt: skip
    path = tmp_path / "bad.toml"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    with pytest.raises(ValueError) as info:
        load_case(path).build(0.01)
    assert str(info.value).startswith(f"{path}: {key}")


def test_a_non_internal_f_Id_is_refused_naming_its_internal_part(tmp_path: Path) -> None:
    path = edited_copy(tmp_path, "push.toml", {"f_Id = [20, 0, 0, 0, 0, 0, -20,":
                                               "f_Id = [20, 0, 0, 0, 0, 0, 0,"})  # fmt: skip
    with pytest.raises(ValueError) as info:
        load_case(path).build(0.01)
    msg = str(info.value)
    assert msg.startswith(f"{path}: controller.internal_force.f_Id") and "not" in msg
    # equal shares of the 20 N net force leave +-10 N along x (Eq. 17-19)
    assert "[10.0, 0.0, 0.0, 0.0, 0.0, 0.0, -10.0," in msg


def test_out_naming_a_file_is_refused_before_any_work(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "file").write_text("mine")
    monkeypatch.setattr("spacecoop.experiments.cases.Case.build", lambda *a: pytest.fail())
    assert main(["run", str(pd_case(tmp_path)), "--out", str(tmp_path / "file")]) == 2
    err = capsys.readouterr().err
    assert "--out" in err and str(tmp_path / "file") in err and "not a folder" in err
    assert main(["reproduce", "--out", str(tmp_path / "file" / "x")]) == 2
    assert "--out" in capsys.readouterr().err
    assert (tmp_path / "file").read_text() == "mine"


def test_a_duration_that_cannot_fit_is_refused_with_the_estimate(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["run", "A-afismc-none", "--out", str(tmp_path / "out"), "--duration", "1e9"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("spacecoop: error: duration 1e+09 s (1000000000000 samples")
    assert "TB" in err and "free" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()
    # reproduce adds up the runs of the paper, beyond and robots groups and the Φ sweep
    # before starting any (the long group's are checked as a set of their own)
    runs = len(case_names("paper")) + len(case_names("beyond")) + len(case_names("robots"))
    runs += len(PHI_SWEEP)
    assert main(["reproduce", "--out", str(tmp_path / "out"), "--duration", "1e7"]) == 2
    err = capsys.readouterr().err
    assert f"for result.h5 of {runs} runs" in err and not (tmp_path / "out").exists()


def test_reproduce_refusal_names_command_line_options(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "paper").mkdir()
    assert main(["reproduce", "--out", str(tmp_path / "paper")]) == 2
    err = capsys.readouterr().err
    assert "--resume" in err and "--force" in err and "force=True" not in err


def test_cases_patterns_select_registered_cases() -> None:
    paper_a = ["A-afismc-none", "A-ismc_sat-none", "A-ismc_sign-none"]
    assert select_cases("A-*", "paper") == paper_a
    # the default groups include "beyond": spacecoop's own laws on case A
    assert select_cases("A-*") == sorted([*paper_a, "A-pismc-none", "A-tsismc-none"])
    assert select_cases("C5-afismc-*, BN-ismc_sign-linear") == [
        "BN-ismc_sign-linear", "C5-afismc-linear", "C5-afismc-stribeck"]  # fmt: skip
    with pytest.raises(ValueError, match="'Z\\*' matches no registered case"):
        select_cases("A-*,Z*")


def test_an_empty_cache_is_detected(tmp_path: Path) -> None:
    code = "from spacecoop._jit import cache_ready; print(cache_ready())"
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert done.stdout.strip() == "False"


# ------------------------------------------------------------------------ Ctrl-C and resume

CASES = "A-afismc-none,A-ismc_sign-none,B-afismc-*"
SELECTION = ["--cases", CASES, "--duration", "0.5", "--jobs", "1"]


@pytest.mark.slow
@pytest.mark.parametrize("presses", [1, 2])
def test_ctrl_c_stops_the_workers_mid_run(tmp_path: Path, presses: int) -> None:
    """README: Ctrl-C stops the workers, each at its next 2 % of progress (a second Ctrl-C
    stops waiting). Two 60-s runs (several seconds each) are interrupted once both have
    started: no run completes (workers that ran on would finish theirs), exit 130, no
    traceback; after one press, no partial folder is left either."""
    out = tmp_path / "cut"
    args = ["reproduce", "--out", str(out), "--cases", "A-afismc-none,A-ismc_sign-none",
            "--duration", "60", "--jobs", "2"]  # fmt: skip

    def default_sigint() -> None:
        signal.signal(signal.SIGINT, signal.SIG_DFL)

    proc = subprocess.Popen(
        [*SPACECOOP, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=True, preexec_fn=default_sigint,
    )  # fmt: skip
    deadline = time.monotonic() + 600
    while len(list(out.glob(".*.partial-*"))) < 2 and time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    time.sleep(0.5)  # both runs under way, far from their end
    for _ in range(presses):
        os.killpg(proc.pid, signal.SIGINT)
        time.sleep(0.2)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr + stdout and "interrupted" in stderr
    assert not list(out.glob(f"*/{RECORD_FILE}")), "a run went on to its end"
    if presses == 1:
        time.sleep(0.5)
        assert not list(out.glob(".*")), sorted(p.name for p in out.iterdir())


@pytest.mark.slow
def test_resume_reruns_only_the_edited_complete_run(tmp_path: Path) -> None:
    """README: ``--resume`` keeps every complete run whose ``case.toml`` is the one it would
    write now and runs the others; a folder it replaces is moved aside, never deleted. Of
    two complete runs, the case file of one is edited: only that one reruns, its old
    folder kept as ``<name>.old-<time>``, the other untouched."""
    cases = tmp_path / "cases"
    cases.mkdir()
    src = case_path("A-afismc-none").read_text(encoding="utf-8")
    mine = cases / "mine.toml"
    mine.write_text(src.replace('name = "A-afismc-none"', 'name = "mine"'), encoding="utf-8")
    out = tmp_path / "r"
    args = ["reproduce", "--out", str(out), "--beyond", str(cases), "--cases",
            "mine,A-ismc_sign-none", "--duration", "0.02", "--jobs", "1"]  # fmt: skip
    assert main(args) == 0
    edited, kept = out / "mine", out / "A-ismc_sign-none"
    assert (edited / RECORD_FILE).is_file() and (kept / RECORD_FILE).is_file()
    record, result = (kept / RECORD_FILE).read_bytes(), (kept / "result.h5").stat().st_mtime_ns
    mine.write_text(mine.read_text().replace("delay_steps = 1", "delay_steps = 2"))
    assert main([*args, "--resume"]) == 0
    (old,) = out.glob("mine.old-*")
    assert "delay_steps = 1" in (old / "case.toml").read_text(encoding="utf-8")
    assert "delay_steps = 2" in (edited / "case.toml").read_text(encoding="utf-8")
    assert (edited / RECORD_FILE).is_file()
    assert (kept / RECORD_FILE).read_bytes() == record  # the other run was not touched
    assert (kept / "result.h5").stat().st_mtime_ns == result
    assert not list(out.glob("A-ismc_sign-none.old-*"))


@pytest.fixture(scope="module")
def uninterrupted_metrics(tmp_path_factory: pytest.TempPathFactory) -> str:
    """``metrics.csv`` of the selection reproduced without interruption (local pool, the
    default executor), once for both executors' interrupted runs: the runs are deterministic
    and it was the same command for both."""
    whole = tmp_path_factory.mktemp("whole") / "whole"
    assert main(["reproduce", "--out", str(whole), *SELECTION]) == 0
    return (whole / "metrics.csv").read_text()


@pytest.mark.slow
@pytest.mark.parametrize("executor", ["local", "dask"])
def test_interrupted_reproduce_resumes_to_the_uninterrupted_metrics(
    tmp_path: Path, executor: str, uninterrupted_metrics: str
) -> None:
    out = tmp_path / "cut"
    args = ["reproduce", "--out", str(out), *SELECTION, "--executor", executor]

    # a shell starts background jobs with SIGINT ignored, which Python would keep: restore it
    def default_sigint() -> None:
        signal.signal(signal.SIGINT, signal.SIG_DFL)

    proc = subprocess.Popen(
        [*SPACECOOP, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=True, preexec_fn=default_sigint,
    )  # fmt: skip
    deadline = time.monotonic() + 600
    while not any(out.glob(f"*/{RECORD_FILE}")) and time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal does: the whole group
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr + stdout and "Error" not in stderr
    assert "interrupted" in stderr
    command = shlex.split(stderr.split("resume with: ")[1].strip())
    assert command[:2] == ["spacecoop", "reproduce"] and "--resume" in command
    complete = sorted(p.parent.name for p in out.glob(f"*/{RECORD_FILE}"))
    assert 1 <= len(complete) < 4
    assert all(not p.name.startswith(".") for p in out.iterdir())  # no partial run left
    assert main(command[1:]) == 0
    cut = (out / "metrics.csv").read_text()
    assert cut == uninterrupted_metrics
    assert len(cut.splitlines()) == 1 + 4 * 2


# ---------------------------------------------------------------------------- bounded memory


def test_streamed_blocks_equal_the_in_memory_run(tmp_path: Path) -> None:
    # 50 samples in blocks of 16 (4 appends, the last partial) against one in-memory run
    case = load_case(pd_case(tmp_path))
    plant, controller, _, _, kw = case.build()
    whole = simulate(plant, controller, **kw)
    with ResultWriter(tmp_path / "r.h5", 12, 2, block=16) as sink:
        end = simulate(plant, controller, sink=sink, **kw)
        assert end.n_samples == 0 and sink.samples == 50
        sink.finish(config=end.config, status=end.status, message="", meta={"x": 1})
    back = SimulationResult.load(tmp_path / "r.h5")
    assert back.meta == {"x": 1} and back.config == end.config
    for name in ("t", "q", "qd", "tau", "target_quaternion", "ee_wrench", "momentum"):
        np.testing.assert_array_equal(getattr(back, name), getattr(whole, name), err_msg=name)
    assert back.controller.keys() == whole.controller.keys()
    for key, value in whole.controller.items():
        np.testing.assert_array_equal(back.controller[key], value, err_msg=key)
    assert siblings(tmp_path) == ["pd-hold.toml", "r.h5"]  # no temporary file left


@pytest.mark.parametrize("every", [3, 16, 50, 64])
def test_record_every_keeps_every_nth_sample_and_the_observer_sees_all(
    tmp_path: Path, every: int
) -> None:
    # the stride crosses the block edges (blocks of 16) unless it divides 16
    case = load_case(pd_case(tmp_path))
    plant, controller, _, _, kw = case.build()
    whole = simulate(plant, controller, **kw)
    seen: list[np.ndarray] = []
    path = tmp_path / f"r{every}.h5"
    with ResultWriter(path, 12, 2, block=16, record_every=every,
                      observe=lambda block, rows: seen.append(block.t.copy())) as sink:  # fmt: skip
        end = simulate(plant, controller, sink=sink, **kw)
        assert sink.samples == 50 and sink.stored == len(range(0, 50, every))
        sink.finish(config=end.config, status=end.status, message="", meta={})
    np.testing.assert_array_equal(np.concatenate(seen), whole.t)
    back = SimulationResult.load(path)
    assert back.meta == {"record_every": every}
    for name in ("t", "q", "tau", "target_quaternion", "ee_wrench", "loop_closure"):
        want = getattr(whole, name)[::every]
        np.testing.assert_array_equal(getattr(back, name), want, err_msg=name)
    for key, value in whole.controller.items():
        np.testing.assert_array_equal(back.controller[key], value[::every], err_msg=key)


def test_a_thinned_run_keeps_the_full_rate_metrics(tmp_path: Path) -> None:
    # run.record_every thins result.h5 only: metrics.csv is that of every sample
    case = load_case(pd_case(tmp_path))
    full = runner.run_case(case, tmp_path / "full")
    thin = runner.run_case(case.with_run(record_every=7), tmp_path / "thin")
    assert (thin.directory / "metrics.csv").read_text() == (
        full.directory / "metrics.csv"
    ).read_text()
    record = tomllib.loads((thin.directory / "complete.toml").read_text())
    assert record["record_every"] == 7 and record["samples"] == 50
    back = SimulationResult.load(thin.directory / "result.h5")
    assert back.n_samples == len(range(0, 50, 7)) and back.meta["record_every"] == 7
    assert "record_every = 7" in (thin.directory / "case.toml").read_text()


def test_record_every_errors_name_the_key(tmp_path: Path) -> None:
    case = load_case(pd_case(tmp_path))
    for bad in (0, -2, 1.5, "3", True):
        with pytest.raises(ValueError, match=r"run\.record_every must be a whole number >= 1"):
            case.with_run(record_every=bad)
    with pytest.raises(ValueError, match=r"run\.compression must be one of 'lz4', 'gzip'"):
        case.with_run(compression="zip")


PEAK = """
import sys, tracemalloc
from pathlib import Path
from spacecoop.experiments.cases import load_case
from spacecoop.experiments.run.runner import warm_up
from spacecoop.sim import simulate
from spacecoop.sim.recorder import ResultWriter

case = load_case(sys.argv[1])
plant, controller, reference, _, kw = case.build(float(sys.argv[2]))
warm_up(plant, kw["dt_control"])
n, m = plant.model.n_joints, plant.model.n_arms
tracemalloc.start()
if sys.argv[3] == "stream":
    with ResultWriter(Path(sys.argv[4]), n, m) as sink:
        end = simulate(plant, controller, sink=sink, **kw)
        sink.finish(config=end.config, status=end.status, message="", meta={})
else:
    simulate(plant, controller, **kw)
print(tracemalloc.get_traced_memory()[1])
"""


def _peak(case: Path, duration: float, mode: str, out: Path) -> int:
    done = subprocess.run([sys.executable, "-c", PEAK, str(case), str(duration), mode, str(out)],
                          capture_output=True, text=True, timeout=600, check=True)  # fmt: skip
    return int(done.stdout.split()[-1])


@pytest.mark.slow
def test_streamed_run_memory_does_not_grow_with_the_samples(tmp_path: Path) -> None:
    # Peak Python-heap memory (tracemalloc sees every numpy buffer) of simulate() at 5 s and
    # 40 s (5000 and 40000 samples). Streamed, the sample buffers are one block and the joint
    # PD's reference rows are made per segment; what still grows is the time vector handed
    # to the controller (one double per sample).
    case = pd_case(tmp_path, duration=40.0)
    growth = {}
    for mode in ("stream", "memory"):
        a = _peak(case, 5.0, mode, tmp_path / f"{mode}-a.h5")
        b = _peak(case, 40.0, mode, tmp_path / f"{mode}-b.h5")
        growth[mode] = (b - a) / 35_000  # bytes per added sample
    allowed = 8 * 1 * 3  # t, generous
    assert growth["stream"] < allowed, growth
    assert growth["memory"] > 4 * allowed, growth  # the unstreamed loop keeps every sample
    back = SimulationResult.load(tmp_path / "stream-b.h5")
    assert back.n_samples == 40_000 and np.all(np.isfinite(back.q))


LONG_PD = Path(__file__).parent / "data" / "long_pd.toml"
RSS = """
import resource, sys
from spacecoop.cli import main
code = main(["run", sys.argv[1], "--out", sys.argv[2], "--duration", sys.argv[3]])
print("peak_kB", resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, code)
"""


def _peak_rss_kB(case: Path, out: Path, duration: float) -> int:
    done = subprocess.run([sys.executable, "-c", RSS, str(case), str(out), str(duration)],
                          capture_output=True, text=True, timeout=1200, check=True)  # fmt: skip
    _, peak, code = done.stdout.split()[-3:]
    assert code == "0", done.stderr
    return int(peak)


@pytest.mark.slow
def test_a_long_run_folder_is_written_in_flat_memory(tmp_path: Path) -> None:
    # Peak RSS of `spacecoop run` (planning, simulation, result.h5, metrics, figures) at 20 s
    # and 200 s (2e4 and 2e5 samples) of a PD + PI run on the base-relative circle. On main
    # before the reference was planned window by window it grew by ~3 kB per sample (60 s:
    # 477 MB, 600 s: 2085 MB); now the longer run may only add the time vector (1.6 MB)
    # and noise. A first short run fills the numba cache (compiling takes memory of its own).
    _peak_rss_kB(LONG_PD, tmp_path / "warm", 0.05)
    short = _peak_rss_kB(LONG_PD, tmp_path / "short", 20.0)
    long = _peak_rss_kB(LONG_PD, tmp_path / "long", 200.0)
    print(f"\npeak RSS: 20 s {short / 1e3:.0f} MB, 200 s {long / 1e3:.0f} MB")
    assert long < 1.3 * short + 50_000, (short, long)
    record = read_record(tmp_path / "long" / "long-pd")
    assert record is not None and record["status"] == "ok" and record["samples"] == 200_000
    rows = {
        r["stat"]: r for r in csv.DictReader((tmp_path / "long" / "long-pd" / "metrics.csv").open())
    }
    whole = SimulationResult.load(tmp_path / "long" / "long-pd" / "result.h5")
    assert whole.n_samples == 200_000 and np.all(np.isfinite(whole.reference["q"]))
    # the chunked metrics equal the in-memory ones to round-off
    want = metrics_rows(whole, case="x", method="y", friction="z")
    for row in want:
        for axis in ("x", "y", "z", "rx", "ry", "rz"):
            assert float(rows[row["stat"]][axis]) == pytest.approx(row[axis], rel=1e-12, abs=0)


@pytest.mark.slow
def test_a_reference_singular_mid_run_stops_the_run_and_keeps_its_samples(tmp_path: Path) -> None:
    # The paper's helix leaves the workspace at t = 44.011 s (docs/long_horizon.md). Planned
    # window by window, that is found while the run is at t = 40.96 s, the start of the
    # window: the run stops there as diverged, with the planner's message and the file.
    path = tmp_path / "helix-pd.toml"
    text = PD_CASE.format(name="helix-pd", system="paper", duration=45.0)
    text = text.replace('kind = "pd"', 'kind = "pd_track"').replace(
        "gains = { Kp = 50.0, Kd = 10.0 }", ""
    )
    path.write_text(text + '[reference]\nplan_on = "plant"\n', encoding="utf-8")
    case = load_case(path)
    outcome = runner.run_case(case, tmp_path / "out")
    assert outcome.status == "diverged", outcome.message
    assert outcome.message.startswith("the reference could not be planned further at t = ")
    assert f"{path}:" in outcome.message and "singular at t = 44.011 s" in outcome.message
    record = read_record(tmp_path / "out" / "helix-pd")
    assert record is not None and record["status"] == "diverged"
    assert 40_000 < record["samples"] < 44_011
    back = SimulationResult.load(tmp_path / "out" / "helix-pd" / "result.h5")
    assert back.n_samples == record["samples"] and np.all(np.isfinite(back.q))
