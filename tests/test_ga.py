"""The GA of Algorithm 5.1 (mjx_bird.ga): operators, evaluation, per-degree search, counts, resume,
the recorded reference and the committed record.

Small on purpose (population 8, 3 generations, 4 degrees; the horizon search with H = 12).
Compiled MJX functions are shared per session: the vmapped and the single evaluation, the
search's degree step (reused by the command-line tests through ``executables.compiled``) and the cosine
reference.
"""

from __future__ import annotations

import dataclasses
import json
import os
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_bird import cli
from mjx_bird.cosine.generator import CosineParams, amplitudes
from mjx_bird.ga import algorithm as A
from mjx_bird.ga import checkpoint, optimizers, search
from mjx_bird.ga import config as config_mod
from mjx_bird.ga import evaluate as E
from mjx_bird.ga import reference as R
from mjx_bird.ga.degree import plan_population
from mjx_bird.ga.result import RECORD_FIELDS
from mjx_bird.io import record
from mjx_bird.physics import model, sim
from mjx_bird.physics.constants import GENE_JOINTS, NGENE, NJOINT
from mjx_bird.runtime.executables import compiled

P, G, N_DEG = 8, 3, 4
DELTA = 0.3
# Algorithm 5.1 as printed but with one elite.
CONFIG = search.SearchConfig.literal(P, G, elitism=1)
H = 12  # horizon of the receding-horizon tests (degrees)
#: Population of the evaluation tests (the known-optimum GA's): they share one batched program
#: per horizon (1 and H degrees).
P_EVAL = 16
HORIZON = search.SearchConfig(P, G, horizon_degrees=H, tolerance=0.0)

# Tolerances of the vmapped against the single evaluation: XLA fuses the batched and the
# unbatched program differently, so float32 positions may differ in the last bits (measured up
# to 2 ulps, 1.9e-6 m, at 10 m altitude, where one ulp is 9.5e-7 m).
COM_ATOL = 4e-6  # m
STATE_ATOL = 1e-6  # rad, m

_evaluate_population = jax.jit(E.evaluate_population)
_evaluate_individual = jax.jit(E.evaluate_individual)


def _exe(fn, *args):
    # Ahead-of-time executable, shared per session: plain jit calls recompile the whole MJX
    # program when an argument's placement differs (a jit output against a fresh array).
    return compiled(fn, {}, *args)[0]


@pytest.fixture(scope="session")
def bird():
    return model.build().bird


@pytest.fixture(scope="session")
def start(bird):
    qvel = np.zeros(bird.mx.nv)
    qvel[0] = 7.0
    return sim.init(bird, qvel=qvel)


@pytest.fixture(scope="session")
def bounds(bird):
    lo, hi = A.gene_bounds(bird)
    return np.asarray(lo), np.asarray(hi)


@pytest.fixture(scope="session")
def reference(bird, start):
    exe, _ = compiled(search.reference, {"n_degrees": N_DEG}, bird, start, CosineParams.make(DELTA))
    return exe(bird, start, CosineParams.make(DELTA))


@pytest.fixture(scope="session")
def full_run(bird, start, reference, tmp_path_factory):
    ckpt = str(tmp_path_factory.mktemp("ga_full") / "checkpoint.npz")
    res = search.run_search(bird, start, reference.positions, CONFIG, seed=3, checkpoint=ckpt)
    return res, ckpt


# ---------------------------------------------------------------------------------------------
# Genes and operators (no MJX)
# ---------------------------------------------------------------------------------------------


def test_genes_mirror_and_roundtrip(bird):
    genes = jnp.arange(NGENE, dtype=jnp.float32)
    u_up, u_down = A.genes_to_amplitudes(genes)
    assert u_up.shape == u_down.shape == (15,)
    np.testing.assert_array_equal(u_up[6:12], u_up[0:6])  # joints 7-12 mirror 1-6
    np.testing.assert_array_equal(u_down[6:12], u_down[0:6])
    np.testing.assert_array_equal(u_down[np.array(GENE_JOINTS)], genes[0::2])
    np.testing.assert_array_equal(u_up[np.array(GENE_JOINTS)], genes[1::2])
    np.testing.assert_array_equal(A.amplitudes_to_genes(u_up, u_down), genes)
    lo, hi = A.gene_bounds(bird)
    up, down = A.genes_to_amplitudes(hi)
    np.testing.assert_array_equal(up, bird.q_max)  # each gene bounded by its joint's limits
    np.testing.assert_array_equal(down, bird.q_max)
    np.testing.assert_array_equal(A.genes_to_amplitudes(lo)[0], bird.q_min)


def test_operators_keep_genes_in_bounds(bounds):
    lo, hi = bounds
    n = 4096
    keys = jax.random.split(jax.random.PRNGKey(0), 4)
    pop = A.uniform_population(keys[0], lo, hi, n)
    assert np.all(pop >= lo) and np.all(pop <= hi)
    other = A.uniform_population(keys[1], lo, hi, n)
    children = jax.vmap(A.crossover, in_axes=(0, 0, 0, None))(
        jax.random.split(keys[2], n), pop, other, 0.8
    )
    assert np.all(children >= lo) and np.all(children <= hi)
    # Large steps on every gene: the clip, not luck, keeps them inside.
    mutants = jax.vmap(A.mutation, in_axes=(0, 0, None, None, None, None))(
        jax.random.split(keys[3], n), children, lo, hi, 1.0, 1.0
    )
    assert np.all(mutants >= lo) and np.all(mutants <= hi)
    assert np.mean(mutants == lo) + np.mean(mutants == hi) > 0.1  # steps did hit the bounds
    # The whole ask of the algorithm (shared compilation with the known-optimum test's GA),
    # over many generations of a random fitness, with large mutations.
    ga = A.PaperGA(16, jnp.zeros(NGENE), lo, hi)
    params = ga.default_params.replace(mutation_rate=0.5, mutation_scale=0.5)
    key = jax.random.PRNGKey(1)
    state = ga.init(key, ga.sample_population(key, params), jnp.zeros(16), params)
    for g in range(20):
        k1, k2, k3 = jax.random.split(jax.random.fold_in(key, g), 3)
        pop, state = ga.ask(k1, state, params)
        assert np.all(pop >= lo) and np.all(pop <= hi)
        state, _ = ga.tell(k3, pop, jax.random.uniform(k2, (16,)), state, params)


