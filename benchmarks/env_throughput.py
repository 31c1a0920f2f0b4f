r"""Env steps per second of egait's jitted, batched Go1 step — and MuJoCo Playground's
Go1JoystickFlatTerrain (impl "jax") side by side in the same process when `playground` is
importable.

Both are timed as a `lax.scan` of `--steps` control steps inside one jit (a Python loop of
jitted steps would measure host round trips, not physics); compile time is reported apart.
egait runs its training configuration: 4 substeps of 0.005 s, explicit PD torques, domain
randomization, noisy 30-step observation history, geometric trunk/leg contact checks and the
full reward. Actions are small random values drawn inside the scan.

Each env count is timed on every terrain of `--terrains` (default: "flat", the floor plane with
its 4 sphere–plane contacts, and "rough_slope", the paper's height field with MJX's
height-field–sphere contacts, 4 per foot, and the terrain-relative contact checks and
curriculum), so that the cost of the height-field path is measured at the same env count.

    python benchmarks/env_throughput.py --num-envs 4096 8192 --steps 100 \
        --json benchmarks/results/env_throughput_gpu.json
"""

from __future__ import annotations

import argparse
import json
import os
import struct
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import jax
import jax.numpy as jnp
import numpy as np

from benchmarks.provenance import record_header


def markdown_table(header, rows) -> str:
    """A Markdown table of `rows` (cells already formatted) under `header`."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(lines + ["| " + " | ".join(str(c) for c in r) + " |" for r in rows])


def write_json(path: str, benchmark: str, **record) -> None:
    """Writes a benchmark's results to `path` after `provenance.record_header` (device, versions, command)."""
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, "w") as f:
        json.dump({**record_header(benchmark), **record}, f, indent=2)


def time_scan(step, state, steps: int, key, repeats: int = 3) -> tuple[float, float]:
    """(compile s, best run s) of `steps` scanned steps."""

    def run(state, key):
        def body(carry, k):
            return step(carry, k), None

        state, _ = jax.lax.scan(body, state, jax.random.split(key, steps))
        return state

    t0 = time.perf_counter()
    compiled = jax.jit(run).lower(state, key).compile()
    compile_s = time.perf_counter() - t0
    best = float("inf")
    for r in range(repeats):
        t0 = time.perf_counter()
        out = compiled(state, jax.random.fold_in(key, r))
        jax.block_until_ready(out)
        best = min(best, time.perf_counter() - t0)
    return compile_s, best


def bench_egait(num_envs: int, steps: int, terrain: str = "flat") -> dict:
    from egait.config import EnvConfig
    from egait.env import Env

    env = Env(EnvConfig(terrain=terrain))
    params = env.default_params()
    state = jax.jit(jax.vmap(env.reset, in_axes=(None, 0)))(params, jax.random.split(jax.random.PRNGKey(0), num_envs))
    vstep = jax.vmap(env.step, in_axes=(None, 0, 0))

    def step(s, k):
        a = 0.3 * jax.random.normal(k, (num_envs, env.action_size))
        return vstep(params, s, a)

    compile_s, run_s = time_scan(step, state, steps, jax.random.PRNGKey(1))
    return {"impl": "egait", "terrain": terrain, "num_envs": num_envs, "steps": steps, "compile_s": compile_s,
            "run_s": run_s,
            "env_steps_per_s": num_envs * steps / run_s, "substeps_per_step": env.config.decimation,
            "sim_dt": env.config.sim_dt}


def _placeholder_meshes() -> None:
    """Playground's Go1 XML references menagerie meshes (visual only, no mass): write tiny
    tetrahedra in their place so that nothing is downloaded."""
    from mujoco_playground._src import mjx_env

    assets = mjx_env.MENAGERIE_PATH / "unitree_go1" / "assets"
    os.makedirs(str(assets), exist_ok=True)
    # binary STL (MuJoCo reads no ASCII STL): one tetrahedron, 4 facets
    v = np.array([[0, 0, 0], [0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.01]], np.float32)
    faces = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]
    body = b"".join(np.zeros(3, np.float32).tobytes() + v[list(f)].tobytes() + b"\0\0" for f in faces)
    stl = b"\0" * 80 + struct.pack("<I", len(faces)) + body
    for name in ("trunk", "hip", "thigh_mirror", "calf", "thigh"):
        p = os.path.join(str(assets), f"{name}.stl")
        if not os.path.exists(p):
            with open(p, "wb") as f:
                f.write(stl)


