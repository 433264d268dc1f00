"""mjx_bird: a 15-DOF flexible-wing seagull-like aerial vehicle in MuJoCo MJX.

See README.md for the tour. The package's folders are its floors, each importing only from its
own floor and the ones below (each ``__init__`` names its modules):

0. ``runtime``: devices, compiled programs, start-up milestones;
1. ``physics``: the core (morphology, MJCF and model, aerodynamics, the air, control, dynamics,
   step and rollout, contact), pure JAX, no I/O;
2. controllers and optimisers: ``cosine`` (Eqs. 2-5, guidance, path follower, landing, planner),
   ``ga`` (Algorithm 5.1), ``grad`` (gradient optimisation); then ``presets`` (tuned settings);
3. ``io`` (records, run folders, writers), ``viz`` (plots, renders), ``runs`` (a flight, a
   tracked path, a landing, a GA run), ``studies`` (many runs, one question), ``bench``;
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

#: XLA CPU flags the package can set before JAX starts its backend (``_set_xla_flags``), only
#: where asked (``XLA_SETTING_ENV``): YNNPACK library fusions for dot products only. jaxlib 0.10
#: also hands the batched step's small elementwise and reduce fusions (the parallel-axis shift of
#: ``dynamics.com_pos``, over (batch, 11, 3, 3); the velocity terms' 3-wide sums) to YNNPACK,
#: whose kernels on such operands run slower than XLA's own loops: measured 1.15-1.30x faster per
#: env-step at batch 1000 with this setting, no change at batch 100 or for one vehicle
#: (docs/results/bench). It is not the default because its batched programs do not reproduce
#: from one process to the next: the cascade's batched start flight of ``mjx-bird learn`` (two
#: members, 5 s, ``studies.learn_episodes``), compiled and run in ten fresh processes, gave four
#: different results (three of them crashes), where jaxlib's own choice (four processes) and no
#: YNNPACK at all (three) gave one result in every process; one vehicle's flight is the same to
#: the bit with and without it.
XLA_CPU_FLAGS = ("--xla_cpu_experimental_ynn_fusion_type=dot",)
#: The jaxlib series the flags were measured with. XLA stops the process at the first flag of
#: ``XLA_FLAGS`` it does not know, and an experimental flag may come or go between versions, so
#: other versions keep XLA's own choice.
XLA_CPU_FLAGS_JAXLIB = ("0.10",)
#: Set to 1 to run with ``XLA_CPU_FLAGS`` (faster batched steps, not reproducible across
#: processes); unset, the package leaves jaxlib's own choice.
XLA_SETTING_ENV = "MJX_BIRD_XLA_YNN_DOT"
#: Set to 1 to keep jaxlib's own fusion choice even where ``XLA_SETTING_ENV`` asks otherwise
#: (the default; the figures measured before the setting existed reproduce to the bit with it).
XLA_DEFAULTS_ENV = "MJX_BIRD_XLA_DEFAULTS"


def xla_flags_apply() -> bool:
    """Whether ``XLA_CPU_FLAGS`` are for the installed jaxlib (``XLA_CPU_FLAGS_JAXLIB``)."""
    from importlib import metadata

    try:
        version = metadata.version("jaxlib")
    except metadata.PackageNotFoundError:
        return False
    return any(version == s or version.startswith(s + ".") for s in XLA_CPU_FLAGS_JAXLIB)


def _set_xla_flags() -> None:
    """Add ``XLA_CPU_FLAGS`` to ``XLA_FLAGS`` where the user asked for them
    (``XLA_SETTING_ENV``), unless the user's flags already name them, the user asked for XLA's
    defaults (``XLA_DEFAULTS_ENV``), JAX's backend has started (a flag read then would not
    apply; the run records the flags it has: ``runinfo``), or the installed jaxlib is not one the
    flags were measured with."""
    import os

    from mjx_bird.runtime.parallel import backend_started

    if os.environ.get(XLA_SETTING_ENV, "") != "1" or os.environ.get(XLA_DEFAULTS_ENV, "") == "1":
        return
    if backend_started():
        return
    if not xla_flags_apply():
        return
    flags = os.environ.get("XLA_FLAGS", "")
    for flag in XLA_CPU_FLAGS:
        if flag.split("=")[0] not in flags:
            flags = f"{flags} {flag}".strip()
    os.environ["XLA_FLAGS"] = flags


#: ``XLA_FLAGS`` as the user set it, before this package added its own (None: not set); the
#: command line checks it (``parallel.xla_flags_problem``) and names the package's flags apart.
USER_XLA_FLAGS = __import__("os").environ.get("XLA_FLAGS")
_set_xla_flags()

# mujoco.mjx prints "Failed to import warp" to stdout when the optional warp backend is absent;
# keep stdout clean for JSON output.
with _contextlib.redirect_stdout(_io.StringIO()):
    from mujoco import mjx as _mjx  # noqa: F401

__version__ = "0.1.0"
