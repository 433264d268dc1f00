"""Benchmarks (``mjx-bird bench``): C MuJoCo baseline vs batched MJX population evaluation, the
C peers of ``bench_peers`` (``mujoco.rollout`` on every core, C steps with NumPy aerodynamics)
and the roofline of an env-step (``roofline``).

Every figure is the median of ``reps`` timed repetitions after compilation, on this machine.
Writes ``bench.json`` (keys documented in ``run``) and prints a table.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mjx_bird.bench.peers import CNumpyAero, CRollout
from mjx_bird.cosine.generator import CosineParams, cosine_controller
from mjx_bird.io import runinfo, writers
from mjx_bird.physics import model, sim
from mjx_bird.runtime import parallel

PAPER_GA_EVALS = 100 * 1000 * 360  # P x G x degrees of one wingbeat (paper, Sec. 5.3)


def _median_time(fn, reps, between=None):
    times = []
    for _ in range(reps):
        if between is not None:
            between()
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def interleaved_times(fns: dict, reps: int) -> dict:
    """Wall times (s) of each zero-argument ``fns[k]()``, blocked until its result is ready, the
    functions taking turns in every one of ``reps`` repetitions: this machine's speed drifts, so
    only times taken side by side compare. Returns {k: [seconds per repetition]}."""
    times = {k: [] for k in fns}
    for _ in range(reps):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            jax.block_until_ready(fn())
            times[k].append(time.perf_counter() - t0)
    return times


class CBaseline:
    """C MuJoCo ``mj_step`` in a loop, aero off, ctrl 0, on one core, timed in repetitions
    interleaved with the MJX timings (``rep`` is passed as their ``between``): this machine's
    speed drifts by up to 2x over minutes (measured 112k-224k steps/s for the same loop), so
    the ratio compares the two measured at the same times.

    The loop runs in C (``mj_step(..., nstep=n)``), so no Python call overhead is counted against
    the baseline (a Python loop of single steps measured ~7 % slower).
    """

    def __init__(self, mj: mujoco.MjModel, n_steps: int):
        self.mj, self.d, self.n_steps, self.times = mj, mujoco.MjData(mj), n_steps, []

    def rep(self) -> None:
        mujoco.mj_resetData(self.mj, self.d)
        t0 = time.perf_counter()
        mujoco.mj_step(self.mj, self.d, nstep=self.n_steps)
        self.times.append(time.perf_counter() - t0)

    def steps_per_s(self, start: int = 0, count: int | None = None) -> float:
        """Median rate (steps/s) over ``count`` repetitions from index ``start`` (default all)."""
        stop = None if count is None else start + count
        return self.n_steps / statistics.median(self.times[start:stop])


def _interleaved(pop: dict, cb, start: int, reps: int) -> dict:
    """A peer's rate (``CBaseline`` or a ``bench_peers`` peer) during each batch's own
    repetitions (batches timed in ``pop``'s order)."""
    return {k: cb.steps_per_s(start + i * reps, reps) for i, k in enumerate(pop)}


def population_rollout(bird, n_steps: int, checkpoint: bool = False):
    """jit(vmap(rollout)) of a population under the cosine generator, aero on; returns fn(states, params)."""

    def one(state, params):
        def body(s, _):
            (q_d, qd), _ = cosine_controller(bird, s, params)
            s, info = sim.step(bird, s, q_d, qd)
            return s, info["com"]

        body_fn = jax.checkpoint(body) if checkpoint else body
        s, com = jax.lax.scan(body_fn, state, None, length=n_steps)
        return s, com[-1]

    return jax.jit(jax.vmap(one))


def make_population(bird, n: int):
    """A population of ``n`` start states (6 +- 1 m/s forward) and cosine parameters (Delta
    0.2-0.5), the same for every call (seed 0)."""
    rng = np.random.default_rng(0)
    qvel = np.zeros((n, bird.mx.nv), np.float32)
    qvel[:, 0] = 6.0 + rng.uniform(-1, 1, n)
    states = jax.vmap(lambda v: sim.init(bird, qvel=v))(jnp.asarray(qvel))
    params = jax.vmap(lambda d: CosineParams.make(d))(
        jnp.asarray(rng.uniform(0.2, 0.5, n), jnp.float32)
    )
    return states, params


def population_rate(
    bird, batch: int, n_steps: int, reps: int, all_devices: bool = True, between=None
) -> dict:
    """Env-steps/s of the batched population evaluation and its compile time.

    With ``all_devices`` and several CPU devices (``parallel.use_all_cores``), the population is
    split across them (one core each); otherwise it runs on device 0, one core.
    """
    states, params = make_population(bird, batch)
    if all_devices:
        states, params = parallel.shard((states, params))
    else:
        states, params = jax.device_put((states, params), jax.local_devices()[0])
    fn = population_rollout(bird, n_steps)
    t0 = time.perf_counter()
    jax.block_until_ready(fn(states, params))
    compile_s = time.perf_counter() - t0
    t = _median_time(lambda: jax.block_until_ready(fn(states, params)), reps, between)
    rate = batch * n_steps / t
    return {
        "env_steps_per_s": rate,
        "evaluations_per_s": rate / bird.physics.steps_per_degree,
        "compile_s": compile_s,
        "seconds_per_call": t,
        "devices": parallel.n_devices() if all_devices and parallel.can_shard(batch) else 1,
    }


def cosine_realtime(bird, seconds: float, reps: int) -> float:
    """One vehicle under the cosine generator and guidance: simulated seconds per wall second."""
    from mjx_bird.cosine import guidance as G

    ctrl = G.controller(G.hold_reference(bird.morph.perch_height), G.GuidanceGains())
    n = int(round(seconds / bird.dt))
    fn = jax.jit(lambda s, c: sim.rollout(bird, s, ctrl, c, n, record=False)[0])
    s0, c0 = sim.init(bird), (G.init_guidance(), jnp.zeros(()))
    jax.block_until_ready(fn(s0, c0))
    return seconds / _median_time(lambda: jax.block_until_ready(fn(s0, c0)), reps)


def ga_generation_compile_s(bird, population: int) -> float:
    """Compile time (s) of one jitted generation of Algorithm 5.1 (lines 8-15, ``ga.degree``;
    the literal one-degree fitness)."""
    from mjx_bird.ga import degree as D
    from mjx_bird.ga.config import SearchConfig
    from mjx_bird.ga.optimizers import optimizer_params
    from mjx_bird.ga.search import horizon_window

    config = SearchConfig.literal(population, 1, elitism=1)
    params = optimizer_params(config, bird)
    key = jax.random.PRNGKey(0)
    opt_state = D.init_search(params, key, config=config)
    state = sim.init(bird, qvel=jnp.zeros(bird.mx.nv).at[0].set(7.0))
    desired, weights = horizon_window(np.zeros((1, 3)), 0, config)
    best = D.empty_best(config, state)
    t0 = time.perf_counter()
    D.generation.lower(
        bird,
        params,
        opt_state,
        best,
        D.Counters.zero(),
        state,
        desired,
        weights,
        key,
        config=config,
    ).compile()
    return time.perf_counter() - t0


def ga_rate(
    bird, population: int, generations: int, degrees: int, horizon: int = 1, reps: int = 3
) -> dict:
    """Rate of the GA itself (``ga.search.run_search``: ask, evaluation of the population over
    ``horizon`` degrees, tell, per generation; horizon 1 is Algorithm 5.1, otherwise the default
    search with that horizon) over ``degrees`` degrees after compilation and one untimed run (the
    first run of an executable pays one-time costs, and a literal search of a few degrees lasts
    a fraction of a second): the median of ``reps`` runs' evaluations/s and
    simulated degrees/s (= physics steps/s at one step per degree)."""
    from mjx_bird.cosine.generator import CosineParams as P
    from mjx_bird.ga import search as S

    start = sim.init(bird, qvel=jnp.zeros(bird.mx.nv).at[0].set(7.0))
    ref = S.reference(bird, start, P.make(0.3), n_degrees=degrees + horizon)
    if horizon == 1:
        config = S.SearchConfig.literal(population, generations, elitism=1)
    else:
        config = S.SearchConfig(population, generations, horizon_degrees=horizon, tolerance=0.0)
    desired = np.asarray(ref.positions)
    first = S.run_search(bird, start, desired, config, seed=0, n_degrees=1)  # compile, warm up
    runs = [
        S.run_search(bird, start, desired, config, seed=rep, n_degrees=degrees)
        for rep in range(max(1, reps))
    ]
    return {
        "evaluations_per_s": float(np.median([r.ga_evaluations / r.run_s for r in runs])),
        "simulated_degrees_per_s": float(np.median([r.simulated_degrees / r.run_s for r in runs])),
        "compile_s": first.compile_s,
        "population": population,
        "generations": generations,
        "horizon_degrees": horizon,
        "degrees": degrees,
    }


_GRAD_CHILD = r"""
import json, resource, sys, time
import jax, jax.numpy as jnp
from mjx_bird.physics import model
from mjx_bird.physics import sim
from mjx_bird.cosine.generator import CosineParams, cosine_targets
n, ckpt = int(sys.argv[1]), sys.argv[2] == "1"
bird = model.build().bird
s0 = sim.init(bird, qvel=jnp.zeros(bird.mx.nv).at[0].set(6.0))
def loss(delta):
    p = CosineParams.make(delta)
    def body(s, _):
        q_d, qd = cosine_targets(bird, s.theta, p)
        s, info = sim.step(bird, s, q_d, qd)
        return s, info["com"]
    body = jax.checkpoint(body) if ckpt else body
    s, com = jax.lax.scan(body, s0, None, length=n)
    return jnp.mean((com - com[0] - jnp.array([3.0, 0.0, 0.0])) ** 2)
g = jax.jit(jax.grad(loss))
jax.block_until_ready(g(0.3))
t0 = time.perf_counter(); jax.block_until_ready(g(0.31)); t1 = time.perf_counter() - t0
print(json.dumps({"s": t1, "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def gradient_wingbeat(n_steps: int, checkpoint: bool = False) -> dict:
    """Wall time and peak RSS of the gradient of a one-wingbeat rollout, in a fresh process."""
    out = subprocess.run(
        [sys.executable, "-c", _GRAD_CHILD, str(n_steps), "1" if checkpoint else "0"],
        capture_output=True,
        text=True,
        timeout=900,
    )
    if out.returncode != 0:
        raise RuntimeError(f"gradient benchmark failed: {out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def _population_and_peers(res, bird, batches, n_steps, reps, cb, cr, ca) -> None:
    """The population rates (all cores, then one core where there are several devices) with
    every peer timed between every repetition, and the ratios of each pass; into ``res``."""

    def peers():
        cb.rep()
        cr.rep()
        ca.rep()

    pop = {str(b): population_rate(bird, b, n_steps, reps, between=peers) for b in batches}
    res["population_env_steps_per_s"] = {k: v["env_steps_per_s"] for k, v in pop.items()}
    res["population_evaluations_per_s"] = {k: v["evaluations_per_s"] for k, v in pop.items()}
    # each ratio against the C repetitions interleaved with that batch's own repetitions
    c_at = _interleaved(pop, cb, 0, reps)
    res["c_mujoco_steps_per_s_at"] = c_at
    res["ratio_to_c"] = {k: v["env_steps_per_s"] / c_at[k] for k, v in pop.items()}
    res["population_devices"] = {k: v["devices"] for k, v in pop.items()}
    res["compile_s"] = {f"batched_step_{k}": v["compile_s"] for k, v in pop.items()}
    r_at = _interleaved(pop, cr, 0, reps)
    res["c_rollout_steps_per_s_at"] = r_at
    res["ratio_mjx_all_cores_to_c_rollout"] = {
        k: v["env_steps_per_s"] / r_at[k] for k, v in pop.items()
    }
    one, c_one, a_one = pop, c_at, _interleaved(pop, ca, 0, reps)
    if any(v["devices"] > 1 for v in pop.values()):
        # the same evaluation on one core, for the per-core comparison with C MuJoCo
        n0 = len(cb.times)
        one = {
            str(b): population_rate(bird, b, n_steps, reps, all_devices=False, between=peers)
            for b in batches
        }
        c_one = _interleaved(one, cb, n0, reps)
        a_one = _interleaved(one, ca, n0, reps)
        res["population_env_steps_per_s_one_core"] = {
            k: v["env_steps_per_s"] for k, v in one.items()
        }
        res["ratio_to_c_one_core"] = {k: v["env_steps_per_s"] / c_one[k] for k, v in one.items()}
    res["ratio_mjx_one_core_to_c_one_core"] = {
        k: v["env_steps_per_s"] / c_one[k] for k, v in one.items()
    }
    res["c_numpy_aero_steps_per_s_at"] = a_one
    res["ratio_mjx_one_core_to_c_numpy_aero"] = {
        k: v["env_steps_per_s"] / a_one[k] for k, v in one.items()
    }
    res["c_mujoco_steps_per_s"] = cb.steps_per_s()  # median of every repetition
    res["c_rollout_steps_per_s"] = cr.steps_per_s()
    res["c_rollout_threads"] = cr.nthread
    res["c_numpy_aero_steps_per_s"] = ca.steps_per_s()


def run(
    out_dir: str,
    batches=(100, 1000),
    reps: int = 5,
    n_steps: int = 360,
    c_steps: int = 100000,
    cosine_seconds: float = 10.0,
    gradient: bool = True,
    ga_generations: int = 20,
    ga_degrees: int = 6,
    ga_horizon: int = 90,
    rollout_vehicles: int = 128,
    aero_steps: int = 360,
    roofline: bool = True,
) -> dict:
    """All benchmarks; writes out_dir/bench.json and returns the dict.

    Keys: c_mujoco_steps_per_s (one core, median of all repetitions; c_mujoco_steps_per_s_at:
    of those interleaved with each batch, the ratios' denominators); population_env_steps_per_s,
    population_evaluations_per_s, ratio_to_c, population_devices and compile_s (objects keyed by
    batch size; the population split across every CPU device there is, ``parallel``); with
    several devices also population_env_steps_per_s_one_core and ratio_to_c_one_core;
    cosine_sim_seconds_per_wall_second;
    ga_paper_wingbeat_projected_s (3.6e7 evaluations at the batch-100 population rate);
    ga_evaluations_per_s and ga_paper_wingbeat_projected_from_ga_s (the GA itself, measured
    over ``ga_degrees`` degrees of ``ga_generations`` generations, one device);
    ga_horizon_simulated_degrees_per_s (the default receding-horizon GA, H = ``ga_horizon``) and
    ga_to_population_one_device (both GA rates in simulated degrees/s over the one-device
    population rate at the same batch);
    gradient_wingbeat_s, gradient_peak_rss_mb (and the checkpointed variant); machine.

    The peers (``bench_peers``), each timed between every MJX repetition: c_rollout_steps_per_s
    (``mujoco.rollout``, ``rollout_vehicles`` x ``n_steps``, c_rollout_threads threads, one per
    core; c_rollout_steps_per_s_at: during each batch's all-core repetitions);
    c_numpy_aero_steps_per_s (one vehicle, ``aero_steps`` C steps with NumPy aerodynamics);
    ratio_mjx_all_cores_to_c_rollout, ratio_mjx_one_core_to_c_one_core and
    ratio_mjx_one_core_to_c_numpy_aero (objects keyed by batch: the MJX rate over the peer's,
    both medians of the same interleaved repetitions; "one core" is the all-core figure where
    there is one device).

    With ``roofline``: roofline (``roofline.roofline``: XLA's flops per env-step, whole and by
    stage, the achieved flop/s of the largest batch on one core and the core's float32 peak).
    """
    c = model.build()
    bird = c.bird
    res: dict = {
        "settings": {
            "batches": list(batches),
            "reps": reps,
            "rollout_steps": n_steps,
            "c_steps": c_steps,
            "cosine_seconds": cosine_seconds,
            "timestep_s": bird.dt,
            "rollout_vehicles": rollout_vehicles,
            "aero_steps": aero_steps,
        }
    }
    cb = CBaseline(c.mj, c_steps)
    cr = CRollout(c.mj, rollout_vehicles, n_steps)
    ca = CNumpyAero(c.mj, bird.morph, bird.physics.air_density, aero_steps)
    try:
        _population_and_peers(res, bird, batches, n_steps, reps, cb, cr, ca)
    finally:
        cr.close()
    if roofline:
        res["roofline"] = _roofline(res, bird, batches)
    res["compile_s"]["ga_generation"] = ga_generation_compile_s(bird, int(batches[0]))
    res["cosine_sim_seconds_per_wall_second"] = cosine_realtime(bird, cosine_seconds, reps)
    pop = res["population_env_steps_per_s"]
    ref = str(100) if "100" in pop else str(batches[0])
    res["ga_paper_wingbeat_projected_s"] = PAPER_GA_EVALS / res["population_evaluations_per_s"][ref]
    res["ga_projection_batch"] = int(ref)
    if ga_degrees > 0:
        _ga_rates(res, bird, ref, ga_generations, ga_degrees, ga_horizon)
    if gradient:
        res.update(_gradient(n_steps))
    res["machine"] = runinfo.machine()
    os.makedirs(out_dir, exist_ok=True)
    writers.write_json(os.path.join(out_dir, "bench.json"), res, default=None)
    return res


def _gradient(n_steps: int) -> dict:
    """The gradient of a wingbeat: its time and peak memory, plain and checkpointed."""
    g = gradient_wingbeat(n_steps, checkpoint=False)
    gc = gradient_wingbeat(n_steps, checkpoint=True)
    return {
        "gradient_wingbeat_s": g["s"],
        "gradient_peak_rss_mb": g["rss_mb"],
        "gradient_wingbeat_checkpointed_s": gc["s"],
        "gradient_peak_rss_checkpointed_mb": gc["rss_mb"],
    }


def _roofline(res: dict, bird, batches) -> dict:
    """``roofline.roofline`` of the largest batch at its one-core rate in ``res``."""
    from mjx_bird.bench import roofline as rl

    big = str(max(int(b) for b in batches))
    one_core = res.get("population_env_steps_per_s_one_core", res["population_env_steps_per_s"])
    states, params = jax.device_put(make_population(bird, int(big)), jax.local_devices()[0])
    return {"batch": int(big), **rl.roofline(bird, states, params, one_core[big])}


def _ga_rates(res: dict, bird, ref: str, ga_generations: int, ga_degrees: int, ga_horizon: int):
    """The GA's own rates into ``res``: the literal GA as it runs (per generation: ask, a
    one-degree evaluation, tell) and the default receding-horizon one, one device, beside the
    population's one-core rate at batch ``ref``."""
    ga = ga_rate(bird, int(ref), ga_generations, ga_degrees)
    res["ga_evaluations_per_s"] = ga["evaluations_per_s"]
    res["ga_paper_wingbeat_projected_from_ga_s"] = PAPER_GA_EVALS / ga["evaluations_per_s"]
    res["compile_s"]["ga_degree"] = ga["compile_s"]
    res["settings"]["ga_rate"] = {k: ga[k] for k in ("population", "generations", "degrees")}
    # The default (receding-horizon) GA: each evaluation flies HORIZON degrees, so its
    # simulated degrees/s compare with the population's env-steps/s at the same batch.
    gh = ga_rate(bird, int(ref), 5, max(1, ga_degrees // 3), horizon=ga_horizon)
    res["ga_horizon_simulated_degrees_per_s"] = gh["simulated_degrees_per_s"]
    res["ga_horizon_evaluations_per_s"] = gh["evaluations_per_s"]
    res["compile_s"]["ga_horizon_degree"] = gh["compile_s"]
    one_core = res.get("population_env_steps_per_s_one_core", res["population_env_steps_per_s"])
    res["ga_to_population_one_device"] = {
        "population_env_steps_per_s": one_core[ref],
        "literal_evaluations_per_s": ga["simulated_degrees_per_s"],
        "horizon_simulated_degrees_per_s": gh["simulated_degrees_per_s"],
        "literal_ratio": ga["simulated_degrees_per_s"] / one_core[ref],
        "horizon_ratio": gh["simulated_degrees_per_s"] / one_core[ref],
    }


def table(res: dict) -> str:
    lines = [f"C MuJoCo mj_step (1 core, aero off): {res['c_mujoco_steps_per_s']:,.0f} steps/s"]
    if "c_rollout_steps_per_s" in res:
        lines.append(
            f"C MuJoCo rollout ({res['c_rollout_threads']} threads, "
            f"{res['settings']['rollout_vehicles']} vehicles, aero off): "
            f"{res['c_rollout_steps_per_s']:,.0f} steps/s"
        )
        lines.append(
            f"C MuJoCo + NumPy aero each step (1 core): {res['c_numpy_aero_steps_per_s']:,.0f} "
            "steps/s"
        )
    for k, v in res["population_env_steps_per_s"].items():
        ndev = res.get("population_devices", {}).get(k, 1)
        lines.append(
            f"MJX population batch {k:>5s} (aero on, {ndev} core{'s' if ndev > 1 else ''}): "
            f"{v:,.0f} env-steps/s  ratio to C {res['ratio_to_c'][k]:.2f}  "
            f"compile {res['compile_s'][f'batched_step_{k}']:.1f} s"
        )
    for k, v in res.get("population_env_steps_per_s_one_core", {}).items():
        lines.append(
            f"MJX population batch {k:>5s} (aero on, 1 core):  {v:,.0f} env-steps/s  "
            f"ratio to C {res['ratio_to_c_one_core'][k]:.2f}"
        )
    for k, r in res.get("ratio_mjx_all_cores_to_c_rollout", {}).items():
        lines.append(
            f"MJX batch {k:>5s}: all cores / C rollout {r:.2f}, one core / C mj_step "
            f"{res['ratio_mjx_one_core_to_c_one_core'][k]:.2f}, one core / C + NumPy aero "
            f"{res['ratio_mjx_one_core_to_c_numpy_aero'][k]:.2f}"
        )
    if "roofline" in res:
        r = res["roofline"]
        peak = r.get("peak_flops_per_s")
        frac = f" = {100 * r['fraction_of_peak']:.2f} % of" if peak else ", peak unknown"
        lines.append(
            f"roofline: {r['flops_per_env_step']:,.0f} flop per env-step (XLA), batch "
            f"{r['batch']} on 1 core {r['achieved_flops_per_s'] / 1e9:.2f} GFLOP/s{frac}"
            + (f" the core's float32 peak {peak / 1e9:.1f} GFLOP/s" if peak else "")
        )
    lines.append(
        f"cosine generator, one vehicle: {res['cosine_sim_seconds_per_wall_second']:.1f} sim s / wall s"
    )
    lines.append(
        f"paper-scale GA wingbeat (3.6e7 evals) projected: "
        f"{res['ga_paper_wingbeat_projected_s'] / 60:.1f} min (batch {res['ga_projection_batch']})"
    )
    if "ga_evaluations_per_s" in res:
        lines.append(
            f"GA as run (ask/evaluate/tell per generation, 1 core): "
            f"{res['ga_evaluations_per_s']:,.0f} evaluations/s -> paper-scale wingbeat "
            f"{res['ga_paper_wingbeat_projected_from_ga_s'] / 60:.1f} min"
        )
    if "gradient_wingbeat_s" in res:
        lines.append(
            f"gradient of a 1-wingbeat rollout: {res['gradient_wingbeat_s']:.2f} s, peak RSS "
            f"{res['gradient_peak_rss_mb']:.0f} MB (checkpointed: "
            f"{res['gradient_wingbeat_checkpointed_s']:.2f} s, {res['gradient_peak_rss_checkpointed_mb']:.0f} MB)"
        )
    return "\n".join(lines)
