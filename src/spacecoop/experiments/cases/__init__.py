"""Case files and their format: one validated TOML file per simulation run.

The registered cases live in this package's folders, one per group (:data:`GROUPS`):
``paper/`` (the runs behind Tables 4-11), ``long/`` (the 300-s runs), ``beyond/``
(spacecoop's own laws on the paper's cases) and ``robots/`` (the shipped example robots).
:mod:`.case` loads and builds them, :mod:`.schema` checks a file's tables and
:mod:`.trajectory_schema` its ``[reference]``.
"""

from . import case
from .case import BEYOND_ENV as BEYOND_ENV
from .case import DISTURBANCES as DISTURBANCES
from .case import GROUPS as GROUPS
from .case import PAPER_CASES as PAPER_CASES
from .case import PAPER_CODES as PAPER_CODES
from .case import PLAN_ON as PLAN_ON
from .case import Case as Case
from .case import case_code as case_code
from .case import case_names as case_names
from .case import case_path as case_path
from .case import load_case as load_case
from .case import modified_from_paper as modified_from_paper
from .case import planned_reference as planned_reference
from .schema import FRICTIONS as FRICTIONS

__all__ = [*case.__all__, "BEYOND_ENV", "DISTURBANCES", "FRICTIONS", "GROUPS", "PAPER_CASES",
           "PAPER_CODES", "PLAN_ON"]  # fmt: skip
