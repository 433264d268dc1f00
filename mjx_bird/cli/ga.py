"""``mjx-bird ga``: the GA of Algorithm 5.1 against the cosine generator.

The options and the run live in ``mjx_bird.ga.runner``; this module maps its return codes onto
the common exit codes (its 1 is a diverged search: exit code 3).
"""

from __future__ import annotations

from mjx_bird.ga import runner

#: ``runner.main``'s return codes -> the command line's (``mjx_bird.cli.EXIT_CODES``).
_CODES = {0: 0, 1: 3, 2: 2}


def add_arguments(p) -> None:
    runner.add_arguments(p)


def run(args) -> int:
    rc = int(runner.main(args) or 0)
    return _CODES.get(rc, rc)
