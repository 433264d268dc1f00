"""The compiled model against the paper (Table 2, Eq. 1) and the builder's promises (C MuJoCo)."""

from __future__ import annotations

import argparse
import dataclasses
import math
import os

import mujoco
import numpy as np
import pytest

from mjx_bird.physics import mjcf, model
from mjx_bird.physics.morphology import herring_gull, preset, seagull_vehicle

# Table 2 of the paper, joints 1-6 (right wing) and 13-15 (tail), written out here rather than
# taken from mjx_bird.physics.constants so that a renumbering in the package is caught.
TABLE2_WING = (
    "arm_dihedral",
    "arm_sweep",
    "arm_twist",
    "elbow_bend",
    "forearm_twist",
    "wrist_bend",
)
TABLE2_TAIL = ("tail_bend", "tail_twist", "tail_spread")
EXPECTED_JOINTS = (
    [f"r_{j}" for j in TABLE2_WING] + [f"l_{j}" for j in TABLE2_WING] + list(TABLE2_TAIL)
)
EXPECTED_SURFACES = [
    f"{s}_{link}" for s in "rl" for link in ("upper_arm", "forearm", "forearm_twist", "hand")
] + ["tail"]

#: Geometry of the compiled model is float64 MuJoCo arithmetic on values the MJCF prints with
#: 6 significant digits, so sizes agree with the morphology to ~1e-6 relative.
GEOM_RTOL = 1e-5


def _name(mj, obj, i):
    return mujoco.mj_id2name(mj, obj, i)


def test_pennycuick_frequency_default_vehicle(compiled, bird):
    """Eq. (1) on the compiled default vehicle gives the paper's 1.7 flaps/s (1.6-1.8 Hz)."""
    info = model.describe(compiled)
    assert 1.6 <= info["pennycuick_frequency_hz"] <= 1.8
    # Eq. (1) by hand from the measured geometry (not through pennycuick_frequency).
    m, b, s = info["mass_kg"], info["span_m"], info["wing_area_m2"]
    rho, g = bird.physics.air_density, bird.physics.gravity
    f = 1.08 / b * (m / rho) ** (1 / 3) * (g * g / s) ** 0.25
    assert info["pennycuick_frequency_hz"] == pytest.approx(f, rel=1e-12)
    # The paper flies below the natural frequency: 1.5 Hz.
    assert info["flap_frequency_hz"] == 1.5
    assert info["pennycuick_frequency_hz"] > info["flap_frequency_hz"]


def test_pennycuick_frequency_formula_by_hand():
    # m = 1.225 kg, rho = 1.225: (m/rho)^(1/3) = 1; g^2/S = 1 for S = g^2: f = 1.08 / b.
    assert model.pennycuick_frequency(1.225, 2.0, 9.81**2, rho=1.225, g=9.81) == pytest.approx(0.54)


def test_pennycuick_frequency_herring_gull():
    mj, _ = model.compile_mj(herring_gull())
    geo = model.wing_geometry(mj)
    f = model.pennycuick_frequency(geo["mass_kg"], geo["span_m"], geo["wing_area_m2"])
    assert 3.1 <= f <= 3.5
    assert geo["span_m"] == pytest.approx(1.4, rel=0.05)


def test_default_vehicle_mass_span_area(compiled):
    morph = seagull_vehicle()
    info = model.describe(compiled)
    assert info["mass_kg"] == pytest.approx(morph.total_mass, rel=GEOM_RTOL)
    assert info["span_m"] == pytest.approx(2 * morph.semispan, rel=GEOM_RTOL)
    wing_area = 2 * float(np.dot(morph.seg_chord, morph.seg_length))
    assert info["wing_area_m2"] == pytest.approx(wing_area, rel=GEOM_RTOL)


