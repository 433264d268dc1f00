"""A small flight record of any shape, written with its model: for tests of record readers."""

from __future__ import annotations

import os

import numpy as np

from mjx_bird.io import record


def fake_record(folder, mj, xml: str, n: int = 5, **change) -> str:
    """``record.npz`` + ``model.xml`` in ``folder``: n steps at rest at the reference pose of
    ``mj``, with the arrays in ``change`` put in their place; returns the folder."""
    os.makedirs(folder, exist_ok=True)
    rec = {
        "time": np.arange(n) * 0.01,
        "qpos": np.tile(mj.qpos0, (n, 1)),
        "qvel": np.zeros((n, mj.nv)),
        "ctrl": np.zeros((n, mj.nu)),
        "xfrc_applied": np.zeros((n, mj.nbody, 6)),
        "theta": np.zeros(n),
        "com": np.zeros((n, 3)),
    }
    rec.update(change)
    record.save_record(str(folder), rec, xml)
    return str(folder)
