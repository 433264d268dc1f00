"""``mjx-bird``: command-line interface. Each subcommand builds a config, runs and writes results.

Exit code 0 on success; on bad input a one-line reason on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys


class CliError(Exception):
    """Bad input: reported as one line, exit code 2."""


def _positive(kind=float, upper=None, name="value"):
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


def _add_model_args(p):
    p.add_argument(
        "--morphology",
        default="seagull_vehicle",
        choices=["seagull_vehicle", "herring_gull"],
        help="vehicle preset (default: seagull_vehicle, 2.2 m span, 1.0 kg)",
    )
    p.add_argument(
        "--frequency",
        type=_positive(float, 20.0, "--frequency"),
        default=1.5,
        help="flapping frequency, Hz (default 1.5, the paper's)",
    )
    p.add_argument(
        "--steps-per-degree",
        type=_positive(int, 64, "--steps-per-degree"),
        default=1,
        help="physics steps per degree of wingbeat (default 1: dt = 1.85 ms at 1.5 Hz)",
    )


def _build(args):
    from mjx_bird import model
    from mjx_bird.morphology import preset

    physics = model.Physics(
        flap_frequency_hz=args.frequency, steps_per_degree=int(args.steps_per_degree)
    )
    return model.build(preset(args.morphology), physics)


def cmd_info(args) -> int:
    from mjx_bird import model

    c = _build(args)
    d = model.describe(c)
    if args.json:
        print(json.dumps(d, indent=2))
        return 0
    print(f"mjx_bird vehicle '{c.bird.morph.name}'")
    print(f"  mass            {d['mass_kg']:.3f} kg")
    print(f"  span            {d['span_m']:.3f} m")
    print(f"  wing area       {d['wing_area_m2']:.4f} m^2")
    print(f"  aspect ratio    {d['aspect_ratio']:.2f}")
    print(f"  wing loading    {d['wing_loading_N_per_m2']:.2f} N/m^2")
    print(
        f"  Pennycuick f    {d['pennycuick_frequency_hz']:.3f} Hz (Eq. 1, from the compiled model)"
    )
    print(
        f"  flapping f      {d['flap_frequency_hz']:.3f} Hz, dt = {d['timestep_s'] * 1e3:.4f} ms "
        f"({d['steps_per_degree']} step/deg)"
    )
    print(f"  nq {d['nq']}, nv {d['nv']}, actuators {d['nu']}")
    print("  joints (paper numbering, Table 2):")
    print(
        f"    {'#':>2} {'name':16s} {'u_min':>8s} {'u_max':>8s} {'kp':>8s} {'kd':>7s} {'tau_max':>7s}"
    )
    for j in d["joints"]:
        print(
            f"    {j['number']:2d} {j['name']:16s} {j['u_min_deg']:7.1f}° {j['u_max_deg']:7.1f}° "
            f"{j['kp_Nm_per_rad']:8.3f} {j['kd_Nms_per_rad']:7.4f} {j['torque_limit_Nm']:7.2f}"
        )
    print("    (kp N m/rad, kd N m s/rad, tau_max N m)")
    return 0


def cmd_fly(args) -> int:
    from mjx_bird import flight

    c = _build(args)
    print(
        f"mjx-bird fly: {args.seconds:g} s from rest at the perch "
        f"({c.bird.morph.perch_height:g} m); compiling the MJX step first (~10-20 s)...",
        file=sys.stderr,
    )
    _, summary = flight.fly(
        c.bird, args.seconds, eq5=args.eq5, out_dir=args.out, progress=not args.quiet
    )
    f = summary["flight"]
    print(json.dumps({k: f[k] for k in f if k != "joint_limits"}, indent=2))
    print(
        f"joint limits: max excursion {f['joint_limits']['max_violation_deg']:.2f} deg "
        f"({f['joint_limits']['worst_joint']}), inside mechanical stops: "
        f"{f['joint_limits']['inside_mechanical_stops']}"
    )
    print(f"wall {summary['wall_time_s']:.1f} s; wrote {args.out}/")
    return 0


def _subcommands():
    return {
        "info": (cmd_info, "print the vehicle: mass, span, area, Eq. (1) frequency, the 15 joints"),
        "fly": (cmd_fly, "free flight from rest at the perch (Figs. 12-14, 18a)"),
    }


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mjx-bird",
        description="15-DOF flexible-wing seagull-like vehicle in MuJoCo MJX (SI units).",
    )
    sub = parser.add_subparsers(dest="cmd", required=True)

    p = sub.add_parser("info", help=_subcommands()["info"][1])
    _add_model_args(p)
    p.add_argument("--json", action="store_true", help="print JSON")

    p = sub.add_parser("fly", help=_subcommands()["fly"][1])
    _add_model_args(p)
    p.add_argument(
        "--seconds",
        type=_positive(float, 3600.0, "--seconds"),
        default=60.0,
        help="simulated time, s (default 60)",
    )
    p.add_argument(
        "--eq5",
        choices=["range", "printed"],
        default="range",
        help="Eq. (5) variant: 'range' (range-preserving, default) or 'printed'",
    )
    p.add_argument("--out", default="runs/fly", help="output folder (default runs/fly)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")

    for name, (_, helptext, add) in _plugins().items():
        p = sub.add_parser(name, help=helptext)
        add(p)
    return parser


#: Subcommands implemented in other modules: name -> (module, help). Each module provides
#: ``add_arguments(parser)`` and ``main(args) -> int``.
_PLUGIN_MODULES = {
    "track": (
        "mjx_bird.tracking_cli",
        "fly a 3D way-point path with the cosine generator (Tables 4-6)",
    ),
    "ga": ("mjx_bird.ga.runner", "the GA of Algorithm 5.1 against the cosine generator"),
    "render": ("mjx_bird.render_cli", "contact sheet, video and plots of a recorded flight"),
    "bench": ("mjx_bird.bench", "benchmarks: C MuJoCo vs batched MJX, GA projection, gradients"),
    "optimize": ("mjx_bird.grad", "gradient-based wingbeat optimisation vs GA and CMA-ES"),
}


def _plugins():
    """name -> (main, help, add_arguments) of the plugin subcommands."""
    import importlib

    out = {}
    for name, (module, helptext) in _PLUGIN_MODULES.items():
        mod = importlib.import_module(module)
        out[name] = (mod.main, helptext, mod.add_arguments)
    return out


def main(argv=None) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    from mjx_bird import parallel

    parallel.use_all_cores(quiet=True)  # one CPU device per core, if JAX has not started
    parser = build_parser()
    args = parser.parse_args(argv)
    handlers = {k: v[0] for k, v in _subcommands().items()}
    handlers.update({k: v[0] for k, v in _plugins().items()})
    try:
        return int(handlers[args.cmd](args) or 0)
    except (CliError, ValueError, FileNotFoundError) as e:
        print(f"mjx-bird {args.cmd}: error: {e}", file=sys.stderr)
        return 2
    except Exception as e:  # a diverged simulation and similar: one line, non-zero
        from mjx_bird.sim import SimulationDiverged

        if isinstance(e, SimulationDiverged):
            print(f"mjx-bird {args.cmd}: {e}", file=sys.stderr)
            return 3
        raise


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
