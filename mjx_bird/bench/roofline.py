"""The floating-point work of one env-step, counted by XLA, against this machine's peak.

``step_flops(bird, batch)`` compiles one batched step of the population evaluation (the cosine
generator, the PD servos, the kinematics, composite rigid body, RNE, aerodynamics and the solve
of ``sim.step``: exactly the body of ``bench.population_rollout``'s scan) and reads XLA's own
count of its floating-point operations (``compiled.cost_analysis()["flops"]``, an FMA counted
as 2), divided by the batch: flops per env-step. One step is compiled rather than the rollout
because XLA's cost analysis counts a loop's body once, whatever its trip count.

``cpu_peak()`` is the float32 SIMD peak of one core from ``/proc/cpuinfo``: the widest vector
unit its flags name (``avx512f``: 16 lanes, ``avx2``/``avx``: 8, else ``sse``: 4), times 2 for
an FMA (``fma`` flag), times the FMA units per core (not in ``/proc/cpuinfo``: 2, as on AMD Zen
and Intel server cores since Haswell; ``fma_units``), times the clock it reports (``cpu MHz``,
the nominal clock under a hypervisor; a boost clock would raise the peak). It is an upper bound
that dense matrix code approaches; ``achieved / peak`` says how far from it an env-step runs.

Floor 3 (runs and reports).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mjx_bird.cosine.generator import cosine_controller
from mjx_bird.physics import sim


def step_flops(bird, states, params) -> float:
    """XLA's flops of one vmapped step of the population ``states``/``params`` (as
    ``bench.make_population`` makes them), per member."""

    def one(state, p):
        (q_d, qd), _ = cosine_controller(bird, state, p)
        return sim.step(bird, state, q_d, qd)[0]

    return _flops(jax.vmap(one), states, params) / int(jnp.shape(states.theta)[0])


def _compiled(fn, *args):
    """The compiled ``fn`` on ``args`` and XLA's flops of it."""
    exe = jax.jit(fn).lower(*args).compile()
    cost = exe.cost_analysis()
    if isinstance(cost, (list, tuple)):  # one entry per device program in older JAX
        cost = cost[0]
    return exe, float(cost.get("flops", 0.0))


def _flops(fn, *args) -> float:
    return _compiled(fn, *args)[1]


def stage_flops(bird, states, params) -> dict:
    """XLA's flops per env-step of each stage of ``sim.step`` (tree dynamics), each compiled
    alone, vmapped over the population, on the data the stages before it leave: the controller
    and PD servos; the kinematics (``dynamics.kinematics`` and ``com_pos``); the composite
    rigid body (``crb``: the mass matrix M, and the actuator moments); the velocity terms and
    RNE (``dynamics.velocity``: ``cvel``, damping, the bias forces); the aerodynamics; the
    solve and the integration (``fwd_actuation``, ``J^T xfrc``, (M + hD) qacc = f, Euler)."""
    from mujoco import mjx
    from mujoco.mjx._src import smooth

    from mjx_bird.physics import dynamics
    from mjx_bird.physics.aero.paper import aero
    from mjx_bird.physics.control import pd_torque

    m = bird.mx
    batch = int(jnp.shape(states.theta)[0])
    vm = jax.vmap

    def control(state, p):
        (q_d, qd), _ = cosine_controller(bird, state, p)
        return pd_torque(bird, state.data.qpos, state.data.qvel, q_d, qd)

    def kin(d):
        return dynamics.com_pos(m, dynamics.kinematics(m, d))

    def crb(d):
        return smooth.transmission(m, dynamics.crb(m, d))

    def vel(d):
        return dynamics.velocity(m, d)

    def aer(d):
        return aero(bird, d)["xfrc"]

    def solve(d, ctrl, xfrc):
        d = mjx.fwd_actuation(m, d.replace(ctrl=ctrl, xfrc_applied=xfrc))
        return dynamics.euler(m, d, bird.physics.solve)

    d0 = states.data
    out = {}
    # each stage compiled once: its flops, then its outputs for the stages after it
    exe, out["controller_pd"] = _compiled(vm(control), states, params)
    ctrl = exe(states, params)
    exe, out["kinematics"] = _compiled(vm(kin), d0)
    d1 = exe(d0)
    exe, out["composite_rigid_body"] = _compiled(vm(crb), d1)
    d2 = exe(d1)
    exe, out["velocity_rne"] = _compiled(vm(vel), d2)
    d3 = exe(d2)
    exe, out["aero"] = _compiled(vm(aer), d3)
    xfrc = exe(d3)
    out["solve_integrate"] = _flops(vm(solve), d3, ctrl, xfrc)
    return {k: v / batch for k, v in out.items()}


def cpu_peak(cpuinfo: str = "/proc/cpuinfo", fma_units: int = 2) -> dict:
    """The float32 SIMD peak (flop/s) of one core and what it is made of; empty where
    ``cpuinfo`` gives no flags or clock."""
    try:
        with open(cpuinfo, encoding="utf-8") as f:
            text = f.read()
    except OSError:
        return {}
    flags, mhz = set(), None
    for line in text.splitlines():
        key, _, value = line.partition(":")
        key = key.strip()
        if key == "flags" and not flags:
            flags = set(value.split())
        elif key == "cpu MHz" and mhz is None:
            try:
                mhz = float(value)
            except ValueError:
                pass
    if not flags or not mhz:
        return {}
    lanes = 16 if "avx512f" in flags else 8 if {"avx2", "avx"} & flags else 4
    per_fma = 2 if "fma" in flags else 1
    per_cycle = lanes * per_fma * fma_units
    return {
        "float32_lanes": lanes,
        "fma": "fma" in flags,
        "fma_units_assumed": fma_units,
        "flops_per_cycle": per_cycle,
        "clock_hz": mhz * 1e6,
        "peak_flops_per_s": per_cycle * mhz * 1e6,
    }


def roofline(bird, states, params, env_steps_per_s: float) -> dict:
    """Flops per env-step (the whole step, and by stage), the achieved flop/s at
    ``env_steps_per_s`` (one core), the core's peak and the fraction of it achieved."""
    flops = step_flops(bird, states, params)
    peak = cpu_peak()
    out = {
        "flops_per_env_step": flops,
        "flops_per_env_step_by_stage": stage_flops(bird, states, params),
        "env_steps_per_s": env_steps_per_s,
        "achieved_flops_per_s": flops * env_steps_per_s,
        **peak,
    }
    if peak:
        out["fraction_of_peak"] = out["achieved_flops_per_s"] / peak["peak_flops_per_s"]
    return out
