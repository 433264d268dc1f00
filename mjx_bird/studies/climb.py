"""Climb and descent: the steepest climb and the shallowest glide the vehicle sustains, from one
vmapped population of free flights (``envelope.fly_population``).

Each member is released at rest from the perch and flies the guidance (``cosine.guidance``) under
a reference that ramps its altitude (``ramp_reference``):

    z_ref(t) = z0 + c max(t - t0, 0),   vz_ref = c for t >= t0 (0 before),

c the member's commanded climb rate (m/s). Climbing members flap as in the envelope's
``envelope_low_floor`` population (the floor of Delta lowered to 0.05, where the speed reference
v_ref sets the speed) and start their ramp at t0 = ``ClimbConfig.ramp_start_s``, once level;
most are fed forward (``feedforward``: ``GuidanceGains.k_ffz``, the Delta whose power makes up
m g c, and ``k_ffg`` = 1, the pitch reference raised by the flight-path angle atan(c / V)), a
few fly the feedback alone. Gliding members never flap: Delta is held at 0 (delta_min =
delta_max = 0), so the wings stay spread at their reference pose (plus the guidance's sweep,
twist and tail offsets; the yaw loop, which flaps the wings differentially, is off); the altitude
loops are off and the pitch loop holds the member's speed reference v_ref (``k_vt``: nose down
when slow), as a glider trims its speed with its elevator: the glide angle is what the lift and
drag at that speed give. They glide from release, from a perch high enough for the whole flight
(the air's density does not change with height in this model).

Measured over the last ``window_s`` of each flight, ending at the last wingbeat start, in two
halves of whole wingbeats (``climb_over``): the climb rate vz = dz / dt, the horizontal speed V
and the flight-path angle gamma = atan2(vz, V). A member *sustains* its climb or glide if it did
not fail and the two halves agree: climb rates within ``steady_rate_m_s`` and speeds within
``steady_speed`` (a fraction), so that neither its altitude rate nor its kinetic energy is
drifting; it *tracks* its command if both halves' climb rates are within ``steady_rate_m_s`` of c.

Rate of climb against excess power: over the last chunk's whole wingbeats the powers of
``power.wingbeat_report`` (actuator net, aerodynamic, damping) give the estimate
vz_P = (P_act - P_act,level) / (m g), P_act,level that of the level member (c = 0) at the same
v_ref: all of the extra actuator power spent on lifting the weight. The exact balance
P_act + P_aero - P_damp = m g vz + dT/dt (``power``) says where the rest goes: the change of the
aerodynamic power between the climb and level flight.
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp
import numpy as np

from mjx_bird.cosine import guidance as G
from mjx_bird.physics import sim
from mjx_bird.physics.frames import euler_rpy
from mjx_bird.studies import envelope, power


@dataclasses.dataclass(frozen=True)
class ClimbConfig:
    """Members (speed references x climb rates, and glides), flight length and measurement."""

    speeds: tuple[float, ...] = (5.0, 5.5, 6.0)  # m/s, v_ref of the climbing members
    climb_rates: tuple[float, ...] = (0.0, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)  # m/s, per speed
    # m/s, at the first speed, flown without the feed-forward as well (the feedback alone)
    feedback_rates: tuple[float, ...] = (0.5, 1.0)
    glide_speeds: tuple[float, ...] = (7.0, 8.0, 9.0, 10.0, 11.0, 12.0)  # m/s, v_ref of gliders
    glide_pitch_deg: float = -5.0  # pitch trim of the gliders (theta_trim)
    glide_speed_gain: float = 0.05  # rad of pitch per m/s of speed above v_ref (k_vt)
    delta_min: float = 0.05  # floor of Delta of the climbing members (envelope_low_floor)
    # Feed-forward of a climb (``feedforward``): the actuator power of level flight and of a
    # 0.5 m/s climb is P = K Delta^2 with K = 180 W (179-182 W at v_ref 5-6 m/s, measured with
    # this population's feedback members), and level flight needs Delta_l = 0.12-0.14.
    power_per_delta_squared_W: float = 180.0
    level_delta: float = 0.13
    ramp_start_s: float = 15.0  # s, t0 of the climbing members' ramp
    perch_height: float = 250.0  # m, so that the steepest glide stays above ground
    seconds: float = 36.0  # flight per member, s (rounded up to whole chunks)
    measure_wingbeats: int = 3  # wingbeats per chunk (the last chunk's powers)
    window_s: float = 8.0  # s: the measurement window, two halves of whole wingbeats
    steady_rate_m_s: float = 0.1  # m/s: the halves' climb rates agree (and match c: tracks)
    steady_speed: float = 0.05  # fraction: the halves' speeds agree

    def members(self) -> list[dict]:
        """One dict per member: kind ("climb" or "glide"), v_ref (m/s), climb rate c (m/s) from
        t0 (s) and whether the climb is fed forward."""
        t0 = self.ramp_start_s
        out = [
            {
                "kind": "climb",
                "v_ref_m_s": v,
                "rate_m_s": c,
                "ramp_start_s": t0,
                "feedforward": c > 0,
            }
            for v in self.speeds
            for c in self.climb_rates
        ]
        out += [
            {
                "kind": "climb",
                "v_ref_m_s": self.speeds[0],
                "rate_m_s": c,
                "ramp_start_s": t0,
                "feedforward": False,
            }
            for c in self.feedback_rates
        ]
        out += [
            {
                "kind": "glide",
                "v_ref_m_s": v,
                "rate_m_s": 0.0,
                "ramp_start_s": 0.0,
                "feedforward": False,
            }
            for v in self.glide_speeds
        ]
        return out


def feedforward(cfg: ClimbConfig, rate: float, weight: float = 9.81) -> float:
    """k_ffz (Delta per m/s) of a climb at ``rate`` (m/s): the Delta whose power K Delta^2 is
    level flight's plus the weight times the rate, less level flight's Delta, per m/s."""
    k, dl = cfg.power_per_delta_squared_W, cfg.level_delta
    return (math.sqrt(dl * dl + weight * rate / k) - dl) / rate if rate > 0 else 0.0


def ramp_reference(z0: float):
    """Reference function of ``guidance.controller`` over the reference state (c, t0) (m/s, s):
    z_ref = z0 + c max(t - t0, 0), vz_ref = c from t0 on, heading 0."""

    def ref_fn(bird, state, rstate):
        c, t0 = rstate
        t = state.data.time
        ref = G.Reference(
            z=jnp.asarray(z0, jnp.float32) + c * jnp.maximum(t - t0, 0.0),
            psi=jnp.asarray(0.0, jnp.float32),
            vz=jnp.where(t >= t0, c, 0.0),
        )
        return ref, rstate

    return ref_fn


def population(cfg: ClimbConfig, weight: float = 9.81):
    """(EnvelopeConfig, gains, reference state) of the population: a (N,) GuidanceGains with each
    member's v_ref, Delta range, feed-forward and pitch loop, and (c, t0) per member."""
    m = cfg.members()
    ecfg = envelope.EnvelopeConfig(
        speeds=tuple(r["v_ref_m_s"] for r in m),
        seconds=cfg.seconds,
        measure_wingbeats=cfg.measure_wingbeats,
        delta_min=cfg.delta_min,
    )
    glide = np.array([r["kind"] == "glide" for r in m])
    ff = np.array([r["feedforward"] for r in m])
    g = envelope.population_gains(ecfg)

    def where(mask, value, x):
        return jnp.where(mask, jnp.asarray(value, jnp.float32), x)

    g = g.replace(
        k_ffz=jnp.asarray(
            [feedforward(cfg, r["rate_m_s"], weight) if r["feedforward"] else 0.0 for r in m],
            jnp.float32,
        ),
        k_ffg=where(ff, 1.0, g.k_ffg),
        # A glider never flaps (Delta pinned to 0; its yaw loop, which would flap the wings
        # differentially, off) and holds its speed with its pitch (the altitude loops off): the
        # glide angle is what the lift and drag at that speed give.
        delta_min=where(glide, 0.0, g.delta_min),
        delta_max=where(glide, 0.0, g.delta_max),
        k_beta=where(glide, 0.0, g.k_beta),
        k_yr=where(glide, 0.0, g.k_yr),
        k_zt=where(glide, 0.0, g.k_zt),
        k_vzt=where(glide, 0.0, g.k_vzt),
        k_zi=where(glide, 0.0, g.k_zi),
        theta_trim=where(glide, math.radians(cfg.glide_pitch_deg), g.theta_trim),
        k_vt=where(glide, cfg.glide_speed_gain, g.k_vt),
    )
    rstate = (
        jnp.asarray([r["rate_m_s"] for r in m], jnp.float32),
        jnp.asarray([r["ramp_start_s"] for r in m], jnp.float32),
    )
    return ecfg, g, rstate