def test_single_point_crossover_is_prefix_and_suffix(bounds):
    lo, hi = bounds
    n = 2000
    k1, k2, k3 = jax.random.split(jax.random.PRNGKey(2), 3)
    a = A.uniform_population(k1, lo, hi, n)
    b = A.uniform_population(k2, lo, hi, n)
    child = np.asarray(
        jax.vmap(A.crossover, in_axes=(0, 0, 0, None))(jax.random.split(k3, n), a, b, 1.0)
    )
    a, b = np.asarray(a), np.asarray(b)
    cuts = []
    for c, pa, pb in zip(child, a, b, strict=True):
        from_a = c == pa
        cut = int(np.argmin(from_a))  # first gene not from parent 1
        assert 1 <= cut < NGENE
        np.testing.assert_array_equal(c[:cut], pa[:cut])
        np.testing.assert_array_equal(c[cut:], pb[cut:])
        cuts.append(cut)
    assert set(cuts) == set(range(1, NGENE))  # every cut point occurs
    # Rate 0: copies of parent 1.
    same = jax.vmap(A.crossover, in_axes=(0, 0, 0, None))(jax.random.split(k3, n), a, b, 0.0)
    np.testing.assert_array_equal(same, a)


def test_rank_selection_prefers_low_error():
    fitness = jnp.array([5.0, 1.0, jnp.nan, 3.0, jnp.inf, 0.5])
    idx = np.asarray(A.rank_selection(jax.random.PRNGKey(0), fitness, 20000, 2.0))
    counts = np.bincount(idx, minlength=6) / len(idx)
    order = [5, 1, 3, 0]  # best to worst of the finite ones
    assert all(counts[i] > counts[j] for i, j in zip(order, order[1:], strict=False))
    assert counts[2] + counts[4] < 0.1  # NaN and inf rank last
    np.testing.assert_allclose(A.rank_weights(6, 2.0).sum(), 1.0, rtol=1e-6)


# ---------------------------------------------------------------------------------------------
# Evaluation
# ---------------------------------------------------------------------------------------------


def test_vmapped_evaluation_equals_single(bird, start, bounds):
    lo, hi = bounds
    pop = A.uniform_population(jax.random.PRNGKey(4), lo, hi, P_EVAL)
    desired = jnp.array([0.02, 0.0, 10.0])
    ev = _exe(_evaluate_population, bird, start, pop, desired)(bird, start, pop, desired)
    assert ev.fitness.shape == (P_EVAL,) and ev.com.shape == (P_EVAL, 1, 3)
    np.testing.assert_array_equal(ev.count, 1)
    np.testing.assert_array_equal(ev.degrees, 1)
    single = _exe(_evaluate_individual, bird, start, pop[0], desired)
    for i in range(P_EVAL):
        one = single(bird, start, pop[i], desired)
        np.testing.assert_allclose(one.com, ev.com[i], rtol=0, atol=COM_ATOL)
        np.testing.assert_allclose(one.fitness, ev.fitness[i], rtol=1e-4, atol=2 * COM_ATOL * 0.1)
        # The fitness is the mean squared error of the position it reports.
        np.testing.assert_allclose(
            ev.fitness[i], np.mean((np.asarray(ev.com[i, 0]) - desired) ** 2), rtol=1e-5
        )


def test_commit_flies_one_recorded_degree(bird, start, bounds):
    """The committed degree is a single-vehicle rollout whose records are the format of
    record.npz, and its end is one degree later: steps_per_degree steps, Theta + 1 degree."""
    genes = jnp.asarray(bounds[0] + 0.3 * (bounds[1] - bounds[0]))
    commit = jax.jit(E.commit)
    state, recs = commit(bird, start, genes)
    n_steps = bird.physics.steps_per_degree
    np.testing.assert_allclose(state.data.time, start.data.time + n_steps * bird.dt, rtol=1e-5)
    np.testing.assert_allclose(state.theta, start.theta + np.deg2rad(1.0), atol=1e-6)
    for k in RECORD_FIELDS:
        assert recs[k].shape[0] == n_steps, k
    np.testing.assert_array_equal(recs["qpos"][0], start.data.qpos)  # the state it started from


def test_nan_fitness_is_inf():
    com = jnp.array([[jnp.nan, 0.0, 0.0], [0.0, 0.0, 1.0]])
    err = E.position_error(com, jnp.zeros(3))
    assert np.isinf(err[0]) and np.isclose(err[1], 1.0 / 3.0)
    failed = E.position_error(jnp.zeros(3), jnp.zeros(3), jnp.asarray(sim.FAIL_QVEL))
    assert np.isinf(failed)


