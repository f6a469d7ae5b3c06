"""Compiled control laws, dispatched on an integer kind inside the simulation loop.

Every law reads the sampled measurement (state ``x`` at ``t_k``, the last measured wrenches)
and the reference row ``ref`` of sample k, may update its own state ``cs``, writes the joint
torques into ``tau`` and its internals into ``log`` (one row of the result's controller
datasets). ``cmf, cmi, cclf`` are the controller's own model (it may differ from the plant's).

Kinds
-----
-1  given torque: ``tau = cp[:n]`` (used by the Python-controller path, one period at a time)
 0  zero torque
 1  joint PD: ``tau = Kp (theta_d - theta) + Kd (theta_dot_d - theta_dot)``,
    ``cp = [Kp (n), Kd (n)]``, ``ref = [theta_d (n), theta_dot_d (n), ...]``
"""

from __future__ import annotations

from .._jit import kernel

KIND_GIVEN, KIND_ZERO, KIND_PD = -1, 0, 1


@kernel
def control_law(kind, cmf, cmi, cclf, cp, cs, k, t, dt, x, ref, wmeas, cws, tau, log):
    """Joint torques of law ``kind`` at sample ``k``; returns 0 or a nonzero error code."""
    n = tau.shape[0]
    if kind == KIND_GIVEN:
        for j in range(n):
            tau[j] = cp[j]
    elif kind == KIND_ZERO:
        for j in range(n):
            tau[j] = 0.0
    elif kind == KIND_PD:
        nq = 7 + n
        for j in range(n):
            e = ref[j] - x[7 + j]
            ed = ref[n + j] - x[nq + 6 + j]
            tau[j] = cp[j] * e + cp[n + j] * ed
            log[j] = e
    else:
        return 9
    return 0