def bench_playground(num_envs: int, steps: int) -> dict:
    _placeholder_meshes()
    from mujoco_playground import registry

    name = "Go1JoystickFlatTerrain"
    env = registry.load(name, config_overrides={"impl": "jax"})
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), num_envs))
    vstep = jax.jit(jax.vmap(env.step))
    zeros = jnp.zeros((num_envs, env.action_size))

    def step(s, k):
        return jax.vmap(env.step)(s, zeros)

    del vstep
    compile_s, run_s = time_scan(step, state, steps, jax.random.PRNGKey(1))
    return {"impl": "playground(jax)", "env": name, "terrain": "flat", "num_envs": num_envs, "steps": steps,
            "compile_s": compile_s, "run_s": run_s, "env_steps_per_s": num_envs * steps / run_s,
            "substeps_per_step": int(round(env._config.ctrl_dt / env._config.sim_dt)), "sim_dt": env._config.sim_dt}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--num-envs", type=int, nargs="+", default=[1024])
    p.add_argument("--steps", type=int, default=100)
    from benchmarks.provenance import json_flags

    json_flags(p)
    p.add_argument("--no-playground", action="store_true")
    p.add_argument("--terrains", nargs="+", default=["flat", "rough_slope"],
                   help="egait terrains to time at each env count (egait.terrain.TERRAINS)")
    args = p.parse_args(argv)
    from benchmarks.provenance import refuse_existing_json

    refuse_existing_json(p, args)

    have_pg = False
    if not args.no_playground:
        try:
            import mujoco_playground  # noqa: F401

            have_pg = True
        except ImportError as e:
            print(f"playground not importable ({e}); measuring egait alone", flush=True)
    rows = []
    for n in args.num_envs:
        for terrain in args.terrains:
            rows.append(bench_egait(n, args.steps, terrain))
            print(f"egait {terrain:12s} {n:6d} envs: {rows[-1]['env_steps_per_s']:12,.0f} env-steps/s  "
                  f"(compile {rows[-1]['compile_s']:.1f} s)", flush=True)
        if have_pg:
            rows.append(bench_playground(n, args.steps))
            print(f"playground  {n:6d} envs: {rows[-1]['env_steps_per_s']:12,.0f} env-steps/s  "
                  f"(compile {rows[-1]['compile_s']:.1f} s)", flush=True)
    print("\n" + markdown_table(("impl", "terrain", "envs", "env-steps/s", "compile s", "substeps × dt"), [
        (r["impl"], r["terrain"], r["num_envs"], f"{r['env_steps_per_s']:,.0f}", f"{r['compile_s']:.1f}",
         f"{r['substeps_per_step']} × {r['sim_dt']}") for r in rows]))
    ratios, terrain_cost = {}, {}
    for n in args.num_envs:
        e = [r for r in rows if r["num_envs"] == n and r["impl"] == "egait" and r["terrain"] == "flat"]
        for r in rows:
            if r["num_envs"] == n and r["impl"] == "egait" and r["terrain"] != "flat" and e:
                # how many times longer a step takes than on the floor plane, at the same env count
                terrain_cost.setdefault(r["terrain"], {})[str(n)] = e[0]["env_steps_per_s"] / r["env_steps_per_s"]
                print(f"{r['terrain']} / flat step time at {n} envs: {terrain_cost[r['terrain']][str(n)]:.2f}×")
        g = [r for r in rows if r["num_envs"] == n and r["impl"] != "egait"]
        if e and g:
            ratios[str(n)] = e[0]["env_steps_per_s"] / g[0]["env_steps_per_s"]
            print(f"egait / playground at {n} envs: {ratios[str(n)]:.2f}×")
    if args.json:
        write_json(args.json, "env_throughput", config={"num_envs": args.num_envs, "steps": args.steps,
                                                        "terrains": args.terrains},
                   results=rows, egait_over_playground=ratios, terrain_over_flat_time=terrain_cost)


if __name__ == "__main__":
    main()