def test_ga_finds_a_known_optimum(bird, start, bounds):
    """Desired = the position the cosine wingbeat's genes reach: the GA must get far below the
    best of its random initial population. Over one degree the position hardly depends on the
    genes (the mass centre moves by external forces only, and those act from the next step on),
    so the fitness looks ahead H degrees (``horizon_degrees``)."""
    lo, hi = bounds
    h, n_pop, n_gen = H, P_EVAL, 150
    u_up, u_down = amplitudes(bird, CosineParams.make(DELTA).delta)
    known = A.amplitudes_to_genes(u_up, u_down)
    assert np.all(known >= lo) and np.all(known <= hi)
    # The same (n_pop, 18) shape as the GA's populations: one compilation.
    copies = jnp.tile(known, (n_pop, 1))
    evaluate = _exe(_evaluate_population, bird, start, copies, jnp.zeros((h, 3)))
    target = evaluate(bird, start, copies, jnp.zeros((h, 3))).com[0]  # (h, 3); scored at its end
    ga = A.PaperGA(n_pop, jnp.zeros(NGENE), lo, hi)  # the paper's fixed step
    params = ga.default_params
    key = jax.random.PRNGKey(0)
    pop = ga.sample_population(jax.random.fold_in(key, 0), params)
    fit = evaluate(bird, start, pop, target).fitness
    state = ga.init(key, pop, fit, params)
    initial_best = float(jnp.min(fit))
    for g in range(n_gen):
        k_ask, k_tell = jax.random.split(jax.random.fold_in(key, g + 1))
        pop, state = ga.ask(k_ask, state, params)
        fit = evaluate(bird, start, pop, target).fitness
        state, _ = ga.tell(k_tell, pop, fit, state, params)
    # Measured over 8 seeds (keys 0-7, this horizon): worst ratio 6.2e-2, median 2e-4; worst
    # final 4.6e-9 m^2, median 2e-11 m^2; key 0: 3.1e-14 m^2.
    assert float(state.best_fitness) < 0.1 * initial_best
    assert float(state.best_fitness) < 1e-8  # m^2: ~0.1 mm per axis from the known position


# ---------------------------------------------------------------------------------------------
# Search: counts, determinism, resume
# ---------------------------------------------------------------------------------------------


def test_cosine_reference_counts_one_per_degree(reference, bird, start):
    assert int(reference.evaluations) == N_DEG
    assert reference.positions.shape == (N_DEG, 3)
    np.testing.assert_allclose(
        reference.times,
        start.data.time + bird.dt * bird.physics.steps_per_degree * np.arange(1, N_DEG + 1),
        rtol=1e-5,
    )


def test_search_counts(full_run, bounds):
    res, _ = full_run
    assert res.complete and res.degrees_done == N_DEG
    np.testing.assert_array_equal(res.evaluations, P * G)  # every degree: P x G
    assert res.generation_evaluations == P * G * N_DEG
    assert res.init_evaluations == P  # Algorithm 5.1 lines 1-5, once
    assert res.reevaluations == 0
    assert res.ga_evaluations == P * G * N_DEG + P
    # Horizon 1: each evaluation simulates one degree; plus one committed degree per degree.
    np.testing.assert_array_equal(res.degrees, P * G + np.r_[P, [0] * (N_DEG - 1)])
    assert res.simulated_degrees == res.ga_evaluations + N_DEG
    np.testing.assert_array_equal(res.generations, G)
    assert res.failed == 0
    assert np.all(np.isfinite(res.fitness))
    lo, hi = bounds
    assert np.all(res.genes >= lo) and np.all(res.genes <= hi)


def test_search_commits_the_best_degree(full_run, reference, bird):
    res, _ = full_run
    # The committed vehicle is the best individual's: its mass centre scores the best fitness.
    # The mass centre is recomputed from the committed state in another compiled program than the
    # fitness, so positions agree to float32 resolution d (a few ulps at 10 m): the squared
    # errors then differ by up to 2 sqrt(3 err) d / 3 + d^2 (fitness here is 1e-15..1e-10 m^2).
    err = np.mean((res.com - np.asarray(reference.positions)) ** 2, axis=1)
    d = COM_ATOL
    np.testing.assert_array_less(np.abs(err - res.fitness), 2 * np.sqrt(3 * err) * d / 3 + d * d)
    np.testing.assert_allclose(
        res.times, bird.dt * bird.physics.steps_per_degree * np.arange(1, N_DEG + 1), rtol=1e-5
    )


