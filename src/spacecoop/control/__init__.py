"""Controllers: one protocol, control laws declared once and compiled into the loop.

* :mod:`.loop` -- the loop core: its bundles, the law dispatch, the compiled period loop;
* :mod:`.law` -- :class:`Law`, a law's one declaration, and :class:`LawController`;
* :mod:`.keys` -- the case keys a law declares (:class:`PerJoint`, :class:`Scalar`, ...);
* :mod:`.internal_force` -- the PI of Eq. 39 around every law;
* :mod:`.laws` -- the built-in laws, one module each;
* :mod:`.lawfile` and :mod:`.registry` -- a law of the user's own (a file or an entry
  point), finding a law by ``controller.kind``.

A law of the user's own (``examples/laws/super_twisting.py`` is one) imports what it needs
from here: the decorators that compile it (:data:`law_kernel`, :data:`inlined`), the
declaration and its keys.
"""

from .._jit import exact as law_kernel
from .._jit import inlined
from ..sim.protocol import Controller, Measurement
from .compiled_law import CompiledLaw
from .keys import Choice, Count, Key, PerAxis, PerJoint, PerWrench, Scalar, Values
from .law import Law, LawController
from .lawfile import load_law
from .laws.pd import JointPD
from .laws.zero import ZeroTorque
from .registry import build_controller, find_law

__all__ = [
    "Choice", "CompiledLaw", "Controller", "Count", "JointPD", "Key", "Law", "LawController",
    "Measurement", "PerAxis", "PerJoint", "PerWrench", "Scalar", "Values", "ZeroTorque",
    "build_controller", "find_law", "inlined", "law_kernel", "load_law",
]  # fmt: skip
