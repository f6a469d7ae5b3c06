"""The built-in control laws: one module each, each declaring its :class:`~..law.Law`.

Every module of this package is imported and every ``Law`` it declares registered by its
name (``controller.kind``), so a new built-in law is its module (and its case files),
nothing else. ``spacecoop laws`` lists them; ``spacecoop show <kind>`` prints a law's keys.
The TDE and surface the paper's laws share (Eq. 23-29) are in :mod:`.tde`.
"""

import importlib
import pkgutil

from ..law import Law


def _declared() -> dict[str, Law]:
    found: dict[str, Law] = {}
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda i: i.name):
        module = importlib.import_module(f"{__name__}.{info.name}")
        for value in vars(module).values():
            if isinstance(value, Law) and value.source is None:
                known = found.setdefault(value.name, value)
                if known is not value:
                    raise ValueError(f"two built-in laws are named {value.name!r}")
    return found


#: The built-in laws by ``controller.kind``.
BUILTIN: dict[str, Law] = _declared()

__all__ = ["BUILTIN"]
