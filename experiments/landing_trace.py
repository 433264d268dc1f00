"""One landing plan flown on the ground and lateral_20m cases (``--cases``: any of the landing
search's four; one batched flight with contact, ``landing.fly_landings``), printed once a second:
time, mass centre, speed, climb rate, roll, pitch and yaw; then each case's landing figures
(``landing.landing_metrics``). For reading what a plan does in the approach.

python experiments/landing_trace.py --plan '{"level_run": 40, "v_approach": 5.6}' > trace.txt
"""

import argparse
import json

import jax.numpy as jnp
import numpy as np

from mjx_bird.cosine import landing as L
from mjx_bird.physics import mjcf, model
from mjx_bird.physics.frames import euler_rpy
from mjx_bird.physics.morphology import seagull_vehicle
from mjx_bird.runs import landing

CASES = landing.START_CASES

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--plan", default="{}", help="JSON of LandingPlan fields over the defaults")
    ap.add_argument("--cases", nargs="*", default=["ground", "lateral_20m"], choices=list(CASES))
    args = ap.parse_args()
    plan = json.loads(args.plan)
    cases = {k: CASES[k] for k in args.cases}
    c = model.build(seagull_vehicle(), mjcf.Physics(contact=True, dynamics="mjx"))
    bird = c.bird
    members = [
        L.LandingPlan(
            target=np.asarray(t, np.float32),
            cruise_z=z,
            release_z=bird.morph.perch_height,
            **plan,
        )
        for t, z in cases.values()
    ]
    rec, fail, fail_time = landing.fly_landings(bird, landing.stack_plans(members))
    print(f"plan {json.dumps(plan)}")
    weight = float(np.sum(c.mj.body_mass)) * bird.physics.gravity
    figures = {}
    for j, name in enumerate(cases):
        t, com, q = rec["time"][j], rec["com"][j], rec["qpos"][j]
        v = np.gradient(com, bird.dt, axis=0)
        rpy = np.degrees(np.asarray(euler_rpy(jnp.asarray(q[:, 3:7]))))
        print(f"== {name}: failure code {int(fail[j])}")
        print("t (s) | x, y, z (m) | speed (m/s) | vz (m/s) | roll, pitch, yaw (deg)")
        for k in range(0, len(t), int(round(1.0 / bird.dt))):
            print(
                f"{t[k]:5.1f} | {com[k, 0]:6.1f} {com[k, 1]:6.1f} {com[k, 2]:5.2f} | "
                f"{np.linalg.norm(v[k]):5.2f} | {v[k, 2]:5.2f} | "
                f"{rpy[k, 0]:6.1f} {rpy[k, 1]:6.1f} {rpy[k, 2]:6.1f}"
            )
        if int(fail[j]) == 0:
            r = {k: v[j] for k, v in rec.items()}
            figures[name] = landing.landing_metrics(c.mj, r, cases[name][0], bird.dt, weight)
    for name, m in figures.items():
        keys = (
            "touchdown_error_m",
            "speed_m_s",
            "v_vertical_m_s",
            "roll_deg",
            "max_roll_before_deg",
            "final_roll_deg",
            "wing_contact",
            "resolve",
        )
        print(
            name, {k: (round(m[k], 2) if isinstance(m[k], float) else m[k]) for k in keys if k in m}
        )
