"""Executables kept on disk whole (``executable_store``): a loaded flight is the compiled one bit
for bit, the key is the same in a fresh process and changes with anything that changes the
program, and any bad entry falls back to compiling without a word. Also the start-up's other
savings: the timeline note, the command line's parser of one subcommand, MJX's mesh module
loaded only when used."""

import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_bird.cosine import guidance as G
from mjx_bird.physics import mjcf, model, sim
from mjx_bird.runtime import executable_store as store
from mjx_bird.runtime import executables, timeline


@pytest.fixture
def store_dir(tmp_path):
    store.set_directory(str(tmp_path / "exe"))
    before = dict(store.stats)
    yield tmp_path / "exe", before
    store.set_directory(None)


def _delta(before):
    return {k: store.stats[k] - before[k] for k in before}


def _twice_plus_one(x, scale: float = 2.0):
    return x * scale + 1.0


_JITTED = jax.jit(_twice_plus_one, static_argnames=("scale",))


def test_a_loaded_flight_is_the_compiled_flight_bit_for_bit(compiled, store_dir):
    """The same short flight flown from a freshly compiled chunk (which is then stored) and
    from the stored executable, in the same process after its compiled programs are dropped."""
    path, before = store_dir
    bird = compiled.bird
    gains = G.GuidanceGains()
    ctrl = G.controller(G.hold_reference(bird.morph.perch_height, 0.0), gains)

    def fly():
        executables.clear()
        _, _, rec = sim.simulate(
            bird,
            sim.init(bird),
            ctrl,
            (G.init_guidance(), jnp.zeros(())),
            0.05,
            progress=False,
        )
        return rec

    first = fly()
    assert _delta(before)["stored"] == 1 and len(os.listdir(path)) == 1
    second = fly()
    d = _delta(before)
    assert d["loaded"] == 1 and d["compiled"] == 1 and d["failed"] == 0
    for k in first:
        np.testing.assert_array_equal(first[k], second[k], err_msg=k)


def test_a_controller_is_named_by_its_settings():
    """``executables.identity``: two controllers of the same settings share one name, a changed
    setting (gains, reference, frequency, path) changes it, and a closure has none."""
    from mjx_bird.cosine.follower import FollowerGains, path_follower
    from mjx_bird.cosine.frequency import constant_frequency, with_frequency

    name = executables.identity

    def hold(z=1.0, gains=None, eq5="range"):
        return G.controller(G.hold_reference(z, 0.0), gains or G.GuidanceGains(), eq5)

    assert name(hold()) == name(hold()) and hash(name(hold())) == hash(name(hold()))
    assert name(hold()) != name(hold(z=1.5))
    assert name(hold()) != name(hold(gains=G.GuidanceGains().replace(k_v=0.1)))
    assert name(hold()) != name(hold(eq5="sin"))
    at = {f: with_frequency(hold(), constant_frequency(f)) for f in (3.0, 3.5)}
    assert None not in (name(at[3.0]), name(at[3.5])) and name(at[3.0]) != name(at[3.5])
    path = np.array([[0.0, 0.0, 1.0], [10.0, 0.0, 1.0], [20.0, 5.0, 1.0]])
    follow = [
        G.controller(path_follower(p, FollowerGains()), G.GuidanceGains())
        for p in (path, path.copy())
    ]
    assert name(follow[0]) == name(follow[1]) and follow[0] == follow[1]
    path[2, 1] = 6.0
    assert name(G.controller(path_follower(path), G.GuidanceGains())) != name(follow[0])
    assert name(lambda bird, state, cstate: None) is None
    assert name(G.controller(lambda bird, state, r: None, G.GuidanceGains())) is None
    batched = G.GuidanceGains().replace(k_v=jnp.zeros(3))
    assert name(hold(gains=batched)) is None