def _same(a, b):
    for k in ("fitness", "genes", "com", "times", "evaluations", "population_evaluations"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)
    xs = jax.tree.leaves((a.final_state, a.opt_state))
    ys = jax.tree.leaves((b.final_state, b.opt_state))
    assert len(xs) == len(ys)
    for x, y in zip(xs, ys, strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_resume_equals_uninterrupted(full_run, bird, start, reference, tmp_path):
    full, full_ckpt = full_run
    ckpt = str(tmp_path / "checkpoint.npz")
    part = search.run_search(
        bird, start, reference.positions, CONFIG, seed=3, checkpoint=ckpt, max_degrees=2
    )
    assert part.degrees_done == 2 and not part.complete
    assert int(checkpoint.load_checkpoint(ckpt)["degree"]) == 2
    assert not [f for f in os.listdir(tmp_path) if f.endswith(".tmp")]  # atomic writes
    rest = search.run_search(
        bird, start, reference.positions, CONFIG, seed=3, checkpoint=ckpt, resume=True
    )
    assert rest.complete and rest.sessions == 2
    _same(rest, full)
    assert rest.ga_evaluations == full.ga_evaluations
    # The finished checkpoint resumes to the same result without running anything.
    again = search.run_search(
        bird, start, reference.positions, CONFIG, seed=3, checkpoint=full_ckpt, resume=True
    )
    _same(again, full)


def test_same_seed_same_result_other_seed_differs(full_run, bird, start, reference):
    full, _ = full_run
    twin = search.run_search(bird, start, reference.positions, CONFIG, seed=3)
    _same(twin, full)
    other = search.run_search(bird, start, reference.positions, CONFIG, seed=4)
    assert not np.array_equal(other.genes, full.genes)


def test_resume_refuses_other_settings(full_run, bird, start, reference):
    _, ckpt = full_run
    with pytest.raises(ValueError, match="seed"):
        search.run_search(
            bird, start, reference.positions, CONFIG, seed=5, checkpoint=ckpt, resume=True
        )
    with pytest.raises(FileNotFoundError):
        search.run_search(
            bird, start, reference.positions, CONFIG, checkpoint="/nonexistent/c.npz", resume=True
        )


@pytest.mark.parametrize("name", ["simple_ga", "cma_es", "de", "SAMR_GA", "xNES", "PSO"])
def test_other_optimizers_by_name_stay_in_limits(name, bird, bounds):
    """Each evosax optimiser plugs into the same search; its solutions decode inside the limits
    (one ask/tell on a stand-in fitness: the MJX degree is the paper GA's, tested above)."""
    lo, hi = bounds
    config = search.SearchConfig(P, G, optimizer=name, genes="mirrored")
    params = search.optimizer_params(config, bird)
    genes, best = _stand_in_generations(bird, params, jax.random.PRNGKey(0), config=config)
    assert genes.shape == (3, P, NGENE)
    assert np.all(genes >= lo[None, None]) and np.all(genes <= hi[None, None])
    assert np.all(np.isfinite(best))


@partial(jax.jit, static_argnames=("config",))
def _stand_in_generations(bird, params, key, *, config):
    # init + 3 x (ask, decode, tell) in one compilation per optimiser.
    algo = optimizers.make_optimizer(config)
    state = search.init_search(params, key, config=config)
    out = []
    for g in range(3):
        k_ask, k_tell = jax.random.split(jax.random.fold_in(key, g))
        sol, state = algo.ask(k_ask, state, params)
        out.append(optimizers.decode(config, bird, sol))
        state, _ = algo.tell(k_tell, sol, jnp.sum(jnp.square(sol - 0.3), axis=1), state, params)
    return jnp.stack(out), state.best_fitness


# ---------------------------------------------------------------------------------------------
# Bad settings
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"population_size": 1}, r">= 2"),
        ({"generations": 0}, r">= 1"),
        ({"optimizer": "sgd"}, r"paper_ga, one of simple_ga, cma_es, de, or an evosax"),
        ({"score": "max"}, r"score must be one of sum, end"),
        ({"genes": "left"}, r"genes must be one of mirrored, asymmetric"),
        ({"step": "big"}, r"step must be one of fixed, self_adaptive"),
        ({"tolerance": -1.0}, r"tolerance must be in \[0, 10\)"),
        ({"optimizer": "de", "population_size": 3}, r">= 4"),
        ({"elitism": 8}, r"\[0, population size - 1"),
        ({"horizon_degrees": 0}, r"\[1, 360\]"),
    ],
)
def test_bad_config_raises(kw, match):
    with pytest.raises(ValueError, match=match):
        search.SearchConfig(**{"population_size": P, "generations": G, **kw}).validate()


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"crossover_rate": 1.5}, r"crossover_rate must be in \[0, 1\]"),
        ({"mutation_rate": -0.1}, r"mutation_rate must be in \[0, 1\]"),
        ({"selection_pressure": 2.5}, r"\[1, 2\]"),
        ({"learning_rate": 0.1}, r"no parameter learning_rate"),
    ],
)
def test_bad_params_raise(bird, kw, match):
    with pytest.raises(ValueError, match=match):
        search.optimizer_params(CONFIG, bird, **kw)


#: ``mjx-bird ga`` settings that make it ``CONFIG`` (the literal search with one elite).
LITERAL_ARGS = dict(
    genes="mirrored", horizon=1, score="end", step="fixed", reevaluate=False, elitism=1
)


def _ga(**kw) -> int:
    """``mjx-bird ga`` with ``--key value`` per keyword (True: a bare flag; False: --no-key)."""
    argv = ["ga", "--no-progress"]
    for k, v in kw.items():
        flag = "--" + k.replace("_", "-")
        if v is True:
            argv.append(flag)
        elif v is False:
            argv.append("--no-" + k.replace("_", "-"))
        else:
            argv += [flag, str(v)]
    return cli.main(argv)


@pytest.mark.parametrize(
    "kw",
    [
        {"population": 1},
        {"generations": 0},
        {"crossover_rate": 2.0},
        {"mutation_rate": -1.0},
        {"optimizer": "adam"},
        {"resume": "/nonexistent/run"},
    ],
)
def test_runner_bad_settings_exit_2(kw, tmp_path, capsys):
    assert _ga(out=str(tmp_path / "run"), **kw) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("mjx-bird ga: error:")


