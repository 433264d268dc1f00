"""Sec. 5.3: the GA of Algorithm 5.1 against the cosine generator on one wingbeat.

    python experiments/ga_vs_cosine.py                      # P=100, G=20, 1 wingbeat
    python experiments/ga_vs_cosine.py --generations 1000   # the paper's scale (hours on a CPU)
    python experiments/ga_vs_cosine.py --resume runs/ga_vs_cosine   # after an interruption

All options are those of ``mjx-bird ga`` (mjx_bird/ga/runner.py); only the defaults differ.
"""

import argparse
import sys

from mjx_bird.ga import runner

if __name__ == "__main__":
    parser = runner.add_arguments(argparse.ArgumentParser(description=__doc__.split("\n")[0]))
    args = parser.parse_args()
    if args.resume is None:
        for k, v in {"population": 100, "generations": 20, "out": "runs/ga_vs_cosine"}.items():
            if getattr(args, k) is None:
                setattr(args, k, v)
    sys.exit(runner.main(args))
