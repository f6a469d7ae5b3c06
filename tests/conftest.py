"""Fixtures shared by the test modules."""

from __future__ import annotations

import pytest

from spacecoop.model.presets import load_preset
from spacecoop.model.system import System
from spacecoop.sim import Plant


@pytest.fixture(scope="module")
def system() -> System:
    """The paper's nominal system (Tables 1-2)."""
    return load_preset("paper")


@pytest.fixture(scope="module")
def plant(system: System) -> Plant:
    """The paper system as a frictionless, undisturbed plant."""
    return Plant(system)
