"""spacecoop: simulation and cooperative control of free-floating closed-chain manipulators.

Layers (data flows one way: model -> dynamics -> sim <- control; experiments drive them all):

* :mod:`spacecoop.model`    system descriptions, presets, TOML files
* :mod:`spacecoop.dynamics` compiled kinematics, momentum, GJM, tree and closed-chain dynamics
* :mod:`spacecoop.sim`      plant, friction, disturbance, integrators, loop, results
* :mod:`spacecoop.control`  the controller protocol and the control laws
"""

__version__ = "0.1.0"
