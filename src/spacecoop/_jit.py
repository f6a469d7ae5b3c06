"""The numba decorators of the project: nopython, cached on disk, GIL released.

Numba's on-disk cache checks only the source file of the function it caches: a compiled
``run`` keeps the old code of a kernel it calls from another module after that module
changed. So the cache lives in a folder named after a hash of the whole package's sources
(``<cache>/spacecoop/numba-<hash>``, under ``$NUMBA_CACHE_DIR`` if set, else
``$XDG_CACHE_HOME`` or ``~/.cache``): any source change starts a fresh, consistent cache.
The experiments layer and the command line are left out of the hash: data flows one way
(``model -> dynamics -> sim <- control``, experiments on top), so no kernel can call into
them, and editing a study or report module does not cost every worker a full recompile.
"""

import hashlib
import importlib.abc
import importlib.machinery
import importlib.util
import os
import sys
import types
from pathlib import Path
from typing import Any

import numba
from numba import njit

#: Top-level parts of the package that hold no kernel and that no kernel imports.
_UNHASHED = ("experiments", "cli.py")


def _source_hash() -> str:
    root = Path(__file__).resolve().parent
    h = hashlib.sha1()
    for path in sorted(root.rglob("*.py")):
        if path.relative_to(root).parts[0] in _UNHASHED:
            continue
        h.update(path.relative_to(root).as_posix().encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def _cache_dir() -> str:
    base = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"),
        "spacecoop",
    )
    return os.path.join(base, f"numba-{_source_hash()}")


# set before any kernel below is decorated: numba picks the cache locator at decoration
numba.config.CACHE_DIR = _cache_dir()  # type: ignore[attr-defined]

#: ``@kernel`` compiles a function in nopython mode with an on-disk cache (``cache=True``),
#: so a second process loads the machine code instead of recompiling; ``nogil`` lets
#: threads run kernels in parallel. ``fastmath=False`` is explicit: numba otherwise lets a
#: callee inherit its first caller's fastmath, and a dispatcher keeps one version per
#: signature, so the arithmetic would depend on which caller compiled it first.
kernel = njit(cache=True, nogil=True, fastmath=False)

#: ``@borrowing`` is ``@kernel`` without numba's reference counting (``_nrt=False``), for
#: the hot kernels that only *borrow* arrays: they neither allocate nor return an array, so
#: their caller's references keep every array they touch alive. Numba otherwise increfs and
#: decrefs (atomically, through a call) every array it binds -- each view taken out of the
#: ``views`` tuple, each row slice -- which was ~2 us of the ~7 us plant derivative.
#: Functions called from a ``@borrowing`` one that are compiled from there inherit the
#: setting, so a ``@borrowing`` function must only call functions that follow the same rule.
#: ``fastmath={"contract"}`` only lets LLVM fuse a * b + c into one FMA (no reassociation,
#: no NaN/inf assumptions): one rounding fewer per fused pair, ~0.2 us of the derivative.
_NO_REFCOUNT: dict[str, Any] = {"_nrt": False}  # a private numba option, not in its stubs
borrowing = njit(cache=True, nogil=True, fastmath={"contract"}, **_NO_REFCOUNT)


#: ``@exact`` is ``@borrowing`` without ``contract``: no reference counting (the function
#: neither allocates nor returns an array) and the arithmetic of ``@kernel``. For the control
#: laws, which read many arrays out of their bundles every sample (each read would otherwise
#: cost an atomic incref/decref pair) and whose results the registered runs pin down.
exact = njit(cache=True, nogil=True, fastmath=False, **_NO_REFCOUNT)


#: ``@inlined`` functions are compiled into each caller (numba IR inlining) with the
#: caller's options (reference counting, fastmath), so one helper serves an ``@exact`` law
#: and a ``@borrowing`` kernel with each one's arithmetic; literal flag arguments are folded
#: away by LLVM.
inlined = njit(inline="always")


#: Measured on the 2-core reference machine (README "Validation and speed"): compiling every
#: kernel of a run into an empty cache, planning included.
COMPILE_SECONDS = 60


def cache_ready() -> bool:
    """Whether the disk cache holds the compiled run loop (``control.loop.run``), so a
    run loads the kernels instead of compiling them (about :data:`COMPILE_SECONDS`)."""
    root = Path(numba.config.CACHE_DIR)  # type: ignore[attr-defined]
    return root.is_dir() and any(root.rglob("loop.run-*.nbi"))


#: Module-name prefix of a control law of the user's own, imported from the law store.
LAW_MODULE_PREFIX = "spacecoop_law_"


def law_store() -> Path:
    """The content-addressed store of the users' law files, beside the numba cache: one
    folder per SHA-256 (first 16 hex digits) holding the file as it was loaded
    (:mod:`spacecoop.control.lawfile`)."""
    return Path(numba.config.CACHE_DIR) / "laws"  # type: ignore[attr-defined]


class _Stub(importlib.abc.Loader):
    """A law version no longer in the store: every name is a fresh class, so that a cache
    index that names its bundles still unpickles (its entries then match nothing)."""

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> types.ModuleType | None:
        return None

    def exec_module(self, module: types.ModuleType) -> None:
        module.__getattr__ = lambda name: type(name, (), {})  # type: ignore[method-assign]


class _LawFinder(importlib.abc.MetaPathFinder):
    """Imports ``spacecoop_law_<sha16>`` from the law store, in any process: numba's cache
    indexes pickle the law's bundle classes by module name."""

    def find_spec(self, fullname: str, path: Any, target: Any = None) -> Any:
        if not fullname.startswith(LAW_MODULE_PREFIX) or "." in fullname:
            return None
        folder = law_store() / fullname.removeprefix(LAW_MODULE_PREFIX)
        files = sorted(folder.glob("*.py")) if folder.is_dir() else []
        if files:
            return importlib.util.spec_from_file_location(fullname, files[0])
        return importlib.machinery.ModuleSpec(fullname, _Stub())


if not any(isinstance(f, _LawFinder) for f in sys.meta_path):
    sys.meta_path.append(_LawFinder())
