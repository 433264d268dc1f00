"""Tuning the guidance law by gradients through a closed-loop flight.

The same machinery as the wingbeat loss differentiates a short flight under ``cosine.guidance``
and ``cosine.follower.path_follower`` with respect to a few gains, loss = mean squared distance of
the mass centre to the path, with truncated back-propagation (the state is ``stop_gradient``-ed
between windows) and gradient clipping.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
import optax

from mjx_bird.cosine.follower import FollowerGains, path_follower
from mjx_bird.physics import sim
from mjx_bird.runtime.executables import jit_compile

#: Gains tuned by default: heading -> bank, roll, sideslip (cosine.guidance) and the pure-pursuit
#: look-ahead (FollowerGains). All positive, tuned in log space: g = g0 exp(w).
TUNE_GAINS = ("k_psi", "k_phi", "k_beta", "lookahead")
_FOLLOWER_FIELDS = ("lookahead", "z_lead")


@dataclasses.dataclass(frozen=True)
class TuneConfig:
    """Settings of ``tune_guidance`` (static). Flight: ``settle_s`` s of the free flight
    (``flight.fly``'s law) from the perch gives the cruise start state; then ``seconds`` s on
    ``tuning_path`` (``lead_m`` straight, a quarter turn, 60 m straight); back-propagation
    through the whole flight (``window_s`` None) or truncated to windows of ``window_s`` s (the
    state is ``stop_gradient``-ed at each window start), each step checkpointed. Adam on
    w = log(g / g0).

    Measured (6 s flight, default gains): the full-horizon gradient matched central
    differences within 4 %; the gradient truncated at 2 s windows was 10-4000 times smaller
    and of the wrong sign for k_psi (heading acts on position over more than 2 s), hence the
    default None."""

    gains: tuple[str, ...] = TUNE_GAINS
    settle_s: float = 20.0
    seconds: float = 20.0
    window_s: float | None = None
    steps: int = 30
    learning_rate: float = 0.03
    clip_norm: float = 1.0
    max_log_change: float = 1.0  # |w| <= 1: each gain within [g0 / e, g0 e]
    lead_m: float = 40.0
    turn_radius_m: float = 40.0
    turn_sign: float = -1.0  # -1 right turn, +1 left
    climb_m: float = 1.0

    def validate(self) -> None:
        from mjx_bird.cosine.guidance import GuidanceGains, traced_fields

        names = set(traced_fields(GuidanceGains)) | set(_FOLLOWER_FIELDS)
        bad = [g for g in self.gains if g not in names]
        if bad or not self.gains:
            raise ValueError(f"unknown gain(s) {bad}; choose from {sorted(names)}")
        if not self.seconds > 0 or not self.settle_s >= 0:
            raise ValueError("seconds must be > 0 and settle_s >= 0")
        if self.window_s is not None and not 0 < self.window_s <= self.seconds:
            raise ValueError(
                f"window_s must be in (0, seconds = {self.seconds}], got {self.window_s}"
            )
        if self.turn_radius_m < 25.0:
            raise ValueError("turn radius must be >= 25 m (paths.MIN_TURN_RADIUS_M)")


def tuning_path(
    com,
    heading: float,
    radius: float = 40.0,
    sign: float = -1.0,
    climb: float = 1.0,
    lead: float = 5.0,
) -> np.ndarray:
    """A short path from the mass centre ``com`` along ``heading`` (rad): ``lead`` m straight,
    a quarter turn of ``radius`` m (sign -1 right, +1 left) in 39 segments, 60 m straight in 30,
    climbing ``climb`` m over the whole length."""
    c, s = math.cos(heading), math.sin(heading)
    fwd, left = np.array([c, s]), np.array([-s, c])
    p0 = np.asarray(com[:2], float)
    a = np.linspace(0.0, math.pi / 2, 40)
    straight = p0 + np.outer(np.linspace(0.0, lead, 4), fwd)
    centre = straight[-1] + sign * radius * left
    arc = centre[None] + radius * (np.outer(np.sin(a), fwd) - sign * np.outer(np.cos(a), left))
    d_out = sign * left
    out = arc[-1] + np.outer(np.linspace(0.0, 60.0, 31)[1:], d_out)
    xy = np.concatenate([straight, arc[1:], out])
    seg = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    z = float(com[2]) + climb * seg / seg[-1]
    return np.column_stack([xy, z])


def path_distance_sq(p: jax.Array, points: jax.Array) -> jax.Array:
    """Squared distance (m^2) from p (3,) to the polyline (min over its segments; the min is
    differentiable almost everywhere, with the nearest segment's gradient)."""
    a, b = points[:-1], points[1:]
    ab = b - a
    t = jnp.clip(jnp.sum((p - a) * ab, -1) / jnp.sum(ab * ab, -1), 0.0, 1.0)
    d2 = jnp.sum(jnp.square(p - (a + t[:, None] * ab)), -1)
    return jnp.min(d2)


def _apply_gains(w, names, gains, fgains):
    g, f = {}, {}
    for i, n in enumerate(names):
        (f if n in _FOLLOWER_FIELDS else g)[n] = getattr(
            fgains if n in _FOLLOWER_FIELDS else gains, n
        ) * jnp.exp(w[i])
    return gains.replace(**g), fgains.replace(**f)


def guidance_loss(
    w,
    bird,
    state,
    cstate,
    points,
    gains,
    fgains,
    names: tuple[str, ...],
    n_steps: int,
    n_windows: int,
):
    """Mean over the flight's steps of the squared distance (m^2) of the mass centre to the
    path, flying ``n_steps`` (static) steps of the closed loop (guidance + path follower) with
    the gains ``names`` scaled by exp(w). Back-propagation is truncated at ``n_windows`` (static)
    equal windows. A failed flight gives NaN. Returns (loss, final fail code)."""
    from mjx_bird.cosine import guidance as G

    g, f = _apply_gains(w, names, gains, fgains)
    ctrl = G.controller(path_follower(points, f), g)
    pts = jnp.asarray(points, jnp.float32)

    @jax.checkpoint
    def step(carry, _):
        s, cs = carry
        (q_d, qd_dot), cs = ctrl(bird, s, cs)
        s1, info = sim.step(bird, s, q_d, qd_dot)
        return (s1, cs), path_distance_sq(info["com"], pts)

    def window(carry, _):
        carry = jax.lax.stop_gradient(carry)  # truncated back-propagation
        return jax.lax.scan(step, carry, None, length=n_steps // n_windows)

    (s, _), d2 = jax.lax.scan(window, (state, cstate), None, length=n_windows)
    loss = jnp.mean(d2)
    return jnp.where(s.fail == sim.OK, loss, jnp.nan), s.fail


def cruise_state(bird, settle_s: float = 20.0, gains=None, progress: bool = False):
    """The free flight (``flight.fly``'s law, from the perch) after ``settle_s`` s: (sim state,
    guidance state)."""
    from mjx_bird.cosine import guidance as G

    gains = gains or G.GuidanceGains()
    ctrl = G.controller(G.hold_reference(bird.morph.perch_height, 0.0), gains)
    state, (gstate, _), _ = sim.simulate(
        bird,
        sim.init(bird),
        ctrl,
        (G.init_guidance(), jnp.zeros(())),
        settle_s,
        progress=progress,
        desc="cruise",
    )
    return state, gstate


def _gradient_check(full_loss, n: int, n_windows: int, gradient_used, eps: float = 0.05) -> dict:
    """Central differences (step ``eps`` in log-gain) of the full-flight loss at w = 0, beside the
    gradient the first update used."""
    fd = []
    for i in range(n):
        e = jnp.zeros(n).at[i].set(eps)
        fd.append((float(full_loss(e)) - float(full_loss(-e))) / (2 * eps))
    return {
        "eps": eps,
        "windows": n_windows,
        "gradient_used": gradient_used,
        "central_difference_full_loss": fd,
        "note": "d loss / d log(gain) at the untuned gains; with windows > 1 the "
        "gradient used is truncated (drops each window's dependence on the "
        "earlier ones)",
    }


def tune_guidance(
    bird,
    config: TuneConfig = TuneConfig(),
    gains=None,
    fgains=None,
    callback: Callable | None = None,
    fd_check: bool = True,
) -> dict:
    """Tune ``config.gains`` by Adam on the truncated-BPTT gradient of ``guidance_loss``.

    Returns a dict: tuned gains (GuidanceGains, FollowerGains), history (loss m^2, gradient
    w.r.t. w per iteration), the gradient check (truncated gradient vs central differences of
    the full loss at w = 0, eps = 0.05), wall times, the path and the start state's figures.
    """
    from mjx_bird.cosine import guidance as G
    from mjx_bird.physics.frames import euler_rpy

    config.validate()
    gains = gains or G.GuidanceGains()
    fgains = fgains or FollowerGains()
    names = tuple(config.gains)
    t0 = time.perf_counter()
    state, gstate = cruise_state(bird, config.settle_s, gains)
    settle_wall = time.perf_counter() - t0
    com = np.asarray(state.data.subtree_com[bird.trunk_id])
    vel = np.asarray(state.data.qvel[:3])
    heading = math.atan2(vel[1], vel[0])
    points = tuning_path(
        com, heading, config.turn_radius_m, config.turn_sign, config.climb_m, config.lead_m
    )
    cstate = (gstate, jnp.asarray(0, jnp.int32))
    n_steps = int(round(config.seconds / bird.dt))
    n_win = 1 if config.window_s is None else max(1, int(round(config.seconds / config.window_s)))
    n_steps -= n_steps % n_win
    pts = jnp.asarray(points, jnp.float32)
    args = (bird, state, cstate, pts)
    update, loss_full, opt = _tuning_programs(config, gains, fgains, names, n_steps, n_win)
    w0 = jnp.zeros(len(names))
    opt_state = opt.init(w0)
    step, c_step = jit_compile(update, w0, opt_state, *args)
    fwd, c_fwd = jit_compile(loss_full, w0, *args)
    w, best, hist, t_run = _descend(step, w0, opt_state, args, config.steps, callback)
    final_loss = float(fwd(w, *args))
    if math.isfinite(final_loss) and final_loss < best[0]:
        best = (final_loss, w)
    check = None
    if fd_check:
        first = hist["grad"][0] if hist["grad"] else None
        check = _gradient_check(lambda w: fwd(w, *args), len(names), n_win, first)
    # Python floats: the flight drivers key their compiled chunks on the (hashable) gains.
    g_t, f_t = (_floats(x) for x in _apply_gains(best[1], names, gains, fgains))
    rpy = np.degrees(np.asarray(euler_rpy(state.data.qpos[3:7])))
    return {
        "gains": g_t,
        "follower": f_t,
        "names": list(names),
        "before": {n: float(getattr(fgains if n in _FOLLOWER_FIELDS else gains, n)) for n in names},
        "after": {n: float(getattr(f_t if n in _FOLLOWER_FIELDS else g_t, n)) for n in names},
        "loss_before_m2": hist["loss_m2"][0] if hist["loss_m2"] else None,
        "loss_after_m2": float(best[0]),
        "final_iterate_loss_m2": final_loss,
        "history": hist,
        "gradient_check": check,
        "points": points,
        "start": {
            "com_m": com.tolist(),
            "velocity_m_s": vel.tolist(),
            "roll_pitch_yaw_deg": rpy.tolist(),
            "time_s": float(state.data.time),
        },
        "config": dataclasses.asdict(config),
        "n_steps": n_steps,
        "n_windows": n_win,
        "compile_s": c_step + c_fwd,
        "run_s": t_run,
        "settle_wall_s": settle_wall,
    }


def _floats(gains):
    """The gains with every field a Python float."""
    return gains.replace(**{k: float(v) for k, v in gains.__dict__.items()})


def _tuning_programs(config: TuneConfig, gains, fgains, names, n_steps: int, n_win: int):
    """(update, full-flight loss, optimiser) of the tuning: ``update(w, opt_state, bird, state,
    cstate, pts)`` one clipped Adam step on the truncated-BPTT loss (w clipped to
    +-``max_log_change``), returning (w, opt_state, loss, gradient)."""

    def loss_fn(w, bird, state, cstate, pts):
        return guidance_loss(w, bird, state, cstate, pts, gains, fgains, names, n_steps, n_win)

    def loss_full(w, bird, state, cstate, pts):
        return guidance_loss(w, bird, state, cstate, pts, gains, fgains, names, n_steps, 1)[0]

    opt = optax.apply_if_finite(
        optax.chain(optax.clip_by_global_norm(config.clip_norm), optax.adam(config.learning_rate)),
        5,
    )

    def update(w, opt_state, bird, state, cstate, pts):
        (loss, fail), g = jax.value_and_grad(loss_fn, has_aux=True)(w, bird, state, cstate, pts)
        upd, opt_state = opt.update(g, opt_state, w)
        w_new = jnp.clip(optax.apply_updates(w, upd), -config.max_log_change, config.max_log_change)
        return w_new, opt_state, loss, g

    return update, loss_full, opt


def _descend(step, w0, opt_state, args, steps: int, callback):
    """``steps`` updates from w0: (last w, (best loss, its w), history, run time s); the
    history holds per iteration the loss (m^2), the gradient, w and the wall time so far."""
    hist = {"loss_m2": [], "grad": [], "w": [], "wall_s": []}
    w, best = w0, (math.inf, w0)
    t_run = 0.0
    for k in range(steps):
        t1 = time.perf_counter()
        w_new, opt_state, loss, g = step(w, opt_state, *args)
        loss = float(loss)
        t_run += time.perf_counter() - t1
        hist["loss_m2"].append(loss)
        hist["grad"].append(np.asarray(g).tolist())
        hist["w"].append(np.asarray(w).tolist())
        hist["wall_s"].append(t_run)
        if math.isfinite(loss) and loss < best[0]:
            best = (loss, w)
        if callback is not None:
            callback(k, {"loss": loss, "grad": np.asarray(g), "w": np.asarray(w)})
        w = w_new
    return w, best, hist, t_run
