"""Run metadata written beside results: library versions, the machine, the settings of a run.

Three views of the same facts, each kept as its result files have always recorded it:
``versions`` (flight and tracking summaries), ``package_versions`` (``mjx-bird optimize``) and
``machine`` (``mjx-bird bench``).
"""

from __future__ import annotations

import os
import platform
from importlib import metadata

import jax

#: Distributions whose versions ``package_versions`` records.
PACKAGES = ("jax", "jaxlib", "mujoco", "mujoco-mjx", "optax", "evosax", "numpy")


def xla_flags() -> str:
    """The ``XLA_FLAGS`` this process runs with (with the package's own,
    ``mjx_bird.XLA_CPU_FLAGS``, where it set them)."""
    return os.environ.get("XLA_FLAGS", "")


def versions() -> dict:
    """Python, jax, mujoco (and evosax, optax, numpy where importable) and the machine."""
    import mujoco

    out = {
        "python": platform.python_version(),
        "jax": jax.__version__,
        "mujoco": mujoco.__version__,
    }
    for pkg in ("evosax", "optax", "numpy"):  # read from the installation: no import (0.4 s)
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:  # pragma: no cover - optional
            pass
    out["machine"] = {"cpus": os.cpu_count(), "platform": platform.platform()}
    out["xla_flags"] = xla_flags()
    return out


def package_versions(packages=PACKAGES) -> dict:
    """Installed versions of ``packages`` (None where absent), the CPU count and JAX devices."""
    out = {}
    for pkg in packages:
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = None
    out["cpus"] = os.cpu_count()
    out["devices"] = devices()
    out["xla_flags"] = xla_flags()
    return out


def devices() -> list[str]:
    return [str(d) for d in jax.devices()]


def cpu_model() -> str | None:
    """The first "model name" of /proc/cpuinfo (None where there is none)."""
    with open("/proc/cpuinfo") as f:
        names = [line.split(":", 1)[1].strip() for line in f if line.startswith("model name")]
    return names[0] if names else None


def machine() -> dict:
    """CPUs, platform, processor, Python, jax, jaxlib, mujoco, JAX devices and the CPU model."""
    import mujoco

    info = {
        "cpus": os.cpu_count(),
        "platform": platform.platform(),
        "processor": platform.processor(),
        "python": platform.python_version(),
        "jax": jax.__version__,
        "jaxlib": jax.lib.__version__ if hasattr(jax, "lib") else None,
        "mujoco": mujoco.__version__,
        "devices": devices(),
        "xla_flags": xla_flags(),
    }
    try:
        info["cpu_model"] = cpu_model()
    except OSError:
        pass
    return info
