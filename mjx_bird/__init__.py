"""mjx_bird: a 15-DOF flexible-wing seagull-like aerial vehicle in MuJoCo MJX.

See README.md for the tour. Four floors, each importing only from the floors below:

1. physics core (pure JAX, no I/O): morphology, constants, model (MJCF from ``data/vehicle.xml``
   and the morphology, BirdModel), aero (Eqs. 6-12), wind (the air: steady wind, 1 - cosine
   gusts, Dryden turbulence), control (Eqs. 25-27), dynamics, sim (step, rollout), frames,
   parallel, executables (compiled functions);
2. controllers and optimisers: ``cosine`` (Eqs. 2-5, guidance, path follower), paths, ``ga``
   (Algorithm 5.1), ``grad`` (gradient optimisation); no printing, plotting or files;
3. runs and reports: flight, tracking, air_robustness, metrics, record, runinfo, writers, plots,
   render, bench;
4. ``cli``: the ``mjx-bird`` command.
"""

import contextlib as _contextlib
import io as _io

# mujoco.mjx prints "Failed to import warp" to stdout when the optional warp backend is absent;
# keep stdout clean for JSON output.
with _contextlib.redirect_stdout(_io.StringIO()):
    from mujoco import mjx as _mjx  # noqa: F401

__version__ = "0.1.0"
