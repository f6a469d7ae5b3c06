"""The ``spacecoop`` command line."""

from __future__ import annotations

import argparse
import os
import signal
import sys
from pathlib import Path
from typing import Any

from . import __version__
from .model.io import load_system
from .model.presets import load_preset, preset_names


def _system(name: str):
    p = Path(name)
    if p.suffix == ".toml" or p.exists():
        return load_system(p)
    return load_preset(name)


def _cmd_systems(args: argparse.Namespace) -> int:
    for name in preset_names():
        print(name)
    return 0


def _show_law(kind: str) -> int:
    """A law's declaration: its case keys with their defaults (on the paper's system),
    units and meanings."""
    from .control.registry import find_law
    from .model.presets import load_preset

    law = find_law(kind)
    paper = load_preset("paper")
    print(f"control law {law.name}: {law.doc}")
    if law.source is not None:
        print(f"from {law.source.origin} (sha256 {law.source.sha256[:16]})")
    rows = law.describe(paper.n_joints, paper.n_arms)
    width = max((len(r[0]) for r in rows), default=0)
    for key, default, unit, doc in rows:
        print(f"  {key:<{width}}  {default}{f' [{unit}]' if unit else ''}  {doc}")
    print(f"(defaults for the paper's {paper.n_joints} joints on {paper.n_arms} arms; a number "
          "stands for one value per joint, task axis or component)")  # fmt: skip
    return 0


def _cmd_show(args: argparse.Namespace) -> int:
    from .control.registry import controller_kinds

    if args.system in controller_kinds() or ".py:" in args.system:
        return _show_law(args.system)
    from .dynamics import compile_system, end_effector_poses

    system = _system(args.system)
    print(system.summary())
    model = compile_system(system)
    q = model.initial_configuration()
    for a, T in enumerate(end_effector_poses(model, q)):
        print(f"end effector {a + 1} at t = 0: {T[:3, 3].round(4).tolist()} m")
    print(f"target frame at t = 0: {model.target_pose0[:3, 3].round(4).tolist()} m")
    return 0


def _listing(names: list[str], describe) -> int:
    """Print one line per name: the name, then its description."""
    width = max(map(len, names), default=0)
    for name in names:
        print(f"{name:<{width}}  {describe(name)}")
    return 0


def _cmd_laws(args: argparse.Namespace) -> int:
    from .control.registry import controller_kinds, find_law

    return _listing(controller_kinds(), lambda k: find_law(k).doc)


def _cmd_cases(args: argparse.Namespace) -> int:
    from .experiments.cases import case_names, load_case

    return _listing(case_names(), lambda n: load_case(n).description)


