"""Case files and their format: one validated TOML file per simulation run.

The registered cases live in this package's folders, one per group (:data:`GROUPS`):
``paper/`` (the runs behind Tables 4-11), ``long/`` (the 300-s runs) and ``beyond/``
(spacecoop's own laws on the paper's cases). :mod:`.case` loads and builds them,
:mod:`.schema` checks a file's tables and :mod:`.trajectory_schema` its ``[reference]``.
"""

from .case import (
    DISTURBANCES,
    GROUPS,
    PAPER_CASES,
    PAPER_CODES,
    PLAN_ON,
    Case,
    case_code,
    case_names,
    case_path,
    load_case,
    modified_from_paper,
    planned_reference,
)
from .schema import FRICTIONS

__all__ = [
    "DISTURBANCES",
    "FRICTIONS",
    "GROUPS",
    "PAPER_CASES",
    "PAPER_CODES",
    "PLAN_ON",
    "Case",
    "case_code",
    "case_names",
    "case_path",
    "load_case",
    "modified_from_paper",
    "planned_reference",
]
