"""Horseshoe vortex lattice over N strips (Weissinger's lifting-surface method, one chordwise
panel per strip). Pure JAX, float32-clean, jittable, vmappable, reverse-mode differentiable.

Strip j carries a horseshoe of circulation Gamma_j (m^2/s): a bound vortex on its quarter-chord
segment a_j -> b_j and two semi-infinite trailing legs, from downstream infinity into a_j and
from b_j out to it, both along one trailing direction t of the whole lattice. A leg is the
semi-infinite limit of the segment law: half the arithmetic of a finite leg 100 spans long, whose
influence on the vehicle differs from it by 1.5e-7 of it (float32 rounding). The flow-tangency
(Kutta) condition is met at each strip's control point, the 3/4-chord point on the chord
through the segment's midpoint (Weissinger's 1/4-3/4 rule, which gives thin-airfoil theory's
2 pi lift slope in the 2D limit).

Sign convention: the circulation is that of the vortex line a_j -> b_j (right-hand rule), so the
Kutta-Joukowski force is ``rho Gamma_j v x (b_j - a_j)`` with v the air velocity relative to the
segment (``unsteady.py``).

One trailing direction for all strips, not each strip's own local stream: neighbouring strips
share a node (b_j = a_{j+1}) and their trailing legs there must coincide so that equal
circulations cancel; legs pointing along different local streams would leave spurious vorticity
between every pair of strips on a flapping wing. The caller chooses t (``unsteady.trail_direction``
uses the area-weighted mean relative stream, which in flight is the flight path, with the body's
-x axis as the fallback at zero airspeed).

The Biot-Savart law carries a Scully (algebraic) vortex core of radius r_c: the 1/h velocity at a
distance h from a line becomes h / (h^2 + r_c^2), finite and smooth when a point lies on a segment
or its extension, and within (r_c/h)^2 of the singular law elsewhere. One r_c for the whole
lattice, ``CORE_FRACTION`` (0.1) of the smallest chord or width of any strip (plus
``_CORE_FLOOR``), so coincident legs of neighbouring strips (b_j = a_{j+1}) cancel exactly (a core
per strip would leave a wide strip's smoothed leg beside a narrow one's sharp leg, and the
difference, at a narrow strip's w/2, doubles its downwash: measured, e of the vehicle's planform
fell from 0.99 to 0.83 between n_sub = 8 and 32 with a core per strip). The control points, c/2
from their own bound vortex and w/2 from their own legs, see at most 4 % smoothing (the vehicle
planform's e and lift slope move by 0.4 % and 0.5 % from a core of 0.02 to 0.1 at n_sub = 2,
0.1 % at n_sub = 32). The core is that large because on a flapping vehicle a strip's control point
can pass close to another strip's trailing leg (a hand swept back past 45 deg against the stream,
a trunk strip behind a swept root): with a core of 0.02 the lattice's circulations alternated in
sign from strip to strip there and diverged within a few steps; 0.1 keeps the influence of any
leg below 1 / (8 pi r_c) per unit circulation, the order of a strip's own.

Linear solve: Gauss-Jordan elimination with partial pivoting in a ``lax.fori_loop`` (no LAPACK:
a batched LAPACK factorisation can hang on CPU at batch >= 150; no ``while_loop``, so reverse
mode works). Pivoting, because the AIC is not always dominated by its diagonal: on a folded or
sideslipping wing a neighbour's coincident trailing leg can outweigh a strip's own horseshoe,
and elimination in the strips' order then amplified rounding into a left-right asymmetry (seen:
a yaw rate of 0.07 rad/s after 0.1 s of symmetric flapping). A pivot smaller than
``_TINY_PIVOT`` is replaced by it, so a degenerate strip (zero chord) gives zero, not NaN. The
damped system the model solves (``solve_regularised``) is symmetric positive definite and needs
no pivoting: an unpivoted Cholesky factorisation, unrolled for the static N (``solve_spd``).

Cost: the Biot-Savart law is evaluated by component ((N, P) arrays), each node's offsets shared
by the segments meeting there, and written so that XLA keeps only the two inverse distances and
the three factors that divide as (N, P) arrays of their own and fuses the rest into them
(``influence_xyz``). Sums over strips are written as additions in order (``sum_in_order``), not
reductions: on CPU jaxlib hands small reductions to a library kernel that runs several times
slower on (batch, 18, 18) operands than XLA's own elementwise loop (the cost:
docs/results/aero/README.md#cost).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

CORE_FRACTION = 0.1  # r_c / min(chord, width), dimensionless
_CORE_FLOOR = 1e-6  # m: r_c at a degenerate (zero-width) strip
_EPS_LEN = 1e-6  # m: guard of |r| at a segment's endpoint
_TINY_PIVOT = 1e-12  # m^-1 (AIC units 1/m): smallest pivot used

_INV_4PI = 1.0 / (4.0 * math.pi)


def _norm(x: jax.Array, eps: float) -> jax.Array:
    return jnp.sqrt(jnp.sum(x * x, axis=-1) + eps * eps)


def segment_velocity(p: jax.Array, a: jax.Array, b: jax.Array, core: jax.Array) -> jax.Array:
    """Velocity at points p induced by the vortex segment a -> b of unit circulation, m/s per m^2/s.

    Biot-Savart for a straight segment (Katz & Plotkin, Low-Speed Aerodynamics, 2nd ed., Sec. 10.4.5)
    with a Scully core: v = (r1 x r2) / (4 pi (|r1 x r2|^2 + r_c^2 |r0|^2)) r0 . (r1/|r1| - r2/|r2|),
    r0 = b - a, r1 = p - a, r2 = p - b. |r1 x r2| = h |r0|, so the core enters as h^2 + r_c^2.

    Args: p (..., 3) m; a, b (..., 3) m; core (...,) r_c in m; all broadcast together.
    Returns: (..., 3).
    """
    r0 = b - a
    r1 = p - a
    r2 = p - b
    cross = jnp.cross(r1, r2)
    den = jnp.sum(cross * cross, axis=-1) + core**2 * jnp.sum(r0 * r0, axis=-1)
    e1 = r1 / _norm(r1, _EPS_LEN)[..., None]
    e2 = r2 / _norm(r2, _EPS_LEN)[..., None]
    k = _INV_4PI * jnp.sum(r0 * (e1 - e2), axis=-1) / den
    return k[..., None] * cross


def core_radius(a: jax.Array, b: jax.Array, chord: jax.Array) -> jax.Array:
    """r_c (N,) m, the same for every strip: ``CORE_FRACTION`` of the smallest chord or width."""
    width = jnp.sqrt(jnp.sum((b - a) ** 2, axis=-1))
    rc = CORE_FRACTION * jnp.min(jnp.minimum(chord, width)) + _CORE_FLOOR
    return jnp.broadcast_to(rc, chord.shape)


def _xyz(x: jax.Array) -> tuple:
    """The components of (..., 3) as a tuple of three (...,) arrays."""
    return x[..., 0], x[..., 1], x[..., 2]


def _dot3(x: tuple, y: tuple) -> jax.Array:
    return x[0] * y[0] + x[1] * y[1] + x[2] * y[2]


def _cross3(x: tuple, y: tuple) -> tuple:
    return (x[1] * y[2] - x[2] * y[1], x[2] * y[0] - x[0] * y[2], x[0] * y[1] - x[1] * y[0])


def _rel(p: tuple, n: tuple) -> tuple:
    """r = p - n (M, P) for nodes n (M,) and points p (P,), by component."""
    return tuple(pk[None, :] - nk[:, None] for pk, nk in zip(p, n))


def _inv_norm(r: tuple) -> jax.Array:
    """1 / |r| (M, P), guarded at r = 0."""
    return 1.0 / jnp.sqrt(_dot3(r, r) + _EPS_LEN * _EPS_LEN)


def _normal_sq(r: tuple, u: tuple, along) -> jax.Array:
    """|r - along u|^2: with along = u . r / |u|^2, the square of r's part normal to u."""
    d = tuple(x - along * y for x, y in zip(r, u))
    return _dot3(d, d)


