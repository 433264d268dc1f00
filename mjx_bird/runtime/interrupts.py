"""Interrupts that end a run within seconds at any moment, its finished work kept.

Python runs a signal handler only between bytecodes of the main thread: while the main thread
is inside one long C call (an XLA compile, tens of seconds; waiting for a long computation) a
Ctrl-C waits for it. So, once ``install``-ed (the command line does):

- ``call(fn)`` runs ``fn`` (an XLA compile: ``executables.compiled``) in a worker thread and
  waits for it in steps of ``POLL_S``, so that the interrupt reaches the main thread at once;
  the compile left behind runs on until the process ends (``abandoned``), which the command
  line then ends with ``os._exit`` (no interpreter teardown under a running compile: that is
  where a segfault came from);
- ``wait(tree)`` blocks until every array of ``tree`` is computed, in the same steps;
- the first SIGINT or SIGTERM raises KeyboardInterrupt; later ones are held (a second Ctrl-C
  must not cut short the saving of the partial work the first asked for), and a watchdog
  thread, told of the signal at once through ``signal.set_wakeup_fd``, ends the process
  (exit 130, after the ``on_exit`` hooks: the output folders' cleanup) if it still runs
  ``GRACE_S`` after the first signal, or ``SAVE_LIMIT_S`` while it is ``saving`` (a C call that
  lets other threads run but never returns cannot hold it);
- a KeyboardInterrupt that Python cannot raise where the handler ran (inside a garbage
  collector callback such as JAX's, or a finaliser: "Exception ignored in ...") is not lost and
  not printed: ``_unraisable`` has the watchdog send the signal again, so that it is raised
  in the main thread once that callback has returned.

Not installed (a library caller, a test), ``call`` and ``wait`` are plain calls and signals keep
Python's handlers. Part of the runtime floor: it imports nothing of the package.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import time

#: Step of the interruptible waits, s.
POLL_S = 0.05
#: The process ends this long after the first signal if it has not ended by itself, s.
GRACE_S = 5.0
#: ... or this long while it saves the work done so far (``saving``), s.
SAVE_LIMIT_S = 60.0

_STATE = {
    "installed": False,
    "first": None,  # time.monotonic() of the first signal
    "raised": False,  # whether the KeyboardInterrupt of the first signal was raised
    "resend": False,  # whether it was swallowed (``_unraisable``) and is to be sent again
    "signum": None,
    "signals": 0,
    "saving": 0,
    "abandoned": 0,
    "done": False,
    "name": "mjx-bird",
    "generation": 0,
}
_PREVIOUS: dict = {}
_ON_EXIT: list = []


def installed() -> bool:
    return _STATE["installed"]


def requested() -> bool:
    """Whether an interrupt signal has arrived since ``install``."""
    return _STATE["first"] is not None


def abandoned() -> int:
    """How many calls (compiles) an interrupt left running in their threads."""
    return _STATE["abandoned"]


def on_exit(fn) -> None:
    """Run ``fn()`` before the watchdog ends the process (cleanup that must not be skipped)."""
    _ON_EXIT.append(fn)


def _handler(signum, frame):
    _STATE["signals"] += 1
    _STATE["signum"] = signum
    if _STATE["first"] is None:
        _STATE["first"] = time.monotonic()
    if _STATE["raised"]:
        return  # held: the first one is being handled
    _STATE["raised"] = True
    raise KeyboardInterrupt("terminated (SIGTERM)" if signum == signal.SIGTERM else "")


def _unraisable(unraisable) -> None:
    """``sys.unraisablehook`` while installed: the first signal's KeyboardInterrupt, swallowed
    where it was raised, is raised again (the main thread signalled anew); anything else goes to
    the previous hook."""
    if (
        _STATE["installed"]
        and _STATE["raised"]
        and isinstance(unraisable.exc_value, KeyboardInterrupt)
    ):
        _STATE["raised"] = False
        _STATE["resend"] = True  # by the watchdog: a signal sent from here is swallowed too
        return
    previous = _PREVIOUS.get("unraisable") or sys.__unraisablehook__
    previous(unraisable)


def _watchdog(read_fd: int, generation: int) -> None:
    """Started by ``install``: learns of a signal at once from the wakeup pipe (the C-level
    handler writes to it even while the main thread is inside a C call, where the Python
    handler cannot run), then ends the process if it outlives the signal by ``GRACE_S``
    (``SAVE_LIMIT_S`` while ``saving``)."""
    import select

    def ended() -> bool:
        return _STATE["done"] or _STATE["generation"] != generation

    try:
        while not ended():
            if _STATE["first"] is None:
                ready, _, _ = select.select([read_fd], [], [], 0.5)
                if ready:
                    got = os.read(read_fd, 64)  # the numbers of the signals caught
                    if not got:
                        return  # the write end closed: uninstalled
                    ours = signal.SIGINT in got or signal.SIGTERM in got
                    if ours and not ended() and _STATE["first"] is None:
                        _STATE["first"] = time.monotonic()
                continue
            if _STATE["resend"]:
                _STATE["resend"] = False
                _STATE["signals"] -= 1  # the same signal, not a second one
                os.kill(os.getpid(), _STATE["signum"] or signal.SIGINT)
            limit = SAVE_LIMIT_S if _STATE["saving"] else GRACE_S
            if time.monotonic() - _STATE["first"] > limit:
                break
            time.sleep(POLL_S)
    except (OSError, ValueError):
        return
    finally:
        with contextlib.suppress(OSError):
            os.close(read_fd)  # the watchdog's end of the pipe: closed here, never reused under it
    if ended():
        return
    for fn in reversed(_ON_EXIT):
        with contextlib.suppress(BaseException):
            fn()
    with contextlib.suppress(BaseException):
        os.write(
            2,
            f"{_STATE['name']}: error: interrupted; the run did not stop within {limit:g} s of "
            "the signal and was ended there (finished files are kept)\n".encode(),
        )
    os._exit(130)


def install(name: str = "mjx-bird") -> bool:
    """Take over SIGINT and SIGTERM (see the module's note) and start the watchdog; ``name``
    starts its line. False where signals cannot be set (not the main thread)."""
    if threading.current_thread() is not threading.main_thread():
        return False
    read_fd, write_fd = os.pipe()
    os.set_blocking(write_fd, False)
    for sig in (signal.SIGINT, signal.SIGTERM):
        _PREVIOUS[sig] = signal.signal(sig, _handler)
    _PREVIOUS["wakeup"] = signal.set_wakeup_fd(write_fd, warn_on_full_buffer=False)
    _PREVIOUS["fds"] = (read_fd, write_fd)
    _PREVIOUS["unraisable"] = sys.unraisablehook
    sys.unraisablehook = _unraisable
    generation = _STATE["generation"] + 1
    _STATE.update(
        installed=True,
        first=None,
        raised=False,
        resend=False,
        signum=None,
        signals=0,
        saving=0,
        done=False,
        name=name,
        generation=generation,
    )
    _ON_EXIT.clear()
    threading.Thread(
        target=_watchdog,
        args=(read_fd, generation),
        name="mjx-bird interrupt watchdog",
        daemon=True,
    ).start()
    return True


def uninstall() -> None:
    """Give SIGINT and SIGTERM their handlers back and stop the watchdog."""
    _STATE.update(installed=False, done=True)
    wakeup = _PREVIOUS.pop("wakeup", -1)
    fds = _PREVIOUS.pop("fds", ())
    sys.unraisablehook = _PREVIOUS.pop("unraisable", None) or sys.__unraisablehook__
    with contextlib.suppress(ValueError, OSError):
        signal.set_wakeup_fd(wakeup)
    for sig, previous in _PREVIOUS.items():
        with contextlib.suppress(ValueError, TypeError):
            signal.signal(sig, previous)
    _PREVIOUS.clear()
    _ON_EXIT.clear()
    if fds:
        with contextlib.suppress(OSError):
            os.write(fds[1], b"x")  # wakes the watchdog, which sees done, closes fds[0], returns
        with contextlib.suppress(OSError):
            os.close(fds[1])


def set_name(name: str) -> None:
    _STATE["name"] = name


@contextlib.contextmanager
def saving():
    """A section that saves the work done so far: the watchdog waits for it up to
    ``SAVE_LIMIT_S`` after the signal."""
    _STATE["saving"] += 1
    try:
        yield
    finally:
        _STATE["saving"] -= 1


def call(fn, *args, **kwargs):
    """``fn(*args, **kwargs)``; once installed, in a worker thread waited on in ``POLL_S``
    steps, so that an interrupt ends the wait at once (the call runs on, abandoned)."""
    if not _STATE["installed"] or threading.current_thread() is not threading.main_thread():
        return fn(*args, **kwargs)
    box: dict = {}

    def work():
        try:
            box["value"] = fn(*args, **kwargs)
        except BaseException as e:  # handed to the caller
            box["error"] = e

    t = threading.Thread(target=work, name="mjx-bird compile", daemon=True)
    t.start()
    try:
        while t.is_alive():
            t.join(POLL_S)
    except BaseException:
        _STATE["abandoned"] += 1
        raise
    if "error" in box:
        raise box["error"]
    return box["value"]


def wait(tree):
    """Block until every array in ``tree`` is computed (in ``POLL_S`` steps once installed,
    so that an interrupt is not held until a long computation ends); returns ``tree``."""
    if not _STATE["installed"]:
        return tree
    import jax

    leaves = [x for x in jax.tree.leaves(tree) if hasattr(x, "is_ready")]
    while not all(x.is_ready() for x in leaves):
        time.sleep(POLL_S)
    return tree