def climb_over(time: np.ndarray, com: np.ndarray, i0: int, i1: int) -> dict:
    """Climb rate vz (m/s), horizontal speed V (m/s) and flight-path angle gamma (deg) of the mass
    centre from state i0 to state i1: dz / dt, |dxy| / dt, atan2(vz, V). Over whole wingbeats the
    flapping's own oscillation of the mass centre cancels."""
    dt = float(time[i1] - time[i0])
    d = np.asarray(com[i1], np.float64) - np.asarray(com[i0], np.float64)
    vz, v = float(d[2] / dt), float(math.hypot(d[0], d[1]) / dt)
    return {"climb_rate_m_s": vz, "speed_m_s": v, "angle_deg": math.degrees(math.atan2(vz, v))}


def _windows(bird, flown: dict, cfg: ClimbConfig, i: int):
    """State indices (begin, middle, end) of member i's window: two halves of whole wingbeats
    (at the physics' frequency) ending at the last chunk's last wingbeat start."""
    last = flown["last"]["theta"][i]
    starts = power.wingbeat_starts(last)
    n_total = flown["com"].shape[1]
    end = n_total - len(last) + int(starts[-1])
    beat = int(round(360 * bird.physics.steps_per_degree))
    half = int(round(cfg.window_s / 2 / (beat * bird.dt))) * beat
    return end - 2 * half, end - half, end


