"""Closure-inconsistent part of joint-space vectors (experiments/windows.py).

* The basis spans exactly the joint rates the closed chain cannot realise: planned reference
  rates (consistent by construction, Eq. 8-9) have no inconsistent part; a vector built from
  the basis is all inconsistent; the basis is orthonormal with 6 (m - 1) columns.
"""

from __future__ import annotations

import numpy as np

from spacecoop.dynamics.compiled import compile_system
from spacecoop.experiments.windows import closure_basis, inconsistent_norms
from spacecoop.model.presets import load_preset
from spacecoop.planning import plan_joint_reference


def test_closure_basis_separates_realisable_rates() -> None:
    system = load_preset("paper")
    model = compile_system(system)
    ref = plan_joint_reference(system, np.arange(400) * 1e-3)
    for k in (0, 399):
        q = ref.configuration(k)
        B = closure_basis(model, q)
        assert B.shape == (12, 6)
        np.testing.assert_allclose(B.T @ B, np.eye(6), atol=1e-12)
        # the planner's rates close the loop to its tolerance: no inconsistent part
        assert np.linalg.norm(B.T @ ref.qd[k]) < 1e-9 * np.linalg.norm(ref.qd[k])
        v = B @ np.arange(1.0, 7.0)
        _, norms = inconsistent_norms(model, q[None, :], v[None, :])
        np.testing.assert_allclose(norms[0], np.linalg.norm(v), rtol=1e-12)
