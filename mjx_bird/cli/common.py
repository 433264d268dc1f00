"""Options shared by several subcommands, and flags whose defaults come from the code they set.

``default_of(owner, name)`` reads a default from a config dataclass field or a function's
keyword parameter, so each default (and its unit, in the field's comment or the help text)
is written once; help texts show it through argparse's ``%(default)s``.
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import math


class CliError(ValueError):
    """Bad input: reported as one line, exit code 2."""


def default_of(owner, name: str):
    """The default of field ``name`` of a dataclass, or of parameter ``name`` of a function."""
    if dataclasses.is_dataclass(owner):
        for f in dataclasses.fields(owner):
            if f.name == name:
                if f.default is not dataclasses.MISSING:
                    return f.default
                return f.default_factory()
        raise KeyError(f"{owner.__name__} has no field {name!r}")
    p = inspect.signature(owner).parameters[name]
    if p.default is inspect.Parameter.empty:
        raise KeyError(f"{owner.__name__}({name}) has no default")
    return p.default


def positive(kind=float, upper=None, name="value", lower=None):
    """An argparse type: a finite ``kind`` > 0 (and >= ``lower``, <= ``upper``)."""

    def parse(text):
        try:
            v = kind(text)
        except (ValueError, OverflowError):
            raise argparse.ArgumentTypeError(
                f"{name} must be a {kind.__name__}, got {text!r}"
            ) from None
        low_ok = v > 0 if lower is None else v >= lower
        if not (low_ok and math.isfinite(v)) or (upper is not None and v > upper):
            lo = "(0" if lower is None else f"[{lower:g}"
            hi = f"{upper:g}]" if upper is not None else "inf)"
            raise argparse.ArgumentTypeError(f"{name} must be in {lo}, {hi}, got {text}")
        return v

    return parse


#: Seeds are unsigned 32-bit integers (jax.random.key and NumPy both take them).
MAX_SEED = 2**32 - 1


def seed_arg(text):
    """An argparse type: an integer seed in [0, 2**32 - 1]."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--seed must be an integer, got {text!r}") from None
    if not 0 <= v <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"--seed must be in [0, {MAX_SEED}], got {text}")
    return v


def finite(name="value", lower=None, upper=None):
    """An argparse type: a finite float in [``lower``, ``upper``] (either end optional)."""

    def parse(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if (
            not math.isfinite(v)
            or (lower is not None and v < lower)
            or (upper is not None and v > upper)
        ):
            lo = "-inf" if lower is None else f"{lower:g}"
            hi = "inf" if upper is None else f"{upper:g}"
            rng = f"[{lo}, {hi}]"
            raise argparse.ArgumentTypeError(f"{name} must be a finite number in {rng}, got {text}")
        return v

    return parse


def add_out_args(p, default: str | None, what: str = "output folder") -> None:
    """--out and --overwrite: a folder holding a different run is refused without --overwrite."""
    p.add_argument(
        "--out",
        default=default,
        help=f"{what} (default {default or 'see above'}); a folder of a different run is refused",
    )
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the files of a different run in --out (only files a run wrote there)",
    )


def add_seconds_arg(p, default, help: str) -> None:
    from mjx_bird.flight import MAX_SECONDS, MIN_SECONDS

    p.add_argument(
        "--seconds",
        type=positive(float, MAX_SECONDS, "--seconds", lower=MIN_SECONDS),
        default=default,
        help=help,
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="run a flight whose record exceeds the memory bound (flight.MAX_RECORD_BYTES)",
    )


def physics(args):
    """The ``model.Physics`` of --frequency (default: the --morphology preset's) and
    --steps-per-degree (nothing compiled)."""
    from mjx_bird import model
    from mjx_bird.morphology import preset_flight

    f = args.frequency
    if f is None:
        f = preset_flight(args.morphology).flap_frequency_hz
    return model.Physics(flap_frequency_hz=f, steps_per_degree=int(args.steps_per_degree))


def preset_gains(args):
    """The guidance gains of the --morphology preset (``morphology.FLIGHT``)."""
    from mjx_bird.cosine.guidance import preset_gains

    return preset_gains(args.morphology)


def plan_flight(cmd: str, args, seconds: float) -> dict:
    """Refuse a flight whose record would not fit the memory bound (unless --force) and print
    its size and a rough wall time when it is long."""
    import sys

    from mjx_bird import flight

    est = flight.plan(physics(args), seconds, force=bool(getattr(args, "force", False)))
    if est["wall_s"] > 120 or est["record_bytes"] > 2**28:
        print(
            f"mjx-bird {cmd}: {seconds:g} s = {est['steps']:,} steps, record "
            f"~{est['record_bytes'] / 2**20:,.0f} MiB in memory, roughly "
            f"{est['wall_s'] / 60:,.0f} min on one core",
            file=sys.stderr,
        )
    return est


def add_model_args(p) -> None:
    """--morphology, --frequency, --steps-per-degree (defaults: ``model.Physics``)."""
    from mjx_bird.model import Physics
    from mjx_bird.morphology import FLIGHT, FLYING_PRESETS

    p.add_argument(
        "--morphology",
        default="seagull_vehicle",
        choices=list(FLYING_PRESETS),
        help="vehicle preset (default: %(default)s, 2.2 m span, 1.0 kg); only presets that fly "
        "(see mjx-bird info); each flies with its own frequency and guidance gains",
    )
    own = ", ".join(f"{n} {FLIGHT[n].flap_frequency_hz:g} Hz" for n in FLYING_PRESETS)
    p.add_argument(
        "--frequency",
        type=positive(float, 20.0, "--frequency"),
        default=None,
        help=f"flapping frequency, Hz (default: the preset's, {own}; "
        f"{default_of(Physics, 'flap_frequency_hz'):g} Hz is the paper's)",
    )
    p.add_argument(
        "--steps-per-degree",
        type=positive(int, 64, "--steps-per-degree"),
        default=default_of(Physics, "steps_per_degree"),
        help="physics steps per degree of wingbeat (default %(default)s: dt = 1.85 ms at 1.5 Hz, "
        "0.83 ms at 3.33 Hz)",
    )


def add_eq5_arg(p, help: str) -> None:
    from mjx_bird.cosine.guidance import controller

    p.add_argument(
        "--eq5", choices=["range", "printed"], default=default_of(controller, "eq5"), help=help
    )


def build_model(args):
    """The compiled model of --morphology, --frequency, --steps-per-degree."""
    from mjx_bird import model
    from mjx_bird.morphology import preset

    return model.build(preset(args.morphology), physics(args))


def interrupted(e, out: str) -> KeyboardInterrupt:
    """The one line of an interrupted flight: how far it got and whether it was saved."""
    if e.records is None:
        return KeyboardInterrupt(f"{e}; nothing was simulated, nothing written")
    return KeyboardInterrupt(f"{e}; partial record written to {out}/ (summary.json partial: true)")
