"""How long after its launch a process reached a point of its start-up.

``since_launch()`` is the time (s) since the operating system started this process, read from
``/proc/self/stat`` (its start time, in clock ticks of 10 ms, against the boot-time clock), so it
counts the interpreter's own start and every import before this module was loaded. Where
``/proc`` is missing it counts from this module's import.

``note(event)`` prints ``mjx-bird: <event> at <t> s after launch (<c> s of CPU)`` on stderr when
the environment variable ``MJX_BIRD_TIMELINE`` is set to anything but ``0`` or empty (nothing
otherwise); the process's CPU time (all threads) tells a start-up on a shared machine apart from
its wait for a core. ``sim.simulate`` notes ``first step starts``, the moment the first compiled
chunk of a flight is called, so a start-up can be measured from outside by repeated runs.

Part of the physics core's floor: it imports nothing of the package.
"""

from __future__ import annotations

import os
import sys
import time

#: Environment variable that turns the notes on.
ENV = "MJX_BIRD_TIMELINE"

_IMPORTED = time.monotonic()


def _start_since_boot() -> float | None:
    try:
        with open("/proc/self/stat", encoding="ascii") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        # field 22 of stat(5), "starttime", is the third-from-"state" count: index 19 here
        return int(fields[19]) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError, AttributeError):
        return None


_START = _start_since_boot()


def since_launch() -> float:
    """Seconds since this process started (since this module's import where ``/proc`` is
    missing)."""
    if _START is not None:
        try:
            return time.clock_gettime(time.CLOCK_BOOTTIME) - _START
        except (AttributeError, OSError):
            pass
    return time.monotonic() - _IMPORTED


def enabled() -> bool:
    return os.environ.get(ENV, "").strip() not in ("", "0")


def note(event: str) -> None:
    """Print when ``event`` happened, in seconds after launch, if ``MJX_BIRD_TIMELINE`` is on."""
    if enabled():
        cpu = time.process_time()
        print(
            f"mjx-bird: {event} at {since_launch():.3f} s after launch ({cpu:.3f} s of CPU)",
            file=sys.stderr,
        )


_NOTED: set[str] = set()


def note_once(event: str) -> None:
    """``note(event)`` the first time this process reaches ``event`` only."""
    if event not in _NOTED:
        _NOTED.add(event)
        note(event)
