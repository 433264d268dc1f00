"""Level-flight envelope: one vmapped population of free flights, one speed reference each.

Each member is released at rest from the perch and flies the cosine generator under the guidance
law (``cosine.guidance``) holding the perch altitude, with its own ``GuidanceGains.v_ref`` (and,
optionally, its own ``theta_trim``; every other gain the default). After the transient, over the
last whole wingbeats, the trim it reached (mean Delta, pitch and tail bend), its powers and cost
of transport (``power``) and its wingtip Strouhal number are measured, and whether it held its
altitude. Beside it, Pennycuick's power curve of the same vehicle (``pennycuick``).

The flights run in chunks of ``measure_wingbeats`` wingbeats: every chunk keeps the mass centre
and the wingbeat angle of every member, the last one the whole record (``sim.rollout``).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from mjx_bird.cosine import guidance as G
from mjx_bird.physics import pytree, sim
from mjx_bird.physics.frames import euler_rpy
from mjx_bird.physics.model import wing_geometry
from mjx_bird.studies import pennycuick, power


@dataclasses.dataclass(frozen=True)
class EnvelopeConfig:
    """Speeds (m/s, one member each), flight length and measurement window."""

    speeds: tuple[float, ...] = (4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0)
    theta_trims: tuple[float, ...] | None = None  # rad, per speed (None: the default gain)
    delta_min: float | None = None  # floor of Delta for every member (None: the default gain)
    seconds: float = 32.0  # flight per member, s (rounded up to whole chunks)
    measure_wingbeats: int = 3  # wingbeats measured at the end (and per chunk)
    settle_s: float = 15.0  # s: the altitude band is taken after this
    band_m: tuple[float, float] = (-1.0, 2.0)  # m about the perch: holding altitude
    gait: str = "continuous"  # or "vortex_ring": every member flies it from the release on
    gains: tuple[tuple[str, float], ...] = ()  # (name, value) of other gains, every member
    # s every member flies the base gains alike (one flight, the same to the bit in each member)
    # before its own take over, at the start of the chunk that begins at or after it: a speed
    # asked of a vehicle already cruising, not of its take-off (0: its own from the release)
    switch_s: float = 0.0


def common_gains(cfg: EnvelopeConfig, base: G.GuidanceGains | None = None) -> G.GuidanceGains:
    """The gains every member shares: ``base`` (default ``GuidanceGains()``) with ``cfg.gains``."""
    return (base or G.GuidanceGains()).replace(**dict(cfg.gains))


def population_gains(cfg: EnvelopeConfig, base: G.GuidanceGains | None = None):
    """GuidanceGains with a leading member axis: v_ref (and theta_trim) per member."""
    base = common_gains(cfg, base)
    if cfg.delta_min is not None:
        base = base.replace(delta_min=cfg.delta_min)
    n = len(cfg.speeds)
    g = jax.tree.map(lambda x: jnp.full((n,), x, jnp.float32), base)
    g = g.replace(v_ref=jnp.asarray(cfg.speeds, jnp.float32))
    if cfg.theta_trims is not None:
        g = g.replace(theta_trim=jnp.asarray(cfg.theta_trims, jnp.float32))
    return g


def _chunk_fn(bird, n_steps: int, switched: bool = False, ref=None):
    ref = ref or G.hold_reference(bird.morph.perch_height, 0.0)

    def one(state, cstate, gains, switch):
        ctrl = G.controller(ref, gains, switch=switch if switched else None)
        return sim.rollout(bird, state, ctrl, cstate, n_steps)

    return jax.jit(jax.vmap(one))


def population_switch(switch: G.GaitSwitch, n: int) -> G.GaitSwitch:
    """``switch`` shared by n members: every leaf with a leading member axis of n."""
    return pytree.broadcast(jax.tree.map(lambda x: jnp.asarray(x, jnp.float32), switch), n)


def fly_population(
    bird,
    cfg: EnvelopeConfig,
    gains=None,
    switch: G.GaitSwitch | None = None,
    gait: float = 0.0,
    per_member: bool = False,
    ref=None,
    rstate=None,
    base: G.GuidanceGains | None = None,
) -> dict:
    """Fly the population; returns ``com`` (N, T, 3), ``time`` (T,), ``fail``, ``fail_time`` (N,)
    (a failed member's later states mean nothing) and the last
    chunk's records (``last``: a dict of (N, n, ...) arrays, ``sim.rollout``'s keys).

    ``ref`` (a ``guidance.controller`` reference function; default: hold the perch altitude)
    with ``rstate``, its state with a leading member axis (default: a zero per member). With a
    ``GaitSwitch`` (shared, or ``per_member``: its leaves with a leading member axis, a search
    over gaits) every member flies it from gait weight ``gait`` (1: the slow gait from the
    release on). With ``cfg.switch_s`` every member flies ``base`` (unbatched ``GuidanceGains``)
    up to then, its own ``gains`` after.
    """
    gains = population_gains(cfg) if gains is None else gains
    n = len(cfg.speeds)
    n_chunk = int(round(cfg.measure_wingbeats * 360 * bird.physics.steps_per_degree))
    chunks = int(np.ceil(cfg.seconds / (n_chunk * bird.dt)))
    fn = _chunk_fn(bird, n_chunk, switch is not None, ref)
    sw = switch if switch is None or per_member else population_switch(switch, n)
    state = pytree.broadcast(sim.init(bird), n)
    cstate = pytree.broadcast(G.init_controller(switch, gait), n)
    if rstate is not None:
        cstate = (cstate[0], rstate, *cstate[2:])
    com, time = [], []
    n_before, alike = 0, None
    if cfg.switch_s > 0.0:
        if base is None:
            raise ValueError(
                "EnvelopeConfig.switch_s > 0 needs the base gains (fly_population's base)"
            )
        n_before = int(np.ceil(cfg.switch_s / (n_chunk * bird.dt)))
        alike = pytree.broadcast(jax.tree.map(jnp.float32, base), n)
    for k in range(chunks):
        g = alike if k < n_before else gains
        state, cstate, rec = fn(state, cstate, g, sw)
        rec = jax.tree.map(np.asarray, rec)
        com.append(rec["com"])
        time.append(rec["time"][0])
    return {
        "com": np.concatenate(com, axis=1),
        "time": np.concatenate(time),
        "fail": np.asarray(state.fail),
        "fail_time": np.asarray(state.fail_time),
        "last": rec,
    }


def _member(rec: dict, i: int) -> dict:
    return {k: v[i] for k, v in rec.items()}


def mean_delta(bird, rec: dict, i0: int, i1: int) -> float:
    """Mean of the two wings' Delta over steps i0 .. i1 - 1 of one wingbeat: the least-squares
    Delta of the arm dihedral targets (joints 1 and 7, no guidance offset) against Eq. (4) at
    Delta = 1 (Delta is latched for the wingbeat)."""
    th = rec["theta"][i0:i1]
    out = []
    for j in (0, 6):
        lo, hi = float(bird.q_min[j]), float(bird.q_max[j])
        w = (hi - lo) * (1.0 - np.sin(th)) / 2.0 + lo
        q = rec["q_d"][i0:i1, j]
        out.append(float(w @ q / (w @ w)))
    return float(np.mean(out))


def measure(mj, bird, flown: dict, cfg: EnvelopeConfig) -> list[dict]:
    """One row per member: speed reference, speed reached, trim, powers, COT, St, held or not."""
    z0 = bird.morph.perch_height
    late = flown["time"] >= cfg.settle_s
    f = bird.physics.flap_frequency_hz
    rows = []
    for i, v_ref in enumerate(cfg.speeds):
        rec = _member(flown["last"], i)
        starts = power.wingbeat_starts(rec["theta"])
        z = flown["com"][i, late, 2]
        row = {"v_ref_m_s": float(v_ref)}
        if cfg.theta_trims is not None:
            row["theta_trim_deg"] = float(np.degrees(cfg.theta_trims[i]))
        row["fail"] = int(flown["fail"][i])
        if row["fail"] != sim.OK or len(starts) < 2:
            row["fail_time_s"] = float(flown["fail_time"][i])
            rows.append(row)
            continue
        row["z_min_after_m"], row["z_max_after_m"] = float(z.min()), float(z.max())
        i0, i1 = int(starts[0]), int(starts[-1])
        rep = power.wingbeat_report(mj, bird, rec, i0, i1, f)
        beats = [mean_delta(bird, rec, a, b) for a, b in zip(starts[:-1], starts[1:])]
        rpy = np.degrees(np.asarray(euler_rpy(jnp.asarray(rec["qpos"][i0:i1, 3:7]))))
        tail = rec["qpos"][i0:i1, bird.qpos_adr[12]]
        climb = rep["climb_m"] / rep["duration_s"]
        row.update(
            speed_m_s=rep["speed_m_s"],
            climb_rate_m_s=climb,
            delta=float(np.mean(beats)),
            pitch_deg=float(rpy[:, 1].mean()),
            tail_bend_deg=float(np.degrees(tail.mean())),
            actuator_W=rep["actuator_W"],
            actuator_positive_W=rep["actuator_positive_W"],
            aero_W=rep["aero_W"],
            damping_W=rep["damping_W"],
            cost_of_transport=rep["cost_of_transport"],
            cost_of_transport_positive=rep["cost_of_transport_positive"],
            strouhal=rep["strouhal"],
            residual_J=rep["residual_J"],
        )
        lo, hi = z0 + cfg.band_m[0], z0 + cfg.band_m[1]
        row["holds_altitude"] = bool(lo < row["z_min_after_m"] and row["z_max_after_m"] < hi)
        rows.append(row)
    return rows


def theory(mj) -> dict:
    """Pennycuick's V_mp, V_mr (m/s) and curve function of the compiled vehicle."""
    geo = wing_geometry(mj)
    m, b, s = geo["mass_kg"], geo["span_m"], geo["wing_area_m2"]
    rho, g = 1.225, -float(mj.opt.gravity[2])
    return {
        "mass_kg": m,
        "span_m": b,
        "area_m2": s,
        "v_mp_m_s": pennycuick.minimum_power_speed(m, b, rho=rho, g=g),
        "v_mr_m_s": pennycuick.maximum_range_speed(m, b, s, rho=rho, g=g),
        "curve": lambda v: pennycuick.power_curve(v, m, b, s, rho=rho, g=g)["total"],
    }


