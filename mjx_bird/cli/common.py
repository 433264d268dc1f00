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
import re


class CliError(ValueError):
    """Bad input: reported as one line, exit code 2."""


#: How a number on the command line may be spelt: decimal digits (an integer), or decimal
#: notation with a point and an exponent (a float); no ``1_000``, no hex.
_INT = re.compile(r"\s*[+-]?\d+\s*")
_FLOAT = re.compile(
    r"\s*[+-]?(?:(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?|nan|inf|infinity)\s*", re.I
)


def _parse(kind, text: str):
    """``kind(text)`` (int or float), refusing what Python accepts but a user does not mean
    (``1_000``, ``0x10``); ValueError otherwise."""
    if not isinstance(text, str):
        return kind(text)
    if not (_INT if kind is int else _FLOAT).fullmatch(text):
        raise ValueError(text)
    return kind(text)


def number(kind=float, name: str = "value"):
    """An argparse type: an int, or a finite float, strictly spelt (no range: the command
    checks it)."""

    def parse(text):
        try:
            v = _parse(kind, text)
        except (ValueError, OverflowError):
            raise argparse.ArgumentTypeError(
                f"{name} must be {'an integer' if kind is int else 'a number'}, got {text!r}"
            ) from None
        if kind is float and not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"{name} must be a finite number, got {text}")
        return v

    return parse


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


def opt(*flags: str, **kwargs) -> tuple[tuple[str, ...], dict]:
    """An entry of an options table (``add_options``): ``add_argument``'s flags and keywords."""
    return flags, kwargs


def add_options(parser, table) -> None:
    """Add a subcommand's options from a declarative table, in order: each entry an ``opt``, or a
    callable that adds a shared group of options to the parser (``add_out_args`` with its
    arguments bound, say)."""
    for entry in table:
        if callable(entry):
            entry(parser)
            continue
        flags, kwargs = entry
        parser.add_argument(*flags, **kwargs)


