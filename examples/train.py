"""Train a Go1 policy with the paper's adaptive energy reward.

    python examples/train.py                          # go1-flat on a GPU, cpu-smoke otherwise
    python examples/train.py --preset go1-flat --alpha 1.0 --seed 0 --run-dir runs/go1
    python examples/train.py --resume runs/go1        # continue from the last checkpoint
    tensorboard --logdir runs/go1                     # every metric, live

Writes RUN_DIR/config.json, metrics.jsonl, TensorBoard events, checkpoint.npz (whole
train state, atomic) and policy.npz (the policy, for evaluation and export).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--preset", default=None, help="cpu-smoke | go1-flat (default: go1-flat on GPU, else cpu-smoke)")
    p.add_argument("--alpha", type=float, default=None, help="energy weight α_en (default 1.0)")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--num-envs", type=int, default=None)
    p.add_argument("--total-steps", type=float, default=None, help="env steps, e.g. 2e8")
    p.add_argument("--max-minutes", type=float, default=None, help="stop (with a checkpoint) after this wall time")
    p.add_argument("--snapshot-every", type=float, default=None, help="seconds between policy snapshots")
    p.add_argument("--run-dir", default=None)
    p.add_argument("--resume", metavar="RUN_DIR", default=None, help="continue the run in RUN_DIR")
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)

    import jax

    from egait import presets, trainer

    preset = args.preset or ("go1-flat" if jax.default_backend() == "gpu" else "cpu-smoke")
    cfg = presets.with_overrides(presets.get_preset(preset), alpha=args.alpha, seed=args.seed,
                                 num_envs=args.num_envs, total_steps=args.total_steps)
    run_dir = args.resume or args.run_dir or os.path.join("runs", f"{preset}-{time.strftime('%Y%m%d-%H%M%S')}")
    print(f"egait: preset {preset}, {cfg.ppo.num_envs} envs on {jax.default_backend()} "
          f"({len(jax.devices())} device(s)), α_en {cfg.env.reward.energy}, run dir {run_dir}", flush=True)
    result = trainer.train(cfg, run_dir, resume=args.resume is not None, max_minutes=args.max_minutes,
                           snapshot_every_s=args.snapshot_every, progress=not args.no_progress)
    m = result.last_metrics[0]
    print(f"done: {result.iterations} iterations, {result.env_steps:.3g} env steps in {result.wall_s:.0f} s "
          f"(compile {result.compile_s:.0f} s, {result.steps_per_s:,.0f} steps/s); "
          f"episode return {m.get('episode/return', float('nan')):.3f}, "
          f"curriculum v_x ≤ {m.get('curriculum/max_vx', float('nan')):.1f} m/s")
    print(f"policy: {os.path.join(result.policy_dirs[0], 'policy.npz')}")


if __name__ == "__main__":
    main()
