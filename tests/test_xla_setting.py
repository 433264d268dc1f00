"""The XLA CPU setting the package makes before JAX starts (``mjx_bird.XLA_CPU_FLAGS``): YNNPACK
library fusions for dot products only, the user's own flag or ``MJX_BIRD_XLA_DEFAULTS=1``
taking precedence, nothing changed once JAX's backend is up, and nothing set for a jaxlib the
flags were not measured with (XLA stops at a flag it does not know)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from importlib import metadata

import jax
import jax.numpy as jnp
import pytest

import mjx_bird

FLAG = "--xla_cpu_experimental_ynn_fusion_type"

# The parallel-axis shift of ``dynamics.com_pos`` over a population (an elementwise product with
# a 3-wide sum) and a batched product of the size of the mass matrix's.
PROBE = textwrap.dedent(
    """
    import json, os, sys
    if sys.argv[1] == "jax-first":
        import jax.numpy as jnp
        jnp.zeros(1).block_until_ready()
    import mjx_bird, jax, jax.numpy as jnp

    def shift(off, rot):
        s = jnp.sum(off * off, -1)[..., None, None] * jnp.eye(3) - off[..., :, None] * off[..., None, :]
        return rot + s

    def bdot(a, b):
        return jnp.einsum("bik,bjk->bij", a, b)

    h1 = jax.jit(shift).lower(jnp.ones((1000, 11, 3)), jnp.ones((1000, 11, 3, 3))).compile()
    a = jnp.ones((1000, 21, 6))
    h2 = jax.jit(bdot).lower(a, a).compile()
    print(json.dumps({
        "flags": os.environ.get("XLA_FLAGS", ""),
        "ynn_elementwise": h1.as_text().count("__ynn_fusion"),
        "ynn_dot": h2.as_text().count("__ynn_fusion"),
    }))
    """
)


def _probe(env_extra: dict, mode: str = "package-first") -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "MJX_BIRD_XLA_DEFAULTS")}
    env.update(env_extra)
    out = subprocess.run(
        [sys.executable, "-c", PROBE, mode],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


measured_jaxlib = pytest.mark.skipif(
    not mjx_bird.xla_flags_apply(), reason="the flags are set for jaxlib 0.10 only"
)


@pytest.mark.parametrize(
    "version, applies",
    [
        ("0.10.2", True),
        ("0.10", True),
        ("0.100.1", False),
        ("0.11.0", False),
        ("0.9.9", False),
    ],
)
def test_flags_only_for_the_measured_jaxlib(monkeypatch, version, applies):
    monkeypatch.setattr(metadata, "version", lambda name: version)
    assert mjx_bird.xla_flags_apply() is applies


@measured_jaxlib
def test_the_package_keeps_ynnpack_for_dots_only():
    """Imported first, the package sets the flag: the elementwise/reduce group compiles to XLA's
    own loop, the batched product still to a YNNPACK fusion."""
    r = _probe({})
    assert f"{FLAG}=dot" in r["flags"].split()
    assert r["ynn_elementwise"] == 0
    assert r["ynn_dot"] >= 1


@measured_jaxlib
def test_xla_defaults_and_the_users_own_flag_take_precedence():
    """``MJX_BIRD_XLA_DEFAULTS=1`` leaves jaxlib's choice (which fuses the elementwise group
    into YNNPACK too: the setting is what changes it); a user's own value of the flag stands."""
    r = _probe({"MJX_BIRD_XLA_DEFAULTS": "1"})
    assert FLAG not in r["flags"]
    assert r["ynn_elementwise"] >= 1 and r["ynn_dot"] >= 1
    r = _probe({"XLA_FLAGS": f"{FLAG}="})
    assert r["flags"].split() == [f"{FLAG}="]
    assert r["ynn_elementwise"] == 0 and r["ynn_dot"] == 0


@measured_jaxlib
def test_nothing_is_set_once_jax_has_started():
    """JAX's backend started before the package was imported: the flag would not apply, so it
    is not written (the run's recorded flags are the ones in effect)."""
    r = _probe({}, mode="jax-first")
    assert FLAG not in r["flags"]
    assert r["ynn_elementwise"] >= 1


@measured_jaxlib
def test_this_process_runs_with_the_setting():
    """The test session imports the package before JAX starts: its programs are the package's."""
    assert f"{FLAG}=dot" in os.environ.get("XLA_FLAGS", "").split()
    assert mjx_bird.XLA_CPU_FLAGS == (f"{FLAG}=dot",)
    off = jnp.ones((1000, 11, 3))
    text = jax.jit(lambda o: jnp.sum(o * o, -1)[..., None] * o - o).lower(off).compile().as_text()
    assert "__ynn_fusion" not in text