def test_joint_names_follow_table2(mj, bird):
    hinges = [
        _name(mj, mujoco.mjtObj.mjOBJ_JOINT, i)
        for i in range(mj.njnt)
        if mj.jnt_type[i] == mujoco.mjtJoint.mjJNT_HINGE
    ]
    assert hinges == EXPECTED_JOINTS
    assert len(hinges) == 15
    actuators = [_name(mj, mujoco.mjtObj.mjOBJ_ACTUATOR, i) for i in range(mj.nu)]
    assert actuators == EXPECTED_JOINTS
    # The JAX-side index tuples point at these joints, in the paper's order.
    for i, n in enumerate(EXPECTED_JOINTS):
        j = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, n)
        assert bird.qpos_adr[i] == mj.jnt_qposadr[j]
        assert bird.dof_adr[i] == mj.jnt_dofadr[j]
        assert mj.actuator_trnid[i, 0] == j
    # One free joint + 15 hinges: nq = 7 + 15, nv = 6 + 15.
    assert (mj.nq, mj.nv, mj.nu) == (22, 21, 15)


def test_joint_limits_gains_and_actuators_match_morphology(mj, bird):
    morph = bird.morph
    for i, n in enumerate(EXPECTED_JOINTS):
        j = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, n)
        lo, hi = morph.joint_limits[i]
        # The MJCF range holds the mechanical stops, a margin outside [u_min, u_max].
        m = morph.stop_margin
        np.testing.assert_allclose(mj.jnt_range[j], (lo - m, hi + m), rtol=GEOM_RTOL, atol=1e-9)
        assert not mj.jnt_limited[j]  # no constraint rows (see mjcf.py)
        np.testing.assert_allclose([bird.q_min[i], bird.q_max[i]], (lo, hi), rtol=1e-6, atol=1e-7)
        dof = mj.jnt_dofadr[j]
        assert mj.dof_armature[dof] == pytest.approx(morph.armature[i], rel=GEOM_RTOL)
        assert mj.dof_damping[dof] == pytest.approx(morph.damping[i], rel=GEOM_RTOL)
        lim = morph.torque_limit[i]
        np.testing.assert_allclose(mj.actuator_ctrlrange[i], (-lim, lim), rtol=GEOM_RTOL)
        assert mj.actuator_ctrllimited[i]
    # Eq. (26) gains from the servo design: kd / kp = 2 zeta / w for every joint.
    w = 2 * math.pi * morph.servo_frequency_hz
    kp, kd = np.asarray(bird.kp, float), np.asarray(bird.kd, float)
    assert np.all(kp > 0)
    np.testing.assert_allclose(kd / kp, 2 * morph.servo_damping_ratio / w, rtol=1e-6)
    # kp = M_ii w^2 with M the joint-space inertia at the reference pose (C MuJoCo, float64).
    d = mujoco.MjData(mj)
    mujoco.mj_forward(mj, d)
    M = np.zeros((mj.nv, mj.nv))
    mujoco.mj_fullM(mj, d, M)
    np.testing.assert_allclose(kp, np.diag(M)[list(bird.dof_adr)] * w * w, rtol=1e-6)


def test_aero_sites_are_boxes_with_wing_area(mj, bird):
    sids = [mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_SITE, f"aero_{s}") for s in EXPECTED_SURFACES]
    assert min(sids) >= 0, "an aero_<surface> site is missing"
    assert tuple(sids) == bird.site_id
    aero_sites = [
        i for i in range(mj.nsite) if _name(mj, mujoco.mjtObj.mjOBJ_SITE, i).startswith("aero_")
    ]
    assert sorted(aero_sites) == sorted(sids)  # exactly 9
    assert all(mj.site_type[i] == mujoco.mjtGeom.mjGEOM_BOX for i in sids)
    planform = np.array([4 * mj.site_size[i, 0] * mj.site_size[i, 1] for i in sids])
    np.testing.assert_allclose(np.asarray(bird.site_area), planform, rtol=1e-6)
    morph = bird.morph
    wing_area = 2 * float(np.dot(morph.seg_chord, morph.seg_length))
    assert planform[:8].sum() == pytest.approx(wing_area, rel=GEOM_RTOL)
    assert planform[:8].sum() == pytest.approx(model.wing_geometry(mj)["wing_area_m2"], rel=1e-12)
    # Each site sits on the body of its surface.
    for s, i in zip(EXPECTED_SURFACES, sids, strict=True):
        assert _name(mj, mujoco.mjtObj.mjOBJ_BODY, mj.site_bodyid[i]) == s


