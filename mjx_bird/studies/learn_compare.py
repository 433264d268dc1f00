"""The evolved guidance against the cascade on the paper's paths: each path flown from the perch
by both guidances in every air condition (still; light and moderate Dryden turbulence at the
evaluation seeds, ``robustness.conditions``, from ``presets.AIR_ONSET_S``) as one batched
program, the cascade being the zero policy (the same flight exactly). Turbulent flights fly the
rough-air setting, the others the calm-air one (``--rough-air auto``).

Per flight: flown ("ok": every point reached in order, no crash, every joint inside its stops:
``robustness.case_metrics``), the mean and max 3D error, the max error at the paper's tabled
points, the mean absolute actuator power and the energy (J), and the batch's wall time per
simulated second of one flight.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

from mjx_bird.cosine import guidance as G
from mjx_bird.cosine import paths
from mjx_bird.cosine import policy as PL
from mjx_bird.cosine.follower import FollowerGains, PathFollower
from mjx_bird.physics import pytree, sim
from mjx_bird.physics.wind import population
from mjx_bird.runs import tracking
from mjx_bird.runtime.executables import cached_jit
from mjx_bird.studies import learn_episodes as E
from mjx_bird.studies import robustness

PATHS = ("straight_climb", "turn_right", "turn_left", "combined")
CONDITIONS = (
    "still",
    "light_turbulence_s0",
    "light_turbulence_s1",
    "light_turbulence_s2",
    "moderate_turbulence_s0",
    "moderate_turbulence_s1",
    "moderate_turbulence_s2",
)
KEEP = ("time", "com", "qpos", "qvel", "theta", "air_velocity", "ctrl")


def _chunk(bird, spec, points: np.ndarray, n_steps: int):
    def make():
        def run(bird, state, cstate, air, gains, fgains, freq, weights):
            follower = PathFollower(jnp.asarray(points, jnp.float32), fgains)
            ctrl = PL.PolicyController(follower, gains, spec, weights, "range", freq)
            return sim.rollout(bird, state, ctrl, cstate, n_steps, air=air)

        return jax.vmap(run, in_axes=(None, 0, 0, 0, 0, 0, 0, 0))

    key = ("learn.compare", id(bird.mx), bird.physics, spec, points.tobytes(), n_steps)
    return cached_jit(key, make)


def fly_path(bird, spec, weights, name: str, conditions=CONDITIONS, morphology="seagull_vehicle"):
    """Fly path ``name`` with the cascade and the policy ``weights`` in every condition as one
    batch (one program, compiled first). Returns (one row per flight, the batch's wall time s
    after its compile, simulated s, the compile's s)."""
    _, pts = paths.get_path(name, bird.morph.perch_height)
    specs_all = robustness.conditions(pts, bird.morph.perch_height)
    specs = [specs_all[c] for c in conditions]
    calm, rough = E.settings(morphology)
    sets = [rough if s.turbulence is not None else calm for s in specs]
    members = [
        (g, c, s, st) for g in ("cascade", "policy") for c, s, st in zip(conditions, specs, sets)
    ]
    n = len(members)
    gains = G.batched_gains(G.GuidanceGains, [E.fields_of(m[3][1]) for m in members])
    fgains = G.batched_gains(FollowerGains, [E.fields_of(m[3][2]) for m in members])
    freq = jnp.asarray([m[3][0] for m in members], jnp.float32)
    w = np.stack([np.zeros_like(weights) if m[0] == "cascade" else weights for m in members])
    air = population([m[2] for m in members])
    state = pytree.broadcast(sim.init(bird), n).replace(freq=freq, freq_cmd=freq)
    cstate = pytree.broadcast(PL.init_controller(), n)
    seconds = robustness.paths_seconds(bird.morph.perch_height, pts, specs)
    p32 = np.asarray(pts, np.float32)
    wj = jnp.asarray(w, jnp.float32)

    n_total = int(round(seconds / bird.dt))
    args = (bird, state, cstate, air, gains, fgains, freq, wj)
    t0 = time.time()
    program = _chunk(bird, spec, p32, n_total).lower(*args).compile()
    t1 = time.time()
    state, _, rec = program(*args)
    rec = {k: np.asarray(v) for k, v in rec.items() if k in KEEP}
    wall = time.time() - t1
    compile_s = t1 - t0
    fail, ft = np.asarray(state.fail), np.asarray(state.fail_time)
    rows = []
    for i, (g, c, s, _) in enumerate(members):
        r = {k: v[i] for k, v in rec.items()}
        cm = robustness.case_metrics(bird, pts, r, int(fail[i]), float(ft[i]))
        m = cm.pop("_metrics")
        tab = tracking.compare_with_paper(name, m)
        keep = r["time"] < ft[i] if fail[i] != sim.OK else np.ones_like(r["time"], bool)
        power = np.abs(r["ctrl"] * r["qvel"][:, list(bird.dof_adr)]).sum(1)[keep]
        rows.append(
            {
                "path": name,
                "condition": c,
                "guidance": g,
                "rough_air_setting": s.turbulence is not None,
                **cm,
                "tabled_max_error_3d_m": tracking.tabled_max_error_3d(tab),
                "mean_abs_power_w": float(power.mean()),
                "energy_j": float(power.sum() * bird.dt),
                "flown_s": float(keep.sum() * bird.dt),
            }
        )
    return rows, wall, seconds, compile_s


def compare(bird, spec, weights, names=PATHS, conditions=CONDITIONS, progress=print) -> dict:
    """``fly_path`` over ``names``: the rows, and per path the batch's timing."""
    rows, timing = [], []
    for name in names:
        w = np.asarray(weights, np.float32)
        r, wall, seconds, compile_s = fly_path(bird, spec, w, name, conditions)
        rows += r
        n = 2 * len(conditions)
        timing.append(
            {
                "path": name,
                "flights": n,
                "simulated_s": seconds,
                "compile_s": compile_s,
                "wall_s": wall,
                "wall_s_per_simulated_s_per_flight": wall / (n * seconds),
            }
        )
        if progress:
            progress(f"{name}: {n} flights of {seconds:.0f} s in {wall:.0f} s (+{compile_s:.0f} s)")
    return {"rows": rows, "timing": timing}


def tally(rows: list[dict]) -> list[dict]:
    """Per guidance and air (still, light, moderate): flights, flown ('ok'), crashes."""
    out = []
    for g in ("cascade", "policy"):
        for air in ("still", "light", "moderate"):
            sel = [r for r in rows if r["guidance"] == g and r["condition"].startswith(air)]
            if not sel:
                continue
            out.append(
                {
                    "guidance": g,
                    "air": air,
                    "flights": len(sel),
                    "ok": sum(r["ok"] for r in sel),
                    "all_reached_in_order": sum(r["all_reached_in_order"] for r in sel),
                    "crashed": sum(r["crashed"] for r in sel),
                    "inside_joint_stops": sum(r["inside_joint_stops"] for r in sel),
                }
            )
    return out
