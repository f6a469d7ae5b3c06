"""The ``spacecoop`` command line."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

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


def _cmd_show(args: argparse.Namespace) -> int:
    from .dynamics import compile_system, end_effector_poses

    system = _system(args.system)
    print(system.summary())
    model = compile_system(system)
    q = model.initial_configuration()
    for a, T in enumerate(end_effector_poses(model, q)):
        print(f"end effector {a + 1} at t = 0: {T[:3, 3].round(4).tolist()} m")
    print(f"target frame at t = 0: {model.target_pose0[:3, 3].round(4).tolist()} m")
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    print(f"spacecoop {__version__}: the paper's system (Li et al., Sensors 2024, Tables 1-2)\n")
    _cmd_show(argparse.Namespace(system="paper"))
    print(
        "\nThe experiments of Section 4 (cases A, B, C) are not built yet: this command will "
        f"run them into {args.out} once the controllers and cases exist."
    )
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``spacecoop`` command."""
    parser = argparse.ArgumentParser(prog="spacecoop", description=__doc__)
    parser.add_argument("--version", action="version", version=f"spacecoop {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("systems", help="list the preset systems").set_defaults(func=_cmd_systems)
    p = sub.add_parser("show", help="summarise a preset or a system TOML file")
    p.add_argument("system", help="preset name or path to a system .toml")
    p.set_defaults(func=_cmd_show)
    p = sub.add_parser("reproduce", help="run the paper's experiments")
    p.add_argument("--out", default="results/paper", help="output folder")
    p.add_argument("--force", action="store_true", help="regenerate an existing output folder")
    p.add_argument("--jobs", type=int, default=2, help="parallel processes")
    p.set_defaults(func=_cmd_reproduce)
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except (ValueError, FileNotFoundError) as exc:
        print(f"spacecoop: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
