"""The target tracking errors the paper reports (Li et al., Sensors 2024, Tables 4-11).

The data ship with the package as ``experiments/paper/data/reported_errors.csv`` (its comment
header carries the citation). The extracted paper text lost the minus signs, so every value
is a magnitude: compare ``abs`` of our signed means (Eq. 51a) with them.
"""

from __future__ import annotations

import csv
import functools
import io
from collections.abc import Iterable
from importlib import resources
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "AXES",
    "CITATION",
    "TABLES",
    "method_order",
    "paper_methods",
    "paper_value",
    "reported_errors",
    "twin_case",
]

#: Error axes of Tables 4-11, in column order.
AXES = ("x", "y", "z", "rx", "ry", "rz")
CITATION = (
    'Li, Zhou, Zhu, Wu, "Adaptive Fuzzy Integral Sliding Mode Cooperative Control Based on '
    'Time-Delay Estimation for Free-Floating Close-Chain Manipulators", Sensors 2024, 24, 3718'
)
#: Paper table number -> (case, statistic).
TABLES: dict[int, tuple[str, str]] = {
    4: ("A", "mean"), 5: ("A", "rms"), 6: ("B", "mean"), 7: ("B", "rms"),
    8: ("C3", "mean"), 9: ("C3", "rms"), 10: ("C5", "mean"), 11: ("C5", "rms"),
}  # fmt: skip
_TEXT_COLUMNS = ("case", "stat", "method", "friction")


@functools.cache
def _load() -> tuple[tuple[tuple[str, Any], ...], ...]:
    text = resources.files(__package__).joinpath("data/reported_errors.csv").read_text("utf-8")
    lines = [line for line in text.splitlines() if line.strip() and not line.startswith("#")]
    rows = []
    for raw in csv.DictReader(io.StringIO("\n".join(lines))):
        row: dict[str, Any] = {"table": int(raw["table"])}
        row.update({k: raw[k].strip() for k in _TEXT_COLUMNS})
        row.update({k: float(raw[k]) for k in AXES})
        rows.append(tuple(row.items()))
    return tuple(rows)


def reported_errors() -> list[dict[str, Any]]:
    """Rows of Tables 4-11 (fresh dicts on every call).

    Returns
    -------
    list of dict
        Keys ``table`` (int), ``case`` ("A", "B", "C3", "C5"), ``stat`` ("mean" or "rms",
        Eq. 51a/b), ``method`` ("ismc_sign", "ismc_sat", "afismc"), ``friction`` ("none",
        "linear" = Eq. 52a, "stribeck" = Eq. 52b) and the magnitudes ``x, y, z`` [m] and
        ``rx, ry, rz`` [rad] as floats.
    """
    return [dict(row) for row in _load()]


def paper_value(case: str, stat: str, method: str, friction: str) -> NDArray[np.float64] | None:
    """The paper's (x, y, z, rx, ry, rz) magnitudes for one row of Tables 4-11, or None.

    N cases ("BN", "C3N", "C5N": references planned on the nominal model) have no paper
    value of their own; look up :func:`twin_case` instead.
    """
    for row in _load():
        d = dict(row)
        if (d["case"], d["stat"], d["method"], d["friction"]) == (case, stat, method, friction):
            return np.array([d[k] for k in AXES], dtype=np.float64)
    return None


def twin_case(case: str) -> str:
    """The paper case an N case is compared with ("C3N" -> "C3"); other cases unchanged."""
    return case[:-1] if len(case) > 1 and case.endswith("N") else case


def paper_methods() -> tuple[str, ...]:
    """The methods of Tables 4-11 in the order they first appear ("ismc_sign", ...); any
    other method is one of spacecoop's own controllers."""
    return tuple(dict.fromkeys(dict(row)["method"] for row in _load()))


def method_order(methods: Iterable[str]) -> list[str]:
    """``methods`` without repeats, the paper's first (in its order), then the others sorted:
    the order of rows and legends wherever runs of several methods are shown."""
    known = paper_methods()
    unique = set(methods)
    return [m for m in known if m in unique] + sorted(unique - set(known))