def test_no_contacts_no_medium_and_solver_settings(mj, bird):
    assert np.all(mj.geom_contype == 0) and np.all(mj.geom_conaffinity == 0)
    assert mj.opt.density == 0.0 and mj.opt.viscosity == 0.0
    assert mj.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    assert mj.opt.jacobian == mujoco.mjtJacobian.mjJAC_SPARSE
    for flag in ("mjDSBL_CONTACT", "mjDSBL_CONSTRAINT"):
        assert mj.opt.disableflags & getattr(mujoco.mjtDisableBit, flag)
    assert mj.opt.gravity[2] == pytest.approx(-bird.physics.gravity)
    # One degree of wingbeat per step at 1.5 Hz: dt = 1 / 540 s.
    assert mj.opt.timestep == pytest.approx(1.0 / (360 * 1.5), rel=1e-8)
    assert bird.dt == pytest.approx(mj.opt.timestep, rel=1e-8)
    # A rest state produces no constraint rows and no contacts.
    d = mujoco.MjData(mj)
    mujoco.mj_forward(mj, d)
    assert d.ncon == 0 and d.nefc == 0


def test_left_wing_mirrors_right_wing(mj, bird):
    """Equal joint angles on both wings give mirror-image sites (y -> -y) and normals."""
    rng = np.random.default_rng(3)
    d = mujoco.MjData(mj)
    lo, hi = np.asarray(bird.q_min, float), np.asarray(bird.q_max, float)
    sids = np.array(bird.site_id)
    mirror = np.array([1.0, -1.0, 1.0])
    for _ in range(5):
        q = rng.uniform(lo, hi)
        q[6:12] = q[:6]
        q[13] = 0.0  # tail twist is the one tail joint that breaks the symmetry
        d.qpos[:] = mj.qpos0
        d.qpos[list(bird.qpos_adr)] = q
        mujoco.mj_kinematics(mj, d)
        pos, xmat = d.site_xpos[sids], d.site_xmat[sids].reshape(-1, 3, 3)
        np.testing.assert_allclose(pos[4:8], pos[:4] * mirror, atol=1e-12)
        np.testing.assert_allclose(xmat[4:8, :, 2], xmat[:4, :, 2] * mirror, atol=1e-12)
        assert abs(pos[8, 1]) < 1e-12 and abs(xmat[8, 1, 2]) < 1e-12


def test_positive_dihedral_raises_the_wing(mj, bird):
    """Morphology convention: arm dihedral + raises both wing tips (up-stroke)."""
    d = mujoco.MjData(mj)
    hand = [bird.site_id[3], bird.site_id[7]]
    for side in (0, 6):
        d.qpos[:] = mj.qpos0
        mujoco.mj_kinematics(mj, d)
        z0 = d.site_xpos[hand, 2].copy()
        d.qpos[bird.qpos_adr[side]] = math.radians(30)
        mujoco.mj_kinematics(mj, d)
        moved = 0 if side == 0 else 1
        assert d.site_xpos[hand[moved], 2] > z0[moved] + 0.1
        assert d.site_xpos[hand[1 - moved], 2] == pytest.approx(z0[1 - moved], abs=1e-12)


def test_morphology_validation_names_the_bad_value():
    import dataclasses

    bad = dataclasses.replace(seagull_vehicle(), trunk_mass=-1.0)
    with pytest.raises(ValueError, match="trunk_mass"):
        mjcf.build_mjcf(bad)


