"""Why egait detects trunk/leg ground contact geometrically: the cost of making those
geoms collide in MJX instead.

Times egait's batched Go1 step (scanned, as env_throughput.py) twice in one process: with
the shipped model (only the 4 foot spheres collide; trunk, hip, thigh and calf contact are
computed from each primitive's lowest point) and with every trunk/hip/thigh/calf primitive
made to collide with the floor as well (MJX contacts; the geometric detection is unchanged,
so both compute the same rewards and terminations).

    python benchmarks/contact_model.py --num-envs 256 --steps 20 --json benchmarks/results/contact_model_cpu.json
"""

from __future__ import annotations

import argparse
import json
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import jax
import mujoco
import numpy as np
from mujoco import mjx

from benchmarks.env_throughput import time_scan
from benchmarks.provenance import record_header


def bench(num_envs: int, steps: int, all_contacts: bool) -> dict:
    from egait.config import EnvConfig
    from egait.env import Env

    env = Env(EnvConfig())
    if all_contacts:
        m = env.mj_model
        body_geoms = np.concatenate([env.layout.term_geoms, env.layout.coll_geoms])
        m.geom_contype[body_geoms] = 1
        m.geom_conaffinity[body_geoms] = 0
        env.mjx_model = mjx.put_model(m)
        d = mujoco.MjData(m)  # the reset template must carry the new contact count
        d.qpos[:] = env.layout.qpos0
        mujoco.mj_forward(m, d)
        env._template = mjx.put_data(m, d)
    params = env.default_params()
    state = jax.jit(jax.vmap(env.reset, in_axes=(None, 0)))(params, jax.random.split(jax.random.PRNGKey(0), num_envs))
    vstep = jax.vmap(env.step, in_axes=(None, 0, 0))

    def step(s, k):
        return vstep(params, s, 0.3 * jax.random.normal(k, (num_envs, env.action_size)))

    compile_s, run_s = time_scan(step, state, steps, jax.random.PRNGKey(1))
    return {"contacts": "all trunk/leg primitives + feet" if all_contacts else "feet only (shipped)",
            "num_envs": num_envs, "steps": steps, "compile_s": compile_s, "env_steps_per_s": num_envs * steps / run_s}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--num-envs", type=int, default=256)
    p.add_argument("--steps", type=int, default=20)
    from benchmarks.provenance import json_flags

    json_flags(p)
    args = p.parse_args(argv)
    from benchmarks.provenance import refuse_existing_json

    refuse_existing_json(p, args)
    rows = [bench(args.num_envs, args.steps, False), bench(args.num_envs, args.steps, True)]
    print("| contacts | envs | env-steps/s | compile s |\n|---|---|---|---|")
    for r in rows:
        print(f"| {r['contacts']} | {r['num_envs']} | {r['env_steps_per_s']:,.0f} | {r['compile_s']:.1f} |")
    print(f"feet-only / all-contacts: {rows[0]['env_steps_per_s'] / rows[1]['env_steps_per_s']:.2f}×")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({**record_header("contact_model"),
                       "config": vars(args), "results": rows}, f, indent=2)


if __name__ == "__main__":
    main()
