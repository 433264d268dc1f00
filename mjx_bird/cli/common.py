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


def positive(kind=float, upper=None, name="value"):
    """An argparse type: a finite ``kind`` > 0 (and <= ``upper``)."""

    def parse(text):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{name} must be a {kind.__name__}, got {text!r}"
            ) from None
        if not (v > 0 and math.isfinite(v)) or (upper is not None and v > upper):
            rng = f"(0, {upper}]" if upper is not None else "> 0"
            raise argparse.ArgumentTypeError(f"{name} must be {rng}, got {text}")
        return v

    return parse


def add_model_args(p) -> None:
    """--morphology, --frequency, --steps-per-degree (defaults: ``model.Physics``)."""
    from mjx_bird.model import Physics
    from mjx_bird.morphology import PRESETS

    p.add_argument(
        "--morphology",
        default="seagull_vehicle",
        choices=list(PRESETS),
        help="vehicle preset (default: %(default)s, 2.2 m span, 1.0 kg)",
    )
    p.add_argument(
        "--frequency",
        type=positive(float, 20.0, "--frequency"),
        default=default_of(Physics, "flap_frequency_hz"),
        help="flapping frequency, Hz (default %(default)s, the paper's)",
    )
    p.add_argument(
        "--steps-per-degree",
        type=positive(int, 64, "--steps-per-degree"),
        default=default_of(Physics, "steps_per_degree"),
        help="physics steps per degree of wingbeat (default %(default)s: dt = 1.85 ms at 1.5 Hz)",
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

    physics = model.Physics(
        flap_frequency_hz=args.frequency, steps_per_degree=int(args.steps_per_degree)
    )
    return model.build(preset(args.morphology), physics)