#: The MJCF text of four builds, kept as fixtures (tests/data/mjcf/): the template and the tree
#: emitted from the morphology must reproduce each of them exactly.
FROZEN_MJCF = {
    "seagull_vehicle": {},
    "herring_gull": {"morph": "herring_gull"},
    "seagull_vehicle_spd3_f2_g9.7": {
        "physics": mjcf.Physics(steps_per_degree=3, flap_frequency_hz=2.0, gravity=9.7)
    },
    "seagull_vehicle_welded": {"free": False, "trunk_pitch": 0.1},
}


def _numeric_fields(obj, prefix: str = "", depth: int = 0) -> dict:
    """Every numeric array and number of an MjModel, and of its opt, vis and stat structs."""
    out = {}
    for name in dir(obj):
        if name.startswith("_"):
            continue
        v = getattr(obj, name)
        if isinstance(v, np.ndarray) and v.dtype != object:
            out[prefix + name] = v
        elif isinstance(v, (int, float)):
            out[prefix + name] = np.asarray(v)
        elif depth < 2 and type(v).__module__.startswith("mujoco") and not callable(v):
            if depth == 0 and name not in ("opt", "vis", "stat"):
                continue
            out.update(_numeric_fields(v, f"{prefix}{name}.", depth + 1))
    return out


@pytest.mark.parametrize("case", list(FROZEN_MJCF))
def test_mjcf_matches_the_frozen_builds(case):
    # The template and the tree emitted from the morphology give the same MJCF text and the same
    # compiled numbers, field by field, as the frozen builds.
    kw = dict(FROZEN_MJCF[case])
    if "morph" in kw:
        kw["morph"] = preset(kw["morph"])
    with open(os.path.join(os.path.dirname(__file__), "data", "mjcf", f"{case}.xml")) as f:
        frozen = f.read()
    xml = mjcf.build_mjcf(**kw)
    old = _numeric_fields(mujoco.MjModel.from_xml_string(frozen))
    new = _numeric_fields(mujoco.MjModel.from_xml_string(xml))
    assert set(old) == set(new)
    assert len(old) > 100
    for name in old:
        np.testing.assert_array_equal(new[name], old[name], err_msg=name)
    assert xml == frozen


@pytest.mark.parametrize(
    "morph",
    [
        seagull_vehicle(),
        herring_gull(),
        dataclasses.replace(
            seagull_vehicle(), seg_length=(0.2, 0.3, 0.1, 0.5), seg_chord=(0.3, 0.2, 0.25, 0.15),
            shoulder_y=0.08, tail_mass=0.07,
        ),
    ],
    ids=["seagull_vehicle", "herring_gull", "reshaped"],
)  # fmt: skip
def test_planform_of_the_morphology_is_the_compiled_model_s(morph):
    """Span, area and mass from the Morphology alone are the compiled model's (at its reference
    pose), and so is the wingbeat frequency range a --frequency is checked against."""
    mj = model.compile_mj(morph, mjcf.Physics())[0]
    geo, own = model.wing_geometry(mj), model.planform_of(morph)
    for k in geo:
        assert own[k] == pytest.approx(geo[k], rel=GEOM_RTOL), k
    assert model.frequency_range(None, morph) == pytest.approx(
        model.frequency_range(mj, morph), rel=GEOM_RTOL
    )


def test_checking_a_frequency_compiles_nothing(monkeypatch):
    from mjx_bird.cli import common

    def refuse(*a, **k):
        raise AssertionError("compiled a model to check a flag")

    monkeypatch.setattr(model, "compile_mj", refuse)
    monkeypatch.setattr(model, "build", refuse)
    args = argparse.Namespace(morphology="seagull_vehicle", frequency=1.7, aero="paper")
    assert common.wingbeat_frequency(args) == 1.7
    with pytest.raises(common.CliError, match=r"--frequency must be in \[1\.18, 2\.00\] Hz"):
        common.wingbeat_frequency(argparse.Namespace(morphology="seagull_vehicle", frequency=3.0))