def test_every_bad_entry_falls_back_to_compiling(store_dir):
    path, before = store_dir
    x = jnp.arange(4.0)
    exe = store.load_or_compile(_JITTED, "test.twice", {"scale": 2.0}, (x,))
    assert _delta(before)["stored"] == 1
    (entry,) = os.listdir(path)
    good = (path / entry).read_bytes()
    bad = {
        "garbage": b"not an executable",
        "truncated": good[: len(good) // 2],
        "flipped byte": good[:-10] + bytes([good[-10] ^ 0xFF]) + good[-9:],
    }
    for what, blob in bad.items():
        (path / entry).write_bytes(blob)
        failed = store.stats["failed"]
        again = store.load_or_compile(_JITTED, "test.twice", {"scale": 2.0}, (x,))
        assert store.stats["failed"] == failed + 1, what
        np.testing.assert_array_equal(again(x), exe(x), err_msg=what)
        assert (path / entry).read_bytes() != blob, what  # replaced by a good entry
    loaded = store.stats["loaded"]
    store.load_or_compile(_JITTED, "test.twice", {"scale": 2.0}, (x,))
    assert store.stats["loaded"] == loaded + 1
    # an entry under another key's name is refused
    k = store.key("test.twice", (("scale", 3.0),), (x,))
    os.replace(path / entry, path / f"{k}.jaxexe")
    failed = store.stats["failed"]
    three = store.load_or_compile(_JITTED, "test.twice", {"scale": 3.0}, (x,))
    assert store.stats["failed"] == failed + 1
    np.testing.assert_array_equal(three(x), x * 3.0 + 1.0)


def test_a_static_value_without_a_stable_text_is_compiled_and_not_stored(store_dir):
    path, before = store_dir
    fn = jax.jit(lambda x, f: f(x), static_argnames=("f",))
    exe = store.load_or_compile(fn, "test.unkeyed", {"f": jnp.sin}, (jnp.ones(3),))
    np.testing.assert_allclose(exe(jnp.ones(3)), np.sin(1.0) * np.ones(3), rtol=1e-6)
    assert _delta(before)["unkeyed"] == 1 and not path.exists()


def test_the_key_follows_everything_that_changes_the_program(compiled):
    bird = compiled.bird
    state = sim.init(bird)
    base = store.key("sim.chunk", (), (bird, state))
    assert base is not None
    assert store.key("sim.chunk", (), (bird, sim.init(bird))) == base  # equal values, new objects
    assert store.key("sim.chunk.other", (), (bird, state)) != base
    assert store.key("sim.chunk", (("n", 2),), (bird, state)) != base
    other = model.build(physics=mjcf.Physics(flap_frequency_hz=2.0)).bird
    assert store.key("sim.chunk", (), (other, sim.init(other))) != base
    x = np.zeros(3, np.float32)
    k = store.key("f", (), (x,))
    assert store.key("f", (), (np.zeros(4, np.float32),)) != k
    assert store.key("f", (), (np.zeros(3, np.int32),)) != k
    assert store.key("f", (), (jnp.zeros(3),)) != k  # a placed array, not a host one


def test_the_key_covers_the_source_of_every_floor(tmp_path, monkeypatch):
    """The key's source digest reads every source and data file of the package, the physics
    as well as this floor's own (a change of the aerodynamics must compile anew), and changes
    with any one of them."""
    files = store.package_files()
    for f in ("physics/aero/lattice.py", "physics/sim.py", "cosine/guidance.py", "data/vehicle.xml",
              "runtime/executable_store.py", "__init__.py"):  # fmt: skip
        assert f in files, f
    # A copy of the package, one physics file edited: another digest.
    import shutil

    root = tmp_path / "mjx_bird"
    shutil.copytree(store._package_root(), root, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(store, "_package_root", lambda: str(root))
    before = store._source_digest()
    with open(root / "physics" / "aero" / "lattice.py", "a", encoding="utf-8") as f:
        f.write("\n# edited\n")
    assert store._source_digest() != before


def test_the_aerodynamic_model_names_its_own_programs(compiled):
    """``Physics.aero`` is part of what names a program: ``executables.identity`` of the physics
    (a field of the in-process keys, ``sim._chunk_fn``'s) and the store's key of a model of the
    same MJCF on the other model differ."""
    paper, unsteady = mjcf.Physics(), mjcf.Physics(aero="unsteady")
    name = executables.identity
    assert name(paper) == name(mjcf.Physics(aero="paper")) and name(paper) is not None
    assert name(unsteady) is not None and name(paper) != name(unsteady)
    assert dict(name(unsteady)[1])["aero"] == ("str", "unsteady")
    bird, other = compiled.bird, model.build(physics=unsteady).bird
    assert other.xml == bird.xml  # only the physics tells the two models apart
    assert store.key("sim.chunk", (), (other,)) != store.key("sim.chunk", (), (bird,))
    assert store.key("sim.chunk", (), (bird,)) == store.key("sim.chunk", (), (model.build().bird,))


def test_the_key_is_the_same_in_a_fresh_process(compiled):
    """MJX keeps NumPy arrays in its model's static fields, wrapped in objects whose repr shows
    their address: the key reads their contents instead."""
    child = (
        "from mjx_bird.physics import model, sim; from mjx_bird.runtime import executable_store "
        "as s; b = model.build().bird; "
        "print(s.key('sim.chunk', (), (b, sim.init(b))))"
    )
    out = subprocess.run(
        [sys.executable, "-c", child], capture_output=True, text=True, timeout=300, check=True
    )
    bird = compiled.bird
    assert out.stdout.split()[-1] == store.key("sim.chunk", (), (bird, sim.init(bird)))


def test_the_timeline_notes_only_when_asked(monkeypatch, capsys):
    monkeypatch.delenv(timeline.ENV, raising=False)
    timeline.note("nothing")
    assert capsys.readouterr().err == ""
    monkeypatch.setenv(timeline.ENV, "1")
    timeline.note("an event")
    line = capsys.readouterr().err.strip()
    assert line.startswith("mjx-bird: an event at ") and "s after launch" in line
    t = float(line.split(" at ")[1].split()[0])
    assert 0 < t <= timeline.since_launch() + 0.001  # printed to the millisecond


def test_a_start_up_loads_neither_other_subcommands_nor_mjx_meshes():
    """``mjx-bird fly --help`` builds only fly's options (no evosax, optax, matplotlib) and MJX's
    mesh module (trimesh, scipy.spatial) loads only when it is used, in full."""
    child = (
        "import sys\n"
        "from mjx_bird import cli\n"
        "p = cli.build_parser(only='fly')\n"
        "p.parse_args(['fly', '--seconds', '1'])\n"
        "heavy = [m for m in ('evosax', 'optax', 'matplotlib', 'trimesh', 'flax') "
        "if m in sys.modules]\n"
        "from mujoco.mjx._src import collision_convex, io, mesh\n"
        "assert collision_convex.mesh is io.mesh is mesh and 'trimesh' not in sys.modules\n"
        "assert callable(mesh.convex) and 'trimesh' in sys.modules\n"
        "print('heavy', heavy)\n"
    )
    out = subprocess.run([sys.executable, "-c", child], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().endswith("heavy []")


_FROM_JAX_CACHE = """
import json, sys
import jax, jax.numpy as jnp
from mjx_bird.runtime import executable_store as store
from mjx_bird.runtime import executables
executables.use_persistent_cache(sys.argv[1])
f = jax.jit(lambda x: jnp.sort(x)[::-1] * 2.0)
exe, _ = executables.compiled(f, {}, jnp.arange(7.0), name="tests.sorted_twice")
out = exe(jnp.arange(7.0))
print(json.dumps({**store.stats, "out": [float(v) for v in out]}))
"""


def test_a_program_from_jax_s_cache_is_used_but_not_stored(tmp_path):
    """Our store misses and JAX's persistent cache holds the program (e.g. after a change of the
    package's source): the executable JAX supplies is used, not stored (re-serialised it lacks
    kernels and a later process could not run it)."""

    def child():
        run = subprocess.run(
            [sys.executable, "-c", _FROM_JAX_CACHE, str(tmp_path)],
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert run.returncode == 0, run.stderr[-2000:]
        import json

        return json.loads(run.stdout.strip().splitlines()[-1])

    entries = lambda: sorted((tmp_path / executables.STORE_SUBDIR).glob("*.jaxexe"))  # noqa: E731
    first = child()
    assert (first["compiled"], first["stored"], first["from_jax_cache"]) == (1, 1, 0)
    assert len(entries()) == 1
    entries()[0].unlink()  # our entry gone, JAX's cache entry kept
    for _ in range(2):
        again = child()
        assert (again["compiled"], again["stored"], again["from_jax_cache"]) == (0, 0, 1)
        assert again["out"] == first["out"] == [12.0, 10.0, 8.0, 6.0, 4.0, 2.0, 0.0]
        assert entries() == []
