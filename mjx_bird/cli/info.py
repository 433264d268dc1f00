"""``mjx-bird info``: the vehicle's mass, span, area, Eq. (1) frequency and its 15 joints."""

from __future__ import annotations

import json

from mjx_bird.cli.common import add_model_args, build_model, wingbeat_frequency


def add_arguments(p) -> None:
    add_model_args(p)
    p.add_argument("--json", action="store_true", help="print JSON")


def run(args) -> int:
    from mjx_bird.physics import model
    from mjx_bird.presets import FLIGHT

    f = wingbeat_frequency(args)
    c = build_model(args)
    d = model.describe(c)
    d["wingbeat_frequency_hz"] = d["flap_frequency_hz"] if f is None else f
    d["presets"] = {
        name: {"flies": f.flies, "flap_frequency_hz": f.flap_frequency_hz, "note": f.note}
        for name, f in FLIGHT.items()
    }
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
        f"({d['steps_per_degree']} step/deg); commanded from "
        f"{d['frequency_range_hz'][0]:.2f} to {d['frequency_range_hz'][1]:.2f} Hz (--frequency: "
        f"{d['wingbeat_frequency_hz']:.3f} Hz, the step unchanged)"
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
    print("  presets (--morphology offers only those that fly):")
    for name, p in d["presets"].items():
        flies = f"flies at {p['flap_frequency_hz']:g} Hz" if p["flies"] else "does not fly"
        print(f"    {name:16s} {flies}: {p['note']}")
    return 0
