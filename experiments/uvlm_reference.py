"""Independent-solver reference data: PteraSoftware's unsteady ring VLM on mjx_bird's wing.

Runs PteraSoftware (open-source unsteady ring vortex-lattice solver, PyPI ``pterasoftware``
5.x) on the vehicle's own wing in "wind tunnel" cases (trunk held fixed in a uniform stream,
both wings flapping kinematically about their shoulder hinges) and writes the per-step loads
as small CSV files, so mjx_bird's tests can compare its aerodynamic model with them without
running PteraSoftware.

How to run (PteraSoftware is never a runtime dependency of mjx_bird; this script does NOT
import mjx_bird, which needs JAX/MuJoCo):

    pip install -e ".[validation]"                 # or a separate venv:
    python3 -m venv /work/venvs/ptera && /work/venvs/ptera/bin/pip install "pterasoftware>=5"
    /work/venvs/ptera/bin/python experiments/uvlm_reference.py --out mjx_bird/data/uvlm

``--cases quick`` runs one flapping case (the corner alpha 5, f 2, A 30, U 8) and the steady
cases only; ``--convergence`` adds a run of one case with panels and time steps doubled.
``--skip-existing`` keeps every case whose CSV and cases.json entry are already in ``--out``
(and the convergence check if cases.json has one) and merges the new ones into cases.json;
``--no-steady`` keeps steady.json. Every file is written to a temporary name and renamed, so
an interrupted run leaves no half-written file.

What it writes in ``--out``:

- ``a{alpha}_f{f}_A{A}_U{U}.csv`` per tunnel case, one row per time step of the whole run:
  ``time_s, phase_deg, dihedral_deg, lift_N, thrust_N, side_N`` (totals over both wings and
  the carry-through panel; lift perpendicular to the stream, up positive; thrust along the
  flight direction, i.e. against the stream, positive forward; side along the body's +y
  (left) axis).
- ``cases.json``: settings of every case and its last-cycle summary (mean lift, lift
  amplitude, phase of peak lift, mean thrust, reduced frequency), plus the convergence check.
- ``steady.json``: steady (non-flapping) vehicle wing at alpha 0/5 deg (CL, CL_alpha, CDi,
  span efficiency), the variant with a gap instead of the carry-through panel, and a planar
  elliptic AR 8 wing as PteraSoftware's own span-efficiency check.

Geometry (SI; mjx_bird body frame x forward, y left, z up). Source:
``mjx_bird/physics/morphology.py`` (Morphology defaults: shoulder_y, shoulder_z, wing_incidence,
seg_length, seg_chord) and ``mjx_bird/physics/model.py`` (``_wing_xml``: the upper-arm body
carries the incidence rotation and the shoulder joints sit in that pitched frame, so the
dihedral hinge axis is the wing's chord (x) direction through the shoulder point; quarter-chord
line at x = 0 in the link frames).
PteraSoftware's geometry axes are x aft, y right, z up: x_G = -x_b, y_G = -y_b, z_G = z_b.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from pathlib import Path

import numpy as np

# --- mjx_bird geometry (mjx_bird/physics/morphology.py defaults, mjx_bird/physics/model.py) ---
SHOULDER_Y = 0.06  # m, shoulder hinge |y| (Morphology.shoulder_y)
SHOULDER_Z = 0.02  # m, shoulder hinge z above the trunk centre (Morphology.shoulder_z)
INCIDENCE_DEG = 4.0  # wing incidence, nose-up, about the quarter-chord line (wing_incidence)
SEG_LENGTH = (0.22, 0.24, 0.18, 0.40)  # m, upper arm, forearm, forearm twist, hand
SEG_CHORD = (0.30, 0.28, 0.26, 0.20)  # m, constant within a segment (stepped planform)
CARRY_CHORD = 0.30  # m, carry-through panel between the shoulders (|y| < SHOULDER_Y)
S_REF = 0.52  # m^2, 8 wing segments (carry-through excluded)
S_CARRY = 2 * SHOULDER_Y * CARRY_CHORD  # 0.018 m^2
B_REF = 2.2  # m
C_REF = 0.236  # m, reduced-frequency reference chord
RHO = 1.225  # kg/m^3

# Section: NACA 5403 mean line (m = 0.05, p = 0.4, 3 % thick; PteraSoftware's panels follow
# the mean camber line, the thickness is not modelled). Thin-airfoil alpha_0 = -5.19 deg.
CAMBER_M, CAMBER_P, THICKNESS = 0.05, 0.4, 0.03
AIRFOIL_NAME = "naca5403"

CASES_ALL = [
    dict(alpha_deg=a, frequency_hz=f, amplitude_deg=A, speed_m_s=U)
    for a in (0.0, 5.0)
    for f in (1.5, 2.0)
    for A in (15.0, 30.0)
    for U in (8.0, 10.0)
]
CASE_CORNER = dict(alpha_deg=5.0, frequency_hz=2.0, amplitude_deg=30.0, speed_m_s=8.0)


def thin_airfoil_alpha0_deg(m: float, p: float) -> float:
    """alpha_0 = -(1/pi) int_0^pi dz/dx (cos th - 1) dth for a NACA 4-digit mean line."""
    th = np.linspace(0.0, math.pi, 200001)
    x = 0.5 * (1.0 - np.cos(th))
    dz = np.where(x < p, 2 * m / p**2 * (p - x), 2 * m / (1 - p) ** 2 * (p - x))
    f = dz * (np.cos(th) - 1.0)
    return math.degrees(-np.trapezoid(f, th) / math.pi)


def case_name(c: dict) -> str:
    return (
        f"a{c['alpha_deg']:g}_f{c['frequency_hz']:.1f}_A{c['amplitude_deg']:g}_U{c['speed_m_s']:g}"
    )


# ----------------------------------------------------------------------------- geometry
def _sections(ps, n_per_m: float, eps: float, airfoil, gap: bool):
    """Cross sections root to tip (right half, PteraSoftware wing axes, pitched by incidence).

    Stations in |y| (m from the centre line): [0 (root, only with the carry-through)],
    0.06 (shoulder, the flapping section), then each segment; a chord step at a segment
    boundary y_b is a single-panel strip from y_b - eps/2 (chord c_k) to y_b + eps/2 (chord
    c_k+1), which keeps the planform area exact (its trapezoid area equals the step's).
    Each section's leading edge sits c/4 ahead of the straight unswept quarter-chord line.
    Returns (sections, index of the shoulder section).
    """
    stations = []  # (y, chord, n_panels_to_next)
    if not gap:
        stations.append((0.0, CARRY_CHORD, max(1, round(SHOULDER_Y * n_per_m))))
    y = SHOULDER_Y
    for k, (L, c) in enumerate(zip(SEG_LENGTH, SEG_CHORD)):
        last = k == len(SEG_LENGTH) - 1
        y_end = y + L
        start = y if (k == 0 or eps == 0) else y + eps / 2
        stop = y_end if (last or eps == 0) else y_end - eps / 2
        stations.append((start, c, max(1, round((stop - start) * n_per_m))))
        if not last:
            stations.append((stop, c, 1))  # then the step strip to the next segment
        y = y_end
    stations.append((y, SEG_CHORD[-1], None))
    # merge: first segment start coincides with the shoulder station already
    secs = []
    prev_y, prev_c = None, None
    for yy, c, n in stations:
        if prev_y is None:
            lp = (0.0, 0.0, 0.0)
        else:
            lp = ((prev_c - c) / 4.0, yy - prev_y, 0.0)
        tip = n is None
        secs.append(
            ps.geometry.wing_cross_section.WingCrossSection(
                airfoil=airfoil,
                num_spanwise_panels=None if tip else n,
                chord=c,
                Lp_Wcsp_Lpp=lp,
                spanwise_spacing=None if tip else "uniform",
                control_surface_symmetry_type="symmetric",
            )
        )
        prev_y, prev_c = yy, c
    shoulder_index = 0 if gap else 1
    return secs, shoulder_index


def build_wing(ps, nc: int, n_per_m: float, eps: float, gap: bool = False):
    airfoil = ps.geometry.airfoil.Airfoil(name=AIRFOIL_NAME)
    secs, i_sh = _sections(ps, n_per_m, eps, airfoil, gap)
    c0 = secs[0].chord
    inc = math.radians(INCIDENCE_DEG)
    y0 = SHOULDER_Y if gap else 0.0
    # Root leading edge (geometry axes, x aft): c/4 ahead of the quarter chord (x_G = 0,
    # z = SHOULDER_Z), raised by the nose-up incidence.
    ler = (-c0 / 4 * math.cos(inc), y0, SHOULDER_Z + c0 / 4 * math.sin(inc))
    wing = ps.geometry.wing.Wing(
        wing_cross_sections=secs,
        name="vehicle wing",
        Ler_Gs_Cgs=ler,
        angles_Gs_to_Wn_ixyz=(0.0, INCIDENCE_DEG, 0.0),  # WnX_G = (cos i, 0, -sin i)
        symmetric=True,
        symmetryNormal_G=(0.0, 1.0, 0.0),
        symmetryPoint_G_Cg=(0.0, 0.0, 0.0),
        num_chordwise_panels=nc,
        chordwise_spacing="uniform",
    )
    return wing, i_sh


def build_airplane(ps, nc, n_per_m, eps, gap=False):
    wing, i_sh = build_wing(ps, nc, n_per_m, eps, gap)
    ap = ps.geometry.airplane.Airplane(
        wings=[wing], name="mjx_bird", s_ref=S_REF, c_ref=C_REF, b_ref=B_REF
    )
    return ap, i_sh


def build_elliptic(ps, nc: int, n_strips: int, ar: float = 8.0, b: float = 2.0):
    """Planar unswept (straight quarter chord) elliptic wing, flat mean line (NACA 0012)."""
    S = b * b / ar
    c0 = 4 * S / (math.pi * b)
    airfoil = ps.geometry.airfoil.Airfoil(name="naca0012")
    # stations clustered to the tip; the tip station trimmed to 0.5 % of the semispan
    eta = 0.995 * np.sin(0.5 * math.pi * np.arange(n_strips + 1) / n_strips)
    ys = 0.5 * b * eta
    cs = c0 * np.sqrt(1.0 - eta**2)
    secs = []
    for i, (yy, c) in enumerate(zip(ys, cs)):
        lp = (0.0, 0.0, 0.0) if i == 0 else ((cs[i - 1] - c) / 4.0, yy - ys[i - 1], 0.0)
        tip = i == len(ys) - 1
        secs.append(
            ps.geometry.wing_cross_section.WingCrossSection(
                airfoil=airfoil,
                num_spanwise_panels=None if tip else 1,
                chord=float(c),
                Lp_Wcsp_Lpp=lp,
                spanwise_spacing=None if tip else "uniform",
                control_surface_symmetry_type="symmetric",
            )
        )
    wing = ps.geometry.wing.Wing(
        wing_cross_sections=secs,
        name="elliptic",
        symmetric=True,
        symmetryNormal_G=(0.0, 1.0, 0.0),
        symmetryPoint_G_Cg=(0.0, 0.0, 0.0),
        num_chordwise_panels=nc,
        chordwise_spacing="cosine",
    )
    # trapezoid-strip area of the discretised planform
    S_disc = 2 * float(np.sum(0.5 * (cs[1:] + cs[:-1]) * np.diff(ys)))
    ap = ps.geometry.airplane.Airplane(wings=[wing], name="elliptic", s_ref=S_disc, b_ref=b)
    return ap, S_disc, b


# ----------------------------------------------------------------------------- loads
def stream_axes(op):
    """Unit vectors (geometry axes): w = direction the air moves past the trunk, l = lift."""
    # Air comes from ahead and (alpha > 0) from below: in geometry axes (x aft, z up) it
    # moves along (cos alpha, 0, sin alpha) (PteraSoftware's vInfHat_GP1__E).
    w = np.asarray(op.vInfHat_GP1__E, dtype=float)
    lift = np.array([-w[2], 0.0, w[0]])
    return w, lift


def airplane_force_G(airplane) -> np.ndarray:
    F = np.zeros(3)
    for wing in airplane.wings:
        for panel in np.ravel(wing.panels):
            F += panel.forces_GP1
    return F


def loads_from_force(F_G, op):
    w, lift = stream_axes(op)
    return float(F_G @ lift), float(-F_G @ w), float(-F_G[1])  # lift, thrust, side(+y_b)


# ----------------------------------------------------------------------------- unsteady
def run_case(ps, case, nc, n_per_m, eps, spc, cycles, verify=False, max_wake_cycles=None):
    f, A = case["frequency_hz"], case["amplitude_deg"]
    U, alpha = case["speed_m_s"], case["alpha_deg"]
    ap, i_sh = build_airplane(ps, nc, n_per_m, eps)
    wing = ap.wings[0]
    period = 1.0 / f
    csm = []
    for i, sec in enumerate(wing.wing_cross_sections):
        if i == i_sh:
            # Dihedral a(t) = A sin(2 pi f t): rotation of the shoulder section's axes (and
            # with them every outboard section) about its own x axis through its leading
            # point, i.e. about the chord line through the shoulder (0, +-0.06, 0.02).
            csm.append(
                ps.movements.wing_cross_section_movement.WingCrossSectionMovement(
                    base_wing_cross_section=sec,
                    ampAngles_Wcsp_to_Wcs_ixyz=(A, 0.0, 0.0),
                    periodAngles_Wcsp_to_Wcs_ixyz=(period, 0.0, 0.0),
                    spacingAngles_Wcsp_to_Wcs_ixyz=("sine", "sine", "sine"),
                )
            )
        else:
            csm.append(
                ps.movements.wing_cross_section_movement.WingCrossSectionMovement(
                    base_wing_cross_section=sec
                )
            )
    wm = ps.movements.wing_movement.WingMovement(base_wing=wing, wing_cross_section_movements=csm)
    am = ps.movements.airplane_movement.AirplaneMovement(base_airplane=ap, wing_movements=[wm])
    op = ps.operating_point.OperatingPoint(rho=RHO, vCg__E=U, alpha=alpha, beta=0.0)
    opm = ps.movements.operating_point_movement.OperatingPointMovement(base_operating_point=op)
    dt = period / spc
    n_steps = cycles * spc
    mov = ps.movements.movement.Movement(
        airplane_movements=[am],
        operating_point_movement=opm,
        delta_time=dt,
        num_steps=n_steps,
        max_wake_cycles=max_wake_cycles,
    )
    problem = ps.problems.UnsteadyProblem(movement=mov)
    geo_check = verify_geometry(problem, case, spc) if verify else None
    solver = ps.unsteady_ring_vortex_lattice_method.UnsteadyRingVortexLatticeMethodSolver(problem)
    t0 = time.time()
    solver.run(prescribed_wake=True, calculate_streamlines=False, show_progress=False)
    wall = time.time() - t0
    rows = []
    for step in range(problem.first_results_step, n_steps):
        sp = problem.steady_problems[step]
        F = airplane_force_G(sp.airplanes[0])
        lift, thrust, side = loads_from_force(F, sp.operating_point)
        t = step * dt
        rows.append(
            (
                t,
                360.0 * (round(f * t, 9) % 1.0),
                A * math.sin(2 * math.pi * f * t),
                lift,
                thrust,
                side,
            )
        )
    return np.array(rows), wall, solver.num_panels, geo_check


def verify_geometry(problem, case, spc):
    """Tip leading-edge point at a = A (step spc/4) vs the rigid rotation expected."""
    ap0 = problem.steady_problems[0].airplanes[0]
    k = spc // 4
    apA = problem.steady_problems[k].airplanes[0]
    P0, PA = ap0.wings[0].panels, apA.wings[0].panels
    A = math.radians(case["amplitude_deg"])
    inc = math.radians(INCIDENCE_DEG)
    out = {}
    for label, j in (("right (body -y)", -1), ("left (body +y)", 0)):
        pt0 = P0[0, j].Frpp_G_Cg if j == -1 else P0[0, j].Flpp_G_Cg
        ptA = PA[0, j].Frpp_G_Cg if j == -1 else PA[0, j].Flpp_G_Cg
        side = 1.0 if pt0[1] > 0 else -1.0
        hinge = np.array([0.0, side * SHOULDER_Y, SHOULDER_Z])
        axis = np.array([math.cos(inc), 0.0, -math.sin(inc)])  # chord line, geometry axes
        ang = side * A  # raise both wings
        r = pt0 - hinge
        rot = (
            r * math.cos(ang)
            + np.cross(axis, r) * math.sin(ang)
            + axis * (axis @ r) * (1 - math.cos(ang))
        )
        expect = hinge + rot
        out[label] = dict(
            tip_le_a0_G=pt0.round(5).tolist(),
            tip_le_aA_G=ptA.round(5).tolist(),
            expected_G=expect.round(5).tolist(),
            error_m=float(np.linalg.norm(ptA - expect)),
        )
    out["time_s"] = k / spc / case["frequency_hz"]
    return out


def summarize(rows, case, spc):
    f, U = case["frequency_hz"], case["speed_m_s"]
    last = rows[-spc:]
    lift, thrust = last[:, 3], last[:, 4]
    prev = rows[-2 * spc : -spc] if len(rows) >= 2 * spc else None
    s = dict(
        mean_lift_N=float(lift.mean()),
        lift_amplitude_N=float((lift.max() - lift.min()) / 2),
        peak_lift_phase_deg=float(last[int(np.argmax(lift)), 1]),
        mean_thrust_N=float(thrust.mean()),
        mean_side_N=float(last[:, 5].mean()),
        reduced_frequency_k=math.pi * f * C_REF / U,
        # largest step-to-step kink of the lift over the last cycle (periodic): a lift sample
        # minus the mean of its two neighbours; flags a one-step spike in the series
        lift_max_kink_N=float(np.max(np.abs(lift - 0.5 * (np.roll(lift, 1) + np.roll(lift, -1))))),
        last_cycle_time_s=[float(last[0, 0]), float(last[-1, 0])],
    )
    if prev is not None:
        s["previous_cycle_mean_lift_N"] = float(prev[:, 3].mean())
        s["previous_cycle_mean_thrust_N"] = float(prev[:, 4].mean())
    return s


def write_csv(path, rows):
    hdr = "time_s,phase_deg,dihedral_deg,lift_N,thrust_N,side_N"
    tmp = path.with_name(path.name + ".tmp")
    np.savetxt(tmp, rows, delimiter=",", header=hdr, comments="", fmt="%.6g")
    os.replace(tmp, path)


def write_json(path, obj):
    """Write ``obj`` to a temporary file beside ``path`` and rename it into place."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(obj, indent=1))
    os.replace(tmp, path)


# ----------------------------------------------------------------------------- steady
def steady_horseshoe(ps, ap, alpha, U=10.0):
    op = ps.operating_point.OperatingPoint(rho=RHO, vCg__E=U, alpha=alpha, beta=0.0)
    prob = ps.problems.SteadyProblem(airplanes=[ap], operating_point=op)
    solver = ps.steady_horseshoe_vortex_lattice_method.SteadyHorseshoeVortexLatticeMethodSolver(
        prob
    )
    solver.run(calculate_streamlines=False)
    F = airplane_force_G(solver.airplanes[0])
    lift, thrust, _ = loads_from_force(F, op)
    return lift, -thrust  # lift, drag (induced)


def steady_ring(ps, ap, alpha, U=10.0):
    op = ps.operating_point.OperatingPoint(rho=RHO, vCg__E=U, alpha=alpha, beta=0.0)
    prob = ps.problems.SteadyProblem(airplanes=[ap], operating_point=op)
    solver = ps.steady_ring_vortex_lattice_method.SteadyRingVortexLatticeMethodSolver(prob)
    solver.run(calculate_streamlines=False)
    F = airplane_force_G(solver.airplanes[0])
    lift, thrust, _ = loads_from_force(F, op)
    return lift, -thrust


def coefficients(lift, drag, U, S, b):
    q = 0.5 * RHO * U * U
    CL, CD = lift / (q * S), drag / (q * S)
    AR = b * b / S
    return dict(
        lift_N=lift,
        drag_N=drag,
        CL=CL,
        CDi=CD,
        AR=AR,
        e=CL * CL / (math.pi * AR * CD) if CD > 0 else None,
        S_ref_m2=S,
    )


def run_steady(ps, nc, n_per_m, eps, tunnel_eps, ring_nc_series=(6, 12, 24, 32)):
    """Steady wing at U = 10 m/s, alpha 0/5 deg: CL, CL_alpha, CDi, e (horseshoe VLM).

    The horseshoe solver is sensitive to very thin spanwise strips next to wide panels (the
    2 mm step strips gave e = 0.82 at 8 chordwise panels, 0.97 at 12), so the steady runs
    use wider step strips (``eps``, default 2 cm; same planform area), where CL, CDi and e
    are settled to < 1 % in panel counts. The ring-VLM CL (the solver family of the tunnel
    cases) is given for several chordwise panel counts to show its slow convergence of the
    camber (zero-lift) term, on the tunnel cases' geometry (25 panels/m, ``tunnel_eps``).
    """
    out = {
        "solver": "steady horseshoe VLM (CL, CDi, e); steady ring VLM CL for comparison",
        "speed_m_s": 10.0,
        "panels_chordwise": nc,
        "spanwise_panels_per_m": n_per_m,
        "step_strip_m": eps,
        "chordwise_spacing": "uniform",
    }
    for gap in (False, True):
        key = "gap_no_carry_through" if gap else "vehicle_carry_through"
        res = {}
        for alpha in (0.0, 5.0):
            ap, _ = build_airplane(ps, nc, n_per_m, eps, gap=gap)
            lift, drag = steady_horseshoe(ps, ap, alpha)
            ap2, _ = build_airplane(ps, nc, n_per_m, eps, gap=gap)
            lift_r, drag_r = steady_ring(ps, ap2, alpha)
            r = dict(alpha_deg=alpha, horseshoe=coefficients(lift, drag, 10.0, S_REF, B_REF))
            r["horseshoe_S_incl_carry"] = coefficients(lift, drag, 10.0, S_REF + S_CARRY, B_REF)
            r["ring_CL"] = lift_r / (0.5 * RHO * 100.0 * S_REF)
            res[f"a{alpha:g}"] = r
            print(key, alpha, r["horseshoe"], "ring CL", r["ring_CL"], flush=True)
        h0, h5 = res["a0"]["horseshoe"], res["a5"]["horseshoe"]
        res["CL_alpha_per_rad"] = (h5["CL"] - h0["CL"]) / math.radians(5.0)
        res["zero_lift_trunk_alpha_deg"] = -h0["CL"] / res["CL_alpha_per_rad"] * 180 / math.pi
        res["ring_CL_alpha_per_rad"] = (res["a5"]["ring_CL"] - res["a0"]["ring_CL"]) / (
            math.radians(5.0)
        )
        out[key] = res
    series = {}
    for n in ring_nc_series:
        cl = []
        for alpha in (0.0, 5.0):
            ap, _ = build_airplane(ps, n, 25.0, tunnel_eps)
            lift_r, _ = steady_ring(ps, ap, alpha)
            cl.append(lift_r / (0.5 * RHO * 100.0 * S_REF))
        series[str(n)] = dict(CL_a0=cl[0], CL_a5=cl[1])
        print("ring nc", n, cl, flush=True)
    out["ring_CL_vs_chordwise_panels"] = dict(
        note="steady ring VLM, 25 spanwise panels/m, the tunnel cases' step strips",
        step_strip_m=tunnel_eps,
        **series,
    )
    ap, S_e, b_e = build_elliptic(ps, nc=8, n_strips=40)
    lift, drag = steady_horseshoe(ps, ap, 5.0)
    out["elliptic_AR8_flat_alpha5"] = dict(
        alpha_deg=5.0,
        b_m=b_e,
        strips_per_side=40,
        panels_chordwise=8,
        **coefficients(lift, drag, 10.0, S_e, b_e),
        lifting_line_CL=2 * math.pi * math.radians(5.0) / (1 + 2 / (b_e * b_e / S_e)),
    )
    print("elliptic", out["elliptic_AR8_flat_alpha5"], flush=True)
    return out


# ----------------------------------------------------------------------------- main
def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=Path("mjx_bird/data/uvlm"))
    ap.add_argument("--cases", choices=("all", "quick", "none"), default="all")
    ap.add_argument("--chordwise", type=int, default=6, help="chordwise panels")
    ap.add_argument(
        "--span-density",
        type=float,
        default=25.0,
        help="spanwise panels per metre of span (per segment, rounded)",
    )
    ap.add_argument(
        "--step-strip",
        type=float,
        default=0.02,
        help="width (m) of the single-panel strip that makes each chord step (2 mm strips "
        "put one-step lift spikes of up to 30 N into the unsteady series)",
    )
    ap.add_argument("--steps-per-cycle", type=int, default=40)
    ap.add_argument("--cycles", type=int, default=3)
    ap.add_argument("--steady-chordwise", type=int, default=16)
    ap.add_argument("--steady-step-strip", type=float, default=0.02)
    ap.add_argument("--steady-span-density", type=float, default=50.0)
    ap.add_argument("--no-steady", action="store_true")
    ap.add_argument(
        "--convergence",
        action="store_true",
        help="also run the corner case with panels and steps doubled",
    )
    ap.add_argument("--only", default=None, help="run only the case with this name")
    ap.add_argument(
        "--skip-existing",
        action="store_true",
        help="keep the cases (and the convergence check) already in --out; run the rest",
    )
    ap.add_argument(
        "--max-wake-cycles",
        type=int,
        default=None,
        help="truncate the wake to this many flap cycles (default: keep it all)",
    )
    ap.add_argument("--convergence-cycles", type=int, default=2)
    ap.add_argument(
        "--convergence-wake-cycles",
        type=int,
        default=1,
        help="wake truncation used by both runs of the convergence pair",
    )
    args = ap.parse_args()

    import pterasoftware as ps

    args.out.mkdir(parents=True, exist_ok=True)
    alpha0 = thin_airfoil_alpha0_deg(CAMBER_M, CAMBER_P)
    meta = dict(
        pterasoftware_version=getattr(ps, "__version__", None),
        solver="UnsteadyRingVortexLatticeMethodSolver, prescribed wake",
        density_kg_m3=RHO,
        camber=dict(
            airfoil=AIRFOIL_NAME,
            m=CAMBER_M,
            p=CAMBER_P,
            thickness=THICKNESS,
            thin_airfoil_alpha0_deg=alpha0,
        ),
        geometry=dict(
            source="mjx_bird/physics/morphology.py (Morphology defaults), "
            "mjx_bird/physics/model.py",
            shoulder_y_m=SHOULDER_Y,
            shoulder_z_m=SHOULDER_Z,
            incidence_deg=INCIDENCE_DEG,
            seg_length_m=SEG_LENGTH,
            seg_chord_m=SEG_CHORD,
            carry_through_chord_m=CARRY_CHORD,
            planform="stepped (chord steps as single-panel strips of width step_strip_m)",
            step_strip_m=args.step_strip,
            S_ref_m2=S_REF,
            S_carry_m2=S_CARRY,
            b_m=B_REF,
            c_ref_m=C_REF,
            tail="not modelled",
            hinge="dihedral about the wing chord (x) axis through (0, +-0.06, 0.02): the "
            "axis of mjx_bird's arm_dihedral joint, pitched 4 deg with the incidence",
        ),
        frames="lift: perpendicular to the stream in the symmetry plane, up positive; "
        "thrust: against the stream (flight direction) positive; side: body +y (left)",
    )
    try:
        from importlib.metadata import version

        meta["pterasoftware_version"] = version("pterasoftware")
    except Exception:
        pass

    if not args.no_steady:
        t0 = time.time()
        steady = run_steady(
            ps,
            args.steady_chordwise,
            args.steady_span_density,
            args.steady_step_strip,
            args.step_strip,
        )
        steady["wall_time_s"] = time.time() - t0
        steady["meta"] = meta
        write_json(args.out / "steady.json", steady)

    cases = {"all": CASES_ALL, "quick": [CASE_CORNER], "none": []}[args.cases]
    if args.only:
        cases = [c for c in CASES_ALL if case_name(c) == args.only]
    cases_path = args.out / "cases.json"
    record = json.loads(cases_path.read_text()) if cases_path.exists() else {}
    record["meta"] = meta
    record.setdefault("cases", {})
    for c in cases:
        name = case_name(c)
        if args.skip_existing and name in record["cases"] and (args.out / f"{name}.csv").exists():
            print(name, "kept", flush=True)
            continue
        rows, wall, npan, geo = run_case(
            ps,
            c,
            args.chordwise,
            args.span_density,
            args.step_strip,
            args.steps_per_cycle,
            args.cycles,
            verify=(c == CASE_CORNER),
            max_wake_cycles=args.max_wake_cycles,
        )
        write_csv(args.out / f"{name}.csv", rows)
        entry = dict(
            **c,
            cycles=args.cycles,
            steps_per_cycle=args.steps_per_cycle,
            panels_chordwise=args.chordwise,
            spanwise_panels_per_m=args.span_density,
            num_panels=int(npan),
            wall_time_s=wall,
            max_wake_cycles=args.max_wake_cycles,
            summary_last_cycle=summarize(rows, c, args.steps_per_cycle),
        )
        if geo is not None:
            entry["geometry_check"] = geo
        record["cases"][name] = entry
        print(name, f"{wall:.1f}s", entry["summary_last_cycle"], flush=True)
        write_json(cases_path, record)

    if args.convergence and not (args.skip_existing and "convergence" in record):
        c = CASE_CORNER
        res = {}
        for label, mult in (("base", 1), ("doubled", 2)):
            rows, wall, npan, _ = run_case(
                ps,
                c,
                args.chordwise * mult,
                args.span_density * mult,
                args.step_strip,
                args.steps_per_cycle * mult,
                args.convergence_cycles,
                max_wake_cycles=args.convergence_wake_cycles,
            )
            s = summarize(rows, c, args.steps_per_cycle * mult)
            res[label] = dict(
                num_panels=int(npan),
                steps_per_cycle=args.steps_per_cycle * mult,
                panels_chordwise=args.chordwise * mult,
                wall_time_s=wall,
                **s,
            )
            print("convergence", label, res[label], flush=True)
        b, d = res["base"], res["doubled"]
        res["change_mean_lift_pct"] = 100 * (d["mean_lift_N"] - b["mean_lift_N"]) / d["mean_lift_N"]
        res["change_lift_amplitude_pct"] = 100 * (
            (d["lift_amplitude_N"] - b["lift_amplitude_N"]) / d["lift_amplitude_N"]
        )
        res["change_mean_thrust_N"] = d["mean_thrust_N"] - b["mean_thrust_N"]
        record = json.loads(cases_path.read_text()) if cases_path.exists() else {"meta": meta}
        record["convergence"] = dict(
            case=case_name(c),
            cycles=args.convergence_cycles,
            max_wake_cycles=args.convergence_wake_cycles,
            **res,
        )
        write_json(cases_path, record)


if __name__ == "__main__":
    main()
