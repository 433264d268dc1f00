"""The main job: free flight from rest at the perch, and its outputs."""

import json
import os

import numpy as np
import pytest

from mjx_bird.cosine import guidance as G
from mjx_bird.io import record
from mjx_bird.physics import mjcf, model, sim
from mjx_bird.physics.morphology import PRESETS, preset
from mjx_bird.presets import FLIGHT, FLYING_PRESETS
from mjx_bird.presets import flight as preset_flight
from mjx_bird.presets import gains as preset_gains
from mjx_bird.runs import flight


@pytest.fixture(scope="module")
def flown(compiled, tmp_path_factory):
    out = str(tmp_path_factory.mktemp("fly"))
    rec, summary = flight.fly(compiled.bird, 60.0, out_dir=out, progress=False)
    return out, rec, summary


@pytest.fixture(scope="module")
def preset_flights(compiled, flown):
    """Each flying preset's 60 s flight from the perch with its own frequency and gains (the
    default preset's is ``flown``)."""
    flights = {compiled.bird.morph.name: (compiled.bird, flown[1], flown[2])}
    for name in FLYING_PRESETS:
        if name not in flights:
            settings = mjcf.Physics(flap_frequency_hz=preset_flight(name).flap_frequency_hz)
            bird = model.build(preset(name), settings).bird
            rec, summary = flight.fly(bird, 60.0, gains=preset_gains(name), progress=False)
            flights[name] = (bird, rec, summary)
    return flights


def test_every_offered_preset_flies_60_s(compiled, preset_flights):
    """The command line offers only presets that fly; each one flies 60 s here, with its own
    settings, holding its height and attitude after the take-off."""
    assert set(FLIGHT) == set(PRESETS)
    assert FLYING_PRESETS[0] == compiled.bird.morph.name
    assert set(preset_flights) == set(FLYING_PRESETS)
    for name, (bird, rec, summary) in preset_flights.items():
        f = summary["flight"]
        assert len(rec["time"]) == round(60.0 / bird.dt), name  # every step of 60 s flown
        assert f["min_z_m"] > 0.0, name
        assert f["min_z_after_m"] > bird.morph.perch_height - 1.0, name
        assert f["max_z_after_m"] < bird.morph.perch_height + 2.0, name
        assert f["max_abs_roll_after_deg"] < 10.0 and f["max_abs_pitch_after_deg"] < 20.0, name
        assert f["joint_limits"]["inside_mechanical_stops"], name
        # the second half holds the first half's height: the altitude is not decaying
        z = rec["com"][:, 2]
        late = rec["time"] >= 30.0
        assert abs(z[late].mean() - z[(rec["time"] >= 15.0) & ~late].mean()) < 0.5, name


def test_presets_fly_with_their_own_settings():
    assert preset_gains("seagull_vehicle") == G.GuidanceGains()
    assert preset_flight("seagull_vehicle").flap_frequency_hz == mjcf.Physics().flap_frequency_hz
    gull = preset_gains("herring_gull")
    assert gull.v_ref > G.GuidanceGains().v_ref  # its wing loading flies faster
    assert preset_flight("herring_gull").flap_frequency_hz == 3.33
    with pytest.raises(ValueError, match="unknown morphology preset"):
        preset_flight("pigeon")


def test_free_flight_holds_altitude_speed_and_attitude(compiled, flown):
    _, rec, summary = flown
    f = summary["flight"]
    z0 = compiled.bird.morph.perch_height
    # after the first 15 s: above the perch height minus 1 m, forward speed 3-15 m/s
    assert f["min_z_after_m"] > z0 - 1.0
    assert 3.0 <= f["mean_forward_speed_after_m_s"] <= 15.0
    assert f["max_abs_roll_after_deg"] < 10.0
    assert f["max_abs_pitch_after_deg"] < 20.0
    # it took off: it moved forward a long way and never touched the ground
    assert f["distance_m"] > 100.0 and f["min_z_m"] > 0.0


def test_joints_stay_inside_their_limits_in_flight(compiled, flown):
    _, rec, summary = flown
    bird = compiled.bird
    lo, hi = np.asarray(bird.q_min), np.asarray(bird.q_max)
    # the generator never asks for an angle outside [u_min, u_max] ...
    assert np.all(rec["q_d"] >= lo - 1e-6) and np.all(rec["q_d"] <= hi + 1e-6)
    # ... and the PD keeps the joints inside the mechanical stops (no constraint rows needed)
    q = rec["qpos"][:, list(bird.qpos_adr)]
    margin = bird.morph.stop_margin
    assert np.all(q >= lo - margin) and np.all(q <= hi + margin)
    assert summary["flight"]["joint_limits"]["inside_mechanical_stops"]
    # the model's joint ranges are the stops, and no limit constraint is active
    jr = compiled.mj.jnt_range[[compiled.mj.joint(n).id for n in _names()]]
    np.testing.assert_allclose(jr[:, 0], lo - margin, atol=1e-5)
    assert not compiled.mj.jnt_limited.any()


def _names():
    from mjx_bird.physics.constants import JOINT_NAMES

    return JOINT_NAMES


def test_outputs_written_and_consistent(compiled, flown):
    out, rec, summary = flown
    for f in ("trajectory.csv", "summary.json", "model.xml", "record.npz"):
        assert os.path.getsize(os.path.join(out, f)) > 0, f
    tab = np.genfromtxt(os.path.join(out, "trajectory.csv"), delimiter=",", names=True)
    assert len(tab) == len(rec["time"]) == int(round(60.0 / compiled.bird.dt))
    np.testing.assert_allclose(tab["z_m"], rec["com"][:, 2], rtol=1e-5)
    loaded, mj = record.load_record(out)
    assert mj.nq == compiled.mj.nq and loaded["xfrc_applied"].shape[1:] == (compiled.mj.nbody, 6)
    s = json.load(open(os.path.join(out, "summary.json")))
    assert s["flight"]["min_z_after_m"] == pytest.approx(summary["flight"]["min_z_after_m"])
    # The manifest lists exactly the files the run wrote; no temporary file is left.
    assert (
        s["files"]
        == sorted(os.listdir(out))
        == sorted(("trajectory.csv", "summary.json", "model.xml", "record.npz"))
    )
    # The memory plan counts what a record holds per step.
    per_step = sum(np.asarray(v[0]).size for k, v in rec.items() if k in record.RECORD_KEYS)
    assert per_step == flight.RECORD_FLOATS_PER_STEP
    # The only external wrench is the aerodynamics, applied to the 9 surface bodies: the trunk
    # and the world receive none.
    x = rec["xfrc_applied"]
    assert np.all(x[:, 0] == 0) and np.all(x[:, compiled.bird.trunk_id] == 0)


def test_diverging_flight_stops_with_a_clear_message(compiled):
    bird = compiled.bird
    qvel = np.zeros(bird.mx.nv)
    qvel[2] = -5.0  # 0.1 m above the ground, falling at 5 m/s: below ground after ~0.02 s
    qpos = np.array(compiled.mj.qpos0)
    qpos[2] = 0.1
    from mjx_bird.cosine import guidance as G

    ctrl = G.controller(G.hold_reference(10.0), G.GuidanceGains())
    with pytest.raises(sim.SimulationDiverged, match=r"t = 0\.0\d+ s.*below the ground"):
        sim.simulate(
            bird,
            sim.init(bird, qpos=qpos, qvel=qvel),
            ctrl,
            (G.init_guidance(), np.zeros(())),
            0.5,
            controller_key="test-diverge",
            progress=False,
        )
