"""A law bound to its bundles for the compiled loop: :class:`CompiledLaw`, what a
controller's ``compiled`` returns and the simulator runs segment by segment.

A controller maps what a real robot measures (:class:`~spacecoop.sim.protocol.Measurement`)
to joint torques. Any object with ``reset`` and ``step`` is a controller and runs in the
simulation loop one control period at a time from Python; the declared laws
(:class:`~.law.LawController`) also provide ``compiled``, returning a :class:`CompiledLaw`
that the loop runs entirely inside numba (no Python per step); both paths give the same
result. The protocol itself lives in :mod:`spacecoop.sim.protocol` (the simulator knows it,
never a law's internals).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..dynamics.compiled import CompiledModel
from ..sim.kernels import PlantData, PlantModel, Samples

__all__ = ["CompiledLaw"]


@dataclass
class CompiledLaw:
    """A law bound to its bundles for the compiled loop (:mod:`.loop`).

    Attributes
    ----------
    bundle : loop.ControlData
        The law's parameters (whose type names the law, see :func:`.loop.register_law`) and
        state, the force loop around it, the controller's model and scratch.
    ref : loop.Ref or None
        Reference rows for every sample of the run; None when ``rows`` gives them.
    model : CompiledModel
        The controller's own model (may differ from the plant's: model uncertainty).
    log : dict[str, tuple[int, tuple[int, ...], str]]
        Logged internals: name -> (column in the log row, shape per sample, unit).
    rows : callable, optional
        ``rows(k0, count)``: the :class:`.loop.Ref` of run samples ``k0 .. k0 +
        count``, made when a segment needs them (a reference planned window by window, so
        that memory does not grow with the duration). Default: slices of ``ref``.
    failure : str
        Why ``rows`` could not give a segment's reference (set when :meth:`run` returns
        :data:`.loop.BAD_REFERENCE`).
    reference_seconds : float
        Wall time spent making the segments' reference rows (planning them, for a
        reference planned window by window) [s]; the simulator reports it apart.
    """

    bundle: Any
    ref: Any
    model: CompiledModel
    log: dict[str, tuple[int, tuple[int, ...], str]] = field(default_factory=dict)
    rows: Callable[[int, int], Any] | None = None
    failure: str = ""
    reference_seconds: float = 0.0

    @property
    def log_size(self) -> int:
        """Width of one log row."""
        return max((o + int(np.prod(s)) for o, s, _ in self.log.values()), default=0)

    def run(
        self, pm: PlantModel, pd: PlantData, x: np.ndarray, k0: int, out: Samples
    ) -> tuple[int, int]:
        """Run ``out.t.size`` control periods from run sample ``k0`` (see
        :func:`.loop.run`); the reference is handed over for this segment only.

        A reference that cannot be planned for the segment stops the run there with
        :data:`.loop.BAD_REFERENCE` (the planner's message in :attr:`failure`).
        """
        from ..planning import SingularReference
        from .loop import BAD_REFERENCE, run

        t0 = time.perf_counter()
        try:
            ref = self.segment(k0, out.t.shape[0])
        except SingularReference as exc:
            self.failure = str(exc)
            return 0, BAD_REFERENCE
        finally:
            self.reference_seconds += time.perf_counter() - t0
        k, status = run(self.bundle, pm, pd, x, k0, ref, out)
        return int(k), int(status)

    def segment(self, k0: int, count: int) -> Any:
        """The :class:`.loop.Ref` rows of run samples ``k0 .. k0 + count``."""
        from .loop import ref_segment

        if self.rows is not None:
            return self.rows(k0, count)
        return ref_segment(self.ref, k0, count)
