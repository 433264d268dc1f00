"""Contact with the ground and the perch (``Physics.contact``): what the step reports, and where the
wings are relative to the surfaces.

The contact itself is MuJoCo's soft contact, made and solved by MJX inside the step
(``sim._dynamics``): the trunk, head, beak and tail fan (``mjcf.CONTACT_GEOMS``) touch the ground
plane and the perch bar; the wings carry no contact pairs and pass through both. Whether a wing
*would* have touched is measured from the geometry (``wing_clearance``, C MuJoCo's
``mj_geomDistance`` on the recorded poses).
"""

from __future__ import annotations

import jax.numpy as jnp
import mujoco
import numpy as np

from mjx_bird.physics.constants import WING_LINKS

#: Farthest distance (m) ``wing_clearance`` resolves: beyond it a wing counts as this far away.
CLEARANCE_MAX = 1.0


def step_contact(d) -> dict:
    """What the contact did in the step that produced MJX data ``d``.

    contact_force (N): the total normal force of all contacts, the sum of ``efc_force`` (every
    constraint row is a contact's: limits and equalities are off; with pyramidal cones the normal
    force of a contact is the sum of its pyramid edges' forces, as in ``mj_contactForce``);
    contact_dist (m): the smallest signed distance of the contact pairs (< 0: touching).
    """
    impl = d._impl
    return {
        "contact_force": jnp.sum(impl.efc_force),
        "contact_dist": jnp.min(impl.contact.dist),
    }


def wing_geoms(mj: mujoco.MjModel) -> np.ndarray:
    """Ids of every geom on a wing link of either side."""
    bodies = {
        mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, f"{side}_{link}")
        for side in "rl"
        for link in WING_LINKS
    }
    return np.array([g for g in range(mj.ngeom) if int(mj.geom_bodyid[g]) in bodies], int)


def surface_geoms(mj: mujoco.MjModel) -> np.ndarray:
    """Ids of the ground plane and (if the model has one) the perch."""
    ids = [mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_GEOM, n) for n in ("ground", "perch")]
    return np.array([i for i in ids if i >= 0], int)


def wing_clearance(mj: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
    """Smallest signed distance (m) between any wing geom and the ground or the perch at each pose
    of ``qpos`` (n, nq): < 0 means a wing went into a surface ("wing contact"). Distances beyond
    ``CLEARANCE_MAX`` read as ``CLEARANCE_MAX``."""
    d = mujoco.MjData(mj)
    wings, surfaces = wing_geoms(mj), surface_geoms(mj)
    out = np.full(len(qpos), CLEARANCE_MAX)
    for k, q in enumerate(np.asarray(qpos, float)):
        d.qpos[:] = q
        mujoco.mj_kinematics(mj, d)
        for s in surfaces:
            for w in wings:
                dist = mujoco.mj_geomDistance(mj, d, int(s), int(w), CLEARANCE_MAX, None)
                out[k] = min(out[k], dist)
    return out


def contact_forces_c(mj: mujoco.MjModel, d: mujoco.MjData) -> float:
    """Total normal contact force (N) of C MuJoCo's data ``d`` after a step (``mj_contactForce``)."""
    f = np.zeros(6)
    total = 0.0
    for i in range(d.ncon):
        mujoco.mj_contactForce(mj, d, i, f)
        total += f[0]
    return total


def rest_penetration(physics, gravity: float | None = None) -> float:
    """Depth (m) a body resting on one frictional contact sinks into it under MuJoCo's default
    soft contact (solref = (0.02 s, 1), solimp = (0.9, 0.95, 0.001 m, 0.5, 2)): the fixed point of
    depth = (1 - d) g (d_max tau)^2 / d^2 (the resting reference acceleration -k r balancing
    gravity, k = d / (d_max tau zeta)^2, through the impedance d(r) of the depth)."""
    g = physics.gravity if gravity is None else gravity
    d0, dmax, width, mid, power = 0.9, 0.95, 0.001, 0.5, 2.0
    tau = 0.02
    depth = 0.0
    for _ in range(200):
        x = min(depth / width, 1.0)
        if x <= mid:
            y = x**power / mid ** (power - 1)
        else:
            y = 1 - (1 - x) ** power / (1 - mid) ** (power - 1)
        imp = d0 + y * (dmax - d0)
        depth = (1 - imp) * g * (dmax * tau) ** 2 / imp**2
    return depth
