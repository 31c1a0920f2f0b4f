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

`--checkouts` compares commits back to back, at the same load: each directory is a checkout of
egait (`git worktree add /tmp/egait-3c1b916 3c1b916`) whose package is compiled, in turn, by a
process of its own; "." is this one.

    python benchmarks/compile_time.py --presets cpu-smoke --repeats 2 \
        --checkouts /tmp/egait-3c1b916 /tmp/egait-3ad8327 . \
        --json benchmarks/results/compile_time_regression_cpu.json
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

_REPO = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
if not os.environ.get("EGAIT_CHECKOUT"):  # a process compiling another checkout finds egait there
    sys.path.insert(0, _REPO)

import jax  # noqa: E402


def compile_once(preset: str) -> dict:
    """Builds the preset's env and train function and times lowering and compiling it."""
    from egait import networks as nw
    from egait import ppo, presets
    from egait.env import Env  # as the trainer builds it (and as older commits spell it)

    cfg = presets.get_preset(preset)
    env = Env(cfg.env)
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
                       "robot": cfg.env.robot, "terrain": getattr(cfg.env, "terrain", "flat"),
                       "actuator": getattr(cfg.env, "actuator", "pd"), "actor_hidden": cfg.network.actor_hidden,
                       "estimator": list(getattr(getattr(cfg.network, "estimator", None), "terms", ()))}}


def _commit(checkout: str) -> str:
    out = subprocess.run(["git", "-C", checkout, "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    return out.stdout.strip() or "?"


def _in_checkout(checkout: str, preset: str, repeats: int) -> dict:
    """`bench` run by a fresh process on another checkout's egait."""
    env = dict(os.environ, PYTHONPATH=os.path.abspath(checkout), EGAIT_CHECKOUT="1")
    code = f"import json, compile_time; print(json.dumps(compile_time.bench({preset!r}, {repeats})))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         cwd=os.path.dirname(os.path.abspath(__file__)))
    if out.returncode != 0:
        raise SystemExit(f"compile_time: {checkout}: {out.stderr.strip().splitlines()[-1]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None):
    from benchmarks.env_throughput import markdown_table, write_json
    from egait import presets

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--presets", nargs="+", default=["cpu-smoke"], choices=sorted(presets.PRESETS))
    p.add_argument("--repeats", type=int, default=1)
    p.add_argument("--checkouts", nargs="+", default=None, help="egait checkouts to compare (\".\": this one)")
    from benchmarks.provenance import json_flags

    json_flags(p)
    args = p.parse_args(argv)
    from benchmarks.provenance import refuse_existing_json

    refuse_existing_json(p, args)
    if args.repeats < 1:
        p.error(f"argument --repeats: must be at least 1, got {args.repeats}")
    for c in args.checkouts or ():
        if not os.path.isdir(os.path.join(c, "egait")):
            p.error(f"argument --checkouts: {c} is no egait checkout (no egait/ inside)")
    rows = []
    for name in args.presets:
        for checkout in args.checkouts or [None]:
            r = bench(name, args.repeats) if checkout is None else _in_checkout(checkout, name, args.repeats)
            r["commit"] = _commit(checkout or _REPO)
            rows.append(r)
            print(f"{name} at {r['commit']}: lower {r['lower_s']:.1f} s, compile {r['compile_s']:.1f} s "
                  f"(CPU {r['compile_cpu_s']:.1f} s)", flush=True)
    print("\n" + markdown_table(("preset", "commit", "envs", "steps/call", "lower s", "compile s", "compile CPU s"), [
        (r["preset"], r["commit"], r["config"]["num_envs"], r["config"]["steps_per_call"], f"{r['lower_s']:.1f}",
         f"{r['compile_s']:.1f}", f"{r['compile_cpu_s']:.1f}") for r in rows]))
    if args.json:
        write_json(args.json, "compile_time", config=vars(args), xla_flags=os.environ.get("XLA_FLAGS", ""),
                   load_average=os.getloadavg(), results=rows)

if __name__ == "__main__":
    main()
