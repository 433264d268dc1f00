"""The unsteady strip model on the vehicle: strips from the MuJoCo sites, forces to ``xfrc_applied``.

Strips (``layout``, fixed when the model is built, N = 8 n_sub + 2):

- each of the 8 wing segments' aero sites cut into ``N_SUB`` equal strips along its span (site y):
  the quarter-chord segment of strip j runs across its share of the site box's y extent through
  the site centre (the segment's quarter-chord point at mid-span), chord direction the site's x
  axis (forward), dorsal normal its z axis, chord 2 sx;
- the trunk's carry-through strip between the two shoulders (``planform.TRUNK_CHORD``, at the
  wing root incidence; a gap there would halve the span efficiency), on the trunk body;
- the tail: one strip at the tail site (chord the tail length R, width S_t / R with S_t of Eqs.
  11-12, so the fan's opening changes its area as in the paper's model).

Velocities of the strips' 3/4-chord and mid-chord points come from MJX's ``cvel`` exactly as the
paper model's site velocities (``paper.surface_state``); the air (``Physics.wind`` and an
``airfield.Air``) is evaluated at each strip's quarter-chord point and held across its chord. Each
strip's force acts at its quarter-chord point with its moment, summed per body as a wrench about
the body's mass centre (``xipos``, where ``xfrc_applied`` acts). The trunk also carries its
parasite drag at its mass centre (``unsteady.parasite_drag``).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from mjx_bird.physics import pytree
from mjx_bird.physics.aero import paper, planform, unsteady
from mjx_bird.physics.airfield import velocity as air_velocity
from mjx_bird.physics.constants import NSURFACE, TAIL_SURFACE

#: The lattice's trailing direction on the vehicle (``unsteady.Config.wake``).
WAKE = "flight_path"

#: Strips per wing segment: e 7.7 % above the converged lattice's on the flat planform
#: (``planform``'s table), at 18 strips in all.
N_SUB = 2


@pytree.dataclass
class Layout:
    """Where the strips sit, in their bodies' site frames (static NumPy, built once)."""

    site: tuple = pytree.field(pytree_node=False)  # (N,) index into the 9 aero sites, -1 trunk
    y0: tuple = pytree.field(pytree_node=False)  # (N,) m, strip start along site y
    y1: tuple = pytree.field(pytree_node=False)  # (N,) m, strip end along site y
    chord: tuple = pytree.field(pytree_node=False)  # (N,) m (the tail's is replaced each step)


def layout(bird, n_sub: int = N_SUB) -> Layout:
    """The strips of ``bird``: n_sub per wing site, the trunk's carry-through strip, the tail."""
    m = bird.morph
    site, y0, y1, chord = [], [], [], []
    for k in range(NSURFACE - 1):
        half = 0.5 * m.seg_length[k % 4]  # the site box's half span (model._wing_link_xml)
        c = m.seg_chord[k % 4]
        for j in range(n_sub):
            site.append(k)
            y0.append(-half + 2 * half * j / n_sub)
            y1.append(-half + 2 * half * (j + 1) / n_sub)
            chord.append(c)
    site.append(-1)
    y0.append(-m.shoulder_y)
    y1.append(m.shoulder_y)
    chord.append(planform.TRUNK_CHORD)
    site.append(TAIL_SURFACE)
    y0.append(-0.5)
    y1.append(0.5)  # scaled by the tail's width each step
    chord.append(m.tail_length)
    return Layout(site=tuple(site), y0=tuple(y0), y1=tuple(y1), chord=tuple(chord))


def strip_bodies(bird, lay: Layout) -> np.ndarray:
    """The body each strip acts on, (N,) int."""
    sb = np.asarray(bird.site_body)
    return np.array([bird.trunk_id if s < 0 else sb[s] for s in lay.site])


def _frames(bird, lay: Layout, d):
    """Per strip: frame origin (N, 3), rotation (N, 3, 3), body (N,)."""
    sid = jnp.asarray(bird.site_id)
    site = np.asarray(lay.site)
    wing = np.where(site < 0, 0, site)
    pos = d.site_xpos[sid][wing]
    rot = d.site_xmat[sid][wing].reshape(-1, 3, 3)
    # The carry-through strip: the trunk frame turned nose-up by the wing incidence, its origin
    # on the shoulder line.
    m = bird.morph
    inc = m.wing_incidence
    r_inc = np.array(
        [[math.cos(inc), 0.0, -math.sin(inc)], [0.0, 1.0, 0.0], [math.sin(inc), 0.0, math.cos(inc)]]
    )
    t_rot = d.xmat[bird.trunk_id].reshape(3, 3)
    t_pos = d.xpos[bird.trunk_id] + t_rot @ jnp.asarray([0.0, 0.0, m.shoulder_z], pos.dtype)
    trunk = jnp.asarray(site < 0)
    pos = jnp.where(trunk[:, None], t_pos, pos)
    rot = jnp.where(trunk[:, None, None], t_rot @ jnp.asarray(r_inc, pos.dtype), rot)
    # The tail: its spread hinge turns the fan about its own normal to open it (Eqs. 11-12 give
    # the area); the strip keeps the frame before that turn, along the symmetry plane.
    q15 = d.qpos[bird.qpos_adr[-1]]
    c, s = jnp.cos(q15), jnp.sin(q15)
    rz_inv = jnp.asarray([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]], pos.dtype)
    # Only the tail's strip turns: a product over every strip is a batched (3 N, 3) x (3, 3)
    # dot, which on CPU cost 6 % of a step (docs/results/aero/README.md#cost).
    (tail,) = np.nonzero(site == TAIL_SURFACE)
    rot = rot.at[tail].set(rot[tail] @ rz_inv)
    return pos, rot