def _cmd_run(args: argparse.Namespace) -> int:
    import time

    from rich.console import Console
    from rich.progress import (
        BarColumn,
        Progress,
        TaskProgressColumn,
        TextColumn,
        TimeElapsedColumn,
    )

    from ._jit import COMPILE_SECONDS, cache_ready
    from .experiments.cases import load_case
    from .experiments.cases.schema import record_every
    from .experiments.run.budget import check_budget
    from .experiments.run.runfolder import check_out
    from .experiments.run.runner import run_case, warm_up

    out = check_out(args.out)  # before any work: a bad --out must not cost a simulation
    case = load_case(args.case)
    if args.record_every is not None:
        case = case.with_run(record_every=record_every(args.record_every, "", "--record-every"))
    duration = None if args.duration is None else case.check_duration(args.duration)
    run_dir = out / case.run_name
    if os.path.lexists(run_dir) and not (run_dir.is_dir() and not any(run_dir.iterdir())):
        if not args.force:
            raise FileExistsError(
                f"{run_dir} already exists; pass --force to run again (the old folder is then "
                f"moved aside to {run_dir.name}.old-<timestamp> once the new run is complete)"
            )
    check_budget(case, duration, out)
    console = Console()
    compiling = not cache_ready()
    what = (f"compiling kernels, once per install, about {COMPILE_SECONDS} s" if compiling
            else "loading compiled kernels")  # fmt: skip
    t0 = time.perf_counter()
    with console.status(f"{case.run_name}: planning the reference, {what}"):
        # validates the controller (errors name file and key); plans the first window
        built = case.build(duration, stream=True)
        warm_up(built[0], built[4]["dt_control"])
    prepared = time.perf_counter() - t0
    if compiling:
        console.print(f"planned and compiled kernels in {prepared:.0f} s (once per install)")
    with Progress(TextColumn("{task.description}"), BarColumn(), TaskProgressColumn(),
                  TimeElapsedColumn(), console=console) as bar:  # fmt: skip
        task = bar.add_task(case.run_name, total=1.0)
        outcome = run_case(case, out, duration=duration, overwrite=args.force, built=built,
                           progress=lambda f: bar.update(task, completed=f))  # fmt: skip
        bar.update(task, completed=1.0)
    print(f"{outcome.name}: {outcome.status} (wall time: simulation {outcome.wall_time_s:.2f} s, "
          f"total {outcome.total_time_s + prepared:.2f} s with {prepared:.2f} s planning and "
          f"kernel loading) -> {outcome.directory}")  # fmt: skip
    if args.force:
        for old in sorted(out.glob(f"{case.run_name}.old-*"))[-1:]:
            print(f"  the previous run folder is now {old}")
    for row in outcome.rows:
        values = ", ".join(f"{k} {row[k]:.3g}" for k in ("x", "y", "z", "rx", "ry", "rz"))
        print(f"  {row['stat']:>4}: {values}")
    if outcome.message:
        print(f"  {outcome.message}")
    return 0 if outcome.status == "ok" else 1


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from .experiments.cases import BEYOND_ENV
    from .experiments.paper.reproduce import Interrupted, reproduce
    from .experiments.run.runner import ERROR_FILE

    for folder in args.beyond or []:
        if not Path(folder).is_dir():
            raise ValueError(f"--beyond {folder}: no such folder of case files")
    if args.beyond:  # the workers (and a resumed run's command) see them through the env
        os.environ[BEYOND_ENV] = os.pathsep.join(str(Path(f).resolve()) for f in args.beyond)
    try:
        out = reproduce(
            args.out, jobs=args.jobs, force=args.force, resume=args.resume,
            duration=args.duration, cases=args.cases, groups=args.groups,
            executor=args.executor, scheduler=args.scheduler,
        )  # fmt: skip
    except Interrupted as stop:
        print(f"\nspacecoop: interrupted; {len(stop.finished)} run(s) complete, "
              f"{len(stop.missing)} not run", file=sys.stderr)  # fmt: skip
        for key in stop.finished:
            print(f"  complete: {key}", file=sys.stderr)
        print(f"resume with: {stop.command}", file=sys.stderr)
        return 130
    except KeyboardInterrupt:  # before any run started (loading cases, compiling)
        print("\nspacecoop: interrupted before any run started", file=sys.stderr)
        return 130
    failed = sorted(p.parent.relative_to(out).as_posix() for p in out.rglob(ERROR_FILE)
                    if ".old-" not in p.parent.name)  # fmt: skip
    if failed:
        print(f"spacecoop: {len(failed)} run(s) failed: {', '.join(failed)}", file=sys.stderr)
    return 1 if failed else 0


def _cmd_report(args: argparse.Namespace) -> int:
    from .experiments.paper.reproduce import rebuild_report

    print(f"report: {rebuild_report(args.dir)}")
    return 0


def _cmd_view(args: argparse.Namespace) -> int:
    from .experiments.viz.viewer import write_view

    page = write_view(args.run_dir, out=args.out, system=args.system, frames=args.frames,
                      overwrite=args.force)  # fmt: skip
    print(f"viewer: {page}")
    if args.screenshot:
        from .experiments.viz.browser import screenshot_view

        print(f"screenshot: {screenshot_view(page, args.screenshot, overwrite=args.force)}")
    return 0


def _cmd_animate(args: argparse.Namespace) -> int:
    from rich.progress import BarColumn, Progress, TaskProgressColumn, TextColumn

    from .experiments.viz.animate import write_animation

    with Progress(TextColumn("{task.description}"), BarColumn(), TaskProgressColumn()) as bar:
        task = bar.add_task("frames", total=1.0)
        path = write_animation(
            args.run_dir, out=args.out, fps=args.fps, speed=args.speed, system=args.system,
            overwrite=args.force, progress=lambda f: bar.update(task, completed=f),
        )  # fmt: skip
    print(f"animation: {path}")
    return 0


