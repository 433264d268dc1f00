"""The differentiable wingbeat objective: parameterisation, rollout under genes, loss.

Differentiable version of the GA's objective (Sec. 5.3.1: reach the desired positions of the
cosine reference). For a horizon of W wingbeats (360 W degrees) the decision variables are the
18 wingbeat parameters of each wingbeat (``GENE_JOINTS``: u_down, u_up of joints 1-6 and 13-15,
joints 7-12 mirroring 1-6, the GA's gene layout ``ga.genes_to_amplitudes``), held for the whole
wingbeat, and the loss is

    L(z) = mean over degrees d of |c_d(z) - c*_d|^2            (m^2)

with c_d the mass centre after degree d and c*_d the cosine reference's (``ga.cosine_reference``).
(The GA's per-degree fitness is the mean over x, y, z, i.e. |.|^2 / 3: same minimiser.) L is
differentiated by ``jax.grad`` through the MJX dynamics, the aerodynamics (Eqs. 6-12), the PD law
(Eqs. 26-27) and the wingbeat generator (Eqs. 4-5). The genes stay inside the joint limits
(Table 2) by a smooth reparameterisation, ``u = u_min + (u_max - u_min) sigmoid(z)``, so an
unconstrained optimiser (optax) can search z.

Memory: a reverse-mode ``lax.scan`` keeps each step's residuals. Rematerialisation
``remat="step"`` wraps the step in ``jax.checkpoint`` (only the carried state is stored, the step
is recomputed in the backward pass); ``"nested"`` additionally rematerialises segments of
``segment_degrees`` degrees (the backward pass stores one state per segment plus one segment's
states: O(sqrt N)).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from mjx_bird.cosine.generator import CosineParams, amplitudes, joint_targets
from mjx_bird.physics import sim

#: Rematerialisation of the rollout in the backward pass (see the module docstring).
REMAT_MODES = ("none", "step", "nested")

# ---------------------------------------------------------------------------------------------
# Genes, reparameterisation
# ---------------------------------------------------------------------------------------------


def gene_bounds(bird) -> tuple[jax.Array, jax.Array]:
    """(lower, upper) (18,) rad: each gene's joint limits (the GA's ``ga.gene_bounds``)."""
    from mjx_bird.ga import gene_bounds as ga_bounds

    return ga_bounds(bird)


def genes_to_amplitudes(genes: jax.Array) -> tuple[jax.Array, jax.Array]:
    """18 genes -> (u_up (15,), u_down (15,)) rad, joints 7-12 mirroring 1-6 (the GA's map)."""
    from mjx_bird.ga import genes_to_amplitudes as ga_map

    return ga_map(genes)


def amplitudes_to_genes(u_up: jax.Array, u_down: jax.Array) -> jax.Array:
    from mjx_bird.ga import amplitudes_to_genes as ga_inv

    return ga_inv(u_up, u_down)


def decode(bird, z: jax.Array) -> jax.Array:
    """Unconstrained z (..., 18) -> genes (rad) inside the limits: lo + (hi - lo) sigmoid(z).

    Computed as a convex combination so that float32 rounding cannot leave [lo, hi] even when
    sigmoid(z) rounds to 0 or 1.
    """
    lo, hi = gene_bounds(bird)
    s = jax.nn.sigmoid(z)
    return jnp.clip((1.0 - s) * lo + s * hi, lo, hi)


def encode(bird, genes: jax.Array, eps: float = 1e-4) -> jax.Array:
    """Inverse of ``decode`` (genes at a limit map to logit(eps) or logit(1 - eps))."""
    lo, hi = gene_bounds(bird)
    s = jnp.clip((genes - lo) / (hi - lo), eps, 1.0 - eps)
    return jnp.log(s) - jnp.log1p(-s)


def cosine_genes(bird, params: CosineParams) -> jax.Array:
    """The 18 genes of the cosine generator's Eqs. (2)-(3) (offsets ignored; a right-wing Delta)."""
    u_up, u_down = amplitudes(bird, params.delta)
    return amplitudes_to_genes(u_up, u_down)


# ---------------------------------------------------------------------------------------------
# Differentiable rollout and loss
# ---------------------------------------------------------------------------------------------


def _remat(fn: Callable, on: bool) -> Callable:
    return jax.checkpoint(fn) if on else fn


def gene_rollout(
    bird,
    state: sim.State,
    genes: jax.Array,
    n_degrees: int,
    remat: str = "none",
    segment_degrees: int = 30,
):
    """Fly ``n_degrees`` (static) degrees under per-wingbeat genes (W, 18) rad (Eqs. 4-5).

    Wingbeat w = degree // 360 uses genes[w] (the last row beyond the table). Returns
    (final state, com (n_degrees, 3) m): the mass centre after each degree.
    ``remat`` is one of ``REMAT_MODES`` (see the module docstring).
    """
    if remat not in REMAT_MODES:
        raise ValueError(f"remat must be one of {REMAT_MODES}, got {remat!r}")
    genes = jnp.atleast_2d(genes)
    spd = bird.physics.steps_per_degree
    n_steps = n_degrees * spd
    steps_per_beat = 360 * spd
    nbeat = genes.shape[0]

    def step(carry, _):
        s, k = carry
        g = genes[jnp.minimum(k // steps_per_beat, nbeat - 1)]
        u_up, u_down = genes_to_amplitudes(g)
        q_d, qd_dot = joint_targets(bird, s.theta, u_up, u_down)
        s1, info = sim.step(bird, s, q_d, qd_dot)
        # info["com"] is the mass centre of the state this step starts from.
        return (s1, k + 1), info["com"]

    step = _remat(step, remat in ("step", "nested"))
    carry0 = (state, jnp.zeros((), jnp.int32))
    if remat == "nested":
        seg = segment_degrees * spd
        if n_steps % seg:
            raise ValueError(
                f"segment_degrees={segment_degrees} must divide the horizon of {n_degrees} degrees"
            )

        @jax.checkpoint
        def segment(carry, _):
            return jax.lax.scan(step, carry, None, length=seg)

        (final, _), coms = jax.lax.scan(segment, carry0, None, length=n_steps // seg)
        coms = coms.reshape(n_steps, 3)
    else:
        (final, _), coms = jax.lax.scan(step, carry0, None, length=n_steps)
    # The mass centre after degree d is the one at the start of step (d + 1) spd; the last one
    # needs the final state's kinematics.
    after = jnp.concatenate([coms[spd::spd], sim.mass_centre_of(bird, final.data)[None]], axis=0)
    return final, after


def position_loss(com: jax.Array, desired: jax.Array) -> jax.Array:
    """mean_d |com_d - desired_d|^2 (m^2)."""
    return jnp.mean(jnp.sum(jnp.square(com - desired), axis=-1))


def wingbeat_loss(
    z: jax.Array,
    bird,
    state: sim.State,
    desired: jax.Array,
    remat: str = "none",
    segment_degrees: int = 30,
):
    """L(z) of the module docstring and aux (com (n, 3), final fail code).

    z (W, 18) unconstrained, desired (n, 3) m with n = 360 W (or fewer degrees). A diverged
    rollout gives NaN (the optimiser skips that step, ``optax.apply_if_finite``).
    """
    n = desired.shape[0]
    final, com = gene_rollout(bird, state, decode(bird, z), n, remat, segment_degrees)
    loss = position_loss(com, desired)
    loss = jnp.where(final.fail == sim.OK, loss, jnp.nan)
    return loss, {"com": com, "fail": final.fail}


# ---------------------------------------------------------------------------------------------
# The problem: start state, cosine reference
# ---------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Problem:
    """Start state (forward speed ``start_speed`` m/s at the perch pose) and the cosine
    reference (``delta`` both wings, ``delta_tail``) over ``wingbeats`` wingbeats (the GA's
    ``mjx-bird ga`` defaults)."""

    wingbeats: int = 1
    start_speed: float = 7.0  # m/s
    delta: float = 0.3
    delta_tail: float = 0.0

    @property
    def n_degrees(self) -> int:
        return 360 * self.wingbeats

    def validate(self) -> None:
        if int(self.wingbeats) != self.wingbeats or not 1 <= self.wingbeats <= 20:
            raise ValueError(f"wingbeats must be an integer in [1, 20], got {self.wingbeats}")
        if not 0.0 <= self.start_speed <= 30.0:
            raise ValueError(f"start speed must be in [0, 30] m/s, got {self.start_speed}")
        if not 0.0 <= self.delta <= 1.0 or not 0.0 <= self.delta_tail <= 1.0:
            raise ValueError(
                f"delta and delta_tail must be in [0, 1], got {self.delta}, {self.delta_tail}"
            )

    def cosine_params(self) -> CosineParams:
        return CosineParams.make(self.delta, delta_tail=self.delta_tail)


def start_state(bird, problem: Problem) -> sim.State:
    """The perch pose moving forward at ``problem.start_speed`` (the GA's start state)."""
    qvel = np.zeros(bird.mx.nv)
    qvel[0] = problem.start_speed
    return sim.init(bird, qvel=qvel)


def reference(bird, state: sim.State, problem: Problem, n_degrees: int | None = None):
    """The cosine reference (``ga.cosine_reference``, jitted): desired positions (n, 3) m.

    Returns (positions as NumPy, run seconds, compile seconds)."""
    from mjx_bird.ga import search
    from mjx_bird.runtime.executables import compiled

    n = problem.n_degrees if n_degrees is None else n_degrees
    params = problem.cosine_params()
    fn, compile_s = compiled(search.reference, {"n_degrees": n}, bird, state, params)
    t0 = time.perf_counter()
    ref = jax.block_until_ready(fn(bird, state, params))
    run_s = time.perf_counter() - t0
    sim.check(ref.final, "the cosine reference")
    return np.asarray(ref.positions), run_s, compile_s
