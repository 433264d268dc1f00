"""The XLA CPU setting the package can make before JAX starts (``mjx_bird.XLA_CPU_FLAGS``, only
with ``MJX_BIRD_XLA_YNN_DOT=1``: its batched programs do not reproduce across processes):
YNNPACK library fusions for dot products only, the user's own flag or
``MJX_BIRD_XLA_DEFAULTS=1`` taking precedence, nothing changed once JAX's backend is up, and
nothing set for a jaxlib the flags were not measured with (XLA stops at a flag it does not
know). Unasked, the package leaves jaxlib's own choice."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from importlib import metadata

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
    drop = ("XLA_FLAGS", "MJX_BIRD_XLA_DEFAULTS", mjx_bird.XLA_SETTING_ENV)
    env = {k: v for k, v in os.environ.items() if k not in drop}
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
def test_the_setting_keeps_ynnpack_for_dots_only():
    """Asked for and imported first, the package sets the flag: the elementwise/reduce group
    compiles to XLA's own loop, the batched product still to a YNNPACK fusion."""
    r = _probe({mjx_bird.XLA_SETTING_ENV: "1"})
    assert f"{FLAG}=dot" in r["flags"].split()
    assert r["ynn_elementwise"] == 0
    assert r["ynn_dot"] >= 1


@measured_jaxlib
def test_xla_defaults_and_the_users_own_flag_take_precedence():
    """Unasked, or asked with ``MJX_BIRD_XLA_DEFAULTS=1``, the package leaves jaxlib's choice
    (which fuses the elementwise group into YNNPACK too: the setting is what changes it); a
    user's own value of the flag stands."""
    for env in ({}, {mjx_bird.XLA_SETTING_ENV: "1", "MJX_BIRD_XLA_DEFAULTS": "1"}):
        r = _probe(env)
        assert FLAG not in r["flags"], env
        assert r["ynn_elementwise"] >= 1 and r["ynn_dot"] >= 1, env
    r = _probe({"XLA_FLAGS": f"{FLAG}=", mjx_bird.XLA_SETTING_ENV: "1"})
    assert r["flags"].split() == [f"{FLAG}="]
    assert r["ynn_elementwise"] == 0 and r["ynn_dot"] == 0


@measured_jaxlib
def test_nothing_is_set_once_jax_has_started():
    """JAX's backend started before the package was imported: the flag would not apply, so it
    is not written (the run's recorded flags are the ones in effect)."""
    r = _probe({mjx_bird.XLA_SETTING_ENV: "1"}, mode="jax-first")
    assert FLAG not in r["flags"]
    assert r["ynn_elementwise"] >= 1


@measured_jaxlib
def test_this_process_runs_with_jaxlibs_choice():
    """The test session imports the package before JAX starts, unasked: XLA_FLAGS carries no
    setting of the package's, so the suite's programs are jaxlib's own (reproducible across
    the processes the suite starts: tests/test_learn.py's resumed training is one)."""
    if os.environ.get(mjx_bird.XLA_SETTING_ENV) == "1":
        pytest.skip("the session asked for the package's setting")
    assert FLAG not in os.environ.get("XLA_FLAGS", "")
    assert mjx_bird.XLA_CPU_FLAGS == (f"{FLAG}=dot",)
