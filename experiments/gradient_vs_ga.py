"""Gradient descent through MJX against the GA and CMA-ES on one wingbeat.

    python experiments/gradient_vs_ga.py                  # comparison + memory (~1 h, 2 CPUs)
    python experiments/gradient_vs_ga.py --tune-guidance  # guidance tuning + tracking flights
    python experiments/gradient_vs_ga.py --wingbeats 2 --steps 100

All options are those of ``mjx-bird optimize`` (mjx_bird/cli/optimize.py); only the defaults
differ: --compare and --memory are on, --out runs/gradient_vs_ga.
"""

import argparse
import sys

from mjx_bird.cli import optimize

if __name__ == "__main__":
    parser = optimize.add_arguments(argparse.ArgumentParser(description=__doc__.split("\n")[0]))
    parser.set_defaults(out="runs/gradient_vs_ga", compare=True, memory=True)
    parser.add_argument("--no-compare", dest="compare", action="store_false")
    parser.add_argument("--no-memory", dest="memory", action="store_false")
    sys.exit(optimize.run(parser.parse_args()))
