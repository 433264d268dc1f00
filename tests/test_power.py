"""Power and energy of a flight record: the work of a wingbeat balances its change of energy."""

import mujoco
import numpy as np
import pytest

from mjx_bird.runs import flight
from mjx_bird.studies import power


@pytest.fixture(scope="module")
def cruise(compiled):
    """14 s of the default free flight from the perch and its last whole wingbeat."""
    rec, _ = flight.fly(compiled.bird, 14.0, progress=False)
    starts = power.wingbeat_starts(rec["theta"])
    return rec, int(starts[-2]), int(starts[-1])


def test_a_wingbeat_is_360_steps_at_the_default_frequency(compiled, cruise):
    rec, i0, i1 = cruise
    assert i1 - i0 == 360 * compiled.bird.physics.steps_per_degree
    assert rec["theta"][i0] < rec["theta"][i0 - 1]


def test_work_of_a_wingbeat_balances_the_change_of_mechanical_energy(compiled, cruise):
    """W_act + W_aero - W_damp = E(end) - E(start) over one wingbeat of cruise (t = 12.67 s).

    Measured residual 6.2e-5 J on this wingbeat (2.70 J of actuator work, -2.24 J of aero work,
    0.078 J of damping, dE = 0.388 J), and 4.6e-5 to 1.8e-4 J on the four wingbeats before it:
    with the mid-step velocity (v_k + v_{k+1}) / 2 the kinetic energy change of a semi-implicit
    Euler step is exact for a constant M, and what is left is M(q) and the potential changing
    along a step, and float32 states. Tolerance 3e-4 J (1e-4 of the actuator work).
    """
    rec, i0, i1 = cruise
    bird = compiled.bird
    p = power.step_powers(compiled.mj, rec, bird.qpos_adr, bird.dof_adr, i0, i1)
    bal = power.energy_balance(p)
    assert abs(bal["residual_J"]) < 3e-4
    # the terms are real: the servos work, the air takes energy out, the dampers dissipate
    assert bal["actuator_J"] > 1.0 and bal["aero_J"] < -1.0 and bal["damping_J"] > 0.0
    assert bal["actuator_positive_J"] >= bal["actuator_J"]
    # without the damping loss the balance fails by far more than the tolerance
    assert abs(bal["residual_J"] + bal["damping_J"]) > 100 * 3e-4


def test_energy_is_kinetic_plus_potential_by_hand(compiled, cruise):
    """MuJoCo's energy flag against T = v^T M v / 2 (mj_fullM) and V = -sum m_b g . xipos_b."""
    rec, i0, _ = cruise
    mj = compiled.mj
    p = power.step_powers(mj, rec, compiled.bird.qpos_adr, compiled.bird.dof_adr, i0, i0 + 1)
    d = mujoco.MjData(mj)
    d.qpos[:], d.qvel[:] = rec["qpos"][i0], rec["qvel"][i0]
    mujoco.mj_forward(mj, d)
    M = np.zeros((mj.nv, mj.nv))
    mujoco.mj_fullM(mj, d, M)
    v = d.qvel
    assert p["kinetic"][0] == pytest.approx(0.5 * v @ M @ v, rel=1e-9)
    pot = -np.sum(mj.body_mass[:, None] * mj.opt.gravity[None, :] * d.xipos)
    assert p["potential"][0] == pytest.approx(pot, rel=1e-9)


def test_cost_of_transport_and_strouhal_number(compiled, cruise):
    rec, i0, i1 = cruise
    r = power.wingbeat_report(compiled.mj, compiled.bird, rec, i0, i1, 1.5)
    m = float(np.sum(compiled.mj.body_mass))
    assert r["cost_of_transport"] == pytest.approx(r["actuator_W"] / (m * 9.81 * r["speed_m_s"]))
    assert r["strouhal"] == pytest.approx(1.5 * r["tip_excursion_m"] / r["speed_m_s"])
    assert 3.0 < r["speed_m_s"] < 15.0
    # the tips beat: a few decimetres of excursion on a 2.2 m span
    assert 0.1 < r["tip_excursion_m"] < 1.1
    # in the reference pose the tips are half the 2.2 m span out, level with each other
    mj = compiled.mj
    tip = power.wingtip_positions(mj, np.array([mj.qpos0]))[0]
    np.testing.assert_allclose(tip[:, 1], [-1.1, 1.1], atol=1e-6)
    assert tip[0, 2] == pytest.approx(tip[1, 2], abs=1e-9)
