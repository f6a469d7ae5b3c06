"""Bundled system models, stored as TOML files in ``spacecoop/model/presets/``.

``paper``
    Li et al., Sensors 2024, 24, 3718, Section 4 and Tables 1-2: the nominal model.
``paper_uncertain``
    The plant of the paper's case B (Section 4.2): ``paper`` with perturbed link masses and
    centres of mass.
"""

from __future__ import annotations

import functools
from importlib import resources
from importlib.abc import Traversable
from pathlib import Path

from .io import loads_system
from .system import System

__all__ = ["load_preset", "preset_names"]


def _preset_dir() -> Traversable:
    return resources.files(__package__ or "spacecoop.model").joinpath("presets")


def preset_names() -> list[str]:
    """Names of the bundled presets, sorted.

    Returns
    -------
    list of str
    """
    return sorted(
        p.name.removesuffix(".toml") for p in _preset_dir().iterdir() if p.name.endswith(".toml")
    )


@functools.cache
def _load(name: str) -> System:
    folder = _preset_dir()
    text = folder.joinpath(f"{name}.toml").read_text(encoding="utf-8")
    # URDF arms name their files relative to the preset folder (an installed package is a
    # folder on disk, so its Traversable is a path)
    return loads_system(text, source=f"{name}.toml", base_dir=Path(str(folder)))


def load_preset(name: str) -> System:
    """Load a bundled system model.

    Parameters
    ----------
    name : str
        One of :func:`preset_names`.

    Returns
    -------
    System
        The (immutable, cached) system.

    Raises
    ------
    ValueError
        If there is no preset of that name; the message lists the available ones.
    """
    names = preset_names()
    if name not in names:
        raise ValueError(f"unknown preset {name!r}; available: {', '.join(names)}")
    return _load(name)