def _add_viz_commands(sub: Any) -> None:
    p = sub.add_parser("view", help="write RUN_DIR/view.html, an interactive 3-D viewer of a run")
    p.add_argument("run_dir", metavar="RUN_DIR", help="a run folder (holding result.h5)")
    p.add_argument("--out", help="page to write (default RUN_DIR/view.html)")
    p.add_argument("--frames", type=int, default=200, help="animation frames over the run")
    p.add_argument("--system", help="plant preset or system .toml, if the run's cannot be found")
    p.add_argument("--screenshot", metavar="PNG", help="also save a screenshot (needs chromium)")
    p.add_argument("--force", action="store_true", help="replace existing files")
    p.set_defaults(func=_cmd_view)
    p = sub.add_parser("animate", help="render a run's 3-D scene to a GIF or MP4 (headless)")
    p.add_argument("run_dir", metavar="RUN_DIR", help="a run folder (holding result.h5)")
    p.add_argument(
        "--out", metavar="FILE", help="FILE.gif or FILE.mp4 (default RUN_DIR/animation.gif)"
    )
    p.add_argument("--fps", type=int, default=15, help="frames per second of the file")
    p.add_argument("--speed", type=float, default=1.0, help="simulated seconds per second")
    p.add_argument("--system", help="plant preset or system .toml, if the run's cannot be found")
    p.add_argument("--force", action="store_true", help="replace an existing file")
    p.set_defaults(func=_cmd_animate)


def _cmd_studies(args: argparse.Namespace) -> int:
    from .experiments.studies.spec import load_study, study_names

    return _listing(study_names(), lambda n: load_study(n).description)


def _cmd_study(args: argparse.Namespace) -> int:
    from .experiments.studies.run import run_study
    from .experiments.studies.spec import load_study

    study = load_study(args.spec)

    def stop(signum: int, frame: object) -> None:
        raise KeyboardInterrupt  # finished rows are written on the way out

    # a terminated client (SIGTERM: kill, a batch system's time limit) stops like Ctrl-C
    signal.signal(signal.SIGTERM, stop)
    outcome = run_study(
        study,
        args.out,
        scheduler=args.scheduler,
        workers=args.workers,
        keep_results=args.keep_results,
        resume=args.resume,
    )
    return 130 if outcome.interrupted else 0


def _cmd_study_report(args: argparse.Namespace) -> int:
    from .experiments.studies.report import write_study_report

    print(f"report: {write_study_report(args.dir)}")
    return 0


def _cmd_tunings(args: argparse.Namespace) -> int:
    from .experiments.tuning import load_tuning, tuning_names

    return _listing(tuning_names(), lambda n: load_tuning(n).description)


def _cmd_tune(args: argparse.Namespace) -> int:
    from .experiments.tuning import load_tuning
    from .experiments.tuning.run import LostSample, run_tuning

    tuning = load_tuning(args.tuning)

    def stop(signum: int, frame: object) -> None:
        raise KeyboardInterrupt  # told trials are in the journal; open ones resume

    signal.signal(signal.SIGTERM, stop)
    try:
        outcome = run_tuning(tuning, args.out, scheduler=args.scheduler, workers=args.workers,
                             resume=args.resume, validate=not args.no_validation)  # fmt: skip
    except LostSample as exc:
        print(f"spacecoop: error: {exc}", file=sys.stderr)
        return 1
    return 130 if outcome.interrupted else 0


