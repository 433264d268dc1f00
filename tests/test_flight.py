"""The main job: free flight from rest at the perch, and its outputs."""

import json
import os

import numpy as np
import pytest

from mjx_bird import flight, record, sim


@pytest.fixture(scope="module")
def flown(compiled, tmp_path_factory):
    out = str(tmp_path_factory.mktemp("fly"))
    rec, summary = flight.fly(compiled.bird, 60.0, out_dir=out, progress=False)
    return out, rec, summary


def test_every_offered_preset_flies_60_s(compiled, flown):
    """The command line offers only presets that fly; each one flies 60 s here."""
    from mjx_bird.morphology import FLIES, FLYING_PRESETS, PRESETS

    assert FLYING_PRESETS == (compiled.bird.morph.name,)  # a new flying preset needs its flight
    assert set(FLIES) == set(PRESETS)
    _, rec, summary = flown
    assert len(rec["time"]) == round(60.0 / compiled.bird.dt)  # every step of 60 s flown
    assert summary["flight"]["min_z_m"] > 0.0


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
    from mjx_bird.constants import JOINT_NAMES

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
