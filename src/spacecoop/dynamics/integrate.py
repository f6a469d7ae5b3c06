"""The one classic Runge-Kutta step of the project, shared by the plant and the planner.

State ``x = [p_b; quat_b; ...]``: after the step the base quaternion ``x[3:7]`` is
renormalised (RK4 does not preserve its norm). The right-hand side ``f(m, d, x, t, out) ->
status`` (0 = ok) is the function registered for the type of the constant bundle ``m``
(:func:`register_rate`): the plant's closed-chain derivative for a ``PlantModel``
(:mod:`spacecoop.sim.kernels`), the planner's configuration rate for a ``PlanModel``
(:mod:`spacecoop.planning.kernels`). It is resolved when the caller is compiled: a function
passed in as a value would make every caller uncacheable by numba.
"""

from __future__ import annotations

from typing import Any

from numba import njit
from numba.extending import overload

from .rotations import normalise_base_quaternion

#: Compiled with its caller's floating-point options (no fastmath of its own): the plant
#: calls it from its ``fastmath={"contract"}`` kernels, the planner from plain ones, and
#: each keeps its arithmetic. The loops are written out here rather than in a helper so
#: that each caller's copy carries its caller's options (a shared helper of one signature
#: would be compiled once, with the options of whichever caller came first).
inheriting = njit(cache=True, nogil=True)

_RATES: dict[type, Any] = {}
_JIT_OPTIONS: Any = {"cache": True, "nogil": True}  # numba's stubs do not list "cache"


def register_rate(model_type: type, f: Any) -> None:
    """Use the kernel ``f(m, d, x, t, out)`` as the right-hand side for bundles ``m`` of
    ``model_type``."""
    _RATES[model_type] = f


def rate(m, d, x, t, out):  # pragma: no cover - compiled code only
    """``out = f(x, t)`` of the function registered for ``type(m)``."""
    raise NotImplementedError("rate is only callable from compiled code")


@overload(rate, jit_options=_JIT_OPTIONS)
def _rate(m, d, x, t, out):
    cls = getattr(m, "instance_class", None)
    if cls not in _RATES:
        raise TypeError(f"no right-hand side registered for {m}")
    f = _RATES[cls]

    def impl(m, d, x, t, out):
        return f(m, d, x, t, out)

    return impl


@inheriting
def rk4(m, d, x, t, h, K, xt):
    """One classic RK4 step of size ``h`` in place; ``K`` (4, nx) stage buffer with ``K[0]``
    already holding ``f(x, t)``, ``xt`` (nx) scratch. Returns the first nonzero status."""
    nx = x.shape[0]
    for i in range(nx):
        xt[i] = x[i] + 0.5 * h * K[0, i]
    s = rate(m, d, xt, t + 0.5 * h, K[1])
    if s != 0:
        return s
    for i in range(nx):
        xt[i] = x[i] + 0.5 * h * K[1, i]
    s = rate(m, d, xt, t + 0.5 * h, K[2])
    if s != 0:
        return s
    for i in range(nx):
        xt[i] = x[i] + h * K[2, i]
    s = rate(m, d, xt, t + h, K[3])
    if s != 0:
        return s
    for i in range(nx):
        x[i] += h / 6.0 * (K[0, i] + 2.0 * K[1, i] + 2.0 * K[2, i] + K[3, i])
    normalise_base_quaternion(x)
    return 0