def _leg(r: tuple, inv, t: tuple, core, sign: float = 1.0) -> tuple:
    """Velocity (M, P) of the semi-infinite trailing legs out of the nodes n (M,) along the unit
    t, from the points' offsets r = p - n and 1 / |r| (``_rel``, ``_inv_norm``): the segment
    law's limit as its far end goes downstream, (t x r) (1 + t . r / |r|) / (4 pi (|t x r|^2 +
    r_c^2)); ``sign`` -1 for the leg into the node."""
    tr = _dot3(t, r)
    k = (sign * _INV_4PI) * (1.0 + tr * inv) / (_normal_sq(r, t, tr) + (core * core)[:, None])
    return tuple(k * x for x in _cross3(t, r))


def influence_xyz(points, a, b, trail, core) -> tuple:
    """``influence`` as its three components, each (N, P): by strip, then point; the same
    velocities as summing ``segment_velocity`` over the horseshoes' segments (the legs as its
    semi-infinite limit), to rounding.

    Written so that only the inverse distances from the nodes and the three factors that divide
    are (N, P) arrays of their own: every other term is a product of (N,) and (P,) factors that
    XLA fuses into them. Each node's offsets from the points are shared by the segments meeting
    there (a horseshoe's bound vortex and legs), and a leg into a node is the leg out of it
    reversed. A cross product's square is taken as that of the offset's part normal to the line,
    |u x v|^2 = |u|^2 |v_n|^2 (v_n = v - (u . v) u / |u|^2), so each cross product is read only
    where it scales the velocity (a product read by two fusions would be an array of its own);
    r1 x r2 is taken as r0 x (p - q), q the bound vortex's midpoint, so neither cancels; the
    legs by ``_leg``."""
    p, t = _xyz(points), _xyz(trail)
    na, nb = _xyz(a), _xyz(b)
    ra, rb = _rel(p, na), _rel(p, nb)
    inv_a, inv_b = _inv_norm(ra), _inv_norm(rb)
    r0 = tuple(y - x for x, y in zip(na, nb))
    col = tuple(x[:, None] for x in r0)
    l2 = _dot3(r0, r0)
    # The bound vortex a -> b.
    m = _rel(p, tuple(0.5 * (x + y) for x, y in zip(na, nb)))
    h2 = _normal_sq(m, col, _dot3(col, m) / (l2[:, None] + _EPS_LEN * _EPS_LEN))
    den = l2[:, None] * (h2 + (core * core)[:, None])
    k = _INV_4PI * (_dot3(col, ra) * inv_a - _dot3(col, rb) * inv_b) / den
    out = tuple(k * ck for ck in _cross3(col, m))
    # The legs out of a (reversed: into a) and out of b.
    for r, inv, sign in ((ra, inv_a, -1.0), (rb, inv_b, 1.0)):
        out = tuple(o + v for o, v in zip(out, _leg(r, inv, t, core, sign)))
    return out