def test_runner_end_to_end(tmp_path, reference, full_run):
    """The runner on 4 waypoints (= the reference, so the GA run equals ``full_run``)."""
    wp = tmp_path / "waypoints.csv"
    np.savetxt(wp, np.asarray(reference.positions), delimiter=",", header="x,y,z")
    out = tmp_path / "run"
    args = dict(
        population=P,
        generations=G,
        seed=3,
        out=str(out),
        waypoints=str(wp),
        delta=DELTA,
        **LITERAL_ARGS,
    )
    assert _ga(**args) == 0
    for f in (
        "per_degree.csv",
        "trajectory.csv",
        "trajectory.png",
        "summary.json",
        "settings.json",
        "checkpoint.npz",
        "record.npz",
        "model.xml",
    ):
        assert (out / f).exists(), f
    s = json.loads((out / "summary.json").read_text())
    m = s["measured"]
    assert m["ga"]["evaluations"] == P * G * N_DEG + P
    assert m["ga"]["generation_evaluations"] == P * G * N_DEG
    assert m["cosine"]["evaluations"] == N_DEG
    assert m["ratio"]["paper"] == 1e5
    assert m["ga"]["simulated_degrees"] == P * G * N_DEG + P + N_DEG
    assert m["cosine"]["simulated_degrees"] == N_DEG
    assert s["seed"] == 3 and s["versions"]["evosax"]
    full, _ = full_run
    rows = np.loadtxt(out / "per_degree.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(rows[:, 3].astype(np.float32), full.fitness)
    # The committed flight replays in C MuJoCo from its record (the C step and the MJX step
    # agree to float32 rounding: tests/test_sim.py's replay tolerance).
    rec, mj = record.load_record(str(out / "record.npz"))
    assert len(rec["time"]) == N_DEG * 1  # one step per degree
    np.testing.assert_allclose(rec["com"][1:], full.com[:-1], atol=COM_ATOL)
    c = record.replay_c(mj, rec, 0, N_DEG - 1)
    np.testing.assert_allclose(c["qpos"], c["qpos_rec"], atol=2e-5)
    # Resuming the finished run reproduces it (settings come from the folder).
    assert _ga(resume=str(out)) == 0
    assert _ga(resume=str(out), seed=4) == 2  # conflicting option
    # The comparison reads the run folder: its costs against the cosine's, and the cheapest run
    # within a bound is the equal-accuracy ratio (an error bound below every run: none).
    from mjx_bird.runs import ga_comparison
    from mjx_bird.viz import ga_plots

    row = ga_comparison.load_run(str(out))
    assert row["evaluations"] == m["ga"]["evaluations"] and row["degrees"] == N_DEG
    assert row["evaluation_ratio"] == m["ratio"]["evaluations"]
    cmp = ga_comparison.write_comparison(str(tmp_path / "cmp"), [row], bounds=(1e3, 0.0))
    assert cmp["equal_accuracy"]["1000"]["case"] == "run" and cmp["equal_accuracy"]["0"] is None
    for f in ("comparison.csv", "comparison.md", "comparison.json"):
        assert (tmp_path / "cmp" / f).exists(), f
    assert all(os.path.exists(p) for p in ga_plots.ga_comparison(str(tmp_path / "cmp"), [row]))
    # The folder holds a run: a new run there is refused unless --overwrite.
    assert _ga(population=P, generations=G, seed=3, out=str(out), waypoints=str(wp)) == 2


# ---------------------------------------------------------------------------------------------
# The horizon fitness, the engine's step, optimisers by name
# ---------------------------------------------------------------------------------------------


def test_horizon_fitness_sees_the_genes_the_literal_one_does_not(bird, start, bounds):
    """Two random gene sets from the same state: after one degree (Algorithm 5.1's fitness) the
    mass centres agree to float32 rounding (the genes act on the mass centre only through the
    next step's aerodynamics: O(dt^3)); after a horizon of H degrees they differ by far more.

    Bounds: one ulp of a position near 10 m is 9.5e-7 m, so the literal difference stays under
    1e-5 m (10 ulps; measured 1.5e-6 m); over H = 12 degrees (22 ms) the joints under the PD
    servo move the wing by degrees and its lift changes by newtons, so the mass centres part
    by more than 1e-4 m (measured: see the assertion message)."""
    lo, hi = bounds
    pop = A.uniform_population(jax.random.PRNGKey(11), lo, hi, P_EVAL)
    one = _exe(_evaluate_population, bird, start, pop, jnp.zeros(3))(bird, start, pop, jnp.zeros(3))
    lit = np.asarray(one.com[:, -1])
    evaluate = _exe(_evaluate_population, bird, start, pop, jnp.zeros((H, 3)))
    hor = np.asarray(evaluate(bird, start, pop, jnp.zeros((H, 3))).com[:, -1])
    d_lit = np.max(np.linalg.norm(lit - lit[0], axis=1))
    d_hor = np.max(np.linalg.norm(hor - hor[0], axis=1))
    assert d_lit < 1e-5, d_lit
    assert d_hor > 1e-4, d_hor
    assert d_hor > 100 * max(d_lit, 9.5e-7), (d_hor, d_lit)


def test_horizon_weights():
    np.testing.assert_array_equal(E.horizon_weights(4, "sum", 4), [1, 1, 1, 1])
    np.testing.assert_array_equal(E.horizon_weights(4, "sum", 2), [1, 1, 0, 0])
    np.testing.assert_array_equal(E.horizon_weights(4, "end", 4), [0, 0, 0, 1])
    np.testing.assert_array_equal(E.horizon_weights(4, "end", 3), [0, 0, 1, 0])
    window, w = search.horizon_window(np.arange(15.0).reshape(5, 3), 3, HORIZON)
    assert window.shape == (H, 3) and float(w.sum()) == 2  # degrees 3 and 4 left
    np.testing.assert_array_equal(window[5], [12.0, 13.0, 14.0])  # past the end: the last row
    # The horizon ends with the wingbeat (355 + 5 = 360), but scores at least 10 degrees.
    long = np.zeros((40, 3))
    wingbeat = search.SearchConfig(P, G, horizon_degrees=H, wingbeat_horizon=True)
    assert float(search.horizon_window(long, 0, wingbeat, phase=355)[1].sum()) == 10
    assert float(search.horizon_window(long, 0, wingbeat, phase=340)[1].sum()) == H
    assert float(search.horizon_window(long, 0, HORIZON, phase=355)[1].sum()) == H


def test_wingbeat_phase_tolerates_theta_rounding(bird):
    """Theta of a long flight carries float32 rounding (359.96 deg where the record's step is
    the last degree of a wingbeat): the phase is still that degree."""
    assert search.wingbeat_phase(sim.init(bird, theta=np.radians(359.96))) == 359
    assert search.wingbeat_phase(sim.init(bird, theta=np.radians(0.96))) == 0
    assert search.wingbeat_phase(sim.init(bird, theta=np.radians(89.9999))) == 90


@pytest.fixture(scope="session")
def horizon_run(bird, start, reference):
    return search.run_search(bird, start, reference.positions, HORIZON, seed=1)


def test_horizon_search_counts_both_units(horizon_run):
    """Evaluations (the paper's unit) and simulated degrees (what they cost) are counted where
    they happen: P per generation and P re-evaluated per degree, H degrees each, plus one
    committed degree per degree."""
    res = horizon_run
    assert res.complete and np.all(np.isfinite(res.fitness))
    np.testing.assert_array_equal(res.evaluations, P * G)
    np.testing.assert_array_equal(res.population_evaluations, P)  # reevaluate: every degree
    assert res.ga_evaluations == (P * G + P) * N_DEG
    np.testing.assert_array_equal(res.degrees, (P * G + P) * H)
    assert res.simulated_degrees == (P * G + P) * H * N_DEG + N_DEG


# --- a plan of two gene sets ------------------------------------------------------------------

#: Degrees of the horizon flown on the first set in the plan tests (the rest on the second).
SWITCH_DEG = 5


def test_a_two_set_plan_flies_the_second_set_exactly_from_the_boundary_on(bird, start, bounds):
    """An individual of a two-set plan flies its first set for ``switch`` steps and its second
    after: the same first set gives the same positions to the bit up to the switch whatever the
    second; after it, the flight is the one the second set flies from the vehicle the first set
    left (that state flown by a separate rollout, so to float32 rounding)."""
    lo, hi = (np.asarray(b) for b in bounds)
    g1 = jnp.asarray(lo + 0.35 * (hi - lo))
    g2 = jnp.asarray(lo + 0.65 * (hi - lo))
    pop = jnp.stack([jnp.concatenate(p) for p in ((g1, g1), (g1, g2), (g2, g2))])
    desired = jnp.zeros((H, 3))
    spd = bird.physics.steps_per_degree
    switch = jnp.asarray(SWITCH_DEG * spd, jnp.int32)
    plan = _exe(_evaluate_population, bird, start, pop, desired, None, switch)
    ev = plan(bird, start, pop, desired, None, switch)
    com = np.asarray(ev.com)
    np.testing.assert_array_equal(com[0, :SWITCH_DEG], com[1, :SWITCH_DEG])
    assert np.all(np.abs(com[0, SWITCH_DEG + 1 :] - com[1, SWITCH_DEG + 1 :]).max(-1) > 1e-5)
    # The second set alone (switch 0: no step on the first) from the state after SWITCH_DEG
    # degrees on g1.
    mid = jax.jit(E.advance, static_argnums=3)(bird, start, g1, SWITCH_DEG)
    after = plan(bird, mid, pop, desired, None, jnp.zeros((), jnp.int32))
    np.testing.assert_allclose(
        com[1, SWITCH_DEG:], np.asarray(after.com)[1, : H - SWITCH_DEG], rtol=0, atol=COM_ATOL
    )


def test_terminal_error_is_the_last_degrees_drift_over_one_more_horizon():
    """By hand: a vehicle held still against desired positions moving 1 cm a degree in x
    drifts 1 cm a degree, H cm over one more horizon; only the scored degrees count."""
    h = 12
    com = jnp.zeros((h, 3))
    desired = jnp.zeros((h, 3)).at[:, 0].set(0.01 * jnp.arange(h))
    full = E.terminal_error(com, desired, E.horizon_weights(h, "sum", h))
    np.testing.assert_allclose(full, (0.01 * h) ** 2 / 3, rtol=1e-5)
    # Desired positions that stop moving after degree 5: the last scored pair decides.
    stops = desired.at[6:, 0].set(desired[5, 0])
    np.testing.assert_allclose(
        E.terminal_error(com, stops, E.horizon_weights(h, "sum", 6)), (0.01 * h) ** 2 / 3, rtol=1e-5
    )
    assert float(E.terminal_error(com, stops, E.horizon_weights(h, "sum", h))) == 0.0
    assert float(E.terminal_error(com, desired, E.horizon_weights(h, "sum", 1))) == 0.0
    # Reached and desired moving alike: no drift.
    assert float(E.terminal_error(desired + 3.0, desired, E.horizon_weights(h, "end", h))) < 1e-9


@dataclasses.dataclass(frozen=True)
class _Population:
    population: jax.Array

    def replace(self, **kw):
        return dataclasses.replace(self, **kw)


@pytest.mark.parametrize("shift", [False, True])
@pytest.mark.parametrize("tie", [False, True])
def test_plan_population_shifts_at_the_boundary_and_ties_inside_the_wingbeat(shift, tie):
    config = search.SearchConfig(4, 1, plan="two")
    n = config.n_genes
    pop = jnp.arange(4 * 2 * n, dtype=jnp.float32).reshape(4, 2 * n)
    out = np.asarray(plan_population(config, _Population(pop), shift, tie).population)
    first = pop[:, n:] if shift else pop[:, :n]
    np.testing.assert_array_equal(out[:, :n], first)
    np.testing.assert_array_equal(out[:, n:], first if tie else pop[:, n:])


def test_polish_is_refused_where_it_cannot_run(bird):
    """Out-of-range steps or rates, an unknown mode, and a lamarckian write-back into an
    optimiser that keeps no population are refused with their range."""
    for bad, match in (
        (dict(polish=-1), "polish must be an integer in"),
        (dict(polish=2, polish_rate=0.0), "polish_rate must be in"),
        (dict(polish=2, polish_mode="darwinian"), "polish_mode must be one of"),
    ):
        with pytest.raises(ValueError, match=match):
            dataclasses.replace(HORIZON, **bad).validate()
    with pytest.raises(ValueError, match="lamarckian writes into a population"):
        optimizers.optimizer_params(
            dataclasses.replace(HORIZON, polish=2, optimizer="cma_es"), bird
        )
    baldwin = dataclasses.replace(HORIZON, polish=2, optimizer="cma_es", polish_mode="baldwinian")
    optimizers.optimizer_params(baldwin, bird)


def test_a_two_set_plan_is_refused_where_it_cannot_run(bird):
    with pytest.raises(ValueError, match="plan two needs a population-based optimizer"):
        optimizers.optimizer_params(search.SearchConfig(8, 1, optimizer="CMA_ES", plan="two"), bird)
    with pytest.raises(ValueError, match="not with wingbeat_horizon"):
        search.SearchConfig(8, 1, plan="two", wingbeat_horizon=True).validate()
    with pytest.raises(ValueError, match="plan must be one of one, two"):
        search.SearchConfig(8, 1, plan="three").validate()
    with pytest.raises(ValueError, match=r"terminal must be in \[0, 100\]"):
        search.SearchConfig(8, 1, terminal=-1.0).validate()


def test_a_two_set_search_across_a_wingbeat_boundary(bird, start, reference):
    """From 2.5 degrees before a wingbeat's end, H = 12: every horizon crosses the boundary,
    and the fourth degree starts the next wingbeat (its first set the carried second one).
    The search counts as the one-set search does, commits one set of genes a degree (inside
    the joint limits), and keeps the vehicle within 2 mm of the reference."""
    late = start.replace(theta=jnp.asarray(np.radians(357.5), start.theta.dtype))
    assert search.wingbeat_phase(late) == 357
    # the reference fixture's program (the start state is an input)
    exe, _ = compiled(search.reference, {"n_degrees": N_DEG}, bird, late, CosineParams.make(DELTA))
    ref = exe(bird, late, CosineParams.make(DELTA))
    config = dataclasses.replace(HORIZON, plan="two")
    res = search.run_search(bird, late, ref.positions, config, seed=1)
    assert res.complete and np.all(np.isfinite(res.fitness))
    assert res.genes.shape == (N_DEG, config.n_genes)
    lo, hi = optimizers.gene_bounds(config, bird)
    assert np.all(res.genes >= np.asarray(lo)) and np.all(res.genes <= np.asarray(hi))
    np.testing.assert_array_equal(res.evaluations, P * G)
    assert res.ga_evaluations == (P * G + P) * N_DEG
    assert res.opt_state.population.shape == (P, config.genome_size)
    assert np.abs(res.com - np.asarray(ref.positions)).max() < 2e-3


def test_tolerance_stops_a_degree_after_min_generations(bird, start, reference, horizon_run):
    """A tolerance every individual meets (9 m RMS) stops each degree's generations at once,
    but not before ``min_generations``: 2 of G = 3 here, and the counters say so. Both are
    run-time inputs of the degree: this search runs horizon_run's compiled program."""
    config = dataclasses.replace(HORIZON, tolerance=9.0, min_generations=2)
    assert search.program_config(config) == HORIZON
    res = search.run_search(bird, start, reference.positions, config, seed=1)
    np.testing.assert_array_equal(res.generations, 2)
    np.testing.assert_array_equal(res.evaluations, P * 2)
    assert res.ga_evaluations == (P * 2 + P) * N_DEG


def test_self_adaptive_step_beats_the_fixed_one_on_the_sphere():
    """The engine alone (no MJX): on an 18-D sphere in [-5.12, 5.12] the paper's fixed step
    (0.1 of the range) stalls near its own scale, the self-adaptive step keeps shrinking.
    Measured (P = 32, 150 generations, seed 0): 0.039 against 0.73 (19x); bound: 10x better."""
    d, n, gens = NGENE, 32, 150
    lo, hi = -5.12 * jnp.ones(d), 5.12 * jnp.ones(d)

    def best(step):
        ga = A.PaperGA(n, jnp.zeros(d), lo, hi, step=step)
        params = ga.default_params
        key = jax.random.PRNGKey(0)
        f = jax.vmap(lambda x: jnp.sum(x**2))
        pop = ga.sample_population(key, params)
        state = ga.init(key, pop, f(pop), params)

        def gen(state, k):
            x, state = ga.ask(k, state, params)
            return ga.tell(k, x, f(x), state, params)[0], None

        state, _ = jax.lax.scan(gen, state, jax.random.split(key, gens))
        return float(state.best_fitness), np.asarray(state.step)

    fixed, steps_fixed = best("fixed")
    adaptive, steps = best("self_adaptive")
    np.testing.assert_array_equal(steps_fixed, np.float32(0.1))
    assert np.all(steps <= 0.5) and np.all(steps >= 1e-6)
    assert adaptive < 0.1 * fixed, (adaptive, fixed)


def test_every_evosax_algorithm_is_selectable():
    """Every name of evosax's registry (and the short aliases) builds its optimiser on the
    GA's genes; unknown names are refused with the list."""
    from evosax.algorithms import algorithms

    for name in (*algorithms, "simple_ga", "cma_es", "de", "cma_es".upper()):
        config = search.SearchConfig(population_size=P, generations=G, optimizer=name)
        config.validate()
        assert optimizers.make_optimizer(config).population_size in (P, P // 2)
    with pytest.raises(ValueError, match="evosax algorithm"):
        config_mod.canonical_optimizer("adam")


def test_asymmetric_genes_roundtrip(bird):
    genes = jnp.arange(2 * NJOINT, dtype=jnp.float32)
    u_up, u_down = A.genes_to_amplitudes(genes)
    np.testing.assert_array_equal(u_down, genes[0::2])
    np.testing.assert_array_equal(u_up, genes[1::2])
    assert not np.array_equal(u_up[6:12], u_up[0:6])  # the wings are free
    np.testing.assert_array_equal(A.amplitudes_to_genes(u_up, u_down, "asymmetric"), genes)
    lo, hi = A.gene_bounds(bird, "asymmetric")
    np.testing.assert_array_equal(A.genes_to_amplitudes(hi)[0], bird.q_max)
    np.testing.assert_array_equal(A.genes_to_amplitudes(lo)[1], bird.q_min)


# ---------------------------------------------------------------------------------------------
# The recorded reference
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="session")
def flight_record(full_run, bird, tmp_path_factory):
    """A recorded flight of this vehicle: the literal search's committed degrees."""
    res, _ = full_run
    out = tmp_path_factory.mktemp("flight")
    record.save_record(str(out), res.flight(), bird.xml)
    return out / "record.npz"


def test_reference_start_and_desired_equal_the_record(flight_record, bird):
    rec, mj = record.load_record(str(flight_record))
    t = rec["time"]
    ref = R.from_record(bird, rec, mj, float(t[1]) - 1e-4, 2)
    spd = bird.physics.steps_per_degree
    k = ref.start_step
    assert k == 1  # the first degree boundary at or after the start time
    np.testing.assert_array_equal(ref.start.data.qpos, rec["qpos"][k])
    np.testing.assert_array_equal(ref.start.data.qvel, rec["qvel"][k])
    np.testing.assert_array_equal(ref.start.theta, rec["theta"][k])
    np.testing.assert_array_equal(ref.start.data.time, t[k])
    idx = k + spd * np.arange(1, len(ref.desired) + 1)
    np.testing.assert_array_equal(ref.desired, rec["com"][idx])
    assert len(ref.desired) == (len(t) - 1 - k) // spd


def test_reference_gives_the_search_nothing_else(flight_record, bird, full_run):
    """Scrambling everything of the record but the states and mass centres (controls, targets,
    aerodynamic wrenches) changes neither the start, the desired positions nor the search."""
    rec, mj = record.load_record(str(flight_record))
    ref = R.from_record(bird, rec, mj, float(rec["time"][0]), 2)
    bad = dict(rec)
    for k in ("ctrl", "q_d", "xfrc_applied"):
        bad[k] = np.full_like(rec[k], np.nan)
    other = R.from_record(bird, bad, mj, float(rec["time"][0]), 2)
    assert sorted(f.name for f in __import__("dataclasses").fields(other)) == [
        "desired",
        "source",
        "start",
        "start_step",
        "times",
    ]
    for a, b in zip(jax.tree.leaves(ref.start), jax.tree.leaves(other.start), strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(ref.desired, other.desired)
    one = search.run_search(bird, ref.start, ref.desired, CONFIG, seed=3, n_degrees=2)
    two = search.run_search(bird, other.start, other.desired, CONFIG, seed=3, n_degrees=2)
    np.testing.assert_array_equal(one.genes, two.genes)
    np.testing.assert_array_equal(one.com, two.com)


def test_bad_references_are_refused(flight_record, bird):
    rec, mj = record.load_record(str(flight_record))
    t0 = float(rec["time"][0])
    with pytest.raises(ValueError, match=r"ends at t = .* fewer than the 720"):
        R.from_record(bird, rec, mj, t0, 720)
    with pytest.raises(ValueError, match="start time must be within the record"):
        R.from_record(bird, rec, mj, t0 + 100.0, 1)
    from mjx_bird.physics.morphology import herring_gull

    other, _ = model.compile_mj(herring_gull())
    with pytest.raises(ValueError, match="another model|timestep"):
        R.from_record(bird, rec, other, t0, 1)


def test_runner_refuses_bad_reference(flight_record, tmp_path, capsys):
    assert _ga(out=str(tmp_path / "r"), reference=str(flight_record), wingbeats=1) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "fewer than the 360" in err[0]
    assert _ga(out=str(tmp_path / "s"), reference=str(tmp_path / "none.npz")) == 2


def test_wingbeats_all_counts_the_whole_wingbeats_after_the_start(tmp_path):
    """``--wingbeats all`` by hand on a record of 3 wingbeats and 5 steps: 3 from its start;
    from 1.5 wingbeats in, aligned to a wingbeat, 1 (the start moves to the third wingbeat's
    first step); aligned to a degree, 1 (1.5 wingbeats left)."""
    from mjx_bird.cli import ga_settings

    settings = {"aero": "paper", "start_time": None, "align": "wingbeat"}
    ph = ga_settings.physics(settings)
    spd, dt = ph.steps_per_degree, ph.timestep
    folder = tmp_path / "rec"
    folder.mkdir()
    np.savez(folder / "record.npz", time=np.arange(3 * 360 * spd + 5) * dt)
    (folder / "model.xml").write_text("<mujoco/>")
    settings["reference"] = str(folder)
    assert ga_settings.whole_wingbeats(settings) == 3
    mid = 1.5 * 360 * spd * dt
    assert ga_settings.whole_wingbeats({**settings, "start_time": mid}) == 1
    assert ga_settings.whole_wingbeats({**settings, "start_time": mid, "align": "degree"}) == 1
    with pytest.raises(ValueError, match="less than one wingbeat"):
        ga_settings.whole_wingbeats({**settings, "start_time": 2.5 * 360 * spd * dt})
    with pytest.raises(ValueError, match="give --reference"):
        ga_settings.whole_wingbeats({**settings, "reference": None})


def test_runner_refuses_wingbeats_all_without_a_whole_wingbeat(flight_record, tmp_path, capsys):
    assert _ga(out=str(tmp_path / "r"), reference=str(flight_record), wingbeats="all") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "less than one wingbeat" in err[0]
    assert _ga(out=str(tmp_path / "s"), wingbeats="all") == 2
    assert "give --reference" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:  # argparse
        _ga(out=str(tmp_path / "t"), wingbeats="every")
    assert e.value.code == 2
    assert "--wingbeats must be an integer, got 'every'" in capsys.readouterr().err


def test_checkpoints_of_another_format_or_broken_are_refused(tmp_path):
    """A checkpoint written by the earlier format, a truncated one and a hand-edited degree are
    refused with one clear reason (ValueError: exit code 2 on the command line)."""
    old = tmp_path / "old.npz"
    np.savez(
        old,
        fingerprint=np.asarray(json.dumps({"version": 1})),
        degree=np.asarray(3),
        fitness=np.zeros(4),
    )
    with pytest.raises(ValueError, match="format 1"):
        checkpoint.load_checkpoint(str(old))
    bad = tmp_path / "bad.npz"
    bad.write_bytes(old.read_bytes()[:40])
    with pytest.raises(ValueError, match="not a readable GA checkpoint"):
        checkpoint.load_checkpoint(str(bad))
    edited = tmp_path / "edited.npz"
    np.savez(
        edited,
        fingerprint=np.asarray(json.dumps({"version": checkpoint.CHECKPOINT_VERSION})),
        degree=np.asarray(9),
        fitness=np.zeros(4),
    )
    with pytest.raises(ValueError, match=r"degree 9 outside \[0, 4\]"):
        checkpoint.load_checkpoint(str(edited))
