r"""Compile time of each preset's train step: the one jitted program `examples/train.py` compiles
before its first iteration ("compiling… N s"), lowered and compiled from abstract shapes as the
trainer does (one policy, `steps_per_call` train steps scanned), without allocating the envs.

    python benchmarks/compile_time.py --presets cpu-smoke go1-flat --repeats 2 \
        --json benchmarks/results/compile_time_cpu.json

Each preset is compiled `--repeats` times in fresh jits (JAX's in-memory cache would return the
first executable; the persistent cache is off unless JAX_COMPILATION_CACHE_DIR is set); the
best wall time is reported with the process CPU time of the same compile, which a shared host
disturbs less. XLA_FLAGS (e.g. the tests' `--xla_llvm_disable_expensive_passes=true`) are
recorded with the results.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import jax

from benchmarks.env_throughput import markdown_table, write_json


def compile_once(preset: str) -> dict:
    """Builds the preset's env and train function and times lowering and compiling it."""
    from egait import networks as nw
    from egait import ppo, presets, trainer

    cfg = presets.get_preset(preset)
    env = trainer.mjx_env(cfg.env)
    nets = nw.make_networks(env.action_size, cfg.network)
    keys = jax.random.split(jax.random.PRNGKey(0), 1)
    ts = jax.eval_shape(jax.vmap(lambda k: ppo.init_train_state(env, nets, cfg, k)), keys)  # shapes only
    fn = ppo.make_train_fn(env, nets, cfg, num_policies=1)
    w0, c0 = time.perf_counter(), time.process_time()
    lowered = fn.lower(ts)
    w1, c1 = time.perf_counter(), time.process_time()
    lowered.compile()
    w2, c2 = time.perf_counter(), time.process_time()
    return {"lower_s": w1 - w0, "compile_s": w2 - w1, "compile_cpu_s": c2 - c1, "lower_cpu_s": c1 - c0,
            "hlo_chars": len(lowered.as_text())}


def bench(preset: str, repeats: int) -> dict:
    from egait import presets

    cfg = presets.get_preset(preset)
    runs = [compile_once(preset) for _ in range(repeats)]
    best = min(runs, key=lambda r: r["compile_s"])
    return {"preset": preset, "repeats": repeats, **best, "all_compile_s": [r["compile_s"] for r in runs],
            "config": {"num_envs": cfg.ppo.num_envs, "horizon": cfg.ppo.horizon, "epochs": cfg.ppo.epochs,
                       "minibatches": cfg.ppo.minibatches, "steps_per_call": cfg.steps_per_call,
                       "robot": cfg.env.robot, "terrain": cfg.env.terrain, "actuator": cfg.env.actuator,
                       "actor_hidden": cfg.network.actor_hidden,
                       "estimator": list(cfg.network.estimator.terms)}}


def main(argv=None):
    from egait import presets

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--presets", nargs="+", default=["cpu-smoke"], choices=sorted(presets.PRESETS))
    p.add_argument("--repeats", type=int, default=1)
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    rows = []
    for name in args.presets:
        r = bench(name, args.repeats)
        rows.append(r)
        print(f"{name}: lower {r['lower_s']:.1f} s, compile {r['compile_s']:.1f} s "
              f"(CPU {r['compile_cpu_s']:.1f} s)", flush=True)
    print("\n" + markdown_table(("preset", "envs", "steps/call", "lower s", "compile s", "compile CPU s"), [
        (r["preset"], r["config"]["num_envs"], r["config"]["steps_per_call"], f"{r['lower_s']:.1f}",
         f"{r['compile_s']:.1f}", f"{r['compile_cpu_s']:.1f}") for r in rows]))
    if args.json:
        write_json(args.json, "compile_time", config=vars(args), xla_flags=os.environ.get("XLA_FLAGS", ""),
                   load_average=os.getloadavg(), results=rows)

if __name__ == "__main__":
    main()
