"""Tuning: tuning files, Optuna ask/tell on a LocalCluster, resume, the results.

* Tuning files are validated with errors naming the file and the key (the CLI exits 2
  with one line); a search key the case does not have is refused at load.
* On a 2-worker LocalCluster: a short tuning tells every trial, trial 0 is the case's own
  gains, rows go to ``trials.parquet``; an interrupted tuning resumed gives the same trial
  list as an uninterrupted one; a worker killed mid-trial loses no trial and no sample.
* A SIGTERM-ed ``spacecoop tune`` exits 130 and ``--resume`` finishes it, no sample doubled.
* ``spacecoop tune`` end to end: best.toml (that ``spacecoop run`` accepts), the
  validation, tuning.md and tuning.html.
"""

from __future__ import annotations

import os
import signal
from pathlib import Path
from typing import Any

import pytest

from spacecoop.cli import main
from spacecoop.experiments.studies.store import read_runs
from spacecoop.experiments.tuning import load_tuning, tuning_names
from spacecoop.experiments.tuning.run import TRIALS, open_study, run_tuning, trial_list

TUNING = """\
name = "t-tune"
case = "BN-afismc-linear"
[search]
"controller.gains.Lambda1" = { low = 50, high = 5000, log = true, tie = "all" }
"controller.gains.K1" = { low = 5, high = 80, tie = "joint" }
"controller.internal_force.Ki" = { low = 20, high = 500, log = true }
[samples]
samples = %(samples)d
seed = 1
mass = 0.2
friction = { spread = 0.3 }
[objective]
metric = "rms_position"
quantile = 0.95
constraints = { max_torque = 500.0 }
[budget]
trials = %(trials)d
batch = 2
duration_s = %(duration)s
seed = 3
"""


def write(folder: Path, text: str, name: str = "tune.toml") -> Path:
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


def tuning_file(folder: Path, trials: int = 4, samples: int = 2, duration: float = 0.2) -> Path:
    text = TUNING % {"trials": trials, "samples": samples, "duration": duration}
    return write(folder, text)


def _list(out: Path) -> list[tuple[int, str, dict[str, float], float | None]]:
    return trial_list(open_study(out, "t-tune"))


# ----------------------------------------------------------------------------- files


def test_tuning_file_loads(tmp_path: Path) -> None:
    t = load_tuning(tuning_file(tmp_path))
    names = [n for p in t.params for n in p.names]
    assert names[:2] == ["controller.gains.Lambda1", "controller.gains.K1[1]"]
    assert len(names) == 1 + 6 + 1  # K1 one value per joint index, shared by the two arms
    start = t.start_params()
    assert start["controller.gains.K1[2]"] == 30.0 and start["controller.gains.Lambda1"] == 400
    case = t.case_for(start)  # the first trial is the case itself
    assert case.controller["gains"] == t.case.controller["gains"]
    assert (t.validation_seed, t.validation_samples) == (2, 4)
    assert set(tuning_names()) >= {"B-afismc", "B-ismc_sat", "C5-afismc", "C5-ismc_sat"}
    for name in tuning_names():
        load_tuning(name)
    assert main(["tunings"]) == 0


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        (("[budget]", "[budget]\nbogus = 1"), "unknown key 'budget.bogus'"),
        (("[search]", "bogus = 1\n[search]"), "unknown key 'bogus'"),
        (("trials = 4", "trials = 0"), "budget.trials must be a whole number >= 1"),
        (("batch = 2", "batch = 'x'"), "budget.batch"),
        (("seed = 3", "seed = 3\nsampler = 'grid'"), "budget.sampler must be one of"),
        (("duration_s = 0.2", "duration_s = -1"), "budget.duration_s"),
        (("low = 5, high = 80", "low = 80, high = 5"), "search.controller.gains.K1.high"),
        (
            ("low = 5, high = 80", "high = 80"),
            "missing required key 'search.controller.gains.K1.low'",
        ),  # noqa: E501
        (
            ("low = 5, high = 80", "low = 25, high = 80"),
            "search.controller.gains.K1 must be a range",
        ),
        (('tie = "joint"', 'tie = "all"'), "search.controller.gains.K1.tie"),
        (('tie = "joint"', 'tie = "arm"'), "search.controller.gains.K1.tie must be one of"),
        (
            ("low = 20, high = 500, log = true", "low = 0, high = 500, log = true"),
            "low must be positive",
        ),  # noqa: E501
        (("log = true, tie", "log = 1, tie"), "search.controller.gains.Lambda1.log"),
        (("mass = 0.2", "mass = 1.5"), "samples.mass.spread must be below 1"),
        (("mass = 0.2", "mass = 0.2\nheat = 1"), "unknown key 'samples.heat'"),
        (("samples = 2", "samples = 0"), "samples.samples must be a whole number >= 1"),
        (('metric = "rms_position"', 'metric = "speed"'), "objective.metric must be"),
        (
            ('metric = "rms_position"', "metric = { rms_position = -1 }"),
            "objective.metric.rms_position",
        ),  # noqa: E501
        (("quantile = 0.95", "quantile = 2"), "objective.quantile"),
        (("max_torque = 500.0", "torque = 500.0"), "objective.constraints.torque"),
        (('case = "BN-afismc-linear"', 'case = "no-such-case"'), "case = 'no-such-case'"),
        (('name = "t-tune"', 'name = "a b"'), "name must be"),
        (("[samples]", "[validation]\nseed = 1\n[samples]"), "validation.seed must be another"),
        (("[samples]", "[validation]\nsamples = 3\n[samples]"), "validation.samples"),
        (("[budget]", "[budget]\n[budget]"), "invalid TOML"),
    ],
)
def test_bad_tuning_files_name_the_key(
    tmp_path: Path, change: tuple[str, str], needle: str, capsys: pytest.CaptureFixture[str]
) -> None:
    text = (TUNING % {"trials": 4, "samples": 2, "duration": 0.2}).replace(*change)
    assert text != TUNING
    path = write(tmp_path, text, "bad.toml")
    with pytest.raises(ValueError, match="bad.toml") as err:
        load_tuning(path)
    assert needle in str(err.value), str(err.value)
    # the command line: exit 2, one line, no traceback, nothing written
    assert main(["tune", str(path), "--out", str(tmp_path / "out")]) == 2
    err_text = capsys.readouterr().err
    assert err_text.count("\n") == 1 and "bad.toml" in err_text and "Traceback" not in err_text
    assert not (tmp_path / "out").exists()


