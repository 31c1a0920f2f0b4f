r"""Training throughput: env steps per second of the whole jitted train step (rollout +
curriculum + normalizer + GAE + PPO epochs) on the go1-flat configuration, compile time apart.

    python benchmarks/train_throughput.py --num-envs 4096 8192 --iterations 10 \
        --json benchmarks/results/train_throughput_gpu.json

`--devices N` shards the envs over the first N visible devices (data parallel).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import jax
import numpy as np

from benchmarks.env_throughput import markdown_table, write_json


def bench(num_envs: int, iterations: int, steps_per_call: int, num_devices: int | None) -> dict:
    from egait import networks as nw
    from egait import ppo, presets
    from egait.env import Env

    cfg = presets.go1_flat()
    cfg = dataclasses.replace(cfg, ppo=dataclasses.replace(cfg.ppo, num_envs=num_envs), steps_per_call=steps_per_call)
    devices = jax.devices()[: num_devices or len(jax.devices())]
    t0 = time.perf_counter()
    env = Env(cfg.env)
    nets = nw.make_networks(env.action_size, cfg.network)
    ts = jax.jit(lambda k: ppo.init_train_state(env, nets, cfg, k))(jax.random.PRNGKey(0))
    ts = jax.tree.map(lambda x: x.copy(), ts)
    ts = ppo.shard_train_state(ts, ppo.env_mesh(devices))
    jax.block_until_ready(ts)
    init_s = time.perf_counter() - t0
    fn = ppo.make_train_fn(env, nets, cfg)
    t0 = time.perf_counter()
    ts, m = fn(ts)
    jax.block_until_ready(ts)
    first_s = time.perf_counter() - t0
    calls = max(1, iterations // steps_per_call)
    t0 = time.perf_counter()
    for _ in range(calls):
        ts, m = fn(ts)
    jax.block_until_ready(ts)
    run_s = time.perf_counter() - t0
    steps = calls * steps_per_call * cfg.steps_per_iteration
    # first call = compile + one call's work; subtract the steady-state time of that work
    compile_s = max(0.0, first_s - run_s / calls)
    return {"num_envs": num_envs, "devices": len(devices), "iterations": calls * steps_per_call,
            "steps_per_call": steps_per_call, "env_steps": steps, "init_s": init_s, "compile_s": compile_s,
            "first_call_s": first_s, "run_s": run_s, "env_steps_per_s": steps / run_s,
            "iteration_s": run_s / (calls * steps_per_call),
            "diverged_resets_last": float(np.asarray(m["env/diverged_resets"])),
            "config": {"horizon": cfg.ppo.horizon, "epochs": cfg.ppo.epochs, "minibatches": cfg.ppo.minibatches,
                       "actor_hidden": cfg.network.actor_hidden, "obs": env.obs_size}}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--num-envs", type=int, nargs="+", default=[256])
    p.add_argument("--iterations", type=int, default=10)
    p.add_argument("--steps-per-call", type=int, default=5)
    p.add_argument("--devices", type=int, default=None)
    from benchmarks.provenance import json_flags

    json_flags(p)
    args = p.parse_args(argv)
    from benchmarks.provenance import refuse_existing_json

    refuse_existing_json(p, args)
    rows = []
    for n in args.num_envs:
        r = bench(n, args.iterations, args.steps_per_call, args.devices)
        rows.append(r)
        print(f"{n:6d} envs on {r['devices']} device(s): {r['env_steps_per_s']:12,.0f} env-steps/s, "
              f"{r['iteration_s'] * 1e3:.0f} ms/iteration, compile {r['compile_s']:.1f} s", flush=True)
    print("\n" + markdown_table(("envs", "devices", "env-steps/s", "ms / iteration", "compile s"), [
        (r["num_envs"], r["devices"], f"{r['env_steps_per_s']:,.0f}", f"{r['iteration_s'] * 1e3:.0f}",
         f"{r['compile_s']:.1f}") for r in rows]))
    if args.json:
        write_json(args.json, "train_throughput", num_visible_devices=len(jax.devices()), results=rows)


if __name__ == "__main__":
    main()
