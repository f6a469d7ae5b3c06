"""Short real runs for the viewer, animation, HTML report and browser tests."""

from __future__ import annotations

from pathlib import Path

from spacecoop.experiments.cases import load_case
from spacecoop.experiments.run.runner import run_case

#: Long enough for the arms to move visibly between the first and the last frame.
DURATION_S = 0.3


def short_run(out: Path, name: str = "A-afismc-none", duration: float = DURATION_S) -> Path:
    """Run the registered case ``name`` for ``duration`` s into ``out``; its run folder."""
    return run_case(load_case(name), out, duration=duration).directory
