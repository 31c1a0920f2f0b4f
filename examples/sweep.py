"""Train several energy weights α_en (and seeds) in ONE program on one GPU (vmapped).

    python examples/sweep.py --alpha 0 0.5 1.0 1.5 --seeds 0 --run-dir runs/sweep [--max-minutes 8]
    python examples/sweep.py --resume --run-dir runs/sweep --total-steps 4.8e8 --max-minutes 9   # the next piece
    python examples/sweep.py --variant raw_released --compare norm_nominal   # + norm_nominal at α 1.0, same program

One run directory per policy: RUN_DIR/alpha_<α>_seed_<s>/ (metrics.jsonl, TensorBoard
events, policy.npz, and train_state.npz: the policy's train state without its env states, a
file of ≈ 14 MB that carries the run to another machine); RUN_DIR/checkpoint.npz holds the
whole stacked train state. `--resume` continues from checkpoint.npz, or from the
train_state.npz files alone where checkpoint.npz was left behind (envs then start new
episodes).
"""

from __future__ import annotations

import argparse
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--alpha", type=float, nargs="+", default=[0.0, 0.5, 1.0, 1.5])
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--preset", default=None, help="default: go1-flat on GPU, cpu-smoke otherwise")
    p.add_argument("--variant", default=None, help="a training variant of egait.presets.VARIANTS applied to the preset")
    p.add_argument("--compare", nargs="+", default=(), metavar="VARIANT",
                   help="also train these variants of egait.presets.VARIANTS, at α --compare-alpha, in the same program")
    p.add_argument("--compare-alpha", type=float, default=1.0)
    p.add_argument("--snapshot-every", type=float, default=None, help="seconds between policy snapshots")
    p.add_argument("--num-envs", type=int, default=None, help="envs per policy")
    p.add_argument("--total-steps", type=float, default=None, help="env steps per policy")
    p.add_argument("--max-minutes", type=float, default=None)
    p.add_argument("--run-dir", default="runs/sweep")
    p.add_argument("--resume", action="store_true")
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    import jax

    from egait import presets, trainer

    preset = args.preset or ("go1-flat" if jax.default_backend() == "gpu" else "cpu-smoke")
    cfg = presets.with_overrides(presets.get_preset(preset), num_envs=args.num_envs or None,
                                 total_steps=args.total_steps or None)
    if args.variant:
        cfg = presets.get_variant(args.variant)(cfg)
    alphas, seeds, variants = args.alpha, args.seeds, None
    if args.compare:
        # every policy a named variant of its own: the sweep's, then the comparisons
        at = trainer.with_alpha_seed
        variants = {f"alpha_{a:g}_seed_{s}": at(cfg, a, s) for a in args.alpha for s in args.seeds}
        variants.update({f"{v}_alpha_{args.compare_alpha:g}_seed_{args.seeds[0]}": at(
            presets.get_variant(v)(cfg), args.compare_alpha, args.seeds[0]) for v in args.compare})
        alphas = seeds = None
    n = len(variants) if variants else len(args.alpha) * len(args.seeds)
    print(f"egait sweep: {n} policies (α {args.alpha} × seeds {args.seeds}"
          f"{', and ' + ', '.join(args.compare) if args.compare else ''}), {cfg.ppo.num_envs} envs each, "
          f"preset {preset}, on {jax.default_backend()}", flush=True)
    r = trainer.train(cfg, args.run_dir, alphas=alphas, seeds=seeds, variants=variants, resume=args.resume,
                      max_minutes=args.max_minutes, snapshot_every_s=args.snapshot_every,
                      progress=not args.no_progress)
    print(f"done: {r.iterations} iterations, {r.env_steps:.3g} env steps per policy in {r.wall_s:.0f} s "
          f"(compile {r.compile_s:.0f} s, {r.steps_per_s * n:,.0f} env-steps/s over all policies)")
    for d, m in zip(r.policy_dirs, r.last_metrics):
        print(f"  {d}: episode return {m.get('episode/return', float('nan')):.3f}, "
              f"curriculum v_x ≤ {m.get('curriculum/max_vx', float('nan')):.1f}")


if __name__ == "__main__":
    main()