def positive(kind=float, upper=None, name="value", lower=None):
    """An argparse type: a finite ``kind`` > 0 (and >= ``lower``, <= ``upper``)."""

    def parse(text):
        try:
            v = _parse(kind, text)
        except (ValueError, OverflowError):
            raise argparse.ArgumentTypeError(
                f"{name} must be a{'n integer' if kind is int else ' number'}, got {text!r}"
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
        v = _parse(int, text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--seed must be an integer, got {text!r}") from None
    if not 0 <= v <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"--seed must be in [0, {MAX_SEED}], got {text}")
    return v


def finite(name="value", lower=None, upper=None):
    """An argparse type: a finite float in [``lower``, ``upper``] (either end optional)."""

    def parse(text):
        try:
            v = _parse(float, text)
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
    from mjx_bird.runs.flight import MAX_SECONDS, MIN_SECONDS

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
    """The ``mjcf.Physics`` of the --morphology preset's frequency (which sets the physics step;
    --frequency commands the wingbeat, ``wingbeat_frequency``) and --steps-per-degree (nothing
    compiled)."""
    from mjx_bird import presets

    aero = getattr(args, "aero", "paper")
    return presets.physics(args.morphology, aero, steps_per_degree=int(args.steps_per_degree))


def frequency_range(args) -> tuple[float, float]:
    """``model.frequency_range`` (Hz) of the --morphology preset, from its planform: nothing
    is compiled."""
    from mjx_bird.physics import model
    from mjx_bird.physics.morphology import preset

    return model.frequency_range(None, preset(args.morphology))


def wingbeat_frequency(args) -> float | None:
    """--frequency (Hz, None if not given), refused (CliError, one line) outside the vehicle's
    range ``frequency_range``."""
    from mjx_bird.physics.morphology import preset

    f = getattr(args, "frequency", None)
    if f is None:
        return None
    lo, hi = frequency_range(args)
    morph = preset(args.morphology)
    if not lo <= f <= hi:
        raise CliError(
            f"--frequency must be in [{lo:.2f}, {hi:.2f}] Hz for {args.morphology} (0.7 x "
            f"Pennycuick's Eq. (1) to a quarter of the {morph.servo_frequency_hz:g} Hz servo "
            f"bandwidth), got {f:g}"
        )
    return f


def preset_gains(args):
    """The guidance gains of the --morphology preset (``presets.FLIGHT``); with
    --vary-frequency, its frequency law on (``guidance.FREQUENCY_LAW_GAIN``) over the vehicle's
    ``model.frequency_range``."""
    from mjx_bird import presets
    from mjx_bird.cosine.guidance import FREQUENCY_LAW_GAIN

    g = presets.gains(args.morphology, getattr(args, "aero", "paper"))
    if getattr(args, "vary_frequency", False):
        lo, hi = frequency_range(args)
        g = g.replace(k_f=FREQUENCY_LAW_GAIN, f_min=lo, f_max=hi)
    return g


def add_frequency_law_arg(p) -> None:
    """--vary-frequency: the guidance chooses the wingbeat frequency (``guidance.frequency_command``)."""
    p.add_argument(
        "--vary-frequency",
        action="store_true",
        help="the guidance varies the wingbeat frequency once a wingbeat (from --frequency or the "
        "preset's), taking up the energy demand Delta's clip leaves unmet, within the range allowed to "
        "--frequency (mjx_bird.cosine.guidance.frequency_command)",
    )


def plan_flight(cmd: str, args, seconds: float) -> dict:
    """Refuse a flight whose record would not fit the memory bound (unless --force) and print
    its size and a rough wall time when it is long."""
    import sys

    from mjx_bird.runs import flight

    est = flight.plan(physics(args), seconds, force=bool(getattr(args, "force", False)))
    if est["wall_s"] > 120 or est["record_bytes"] > 2**28:
        print(
            f"mjx-bird {cmd}: {seconds:g} s = {est['steps']:,} steps, record "
            f"~{est['record_bytes'] / 2**20:,.0f} MiB in memory, roughly "
            f"{est['wall_s'] / 60:,.0f} min on one core",
            file=sys.stderr,
        )
    return est


def add_aero_arg(p, default: str | None = "paper", note: str = "default") -> None:
    """--aero: the aerodynamic model (``mjcf.AERO_MODELS``); ``default`` None: the command picks
    it when not given (``note`` says how)."""
    from mjx_bird.physics.mjcf import AERO_MODELS

    p.add_argument(
        "--aero",
        choices=list(AERO_MODELS),
        default=default,
        help=f"aerodynamic model: 'paper' (the paper's quasi-steady flat plates, Eqs. 6-12; {note}) "
        "or 'unsteady' (finite-span strips with circulation lag, added mass, dynamic "
        "stall, profile and body drag; docs/results/aero)",
    )


def add_model_args(p) -> None:
    """--morphology, --aero, --frequency, --steps-per-degree (defaults: ``mjcf.Physics``)."""
    from mjx_bird.physics.mjcf import Physics
    from mjx_bird.presets import FLIGHT, FLYING_PRESETS

    p.add_argument(
        "--morphology",
        default="seagull_vehicle",
        choices=list(FLYING_PRESETS),
        help="vehicle preset (default: %(default)s, 2.2 m span, 1.0 kg); only presets that fly "
        "(see mjx-bird info); each flies with its own frequency and guidance gains",
    )
    add_aero_arg(p)
    own = ", ".join(f"{n} {FLIGHT[n].flap_frequency_hz:g} Hz" for n in FLYING_PRESETS)
    p.add_argument(
        "--frequency",
        type=positive(float, 20.0, "--frequency"),
        default=None,
        help=f"wingbeat frequency, Hz, commanded from release (default: the preset's, {own}, "
        "which also sets the physics step, kept at any --frequency); allowed from 0.7 x "
        "Pennycuick's Eq. (1) frequency to a quarter of the servo bandwidth (seagull_vehicle "
        "1.18-2.0 Hz; mjx_bird.physics.model.frequency_range)",
    )
    p.add_argument(
        "--steps-per-degree",
        type=positive(int, 64, "--steps-per-degree"),
        default=default_of(Physics, "steps_per_degree"),
        help="physics steps per degree of wingbeat at the preset's frequency (default "
        "%(default)s: dt = 1.85 ms at 1.5 Hz, 0.83 ms at 3.33 Hz)",
    )


def add_eq5_arg(p, help: str) -> None:
    from mjx_bird.cosine.guidance import controller

    p.add_argument(
        "--eq5", choices=["range", "printed"], default=default_of(controller, "eq5"), help=help
    )


def build_model(args):
    """The compiled model of --morphology and --steps-per-degree (at the preset's frequency)."""
    from mjx_bird.physics import model
    from mjx_bird.physics.morphology import preset

    return model.build(preset(args.morphology), physics(args))


def crashed(e, out: str):
    """The one line of a flight that crashed (``sim.SimulationCrashed``, exit code 5): when,
    where, why, and where its record up to the crash was written."""
    from mjx_bird.physics.sim import SimulationCrashed

    saved = (
        f"; the flight up to it is in {out}/ (summary.json crashed: true)"
        if e.records is not None
        else ""
    )
    return SimulationCrashed(f"{e}{saved}", None, e.time, e.place, e.reason)


def interrupted(e, out: str) -> KeyboardInterrupt:
    """The one line of an interrupted flight: how far it got and whether it was saved."""
    if e.records is None:
        return KeyboardInterrupt(f"{e}; nothing was simulated, nothing written")
    return KeyboardInterrupt(f"{e}; partial record written to {out}/ (summary.json partial: true)")


# ----------------------------------------------------------------------------------------------
# The air: --wind, --gust, --turbulence, --wind-seed, --air FILE.json (``wind.AirSpec``)
# ----------------------------------------------------------------------------------------------


def _wind_vector(text):
    from mjx_bird.physics.wind import MAX_WIND

    parts = text.split(",")
    try:
        v = tuple(_parse(float, p) for p in parts)
    except ValueError:
        v = ()
    if len(v) != 3 or not all(math.isfinite(x) and abs(x) <= MAX_WIND for x in v):
        raise argparse.ArgumentTypeError(
            f"--wind must be VX,VY,VZ, each in [-{MAX_WIND:g}, {MAX_WIND:g}] m/s, got {text!r}"
        )
    return v


_GUST_FORM = "U,H,START[,DX,DY,DZ] (START t=SECONDS or x=|y=|z=METRES)"


def _gust(text):
    """--gust U,H,START[,DX,DY,DZ] -> wind.GustSpec: amplitude U (m/s), gradient distance H (m),
    START ``t=30`` (a gust in time, from 30 s, penetrated at the cruise speed) or ``x=120``
    (fixed in space, starting at the plane x = 120 m, penetrated along +x; also y=, z=), and the
    direction of the gust velocity (default 0,0,1: up)."""
    from mjx_bird.physics.wind import GustSpec

    parts = [p.strip() for p in text.split(",")]
    if len(parts) not in (3, 6):
        raise argparse.ArgumentTypeError(f"--gust must be {_GUST_FORM}, got {text!r}")
    try:
        u, h = _parse(float, parts[0]), _parse(float, parts[1])
        direction = tuple(_parse(float, p) for p in parts[3:]) or (0.0, 0.0, 1.0)
        key, _, value = parts[2].rpartition("=")
        start = _parse(float, value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--gust must be {_GUST_FORM}, got {text!r}") from None
    if key in ("", "t"):
        spec = GustSpec(u, h, direction, start_time=start)
    elif key in ("x", "y", "z"):
        normal = tuple(float(key == a) for a in "xyz")
        spec = GustSpec(
            u, h, direction, None, front_point=tuple(start * n for n in normal), front_normal=normal
        )
    else:
        raise argparse.ArgumentTypeError(f"--gust START must be t=, x=, y= or z=, got {parts[2]!r}")
    try:
        return spec.validate("--gust")
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def _onset(text):
    from mjx_bird.physics.wind import MAX_TIME

    try:
        v = tuple(_parse(float, p) for p in text.split(","))
    except ValueError:
        v = ()
    if len(v) not in (1, 2) or not all(math.isfinite(x) and 0 <= x <= MAX_TIME for x in v):
        raise argparse.ArgumentTypeError(
            f"--wind-onset must be T0[,RAMP], each in [0, {MAX_TIME:g}] s, got {text!r}"
        )
    return (v[0], v[1] if len(v) == 2 else 0.0)


def add_air_args(p) -> None:
    """--wind, --gust, --turbulence, --wind-seed, --air: the air the vehicle flies in (default
    still air). Ranges: ``mjx_bird.physics.wind``."""
    from mjx_bird.physics import wind

    g = p.add_argument_group("air (default still air; mjx_bird.physics.wind)")
    g.add_argument(
        "--wind",
        type=_wind_vector,
        metavar="VX,VY,VZ",
        help=f"steady wind, m/s, world frame, each in [-{wind.MAX_WIND:g}, {wind.MAX_WIND:g}]",
    )
    g.add_argument(
        "--gust",
        type=_gust,
        action="append",
        metavar="U,H,START[,DX,DY,DZ]",
        help="a 1-cosine gust v = U/2 (1 - cos(pi s/H)), 0 <= s <= 2H (s the distance "
        f"penetrated): peak U in [-{wind.MAX_GUST:g}, {wind.MAX_GUST:g}] m/s, gradient distance H "
        f"in [{wind.GUST_H_RANGE[0]:g}, {wind.GUST_H_RANGE[1]:g}] m, START t=SECONDS (penetrated "
        f"at {wind.CRUISE_SPEED:g} m/s from then) or x=|y=|z=METRES (a front fixed in space, "
        "penetrated along +axis), direction of the gust velocity (default 0,0,1); repeatable",
    )
    g.add_argument(
        "--turbulence",
        choices=list(wind.W20_KNOTS),
        help="Dryden turbulence, MIL-F-8785C low altitude at the perch height (a frozen field)",
    )
    g.add_argument(
        "--wind-seed",
        type=seed_arg,
        default=0,
        help=f"seed of the turbulence, in [0, {MAX_SEED}] (default %(default)s)",
    )
    g.add_argument(
        "--wind-onset",
        type=_onset,
        metavar="T0[,RAMP]",
        help="the steady wind and the turbulence begin at T0 s, ramped in (1 - cosine) over RAMP "
        f"s (default 0: from release); each in [0, {wind.MAX_TIME:g}]",
    )
    g.add_argument(
        "--air",
        metavar="FILE.json",
        help='the air as JSON: {"steady": [vx, vy, vz], "gusts": [{"amplitude", '
        '"gradient_distance", "direction", "start_time", "speed" | "front_point", '
        '"front_normal"}], "turbulence": {"intensity", "seed", "altitude", "n_shells" | '
        '"sigma", "scale"}, "onset", "ramp"}; not with the flags above',
    )


def read_json(path: str, what: str):
    """The JSON value of the ``what`` file at ``path``: FileNotFoundError or CliError (exit 2,
    one line) if it is missing or not JSON."""
    from mjx_bird.io import readers

    return readers.read_json(path, what)


def air_spec(args, altitude: float):
    """The ``wind.AirSpec`` of the air options (None: still air); ValueError (exit 2) on a bad
    file or value. ``altitude`` (m): where the turbulence scales are taken."""

    from mjx_bird.physics.wind import AirSpec, TurbulenceSpec

    flags = [f for f in ("wind", "gust", "turbulence", "wind_onset") if getattr(args, f, None)]
    if getattr(args, "air", None):
        if flags:
            names = ", ".join("--" + f.replace("_", "-") for f in flags)
            raise CliError(f"--air cannot be combined with {names}")
        from mjx_bird.io.readers import reject_booleans

        d = read_json(args.air, "air")
        reject_booleans(d, args.air)
        try:
            spec = AirSpec.from_dict(d)
        except (TypeError, ValueError) as e:
            raise CliError(f"{args.air}: {e}") from None
        return None if spec.still else spec
    if not flags:
        return None
    turb = None
    if args.turbulence:
        turb = TurbulenceSpec(args.turbulence, seed=args.wind_seed, altitude=altitude)
    onset, ramp = args.wind_onset or (0.0, 0.0)
    spec = AirSpec(args.wind or (0.0, 0.0, 0.0), tuple(args.gust or ()), turb, onset, ramp)
    spec = spec.validate()
    return None if spec.still else spec
