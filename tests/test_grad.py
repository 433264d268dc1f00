"""Gradient wingbeat optimisation (mjx_bird.grad): loss gradients against central differences,
the reparameterisation's limits, optax descent, memory of the backward pass with rematerialisation.

One value-and-gradient is compiled for the session (``loss_and_grad`` on a 30-degree
horizon; remat="none", which compiles faster than "step": jax.checkpoint changes what the
backward pass stores, not what it computes); every test reuses it.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
import optax
import pytest

from mjx_bird.cosine.generator import CosineParams, joint_targets
from mjx_bird.grad.guidance_tuning import path_distance_sq, tuning_path
from mjx_bird.grad.loss import (
    REMAT_MODES,
    cosine_genes,
    decode,
    encode,
    gene_bounds,
    genes_to_amplitudes,
)
from mjx_bird.grad.memory import residual_bytes
from mjx_bird.grad.optimize import OptimizeConfig, loss_and_grad, make_optimizer
from mjx_bird.physics import sim
from mjx_bird.physics.constants import NGENE
from mjx_bird.runtime.executables import compiled

#: Short horizon of the gradient tests: 30 degrees (56 ms of flight at 1.5 Hz), started 2 m up:
#: the dynamics do not depend on altitude, and float32 positions near 2 m round to 2.4e-7 m
#: instead of 9.5e-7 m near the 10 m perch, so the differences below rise out of the rounding.
N_DEG = 30
START_Z = 2.0
#: Central differences in z (logit) units. The PD torque clamp (Eq. 27) makes the loss only
#: piecewise smooth: at eps = 0.05 a kink inside +/- eps gave 2.5 % error along the gradient of
#: a random point, at eps = 0.01 the measured error was <= 0.4 % along the gradient and <= 1 % on
#: random directions (<= 1e-3 of |dL/dz| in absolute terms); rounding ~1e-3 at this eps.
FD_EPS = 0.01
FD_RTOL = 2e-2
FD_ATOL_FRAC = 1e-3  # of |dL/dz| (directional derivatives much smaller than the gradient)
#: Extreme logits of the reparameterisation test.
Z_EXTREME = (-1e4, -80.0, -20.0, 0.0, 20.0, 80.0, 1e4)


@pytest.fixture(scope="session")
def problem(bird):
    """Start state (7 m/s forward, START_Z up), the cosine genes (Delta = 0.3) and, as desired
    positions, the mass centre after each of N_DEG degrees under those genes (the cosine
    reference: Eqs. 2-5 with zero offsets are these genes, ``cosine_genes``)."""
    qvel = np.zeros(bird.mx.nv)
    qvel[0] = 7.0
    qpos = np.array(bird.mx.qpos0)
    qpos[2] = START_Z
    state = sim.init(bird, qpos=qpos, qvel=qvel)
    z_ref = encode(bird, cosine_genes(bird, CosineParams.make(0.3)))[None]
    vg = compiled(
        loss_and_grad,
        {"remat": "none", "segment_degrees": 30},
        z_ref,
        bird,
        state,
        jnp.zeros((N_DEG, 3)),
    )[0]
    (_, aux), _ = vg(z_ref, bird, state, jnp.zeros((N_DEG, 3)))
    desired = aux["com"]

    def loss(z):
        return float(vg(z, bird, state, desired)[0][0])

    def value_and_grad(z):
        (v, _), g = vg(z, bird, state, desired)
        return float(v), np.asarray(g)

    return {
        "state": state,
        "desired": desired,
        "z_ref": z_ref,
        "loss": loss,
        "value_and_grad": value_and_grad,
    }


def test_reference_genes_reach_the_desired_positions(problem):
    # The cosine genes reproduce the reference (up to encode's clamp at the limits).
    assert problem["loss"](problem["z_ref"]) < 1e-10


@pytest.mark.parametrize("seed", [0, 1])
def test_loss_gradient_matches_central_differences(problem, seed):
    rng = np.random.default_rng(seed)
    # Seed 0: all genes at the centre of their ranges; seed 1: a random point.
    z = jnp.asarray(0.0 if seed == 0 else rng.normal(size=(1, NGENE)), jnp.float32)
    z = jnp.broadcast_to(z, (1, NGENE))
    value, g = problem["value_and_grad"](z)
    assert value > 1e-8 and np.all(np.isfinite(g))
    gnorm = np.linalg.norm(g)
    dirs = [g / gnorm] + [v / np.linalg.norm(v) for v in rng.normal(size=(2, 1, NGENE))]
    for d in dirs:
        d = jnp.asarray(d, jnp.float32)
        fd = (problem["loss"](z + FD_EPS * d) - problem["loss"](z - FD_EPS * d)) / (2 * FD_EPS)
        ad = float(np.sum(g * np.asarray(d)))
        assert abs(fd - ad) <= FD_RTOL * abs(ad) + FD_ATOL_FRAC * gnorm, (fd, ad, gnorm)


def test_reparameterisation_keeps_targets_inside_joint_limits(bird):
    lo, hi = (np.asarray(b) for b in gene_bounds(bird))
    zs = jnp.asarray(
        [[v] * NGENE for v in Z_EXTREME]
        + [[-1e4, 1e4] * (NGENE // 2)]
        + [[1e4, -1e4] * (NGENE // 2)],
        jnp.float32,
    )
    genes = np.asarray(decode(bird, zs))
    assert np.all(genes >= lo) and np.all(genes <= hi)
    assert np.all(np.isfinite(genes))
    np.testing.assert_allclose(genes[0], lo)
    np.testing.assert_allclose(genes[len(Z_EXTREME) - 1], hi)
    q_lo, q_hi = np.asarray(bird.q_min), np.asarray(bird.q_max)
    for g in genes:
        u_up, u_down = genes_to_amplitudes(jnp.asarray(g))
        for theta in np.linspace(0.0, 2 * math.pi, 37):
            q, _ = joint_targets(bird, jnp.asarray(theta), u_up, u_down)
            q = np.asarray(q)
            assert np.all(q >= q_lo) and np.all(q <= q_hi)
    # encode inverts decode away from the limits
    z = jnp.linspace(-5.0, 5.0, NGENE)
    np.testing.assert_allclose(encode(bird, decode(bird, z)), z, atol=2e-3)


def test_adam_steps_reduce_the_loss(problem):
    opt = make_optimizer(OptimizeConfig(optimizer="adam", learning_rate=0.3))
    z = jnp.zeros((1, NGENE))
    state = opt.init(z)
    l0, _ = problem["value_and_grad"](z)
    losses = [l0]
    for _ in range(4):
        _, g = problem["value_and_grad"](z)
        upd, state = opt.update(jnp.asarray(g) / l0, state, z)
        z = optax.apply_updates(z, upd)
        losses.append(problem["loss"](z))
    assert losses[-1] < 0.5 * losses[0], losses


def test_remat_reduces_backward_memory(bird, problem):
    # Residuals kept by the reverse pass, found by tracing (deterministic), with and without
    # jax.checkpoint.
    state = problem["state"]
    # Tracing costs the same for any horizon (~10 s each on a loaded CPU): one wingbeat, the
    # three modes.
    res = {m: residual_bytes(bird, state, jnp.zeros((360, 3)), m, 30) for m in REMAT_MODES}
    assert res["step"] < 0.2 * res["none"], res
    assert res["nested"] < res["step"], res


def test_tuning_path_and_distance():
    # The guidance-tuning path is flyable (paths.validate: turn radius >= 25 m) and the loss's
    # distance to it agrees with metrics.distance_to_path (NumPy).
    from mjx_bird.cosine import paths
    from mjx_bird.runs.metrics import distance_to_path

    com = np.array([120.0, -3.0, 10.5])
    pts = tuning_path(com, heading=0.3, radius=40.0, sign=-1.0, climb=1.0)
    paths.validate(pts, "tuning path")
    np.testing.assert_allclose(pts[0], com)
    rng = np.random.default_rng(0)
    probe = pts[rng.integers(0, len(pts), 20)] + rng.normal(scale=3.0, size=(20, 3))
    ours = np.array([float(path_distance_sq(jnp.asarray(p), jnp.asarray(pts))) for p in probe])
    np.testing.assert_allclose(np.sqrt(ours), distance_to_path(probe, pts), rtol=1e-4, atol=1e-4)