def test_search_key_the_case_lacks_is_refused(tmp_path: Path) -> None:
    # Phi is a key of the sat law, not of AFISMC
    text = (TUNING % {"trials": 4, "samples": 2, "duration": 0.2}).replace(
        "[search]", '[search]\n"controller.gains.Phi" = { low = 0.01, high = 0.1 }'
    )
    with pytest.raises(ValueError, match=r"bad.toml.*'controller.gains.Phi'.*no such key"):
        load_tuning(write(tmp_path, text, "bad.toml"))


def test_out_dir_is_never_overwritten(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "mine.txt").write_text("keep")
    assert main(["tune", str(tuning_file(tmp_path)), "--out", str(out)]) == 2
    assert "--resume" in capsys.readouterr().err and (out / "mine.txt").read_text() == "keep"
    assert main(["tune", str(tuning_file(tmp_path)), "--out", str(out), "--resume"]) == 2
    assert "nothing to resume" in capsys.readouterr().err


@pytest.mark.parametrize("sampler", ["tpe", "cmaes"])
def test_asks_do_not_depend_on_tell_order_or_restarts(tmp_path: Path, sampler: str) -> None:
    """The sampler side alone (a made-up objective, no simulation): telling a batch in
    another order, and reopening the journal in the middle of a batch, asks the same."""
    from spacecoop.experiments.tuning.run import _distributions, _step

    text = (TUNING % {"trials": 12, "samples": 2, "duration": 0.2}).replace(
        "seed = 3", f"seed = 3\nsampler = '{sampler}'"
    )
    tuning = load_tuning(write(tmp_path, text))
    dists = _distributions(tuning)

    def value(params: dict[str, float]) -> float:
        v = sum((p - 30.0) ** 2 for p in params.values())
        return float("inf") if params["controller.gains.Lambda1"] > 3000 else v

    def tune(out: Path, reverse: bool, restart_at: int | None) -> list[Any]:
        out.mkdir()
        study = open_study(out, tuning.name)
        study.enqueue_trial(tuning.start_params())
        while batch := _step(tuning, study, dists):
            for t in reversed(batch) if reverse else batch:
                if t.number == restart_at:  # stop here: a new process opens the journal
                    study = open_study(out, tuning.name)
                    restart_at = None
                    break
                study.tell(t.number, value(t.params))
        return trial_list(study)

    plain = tune(tmp_path / "a", False, None)
    assert [t[1] for t in plain] == ["COMPLETE"] * 12 and plain[0][2] == tuning.start_params()
    assert tune(tmp_path / "b", True, None) == plain
    assert tune(tmp_path / "c", False, 5) == plain


# ----------------------------------------------------------------------------- on Dask