def point_velocity(bird, d, body, p, origin=None):
    """Velocity (m/s) of points p (N, 3) fixed to bodies ``body`` (N,), from MJX's ``cvel``; p
    relative to ``origin`` (3,) when given (world frame otherwise)."""
    cvel = d.cvel[jnp.asarray(body)]
    com = d.subtree_com[bird.trunk_id]
    if origin is not None:
        com = com - origin
    return cvel[:, 3:] + jnp.cross(cvel[:, :3], p - com)


def origin_of(bird, d):
    """The point (3,) m the strips are placed from: the trunk's frame origin."""
    return d.xpos[bird.trunk_id]


def geometry(bird, lay: Layout, d, wind=None, air=None):
    """The strips' ``unsteady.StripGeom`` of the current state (after the position and velocity
    stages), positions relative to ``origin_of``, their bodies (N,), and the air's velocity
    (N + 1, 3) m/s at each strip's quarter-chord point and, last, at the trunk's mass centre."""
    pos, rot = _frames(bird, lay, d)
    # The strips are placed relative to the trunk (``origin_of``): in float32 a strip built in
    # world coordinates far from the origin has its quarter-chord point off its own bound vortex
    # by rounding, and the vortex core turns that into noise in its local velocity (measured:
    # 4e-3 of the forces 500 m out); relative to the trunk the strip is exact, and only the
    # smooth placement of the whole vehicle carries the world's rounding.
    o = origin_of(bird, d)
    pos = pos - o
    x, y, z = rot[:, :, 0], rot[:, :, 1], rot[:, :, 2]
    y0 = jnp.asarray(lay.y0, pos.dtype)
    y1 = jnp.asarray(lay.y1, pos.dtype)
    chord = jnp.asarray(lay.chord, pos.dtype)
    # The tail: its width from Eqs. (11)-(12), its chord the fan radius.
    area = paper.surface_areas(bird, d.qpos)
    tail = np.asarray(lay.site) == TAIL_SURFACE
    width_t = area[TAIL_SURFACE] / bird.morph.tail_length
    scale = jnp.where(jnp.asarray(tail), width_t, 1.0)
    a = pos + (scale * y0)[:, None] * y
    b = pos + (scale * y1)[:, None] * y
    q = 0.5 * (a + b)
    cp = q - 0.5 * chord[:, None] * x
    mid = q - 0.25 * chord[:, None] * x
    body = strip_bodies(bird, lay)
    u_cp = point_velocity(bird, d, body, cp, o)
    u_mid = point_velocity(bird, d, body, mid, o)
    # ... and moves without the spread hinge's rate (a turn of the fan about its centroid, on
    # the hinge axis through the site, not a motion of the surface through the air).
    w_spread = d.qvel[bird.dof_adr[-1]] * z
    u_cp = u_cp + jnp.where(jnp.asarray(tail)[:, None], -jnp.cross(w_spread, cp - pos), 0.0)
    u_mid = u_mid + jnp.where(jnp.asarray(tail)[:, None], -jnp.cross(w_spread, mid - pos), 0.0)
    if wind is None:
        wind = jnp.asarray(bird.physics.wind, pos.dtype)
    w = jnp.broadcast_to(wind, q.shape)
    if air is not None:
        w = w + air_velocity(air, d.time, q + o).astype(pos.dtype)
    # The flight path: the air at the trunk's mass centre relative to it (the lattice's wake).
    p_t = d.xipos[bird.trunk_id][None]
    u_t = point_velocity(bird, d, np.array([bird.trunk_id]), p_t)[0]
    w_t = jnp.asarray(bird.physics.wind, pos.dtype) if wind is None else wind
    if air is not None:
        w_t = w_t + air_velocity(air, d.time, p_t)[0].astype(pos.dtype)
    geom = unsteady.StripGeom(
        a=a,
        b=b,
        chord_dir=x,
        normal=z,
        chord=chord,
        v_motion_cp=-u_cp,
        v_air_cp=w,
        v_motion_mid=-u_mid,
        v_air_mid=w,
        stream=w_t - u_t,
    )
    return geom, body, jnp.concatenate([w, w_t[None]])


