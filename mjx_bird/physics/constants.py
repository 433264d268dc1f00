"""Names and numbering shared by the model builder, the controllers and the tools.

Joint numbering follows Table 2 of the reference paper (1-based there, 0-based index here):
1-6 right wing, 7-12 left wing (mirror of 1-6), 13-15 tail.
"""

from __future__ import annotations

# Per-wing joints in the paper's order (Table 2): 1 arm dihedral, 2 arm sweep, 3 arm twist,
# 4 elbow bend, 5 forearm twist, 6 wrist bend.
WING_JOINTS: tuple[str, ...] = (
    "arm_dihedral",
    "arm_sweep",
    "arm_twist",
    "elbow_bend",
    "forearm_twist",
    "wrist_bend",
)
TAIL_JOINTS: tuple[str, ...] = ("tail_bend", "tail_twist", "tail_spread")

#: The 15 actuated joints, index i is the paper's joint i + 1.
JOINT_NAMES: tuple[str, ...] = (
    tuple(f"r_{j}" for j in WING_JOINTS) + tuple(f"l_{j}" for j in WING_JOINTS) + TAIL_JOINTS
)
NJOINT = len(JOINT_NAMES)  # 15

#: Which wave shape each joint follows: Eq. (4) ("sin") for joints 1, 4, 6 (and 7, 10, 12),
#: Eq. (5) ("cos") for joints 2, 3, 5 (and 8, 9, 11). The paper does not say which shape the tail
#: joints follow; we give tail bend and twist Eq. (5) and tail spread Eq. (4), so that the fan opens
#: in the up-stroke as the paper's Sec. 3.2 describes ("increase lift during the upstroke").
_WING_SHAPE = ("sin", "cos", "cos", "sin", "cos", "sin")
JOINT_SHAPE: tuple[str, ...] = _WING_SHAPE + _WING_SHAPE + ("cos", "cos", "sin")

#: Wing segments (4 links per wing) and the tail, in the order of the 9 aerodynamic surfaces.
WING_LINKS: tuple[str, ...] = ("upper_arm", "forearm", "forearm_twist", "hand")
SURFACES: tuple[str, ...] = (
    tuple(f"r_{s}" for s in WING_LINKS) + tuple(f"l_{s}" for s in WING_LINKS) + ("tail",)
)
NSURFACE = len(SURFACES)  # 9
SITE_NAMES: tuple[str, ...] = tuple(f"aero_{s}" for s in SURFACES)
TAIL_SURFACE = NSURFACE - 1

TRUNK_BODY = "trunk"
ROOT_JOINT = "root"

#: The 18 wingbeat parameters of the GA individual (Sec. 5.3.1): (u_down, u_up) for joints 1-6
#: and 13-15; joints 7-12 mirror 1-6.
GENE_JOINTS: tuple[int, ...] = (0, 1, 2, 3, 4, 5, 12, 13, 14)
NGENE = 2 * len(GENE_JOINTS)  # 18
