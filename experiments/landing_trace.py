"""One landing plan flown on the ground and lateral_20m cases (one batched flight with contact,
``landing.fly_landings``), printed once a second: time, mass centre, speed, climb rate, roll,
pitch and yaw. For reading what a plan does in the approach.

python experiments/landing_trace.py --plan '{"level_run": 40, "v_approach": 5.6}' > trace.txt
"""

import argparse
import json

import jax.numpy as jnp
import numpy as np

from mjx_bird import landing, model
from mjx_bird.cosine import landing as L
from mjx_bird.frames import euler_rpy
from mjx_bird.morphology import seagull_vehicle

CASES = {"ground": ((200.0, 0.0, 0.0), 10.0), "lateral_20m": ((200.0, 20.0, 0.0), 10.0)}

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--plan", default="{}", help="JSON of LandingPlan fields over the defaults")
    args = ap.parse_args()
    plan = json.loads(args.plan)
    c = model.build(seagull_vehicle(), model.Physics(contact=True, dynamics="mjx"))
    bird = c.bird
    members = [
        L.LandingPlan(
            target=np.asarray(t, np.float32),
            cruise_z=z,
            release_z=bird.morph.perch_height,
            **plan,
        )
        for t, z in CASES.values()
    ]
    rec, fail, fail_time = landing.fly_landings(bird, landing.stack_plans(members))
    print(f"plan {json.dumps(plan)}")
    for j, name in enumerate(CASES):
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