def influence_wash(points, a, b, trail, core, normal) -> tuple:
    """``influence_xyz`` with the first K points' normal wash w . n (N, K) in place of their three
    components (``aic``: the one component the flow-tangency condition needs), then the other
    points' three components (N, P - K) each; ``normal`` (K, 3). A Biot-Savart loop each.

    The inputs pass an optimisation barrier together: they are arrays of their own, so the
    gathers and selects that build the strips (``vehicle.geometry``) are not fused into, and
    recomputed unvectorised in, every (N, P) loop of the Biot-Savart law. (Passing the two point
    sets through it apart, not as one array, measured 0.37x instead of 0.54x on
    ``experiments/aero_cost.py``.)"""
    points, a, b, trail, core = jax.lax.optimization_barrier((points, a, b, trail, core))
    k = normal.shape[0]
    w = influence_xyz(points[:k], a, b, trail, core)
    wn = _dot3(w, tuple(x[None, :] for x in _xyz(normal)))
    return (wn,) + influence_xyz(points[k:], a, b, trail, core)


def influence(
    points: jax.Array,
    a: jax.Array,
    b: jax.Array,
    trail: jax.Array,
    core: jax.Array,
) -> jax.Array:
    """Velocity at each point induced by each horseshoe of unit circulation, (P, N, 3).

    Args:
      points: (P, 3) m, where the velocity is wanted.
      a, b: (N, 3) m, bound-vortex endpoints (quarter-chord segment, vortex line a -> b).
      trail: (3,) unit trailing direction (downstream).
      core: (N,) m, core radius of each horseshoe's segments.

    The legs leave the bound vortex straight along ``trail``; the NumPy reference
    (``unsteady_numpy.horseshoes``) can also lay them first along each strip's chord to its
    trailing edge (Katz & Plotkin's horseshoe on a lifting surface), for comparison.
    """
    return jnp.stack([w.T for w in influence_xyz(points, a, b, trail, core)], axis=-1)


def aic(w_cp: jax.Array, normal: jax.Array) -> jax.Array:
    """Normal-wash aerodynamic influence coefficients A_ij = w_ij(cp_i) . n_i, (N, N), 1/m."""
    return jnp.einsum("ijk,ik->ij", w_cp, normal)


def solve(A: jax.Array, B: jax.Array) -> jax.Array:
    """x with A x = B: Gauss-Jordan elimination with partial pivoting, pure JAX (see module doc).

    A (N, N); B (N,) or (N, m). Cost N^2 (N + m) multiply-adds; differentiable in both.
    """
    n = A.shape[0]
    vec = B.ndim == 1
    M = jnp.concatenate([A, B[:, None] if vec else B], axis=1)
    eye = jnp.eye(n, dtype=A.dtype)
    rows = jnp.arange(n)

    def body(k, M):
        # Partial pivoting: the largest |M[i, k]| of the rows not yet used (i >= k) swaps into
        # row k, so the result does not depend on the strips' order (mirror symmetry holds to
        # rounding) when a strip's own influence is not the largest of its column.
        col_k = jnp.where(rows >= k, jnp.abs(M[:, k]), -1.0)
        p = jnp.argmax(col_k)
        rk, rp = M[k], M[p]
        M = M.at[p].set(rk).at[k].set(rp)
        row = M[k]
        piv = row[k]
        piv = jnp.where(jnp.abs(piv) > _TINY_PIVOT, piv, _TINY_PIVOT)
        row = row / piv
        col = M[:, k] * (1.0 - eye[k])  # every row but k
        return (M - col[:, None] * row[None, :]).at[k].set(row)

    M = jax.lax.fori_loop(0, n, body, M)
    x = M[:, n:]
    return x[:, 0] if vec else x