def measure(mj, bird, flown: dict, cfg: ClimbConfig) -> list[dict]:
    """One row per member: command, the climb of each half window, whether it sustains and tracks
    it, and the powers of the last chunk's whole wingbeats (with the excess-power estimate)."""
    mass = float(np.sum(mj.body_mass))
    weight = mass * -float(mj.opt.gravity[2])
    f = bird.physics.flap_frequency_hz
    t = flown["time"]
    rows = []
    for i, mem in enumerate(cfg.members()):
        row = {**mem, "fail": int(flown["fail"][i])}
        if row["fail"] != sim.OK:
            row["fail_time_s"] = float(flown["fail_time"][i])
            rows.append(row)
            continue
        a, b, e = _windows(bird, flown, cfg, i)
        com = flown["com"][i]
        first, second = climb_over(t, com, a, b), climb_over(t, com, b, e)
        whole = climb_over(t, com, a, e)
        row.update(
            window_start_s=float(t[a]),
            window_end_s=float(t[e]),
            climb_rate_m_s=whole["climb_rate_m_s"],
            speed_m_s=whole["speed_m_s"],
            angle_deg=whole["angle_deg"],
            climb_rate_1_m_s=first["climb_rate_m_s"],
            climb_rate_2_m_s=second["climb_rate_m_s"],
            speed_1_m_s=first["speed_m_s"],
            speed_2_m_s=second["speed_m_s"],
        )
        rates = np.array([first["climb_rate_m_s"], second["climb_rate_m_s"]])
        speeds = np.array([first["speed_m_s"], second["speed_m_s"]])
        row["sustained"] = bool(
            abs(rates[1] - rates[0]) <= cfg.steady_rate_m_s
            and abs(speeds[1] - speeds[0]) <= cfg.steady_speed * speeds.mean()
        )
        row["tracks"] = bool(np.all(np.abs(rates - mem["rate_m_s"]) <= cfg.steady_rate_m_s))
        rec = {k: v[i] for k, v in flown["last"].items()}
        starts = power.wingbeat_starts(rec["theta"])
        rep = power.wingbeat_report(mj, bird, rec, int(starts[0]), int(starts[-1]), f)
        rpy = np.degrees(
            np.asarray(euler_rpy(jnp.asarray(rec["qpos"][starts[0] : starts[-1], 3:7])))
        )
        row.update(
            pitch_deg=float(rpy[:, 1].mean()),
            delta=envelope.mean_delta(bird, rec, int(starts[0]), int(starts[-1])),
            actuator_W=rep["actuator_W"],
            aero_W=rep["aero_W"],
            damping_W=rep["damping_W"],
            power_climb_rate_m_s=rep["climb_m"] / rep["duration_s"],
            residual_J=rep["residual_J"],
        )
        rows.append(row)
    _excess_power(rows, weight)
    return rows


