"""One process of tests/test_distributed.py: a sharded population rollout and one GA degree
over ``--devices`` devices in all, either as one of several processes (``--processes N
--process-id I --port P``, the coordinator on 127.0.0.1) or alone (``--processes 1``); each
process's CPU device count comes from ``XLA_FLAGS``. Process 0 (or the single process) writes
the results to ``--out`` (npz)."""

from __future__ import annotations

import argparse
import sys
import time

from mjx_bird.runtime import parallel

#: The population rollout: vehicles x physics steps (bench.population_rollout, aero on).
N_VEHICLES, N_STEPS = 8, 20
#: The GA degree: population, generations, horizon (degrees).
POPULATION, GENERATIONS, HORIZON = 8, 2, 5


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--processes", type=int, required=True)
    ap.add_argument("--process-id", type=int, default=0)
    ap.add_argument("--port", type=int, default=0)
    ap.add_argument("--devices", type=int, required=True)
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    t0 = time.perf_counter()
    if a.processes > 1:
        address = f"127.0.0.1:{a.port}"
        joined = parallel.initialize_distributed(
            address, a.processes, a.process_id, bind_address=address, timeout_s=120
        )
        assert joined
    import jax
    import numpy as np

    from mjx_bird.bench import run as bench
    from mjx_bird.ga import search as S
    from mjx_bird.physics import model, sim

    def log(msg):
        print(f"[{a.process_id}] {time.perf_counter() - t0:7.1f} s {msg}", file=sys.stderr)

    log(f"devices {jax.devices()} (local {jax.local_devices()})")
    assert parallel.n_devices() == a.devices and parallel.process_count() == a.processes
    bird = model.build().bird

    # (a) a population rollout: each process contributes its own rows, the result is gathered
    states, params = bench.make_population(bird, N_VEHICLES)
    rows = parallel.local_rows(N_VEHICLES)
    mine = jax.tree.map(lambda x: np.asarray(x)[rows], (states, params))
    fn = bench.population_rollout(bird, N_STEPS)
    final, com = fn(*parallel.shard_local(mine, N_VEHICLES))
    assert len(final.data.qpos.sharding.device_set) == a.devices
    assert final.data.qpos.is_fully_addressable == (a.processes == 1)  # global over processes
    qpos, qvel, com = parallel.gather((final.data.qpos, final.data.qvel, com))
    log(f"rollout of rows {rows.start}-{rows.stop - 1} done")

    # (b) one GA degree: the population of each generation split across every device
    q = np.zeros(bird.mx.nv, np.float32)
    q[0] = 7.0
    start = sim.init(bird, qvel=q)
    # targets 7 m/s ahead of the trunk, one per degree of the horizon
    ahead = np.arange(1, HORIZON + 2)[:, None] * np.array([7.0 * bird.dt, 0.0, 0.0])
    desired = np.asarray(start.data.qpos[:3])[None] + ahead
    config = S.SearchConfig(POPULATION, GENERATIONS, horizon_degrees=HORIZON, shard=True)
    assert config.split() == (a.devices > 1)
    res = S.run_search(bird, start, desired, config, seed=0, n_degrees=1)
    log(f"GA degree done (compile {res.compile_s:.1f} s)")
    if parallel.process_index() == 0:
        np.savez(
            a.out,
            qpos=qpos,
            qvel=qvel,
            com=com,
            ga_fitness=res.fitness,
            ga_genes=res.genes,
            ga_committed_com=res.com,
            ga_evaluations=res.evaluations,
            **{f"ga_{k}": v for k, v in res.records.items()},
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
