"""mjx_bird: a 15-DOF flexible-wing seagull-like aerial vehicle in MuJoCo MJX.

See README.md for the tour. Modules: morphology (dimensions, limits), model (MJCF, BirdModel),
aero (Eqs. 6-12), control (Eqs. 25-27), sim (step, rollout), cosine (Eqs. 2-5, guidance), ga
(Algorithm 5.1), paths, metrics, flight, tracking, record, render, plots, bench, grad.
"""

import contextlib as _contextlib
import io as _io

# mujoco.mjx prints "Failed to import warp" to stdout when the optional warp backend is absent;
# keep stdout clean for JSON output.
with _contextlib.redirect_stdout(_io.StringIO()):
    from mujoco import mjx as _mjx  # noqa: F401

__version__ = "0.1.0"