def _cholesky(M: jax.Array) -> tuple:
    """Lower Cholesky factor of the symmetric positive definite M (n, n), unpivoted and unrolled
    for the static n: rows of (...,) scalars ``L[i][j]`` (j <= i) and the inverse diagonal
    ``inv[j]`` = 1 / L[j][j]. A pivot below ``_TINY_PIVOT``^2 is replaced by it."""
    n = M.shape[0]
    L = [[None] * (i + 1) for i in range(n)]
    inv = [None] * n
    for j in range(n):
        d = M[j, j]
        for k in range(j):
            d = d - L[j][k] * L[j][k]
        d = jnp.maximum(d, _TINY_PIVOT * _TINY_PIVOT)
        inv[j] = jax.lax.rsqrt(d)
        L[j][j] = d * inv[j]
        for i in range(j + 1, n):
            t = M[i, j]
            for k in range(j):
                t = t - L[i][k] * L[j][k]
            L[i][j] = t * inv[j]
    return L, inv


def _cholesky_substitute(L: list, inv: list, b: jax.Array) -> jax.Array:
    """x with L L^T x = b (n,), forward then back substitution on ``_cholesky``'s factor."""
    n = len(inv)
    y = [None] * n
    for i in range(n):
        t = b[i]
        for k in range(i):
            t = t - L[i][k] * y[k]
        y[i] = t * inv[i]
    x = [None] * n
    for i in reversed(range(n)):
        t = y[i]
        for k in range(i + 1, n):
            t = t - L[k][i] * x[k]
        x[i] = t * inv[i]
    return jnp.stack(x)


def solve_spd(M: jax.Array, B: jax.Array) -> jax.Array:
    """x with M x = B for a symmetric positive definite M (n, n): Cholesky, pure JAX, unrolled
    (see ``solve_regularised``). B (n,) or (n, m). Cost n^3 / 6 + n^2 m multiply-adds."""
    L, inv = _cholesky(M)

    def substitute(_, b):
        if b.ndim == 1:
            return _cholesky_substitute(L, inv, b)
        return jnp.stack([_cholesky_substitute(L, inv, b[:, c]) for c in range(b.shape[1])], axis=1)

    # Derivatives by the implicit function theorem (dx = M^-1 (dB - dM x)), the factor reused:
    # the unrolled factorisation itself is never differentiated, which kept its reverse mode's
    # program (and compile time) an order of magnitude larger.
    return jax.lax.custom_linear_solve(lambda x: M @ x, B, substitute, symmetric=True)


def sum_in_order(terms):
    """The sum of a list of arrays, added in order: one elementwise loop. A reduction over the
    (batch, N, N, N) products is handed to a library kernel on CPU that runs several times
    slower on operands this small (docs/results/aero/README.md#cost)."""
    out = terms[0]
    for t in terms[1:]:
        out = out + t
    return out


def solve_regularised(A: jax.Array, B: jax.Array, damping: float) -> jax.Array:
    """The damped least-squares solution of A x = B: (A^T A + damping^2 I) x = A^T B.

    A flapping vehicle's lattice can come near a singular configuration (a strip meeting the air
    from its dorsal side while the shared wake leaves toward that side, a hand swept far back):
    its smallest singular values fall toward 0 and the exact solution grows an alternating
    strip-to-strip mode without bound. Damping by ``damping`` (1/m, against the 1-10 1/m of a
    strip's own influence) leaves a well-conditioned solve within (damping / s_min)^2 of the
    exact one and caps the near-singular modes. 0: the exact solve (``solve``, pivoted).

    The damped matrix is symmetric positive definite (its eigenvalues are s_i^2 + damping^2 >=
    damping^2), so it is solved by ``solve_spd`` without pivoting: Cholesky's elimination is
    backward stable in any order (the Schur complements stay positive definite, no element
    grows), so the strips' order, and with it mirror symmetry, costs only rounding, as with the
    pivoted elimination of A itself."""
    if damping <= 0:
        return solve(A, B)
    n = A.shape[0]
    B2 = B if B.ndim == 2 else B[:, None]
    AtB = sum_in_order([A[k][:, None] * B2[k][None, :] for k in range(n)])
    M = sum_in_order([A[k][:, None] * A[k][None, :] for k in range(n)])
    M = M + (damping * damping) * jnp.eye(n, dtype=A.dtype)
    x = solve_spd(M, AtB)
    return x if B.ndim == 2 else x[:, 0]