def _excess_power(rows: list[dict], weight: float) -> None:
    """vz_P = (P_act - P_act,level) / (m g) and the change of the aerodynamic power, for each
    climbing row with a level row (c = 0, not failed) at its v_ref."""
    level = {
        r["v_ref_m_s"]: r
        for r in rows
        if r["kind"] == "climb" and r["rate_m_s"] == 0.0 and "actuator_W" in r
    }
    for r in rows:
        lv = level.get(r["v_ref_m_s"])
        if r["kind"] != "climb" or lv is None or "actuator_W" not in r:
            continue
        r["excess_power_W"] = r["actuator_W"] - lv["actuator_W"]
        r["excess_power_climb_rate_m_s"] = r["excess_power_W"] / weight
        r["aero_power_change_W"] = r["aero_W"] - lv["aero_W"]


def extremes(rows: list[dict]) -> dict:
    """The steepest sustained climb (largest angle among sustained climbing rows, per v_ref and
    overall) and the shallowest sustained glide (smallest |angle| among sustained glides)."""
    out = {"steepest_climb": {}, "shallowest_glide": None}
    ok = [r for r in rows if r.get("sustained")]
    for v, f in sorted({(r["v_ref_m_s"], r["feedforward"]) for r in rows if r["rate_m_s"] > 0}):
        climbs = [r for r in ok if r["kind"] == "climb" and r["rate_m_s"] > 0]
        climbs = [r for r in climbs if (r["v_ref_m_s"], r["feedforward"]) == (v, f)]
        if climbs:
            best = max(climbs, key=lambda r: r["angle_deg"])
            out["steepest_climb"][f"v_ref {v:g}{', fed forward' if f else ''}"] = _pick(best)
    glides = [r for r in ok if r["kind"] == "glide" and r["climb_rate_m_s"] < 0]
    if glides:
        out["shallowest_glide"] = _pick(max(glides, key=lambda r: r["angle_deg"]))
    return out


def _pick(r: dict) -> dict:
    keys = (
        "v_ref_m_s",
        "feedforward",
        "pitch_deg",
        "rate_m_s",
        "climb_rate_m_s",
        "speed_m_s",
        "angle_deg",
        "tracks",
    )
    return {k: r[k] for k in keys if k in r}


def run(compiled, cfg: ClimbConfig, out: str, name: str = "climb") -> dict:
    """Fly (``compiled`` must have its perch at ``cfg.perch_height``), measure and write
    ``name``.csv, .md and .json to ``out``."""
    from mjx_bird.io import writers

    mj, bird = compiled.mj, compiled.bird
    if bird.morph.perch_height != cfg.perch_height:
        raise ValueError(
            f"the model's perch is at {bird.morph.perch_height:g} m, the config's at "
            f"{cfg.perch_height:g} m"
        )
    ecfg, gains, rstate = population(cfg, float(np.sum(mj.body_mass)) * -float(mj.opt.gravity[2]))
    flown = envelope.fly_population(
        bird, ecfg, gains, ref=ramp_reference(cfg.perch_height), rstate=rstate
    )
    rows = measure(mj, bird, flown, cfg)
    writers.write_table(out, envelope.rows_for_table(rows), name)
    summary = {"config": dataclasses.asdict(cfg), **extremes(rows), "rows": rows}
    writers.write_json(f"{out}/{name}.json", summary)
    return summary
