"""Train a Go1 (or ANYmal-C) policy with the paper's adaptive energy reward.

    python examples/train.py                          # go1-flat on a GPU, cpu-smoke otherwise
    python examples/train.py --preset go1-flat --alpha 1.0 --seed 0 --run-dir runs/go1
    python examples/train.py --preset anymal-flat --run-dir runs/anymal             # ANYmal-C, legged_gym's reward
    python examples/train.py --preset anymal-flat-energy --run-dir runs/anymal-en   # ANYmal-C, the paper's reward
    python examples/train.py --resume runs/go1        # continue from the last checkpoint
    python examples/train.py --resume runs/go1 --total-steps 1e9   # train a finished run longer
    tensorboard --logdir runs/go1                     # every metric, live

Writes RUN_DIR/config.json, metrics.jsonl, TensorBoard events, checkpoint.npz (whole
train state, atomic) and policy.npz (the policy, for evaluation and export). A run
directory that already holds a run is left alone: --resume continues it, --force deletes it
and starts over. A resume continues the experiment exactly as saved: of the flags, only
--total-steps (to train longer), --max-minutes, --snapshot-every and --no-progress apply.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from egait import cli, presets  # noqa: E402  (no JAX: bad flags are reported before JAX starts)

# the flags that define the experiment: a resume takes them from the run's config.json
EXPERIMENT_FLAGS = ("--preset", "--alpha", "--seed", "--num-envs")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--preset", default=None, choices=sorted(presets.PRESETS),
                   help="default: go1-flat on a GPU, cpu-smoke otherwise")
    p.add_argument("--alpha", type=cli.number(0.0), default=None, help="energy weight α_en (default 1.0)")
    p.add_argument("--seed", type=cli.number(0, 2**32 - 1, whole=True), default=None)
    p.add_argument("--num-envs", type=cli.number(1, whole=True), default=None)
    p.add_argument("--total-steps", type=cli.number(1, whole=True), default=None, help="env steps, e.g. 2e8")
    p.add_argument("--max-minutes", type=cli.number(0.0, above=True), default=None,
                   help="stop (with a checkpoint) before the next train call would end past this wall time from "
                        "launch, compile included")
    p.add_argument("--snapshot-every", type=cli.number(0.0, above=True), default=None,
                   help="seconds between policy snapshots")
    p.add_argument("--run-dir", default=None, help="a new directory (default: runs/PRESET-DATE-TIME)")
    p.add_argument("--resume", metavar="RUN_DIR", default=None, help="continue the run in RUN_DIR")
    p.add_argument("--force", action="store_true", help="delete the run in --run-dir and start over")
    p.add_argument("--no-progress", action="store_true")
    return p


def main(argv=None) -> int:
    p = build_parser()
    args = p.parse_args(argv)
    if args.resume is not None:
        cli.refuse_with_resume(p, args, EXPERIMENT_FLAGS, args.resume, other_flags=("--run-dir", "--force"))
    import jax

    options = dict(max_minutes=args.max_minutes, snapshot_every_s=args.snapshot_every, progress=not args.no_progress)
    try:
        if args.resume is not None:
            run_dir = args.resume
            result = cli.resume_run(p, "--resume", run_dir, args.total_steps, **options)
            if result is None:
                return 0
        else:
            preset = args.preset or ("go1-flat" if jax.default_backend() == "gpu" else "cpu-smoke")
            cfg = presets.get_preset(preset)
            for flag, key in (("--alpha", "alpha"), ("--seed", "seed"), ("--num-envs", "num_envs"),
                              ("--total-steps", "total_steps")):
                try:
                    cfg = presets.with_overrides(cfg, **{key: getattr(args, key)})
                except ValueError as e:  # e.g. envs × horizon not divisible into the preset's minibatches
                    cli.fail(p, flag, str(e))
            cli.check_num_envs(p, cfg.ppo.num_envs)
            run_dir = args.run_dir or os.path.join("runs", f"{preset}-{time.strftime('%Y%m%d-%H%M%S')}")
            print(f"egait: preset {preset}, {cfg.ppo.num_envs} envs on {jax.default_backend()} "
                  f"({len(jax.devices())} device(s)), α_en {cfg.env.reward.energy}, run dir {run_dir}", flush=True)
            result = cli.start_run(p, cfg, run_dir, force=args.force,
                                   exists_hint=f"--resume {run_dir} continues it, --force deletes it and starts over",
                                   **options)
    except FloatingPointError as e:  # training diverged: the last good checkpoint is kept
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(cli.train_summary(result))
    print(f"policy: {os.path.join(result.policy_dirs[0], 'policy.npz')}")
    print(cli.next_steps(os.path.dirname(os.path.abspath(__file__)), result.policy_dirs,
                         ["python", cli.typed_path(__file__), "--resume", run_dir], result.finished,
                         result.total_steps, result.run_dir))
    return 0


if __name__ == "__main__":
    sys.exit(main())
