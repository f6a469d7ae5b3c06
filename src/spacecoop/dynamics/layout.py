"""Flat array layout of a compiled system, shared by the numba kernels and the typed layer.

A :class:`~spacecoop.model.system.System` is packed into one float64 array ``mf`` and one
int64 array ``mi`` so that a compiled kernel takes few arguments (numba's dispatch cost grows
with every array argument, ~0.15 us each on the reference machine) and touches no Python
object.

Bodies
------
Body 0 is the base; bodies ``1..nb`` are the links, arm 1's first (base-to-tip), then
arm 2's, and so on. Every link is driven by one revolute joint about the local z axis of its
*kernel frame*: the frame obtained from the parent's kernel frame by the fixed transform
``(R_tree, p_tree)`` followed by ``Rz(q)``. For modified DH the kernel frame is the link's DH
frame; for standard DH the DH frame is the kernel frame times a fixed ``(R_link, p_link)``
(``Tz(d) Tx(a) Rx(alpha)``), which is why that transform is stored per body.

``mi`` (int64)::

    [0] nb        number of links (= joints)
    [1] na        number of arms
    [2] target    1 if the target is merged into arm 1's last body, else 0
    [3] reserved
    [4 : 4+nb]            parent body of each link (0 = base, else 1-based link index)
    [4+nb : 4+nb+na+1]    first link (0-based) of each arm; the last entry is nb

``mf`` (float64)::

    base   : mass, com(3), Icom(9)                                    13
    link k : R_tree(9), p_tree(3), mass, com(3), Icom(9),
             R_link(9), p_link(3)                                     37 each
    arm a  : R_ee(9), p_ee(3)   end-effector frame in its last
             link's kernel frame                                      12 each
    target : mass, com(3), Icom(9), R_g(9), p_g(3)  target frame in
             arm 1's last kernel frame (zeros when there is none)     25

``com`` and ``Icom`` are the body's centre of mass and inertia about it, in the kernel frame.
Rotations are stored row-major.
"""

from __future__ import annotations

BASE_SIZE = 13
LINK_SIZE = 37
ARM_SIZE = 12
TARGET_SIZE = 25
MI_HEADER = 4

# offsets inside a link block
L_RTREE = 0
L_PTREE = 9
L_MASS = 12
L_COM = 13
L_ICOM = 16
L_RLINK = 25
L_PLINK = 34


def link_offset(k: int) -> int:
    """Offset of link ``k`` (0-based) in ``mf``."""
    return BASE_SIZE + LINK_SIZE * k


def arm_offset(nb: int, a: int) -> int:
    """Offset of arm ``a`` (0-based) in ``mf``."""
    return BASE_SIZE + LINK_SIZE * nb + ARM_SIZE * a


def target_offset(nb: int, na: int) -> int:
    """Offset of the target block in ``mf``."""
    return BASE_SIZE + LINK_SIZE * nb + ARM_SIZE * na


def mf_size(nb: int, na: int) -> int:
    """Length of ``mf`` for ``nb`` links and ``na`` arms."""
    return target_offset(nb, na) + TARGET_SIZE


def mi_size(nb: int, na: int) -> int:
    """Length of ``mi`` for ``nb`` links and ``na`` arms."""
    return MI_HEADER + nb + na + 1


def ws_size(nb: int, na: int) -> int:
    """Length of the scratch array the kernels carve their views from."""
    nv = 6 + nb
    nc = 6 * max(na - 1, 0)
    per_body = 9 + 3 + 6 + 6 + 6 + 6 + 1 + 3 + 9 + 1 + 3 + 9 + 6
    return (nb + 1) * per_body + nv * nv + 4 * nv + nc * nv * 2 + nc * nc + 3 * nc + 64
