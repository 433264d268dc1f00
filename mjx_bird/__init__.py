"""mjx_bird: a 15-DOF flexible-wing seagull-like aerial vehicle in MuJoCo MJX.

See README.md for the tour. Four floors, each importing only from the floors below:

1. physics core (pure JAX, no I/O): morphology, constants, model (MJCF from ``data/vehicle.xml``
   and the morphology, BirdModel), aero (Eqs. 6-12), wind (the air: steady wind, 1 - cosine
   gusts, Dryden turbulence), control (Eqs. 25-27), dynamics, sim (step, rollout), contact
   (ground and perch, opt-in), frames, parallel, executables (compiled functions);
2. controllers and optimisers: ``cosine`` (Eqs. 2-5, guidance, path follower, landing), paths, ``ga``
   (Algorithm 5.1), ``grad`` (gradient optimisation); no printing, plotting or files;
3. runs and reports: flight, tracking, landing, air_robustness, metrics, record, runinfo, writers, plots,
   render, bench;
4. ``cli``: the ``mjx-bird`` command.
"""

import contextlib as _contextlib
import io as _io


class _DeferMjxMeshes:
    """Load MJX's mesh module (``mujoco.mjx._src.mesh``, which imports ``trimesh`` and
    ``scipy.spatial``: 0.5 s, a quarter of a warm start of the command line) when it is first
    used rather than when MJX is imported. Only collisions with meshes, boxes and height fields
    use it, and the flying model has no contacts. Its importers (MJX's ``io`` and
    ``collision_convex``, ``from mujoco.mjx._src import mesh``) use it only inside functions,
    where it then loads in full (``importlib.util.LazyLoader``). A finder on ``sys.meta_path``
    for that one name, used once; anything unexpected leaves the ordinary import."""

    NAME = "mujoco.mjx._src.mesh"

    def find_spec(self, name, path=None, target=None):
        if name != self.NAME:
            return None
        import importlib.machinery
        import importlib.util
        import sys

        if self in sys.meta_path:
            sys.meta_path.remove(self)
        try:
            spec = importlib.machinery.PathFinder.find_spec(name, path)
            if spec is None or spec.loader is None:
                return None
            spec.loader = importlib.util.LazyLoader(spec.loader)
        except Exception:
            return None
        return spec


def _defer_mjx_meshes() -> None:
    import sys

    if "mujoco.mjx" not in sys.modules:
        sys.meta_path.insert(0, _DeferMjxMeshes())


_defer_mjx_meshes()

# mujoco.mjx prints "Failed to import warp" to stdout when the optional warp backend is absent;
# keep stdout clean for JSON output.
with _contextlib.redirect_stdout(_io.StringIO()):
    from mujoco import mjx as _mjx  # noqa: F401

__version__ = "0.1.0"
