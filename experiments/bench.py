"""Benchmark suite: C MuJoCo baseline vs the batched MJX population evaluation.

python experiments/bench.py --out runs/bench

All options are those of ``mjx-bird bench``.
"""

import argparse
import sys

from mjx_bird.runtime import parallel

parallel.use_all_cores()  # before JAX starts: one CPU device per core

from mjx_bird.cli import bench  # noqa: E402

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    bench.add_arguments(ap)
    sys.exit(bench.run(ap.parse_args()))