def power_plot(rows: list[dict], th: dict, out: str) -> str:
    """Mechanical power (net and positive) against speed reached, with Pennycuick's curve."""
    from mjx_bird.viz import figures

    fig = figures.new_figure(6.4, 4.2)
    ax = fig.add_subplot(111)
    ok = [r for r in rows if "speed_m_s" in r]
    v = np.array([r["speed_m_s"] for r in ok])
    held = np.array([r.get("holds_altitude", False) for r in ok])
    for key, label, mk in (("actuator_W", "net", "o"), ("actuator_positive_W", "positive", "s")):
        p = np.array([r[key] for r in ok])
        ax.plot(v[held], p[held], mk, label=f"simulated, actuator {label}")
        ax.plot(
            v[~held],
            p[~held],
            mk,
            mfc="none",
            color="grey",
            label=f"{label}, outside the perch band",
        )
    vv = np.linspace(3.0, 16.0, 200)
    ax.plot(vv, th["curve"](vv), "k-", label="Pennycuick (2008), mechanical")
    ax.axvline(th["v_mp_m_s"], color="k", ls=":", lw=0.8)
    ax.set_xlabel("speed (m/s)")
    ax.set_ylabel("power (W)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    return figures.save_figure(fig, out)


def run(
    compiled,
    cfg: EnvelopeConfig,
    out: str,
    name: str = "envelope",
    base: G.GuidanceGains | None = None,
) -> dict:
    """Fly, measure and write ``name``.csv, .md, .png (the power curve) and .json (theory,
    slowest and fastest level speeds, minimum-power speed) to ``out``. ``base``: the gains every
    member starts from before ``cfg`` sets its own (default ``GuidanceGains()``, the paper
    model's; a preset's on another aerodynamic model, ``presets.gains``)."""
    from mjx_bird.io import writers

    mj, bird = compiled.mj, compiled.bird
    switch = G.vortex_ring_switch(bird) if cfg.gait == "vortex_ring" else None
    gains = population_gains(cfg, base)
    start = common_gains(cfg, base)
    flown = fly_population(bird, cfg, gains, switch=switch, gait=1.0, base=start)
    rows = measure(mj, bird, flown, cfg)
    th = theory(mj)
    writers.write_table(out, rows_for_table(rows), name)
    power_plot(rows, th, f"{out}/{name}.png")
    level = [r for r in rows if r.get("holds_altitude")]
    summary = {
        "config": dataclasses.asdict(cfg),
        "aero": bird.physics.aero,
        "flap_frequency_hz": bird.physics.flap_frequency_hz,
        "pennycuick": {k: v for k, v in th.items() if k != "curve"},
        "slowest_level_m_s": min((r["speed_m_s"] for r in level), default=None),
        "fastest_level_m_s": max((r["speed_m_s"] for r in level), default=None),
        "min_power_level_m_s": min(level, key=lambda r: r["actuator_W"])["speed_m_s"]
        if level
        else None,
        "rows": rows,
    }
    writers.write_json(f"{out}/{name}.json", summary)
    return summary


def rows_for_table(rows: list[dict]) -> list[dict]:
    """The rows with the same columns each (absent measurements as empty cells)."""
    cols = list(dict.fromkeys(c for r in rows for c in r))
    return [{c: r.get(c, "") for c in cols} for r in rows]