def test_short_tuning_and_resume_equals_uninterrupted(tmp_path: Path, client: Any) -> None:
    tuning = load_tuning(tuning_file(tmp_path, trials=4))
    whole = run_tuning(tuning, tmp_path / "whole", client=client, validate=False)
    assert (whole.complete, whole.interrupted) == (4, False)
    trials = _list(tmp_path / "whole")
    assert [t[1] for t in trials] == ["COMPLETE"] * 4
    assert trials[0][2] == tuning.start_params()  # trial 0: the case's own gains
    assert len({tuple(sorted(t[2].items())) for t in trials}) == 4
    rows = read_runs(tmp_path / "whole" / TRIALS).to_pylist()
    assert sorted((r["trial"], r["index"]) for r in rows) == [(n, i) for n in range(4)
                                                              for i in range(2)]  # fmt: skip
    assert all(r["status"] == "ok" for r in rows) and "param.controller.gains.K1[1]" in rows[0]
    best = min(t[3] for t in trials)
    assert whole.best_value == best

    # interrupted after the first trial of the second batch is told (one trial open)
    told: list[int] = []

    def stop(number: int, value: float) -> None:
        told.append(number)
        if len(told) == 3:
            raise KeyboardInterrupt

    cut = run_tuning(tuning, tmp_path / "cut", client=client, validate=False, on_trial=stop)
    assert cut.interrupted and cut.complete == 3
    states = [t[1] for t in _list(tmp_path / "cut")]
    assert states.count("COMPLETE") == 3 and states.count("RUNNING") == 1
    with pytest.raises(FileExistsError, match="--resume"):
        run_tuning(tuning, tmp_path / "cut", client=client, validate=False)
    again = run_tuning(tuning, tmp_path / "cut", client=client, validate=False, resume=True)
    assert again.told == 1 and again.complete == 4
    assert _list(tmp_path / "cut") == trials  # numbers, parameters and values
    rows = read_runs(tmp_path / "cut" / TRIALS).to_pylist()
    keys = [(r["trial"], r["index"]) for r in rows]
    assert len(keys) == len(set(keys)) == 8  # no sample doubled


def test_killed_worker_loses_no_trial(tmp_path: Path, client: Any) -> None:
    tuning = load_tuning(tuning_file(tmp_path, trials=2, samples=4, duration=0.5))
    victim = sorted(client.run(os.getpid).values())[0]
    killed: list[int] = []

    def kill(row: dict[str, Any]) -> None:
        if not killed:  # one worker dies with samples in flight: 7 of 8 still to go
            os.kill(victim, signal.SIGKILL)
            killed.append(victim)

    out = run_tuning(tuning, tmp_path / "out", client=client, validate=False, on_row=kill)
    assert killed and out.complete == 2 and not out.interrupted
    rows = read_runs(tmp_path / "out" / TRIALS).to_pylist()
    keys = [(r["trial"], r["index"]) for r in rows]
    assert len(keys) == len(set(keys)) == 8
    assert all(r["status"] == "ok" for r in rows), [r["message"] for r in rows]
    assert victim not in client.run(os.getpid).values()  # the nanny started a new worker
    assert [t[1] for t in _list(tmp_path / "out")] == ["COMPLETE", "COMPLETE"]


@pytest.mark.slow
def test_cli_tune_end_to_end(tmp_path: Path) -> None:
    path = tuning_file(tmp_path, trials=2, samples=1, duration=0.2)
    out = tmp_path / "out"
    assert main(["tune", str(path), "--out", str(out), "--workers", "2"]) == 0
    for name in ("best.toml", "tuning.md", "tuning.html", "validation.toml"):
        assert (out / name).is_file(), name
    best = (out / "best.toml").read_text()
    assert "tuning file:" in best and "trial" in best.splitlines()[0]
    text = (out / "tuning.md").read_text()
    assert "## Validation on held-out plants" in text and "| tuned |" in text
    assert "plotly" in (out / "tuning.html").read_text()
    rows = read_runs(out / "validation" / "runs.parquet").to_pylist()
    assert sorted({r["method"] for r in rows}) == ["start", "tuned"] and len(rows) == 4
    assert {r["seed"] for r in rows} == {2}
    # spacecoop run accepts the tuned case
    assert main(["run", str(out / "best.toml"), "--out", str(tmp_path / "runs"),
                 "--duration", "0.05"]) == 0  # fmt: skip
    # a second call on the finished folder only rewrites the results
    assert main(["tune", str(path), "--out", str(out), "--resume", "--workers", "1"]) == 0


@pytest.mark.slow
def test_terminated_client_resumes(tmp_path: Path) -> None:
    import subprocess
    import sys
    import time

    path = tuning_file(tmp_path, trials=4, samples=2, duration=1.0)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "spacecoop.cli", "tune", str(path), "--out", str(out),
           "--workers", "1", "--no-validation"]  # fmt: skip
    env = {**os.environ, "SPACECOOP_STUDY_FLUSH_S": "0"}  # every row on disk at once
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env)
    deadline = time.monotonic() + 300
    while not list((out / TRIALS).glob("part-*.parquet")) and time.monotonic() < deadline:
        time.sleep(0.05)  # the first sample is on disk
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=120) == 130, proc.stdout.read().decode()  # type: ignore[union-attr]
    # stopped before the end: mid-batch (a RUNNING trial) or between batches (the signal can
    # land after a batch is told and before the next is asked)
    assert [t[1] for t in _list(out)].count("COMPLETE") < 4
    assert main(["tune", str(path), "--out", str(out), "--workers", "1", "--resume",
                 "--no-validation"]) == 0  # fmt: skip
    assert [t[1] for t in _list(out)] == ["COMPLETE"] * 4
    keys = [(r["trial"], r["index"]) for r in read_runs(out / TRIALS).to_pylist()]
    assert len(keys) == len(set(keys)) == 8