def build_parser() -> argparse.ArgumentParser:
    """The parser of the ``spacecoop`` command (the site's command-line reference is
    generated from it)."""
    parser = argparse.ArgumentParser(prog="spacecoop", description=__doc__)
    parser.add_argument("--version", action="version", version=f"spacecoop {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("systems", help="list the preset systems").set_defaults(func=_cmd_systems)
    p = sub.add_parser(
        "show", help="summarise a preset, a system TOML file or a control law and its keys"
    )
    p.add_argument(
        "system", help="preset name, path to a system .toml, a law kind or 'path/law.py:name'"
    )
    p.set_defaults(func=_cmd_show)
    sub.add_parser("cases", help="list the registered cases").set_defaults(func=_cmd_cases)
    laws = sub.add_parser("laws", help="list the control laws (controller.kind)")
    laws.set_defaults(func=_cmd_laws)
    p = sub.add_parser("run", help="run one case into OUT/<case name>")
    p.add_argument("case", metavar="CASE_OR_TOML", help="registered case name or a case .toml")
    p.add_argument("--out", required=True, help="parent folder of the run folder")
    p.add_argument("--duration", type=float, help="simulated time [s] instead of the case's")
    p.add_argument(
        "--record-every",
        type=int,
        metavar="N",
        help="store every N-th sample in result.h5 (run.record_every; metrics see every sample)",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="run again over an existing run folder (moved aside, not deleted)",
    )
    p.set_defaults(func=_cmd_run)
    p = sub.add_parser(
        "reproduce", help="run the paper's experiments, spacecoop's own and the long-horizon runs"
    )
    p.add_argument("--out", default="results/paper", help="output folder")
    p.add_argument(
        "--force",
        action="store_true",
        help="regenerate an existing output folder (moved aside, not deleted)",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="keep the complete runs of an existing output folder, run only the others",
    )
    p.add_argument(
        "--cases",
        metavar="PATTERN",
        help="registered cases to run: comma-separated shell globs, e.g. 'A-*,B-afismc-*'",
    )
    p.add_argument(
        "--groups",
        metavar="GROUPS",
        help="case groups to run, comma-separated from paper, beyond, long (default all)",
    )
    p.add_argument("--jobs", type=int, default=2, help="parallel worker processes")
    p.add_argument(
        "--beyond", action="append", metavar="DIR",
        help="also run the case files of DIR in group 'beyond' (e.g. examples/laws/cases)",
    )  # fmt: skip
    p.add_argument("--duration", type=float, help="simulated time [s] of every run")
    p.add_argument(
        "--executor",
        choices=("local", "dask"),
        default="local",
        help="local process pool or dask.distributed",
    )
    p.add_argument("--scheduler", metavar="ADDR", help="dask scheduler address (--executor dask)")
    p.set_defaults(func=_cmd_reproduce)
    p = sub.add_parser("report", help="rebuild DIR/report.md and report.html from its run folders")
    p.add_argument("dir", metavar="DIR", help="a folder written by reproduce")
    p.set_defaults(func=_cmd_report)
    _add_viz_commands(sub)
    sub.add_parser("studies", help="list the registered studies").set_defaults(func=_cmd_studies)
    p = sub.add_parser("study", help="run a study (grid or Monte Carlo) on Dask into DIR")
    p.add_argument("spec", metavar="STUDY_OR_TOML", help="registered study name or a study .toml")
    p.add_argument("--out", required=True, metavar="DIR", help="study folder (new or empty)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="a running dask scheduler")
    p.add_argument("--workers", type=int, help="local worker processes (default: one per core)")
    p.add_argument("--keep-results", action="store_true", help="also write every run's result.h5")
    p.add_argument(
        "--resume", action="store_true", help="finish a study in DIR: run only missing rows"
    )
    p.set_defaults(func=_cmd_study)
    p = sub.add_parser("study-report", help="write DIR/study.md and figures of a study")
    p.add_argument("dir", metavar="DIR", help="a folder written by spacecoop study")
    p.set_defaults(func=_cmd_study_report)
    sub.add_parser("tunings", help="list the shipped tunings").set_defaults(func=_cmd_tunings)
    p = sub.add_parser(
        "tune", help="tune a case's gains on Monte Carlo plants with Optuna, on Dask, into DIR"
    )
    p.add_argument("tuning", metavar="TUNING_OR_TOML", help="shipped tuning name or a .toml")
    p.add_argument("--out", required=True, metavar="DIR", help="tuning folder (new or empty)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="a running dask scheduler")
    p.add_argument("--workers", type=int, help="local worker processes (default: one per core)")
    p.add_argument(
        "--resume", action="store_true", help="continue a tuning in DIR (open trials run again)"
    )
    p.add_argument(
        "--no-validation", action="store_true", help="stop after the trials (no best.toml)"
    )
    p.set_defaults(func=_cmd_tune)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``spacecoop`` command.

    Parameters
    ----------
    argv : list of str, optional
        The arguments after the command's name; default ``sys.argv[1:]``.

    Returns
    -------
    int
        The exit status: 0, 2 for an error the message explains, 130 after Ctrl-C.
    """
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except KeyboardInterrupt:
        print("\nspacecoop: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `spacecoop cases | head`: stop quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1
    except (ValueError, OSError) as exc:
        print(f"spacecoop: error: {exc}", file=sys.stderr)
        return 2
    except (RecursionError, OverflowError) as exc:  # a loader that missed one: still one line
        print(f"spacecoop: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 2
    except RuntimeError as exc:
        from .planning.joint_reference import SingularReference

        if not isinstance(exc, SingularReference):
            raise
        print(f"spacecoop: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