def _trunk_drag(bird, geom, config):
    """The trunk's parasite drag (3,) N in the flight path's stream ``geom.stream``."""
    area = unsteady.frontal_area(bird.morph.trunk_semi_axes)
    return unsteady.parasite_drag(geom.stream, area, rho=config.rho)


def config_of(bird, inviscid: bool = False) -> unsteady.Config:
    """The model's settings for ``bird`` (its air density); ``inviscid``: attached, inviscid
    flow, what a vortex-lattice solver sees (no separation, no profile or body drag)."""
    c = unsteady.Config(rho=bird.physics.air_density, wake=WAKE)
    return c.replace(separation=False, profile_drag=False) if inviscid else c


def initial_state(bird, d, wind=None, air=None, config=None) -> unsteady.StripState:
    """The fully developed flow about the state's kinematics (after position and velocity)."""
    lay = layout(bird)
    geom, _, _ = geometry(bird, lay, d, wind, air)
    return unsteady.initial(config or config_of(bird), geom)


def aero(bird, d, state: unsteady.StripState, wind=None, air=None, config=None):
    """Forces of the current state and the model's state one step (``bird.dt``) on.

    Returns (out, new_state); out as ``paper.aero``'s: ``xfrc`` (nbody, 6) for
    ``Data.xfrc_applied``, per strip ``lift``, ``drag``, ``force`` (N, 3) N, ``alpha`` (N,) rad,
    ``pos`` (N, 3) m, ``gamma`` (N,) m^2/s, and ``trunk_drag`` (3,) N; with ``air``, also
    ``air_velocity`` (N + 1, 3) m/s, the wind at each strip and at the trunk's mass centre.
    ``config``: the model's terms and constants (default ``config_of(bird)``, every term on);
    without profile drag the trunk's parasite drag is off too (the inviscid model).
    """
    config = config or config_of(bird)
    lay = layout(bird)
    geom, body, w = geometry(bird, lay, d, wind, air)
    out, new = unsteady.strip_forces(config, geom, state, bird.dt)
    drag = _trunk_drag(bird, geom, config) if config.profile_drag else jnp.zeros(3, geom.a.dtype)
    o = origin_of(bird, d)
    force = jnp.concatenate([out["force"], drag[None]])
    point = jnp.concatenate([out["point"], (d.xipos[bird.trunk_id] - o)[None]])
    moment = jnp.concatenate([out["moment"], jnp.zeros_like(drag)[None]])
    bodies = np.concatenate([body, [bird.trunk_id]])
    torque = jnp.cross(point - (d.xipos[jnp.asarray(bodies)] - o), force) + moment
    wrench = jnp.concatenate([force, torque], axis=-1)
    # Summed per body by a constant 0/1 matrix (the bodies are static): a scatter-add is a
    # serial loop on CPU.
    per_body = np.arange(bird.nbody)[:, None] == bodies[None, :]
    xfrc = jnp.matmul(jnp.asarray(per_body, wrench.dtype), wrench, precision="highest")
    res = {
        "xfrc": xfrc,
        "lift": out["lift"],
        "drag": out["drag"],
        "force": out["force"],
        "alpha": out["alpha_eff"],
        "pos": out["point"] + o,
        "gamma": out["gamma"],
        "trunk_drag": drag,
    }
    if air is not None:
        res["air_velocity"] = w
    return res, new


#: The record's columns of the model's state per strip, in this order (``pack``).
STATE_COLUMNS = (
    "wagner_0",
    "wagner_1",
    "kuessner_0",
    "kuessner_1",
    "gamma_motion",
    "gamma_air",
    "vn_mid",
    "dvn_mid",
    "f",
)


def pack(state: unsteady.StripState) -> jax.Array:
    """The model's state as one (N, 9) array, columns ``STATE_COLUMNS`` (for the record)."""
    return jnp.concatenate(
        [
            state.wagner,
            state.kuessner,
            jnp.stack(
                [state.gamma_motion, state.gamma_air, state.vn_mid, state.dvn_mid, state.f], -1
            ),
        ],
        axis=-1,
    )


def unpack(x) -> unsteady.StripState:
    """``pack``'s inverse."""
    x = jnp.asarray(x)
    return unsteady.StripState(
        wagner=x[..., 0:2],
        kuessner=x[..., 2:4],
        gamma_motion=x[..., 4],
        gamma_air=x[..., 5],
        vn_mid=x[..., 6],
        dvn_mid=x[..., 7],
        f=x[..., 8],
    )
