"""PD joint control, Eqs. (25)-(27).

Eq. (25), tau = (I + eta^2 I_m) qdd + (b + eta^2 b_m) qd with eta = 1 (direct drive), is the joint
dynamics MuJoCo integrates: I_m is each joint's ``armature``, b + b_m its ``damping`` (both set
from the morphology in mjcf.py). This module computes the commanded torque of Eqs. (26)-(27):

    tau_i = kp_i e_i + kd_i de_i/dt,   e_i = q_d,i - q_i,

evaluated on the state the step starts from (the "t - 1" of Eq. 27), saturated at the joint's
torque limit, and applied through a ``motor`` actuator (ctrl = torque, N m).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def joint_state(bird, qpos: jax.Array, qvel: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Angles (rad) and rates (rad/s) of the 15 actuated joints."""
    return qpos[jnp.asarray(bird.qpos_adr)], qvel[jnp.asarray(bird.dof_adr)]


def pd_torque(bird, qpos, qvel, q_d, qd_dot) -> jax.Array:
    """Eqs. (26)-(27): saturated PD torque (15,), N m."""
    q, qd = joint_state(bird, qpos, qvel)
    tau = bird.kp * (q_d - q) + bird.kd * (qd_dot - qd)
    return jnp.clip(tau, -bird.torque_limit, bird.torque_limit)
