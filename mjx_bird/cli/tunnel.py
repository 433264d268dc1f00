"""``mjx-bird tunnel``: the trunk held in a uniform stream, the wings moved kinematically, the
aerodynamic forces measured (``runs.tunnel``). The one command whose motion is prescribed: it
writes forces, never a flight record."""

from __future__ import annotations

import json
import sys

from mjx_bird.cli.common import add_aero_arg, add_out_args, finite, positive


def add_arguments(p) -> None:
    p.add_argument(
        "--speed",
        type=positive(float, 30.0, "--speed"),
        required=True,
        help="stream speed, m/s (0, 30]",
    )
    p.add_argument(
        "--alpha",
        type=finite("--alpha", -30.0, 30.0),
        default=0.0,
        help="trunk's nose-up attitude against the stream, deg [-30, 30] (default 0; the wings sit "
        "4 deg more nose-up)",
    )
    p.add_argument(
        "--frequency",
        type=positive(float, 20.0, "--frequency"),
        required=True,
        help="wingbeat frequency, Hz (0, 20]",
    )
    p.add_argument(
        "--amplitude",
        type=finite("--amplitude", 0.0, 60.0),
        default=0.0,
        help="both shoulders' dihedral flap a(t) = A sin(2 pi f t), deg [0, 60] (default 0: held)",
    )
    p.add_argument(
        "--kinematics",
        default=None,
        metavar="FILE.csv",
        help="joint-angle history instead of the flap: header time_s and joint names (rad)",
    )
    p.add_argument(
        "--cycles",
        type=positive(int, 50, "--cycles"),
        default=3,
        help="wingbeats (default 3, at most 50)",
    )
    add_aero_arg(p)
    p.add_argument(
        "--inviscid",
        action="store_true",
        help="with --aero unsteady: attached, inviscid flow (no separation, no profile or body "
        "drag), what a vortex-lattice solver sees",
    )
    p.add_argument(
        "--steps-per-degree",
        type=positive(int, 64, "--steps-per-degree"),
        default=1,
        help="time steps per degree of wingbeat (default 1)",
    )
    add_out_args(p, "runs/tunnel")


def run(args) -> int:
    from mjx_bird.io import writers
    from mjx_bird.io.runfolder import RunFolder
    from mjx_bird.physics import model
    from mjx_bird.runs import tunnel

    if args.inviscid and args.aero != "unsteady":
        raise ValueError("--inviscid needs --aero unsteady (the paper's model has no such terms)")
    kin = tunnel.load_kinematics(args.kinematics) if args.kinematics else None
    folder = RunFolder(args.out, "tunnel", overwrite=args.overwrite)
    physics = model.Physics(
        flap_frequency_hz=args.frequency,
        steps_per_degree=int(args.steps_per_degree),
        aero=args.aero,
    )
    bird = model.build(physics=physics).bird
    print(
        f"mjx-bird tunnel: {args.cycles} cycles at {args.frequency:g} Hz, {args.speed:g} m/s, "
        f"alpha {args.alpha:g} deg, {args.aero} model (prescribed motion, no flight)...",
        file=sys.stderr,
    )
    res = tunnel.run(
        bird,
        args.speed,
        args.alpha,
        args.frequency,
        args.amplitude,
        args.cycles,
        kin,
        args.inviscid,
    )
    header, rows = tunnel.force_rows(res)
    writers.write_rows(folder.file("forces.csv"), header, rows)
    summary = {
        "prescribed_motion": True,
        "note": "wind tunnel: the trunk is held and the joints follow the given kinematics; the "
        "forces are the aerodynamic model's, no dynamics were integrated and this is not a flight",
        "aero": args.aero,
        "inviscid": bool(args.inviscid),
        "speed_m_s": args.speed,
        "alpha_deg": args.alpha,
        "frequency_hz": args.frequency,
        "amplitude_deg": None if kin is not None else args.amplitude,
        "kinematics": args.kinematics,
        "cycles": args.cycles,
        "dt_s": bird.dt,
        "parts": list(res["parts"]),
        **res["summary"],
    }
    folder.finish(summary)
    print(json.dumps(res["summary"], indent=2))
    print(f"wrote {args.out}/")
    return 0
