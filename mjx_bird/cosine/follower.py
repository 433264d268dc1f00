"""Path follower (pure JAX): a stateful reference for ``guidance.controller``.

It keeps the index of the path segment the mass centre is on (advancing when the projection
passes the segment's end), projects the mass centre onto it, and aims at the point ``lookahead``
metres further along the path:

- heading psi_ref = direction from the mass centre to the look-ahead point (pure pursuit; past
  the last point it runs on along the last segment);
- altitude z_ref  = path altitude at the projection plus ``z_lead`` metres of look-ahead;
- climb rate vz_ref = path slope there times the speed;
- curvature kappa of the path between the two (1/m, left turn +), for the bank feed-forward.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from mjx_bird.cosine import guidance as G
from mjx_bird.physics import pytree
from mjx_bird.runtime.executables import identity


@pytree.dataclass
class FollowerGains:
    lookahead: float = 17.28  # m, pure-pursuit distance along the path
    z_lead: float = 3.0  # m of look-ahead for the altitude reference


@dataclasses.dataclass(frozen=True, eq=False)
class PathFollower:
    """A stateful reference for ``guidance.controller`` along the path ``points`` ((n, 3) m);
    state = segment index (int32). Named to the compile caches by its points and gains
    (``executables.identity``); compared by that name."""

    points: np.ndarray
    fg: FollowerGains
    # made from the points once, as constants of the program
    P: jax.Array = dataclasses.field(init=False, repr=False)
    seg_len: jax.Array = dataclasses.field(init=False, repr=False)
    S: jax.Array = dataclasses.field(init=False, repr=False)

    def __post_init__(self):
        P = jnp.asarray(self.points, jnp.float32)
        seg_len = jnp.linalg.norm(P[1:] - P[:-1], axis=1)
        object.__setattr__(self, "P", P)
        object.__setattr__(self, "seg_len", seg_len)
        object.__setattr__(self, "S", jnp.concatenate([jnp.zeros(1), jnp.cumsum(seg_len)]))

    def _point_at(self, s):
        # extrapolate beyond the ends along the first/last segment
        P, S, seg_len, nseg = self.P, self.S, self.seg_len, len(self.points) - 1
        j = jnp.clip(jnp.searchsorted(S, s, side="right") - 1, 0, nseg - 1)
        u = (s - S[j]) / seg_len[j]
        return P[j] + u * (P[j + 1] - P[j]), (P[j + 1] - P[j]) / seg_len[j]

    def __call__(self, bird, state, i):
        P, S, seg_len, fg, nseg = self.P, self.S, self.seg_len, self.fg, len(self.points) - 1
        point_at = self._point_at
        com = state.data.subtree_com[bird.trunk_id]
        a, b = P[i], P[i + 1]
        t = jnp.dot(com - a, b - a) / seg_len[i] ** 2
        i = jnp.where((t > 1.0) & (i < nseg - 1), i + 1, i)
        a, b = P[i], P[i + 1]
        # Past the last point the reference runs on along the last segment (it would otherwise
        # stop, and the vehicle turn back to it).
        t_max = jnp.where(i == nseg - 1, 1e6, 10.0)
        t = jnp.clip(jnp.dot(com - a, b - a) / seg_len[i] ** 2, -10.0, t_max)
        s_c = S[i] + t * seg_len[i]
        target, _ = point_at(s_c + fg.lookahead)
        zt, tang = point_at(s_c + fg.z_lead)
        _, tang_far = point_at(s_c + fg.lookahead)
        psi = jnp.arctan2(target[1] - com[1], target[0] - com[0])
        vel = state.data.qvel[0:3]
        speed = jnp.linalg.norm(vel[:2])
        horiz = jnp.maximum(jnp.linalg.norm(tang[:2]), 1e-3)
        vz = tang[2] / horiz * speed
        # curvature between here and the look-ahead point -> coordinated-turn bank, right-down +
        dpsi = jnp.arctan2(
            tang[0] * tang_far[1] - tang[1] * tang_far[0],
            tang[0] * tang_far[0] + tang[1] * tang_far[1],
        )
        kappa = dpsi / (fg.lookahead - fg.z_lead)
        return G.Reference(z=zt[2], psi=psi, vz=vz, kappa=kappa), i

    def __eq__(self, other):
        if self is other:
            return True
        mine = identity(self)
        return mine is not None and isinstance(other, PathFollower) and mine == identity(other)

    def __hash__(self):
        mine = identity(self)
        return id(self) if mine is None else hash(mine)


def path_follower(points: np.ndarray, fg: FollowerGains | None = None) -> PathFollower:
    """A stateful reference for ``guidance.controller``; state = segment index (int32)."""
    if not isinstance(points, jax.Array):
        # a copy the caller cannot change under the follower's name
        points = np.array(points)
        points.flags.writeable = False
    return PathFollower(points, fg or FollowerGains())
