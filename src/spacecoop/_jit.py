"""The one numba decorator of the project: nopython, cached on disk, GIL released."""

from numba import njit

#: ``@kernel`` compiles a function in nopython mode with an on-disk cache (``cache=True``),
#: so a second process loads the machine code instead of recompiling; ``nogil`` lets
#: threads run kernels in parallel.
kernel = njit(cache=True, nogil=True)
