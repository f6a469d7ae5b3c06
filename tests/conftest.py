"""Fixtures shared by the test modules."""

from __future__ import annotations

import pytest
from hypothesis import settings

from spacecoop.model.presets import load_preset
from spacecoop.model.system import System
from spacecoop.sim import Plant

# Every property test draws the same examples on every run and machine (derandomize: examples
# derived from the test itself, no example database), so a failure in CI reproduces locally.
settings.register_profile("spacecoop", derandomize=True, database=None)
settings.load_profile("spacecoop")


@pytest.fixture(scope="module")
def system() -> System:
    """The paper's nominal system (Tables 1-2)."""
    return load_preset("paper")


@pytest.fixture(scope="module")
def plant(system: System) -> Plant:
    """The paper system as a frictionless, undisturbed plant."""
    return Plant(system)
