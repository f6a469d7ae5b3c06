"""The numba decorators of the project: nopython, cached on disk, GIL released."""

from typing import Any

from numba import njit

#: ``@kernel`` compiles a function in nopython mode with an on-disk cache (``cache=True``),
#: so a second process loads the machine code instead of recompiling; ``nogil`` lets
#: threads run kernels in parallel.
kernel = njit(cache=True, nogil=True)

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
