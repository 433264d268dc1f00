"""Wingbeats of a flight record: the complete wingbeats (``wingbeats``), one of them
(``pick_wingbeat``) and its steps at given wingbeat angles (``steps_at_angles``). NumPy only;
used by the contact sheets (``mjx_bird.viz.render``) and the plots (``mjx_bird.viz.plots``).
"""

from __future__ import annotations

import itertools
import math

import numpy as np


def wingbeats(theta: np.ndarray) -> list[tuple[int, int]]:
    """Complete wingbeats of a record as [start, stop) step ranges.

    A wingbeat starts where the wingbeat angle wraps from ~360 deg to ~0 (or at step 0 if the
    record starts at Theta = 0) and is complete if the next wrap follows.
    """
    th = np.mod(np.asarray(theta, float), 2 * math.pi)
    if len(th) < 2:
        return []
    wraps = np.flatnonzero(np.diff(th) < -math.pi) + 1
    dth = np.median(np.abs(np.diff(np.unwrap(th))))
    starts = list(wraps)
    if th[0] <= 1.5 * dth + 1e-9:
        starts = [0] + starts
    # Consecutive starts bound complete beats; the tail after the last wrap is partial.
    return [(int(a), int(b)) for a, b in itertools.pairwise(starts)]


def pick_wingbeat(theta: np.ndarray, wingbeat: int | None = None) -> tuple[int, int, bool]:
    """(start, stop, complete) of wingbeat number ``wingbeat`` (default the last complete one).

    Without a complete wingbeat, the whole record (complete = False).
    """
    beats = wingbeats(theta)
    if not beats:
        if wingbeat not in (None, 0, -1):
            raise ValueError("the record holds no complete wingbeat")
        return 0, len(theta), False
    if wingbeat is None:
        wingbeat = -1
    try:
        a, b = beats[wingbeat]
    except IndexError:
        raise ValueError(
            f"wingbeat {wingbeat} out of range: the record holds {len(beats)} complete wingbeats"
        ) from None
    return a, b, True


def steps_at_angles(theta: np.ndarray, start: int, stop: int, angles_deg) -> np.ndarray:
    """Step index in [start, stop) whose Theta is nearest (on the circle) to each angle."""
    th = np.mod(np.asarray(theta[start:stop], float), 2 * math.pi)
    out = []
    for a in np.radians(np.asarray(angles_deg, float)):
        diff = np.abs(np.angle(np.exp(1j * (th - a))))
        out.append(start + int(np.argmin(diff)))
    return np.array(out)
