"""Train several energy weights α_en (and seeds) in ONE program on one GPU (vmapped).

    python examples/sweep.py --alpha 0 0.5 1.0 1.5 --seeds 0 --run-dir runs/sweep [--max-minutes 8]
    python examples/sweep.py --resume --run-dir runs/sweep --total-steps 4.8e8 --max-minutes 9   # the next piece
    python examples/sweep.py --variant raw_released --compare norm_nominal   # + norm_nominal at α 1.0, same program

One run directory per policy: RUN_DIR/alpha_<α>_seed_<s>/ (metrics.jsonl, TensorBoard
events, policy.npz, and train_state.npz: the policy's train state without its env states and
Adam moments, a file of ≈ 5 MB that carries the run to another machine, see egait.run_pack);
RUN_DIR/checkpoint.npz holds the whole stacked train state. `--resume` continues from
checkpoint.npz, or from the train_state.npz files alone where checkpoint.npz was left behind
(envs then start new episodes, Adam new moments), exactly as saved: of the flags, only
--total-steps (to train longer), --max-minutes, --snapshot-every and --no-progress apply
(experiment flags equal to the saved ones are accepted). A --run-dir that already holds a run
is left alone unless --force (which deletes it and starts over). `--set PATH=VALUE` sets any
TrainConfig field, as for train.py.
"""

from __future__ import annotations

import argparse
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from egait import cli, policy_axis, presets  # noqa: E402  (no JAX: bad flags are reported before JAX starts)

DEFAULT_ALPHAS = [0.0, 0.5, 1.0, 1.5]
# the flags that define the experiment: a resume takes them from the run's config.json
EXPERIMENT_FLAGS = ("--alpha", "--seeds", "--preset", "--variant", "--compare", "--compare-alpha", "--num-envs",
                    "--set")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--alpha", type=cli.number(0.0), nargs="+", default=None,
                   help=f"energy weights α_en (default {' '.join(f'{a:g}' for a in DEFAULT_ALPHAS)})")
    p.add_argument("--seeds", type=cli.number(0, 2**32 - 1, whole=True), nargs="+", default=None, help="default 0")
    p.add_argument("--preset", default=None, choices=sorted(presets.PRESETS),
                   help="default: go1-flat on GPU, cpu-smoke otherwise")
    p.add_argument("--variant", default=None, choices=sorted(policy_axis.VARIANTS),
                   help="a training variant applied to the preset")
    p.add_argument("--compare", nargs="+", default=None, metavar="VARIANT", choices=sorted(policy_axis.VARIANTS),
                   help="also train these variants, at α --compare-alpha, in the same program")
    p.add_argument("--compare-alpha", type=cli.number(0.0), default=None, help="default 1.0")
    p.add_argument("--snapshot-every", type=cli.number(0.0, above=True), default=None,
                   help="seconds between policy snapshots")
    p.add_argument("--num-envs", type=cli.number(1, whole=True), default=None, help="envs per policy")
    cli.set_flag(p)
    p.add_argument("--total-steps", type=cli.number(1, whole=True), default=None, help="env steps per policy")
    p.add_argument("--max-minutes", type=cli.number(0.0, above=True), default=None,
                   help="stop (with a checkpoint) before the next train call would end past this wall time from "
                        "launch, compile included")
    p.add_argument("--run-dir", default="runs/sweep")
    p.add_argument("--resume", action="store_true", help="continue the run in --run-dir")
    p.add_argument("--force", action="store_true", help="delete the run in --run-dir and start over")
    p.add_argument("--no-progress", action="store_true")
    return p


def experiment(p: argparse.ArgumentParser, args: argparse.Namespace, base=None):
    """(preset, TrainConfig, alphas, seeds, variants) of a new sweep from the flags; `base` (a
    saved run's config) stands in for --preset and --variant where they are not given."""
    preset = args.preset or ("go1-flat" if base is None and _on_gpu() else "cpu-smoke")
    cfg = presets.get_preset(preset) if base is None or args.preset else base
    for flag, key in (("--num-envs", "num_envs"), ("--total-steps", "total_steps")):
        try:
            cfg = presets.with_overrides(cfg, **{key: getattr(args, key)})
        except ValueError as e:  # e.g. envs × horizon not divisible into the preset's minibatches
            cli.fail(p, flag, str(e))
    taken = {path: flag for flag, path in (("--num-envs", "ppo.num_envs"), ("--total-steps", "total_steps"))
             if base is None and getattr(args, cli.flag_name(flag)) is not None}
    cfg = cli.apply_sets(p, cfg, args.set, taken)
    if args.variant:
        cfg = policy_axis.get_variant(args.variant)(cfg)
    alphas, seeds = args.alpha or DEFAULT_ALPHAS, args.seeds or [0]
    for flag, values in (("--alpha", alphas), ("--seeds", seeds), ("--compare", args.compare or [])):
        if len(set(values)) < len(values):  # one policy directory each: no repeats
            cli.fail(p, flag, f"values must not repeat, got {values}")
    variants = None
    if args.compare:
        # every policy a named variant of its own: the sweep's, then the comparisons
        compare_alpha = 1.0 if args.compare_alpha is None else args.compare_alpha
        variants = policy_axis.compared_variants(cfg, alphas, seeds, args.compare, compare_alpha)
        alphas = seeds = None
    elif args.compare_alpha is not None:
        cli.fail(p, "--compare-alpha", "only with --compare")
    cli.check_num_envs(p, cfg.ppo.num_envs)
    return preset, cfg, alphas, seeds, variants


def resume_changes(p: argparse.ArgumentParser, args: argparse.Namespace, record) -> dict[str, list]:
    """What each given experiment flag would change in the saved run (`record`, a
    RunRecord): flag → [(what, saved, given)]. Flags not given take the saved values."""
    given = [f for f in EXPERIMENT_FLAGS if getattr(args, cli.flag_name(f)) is not None]
    if not given:
        return {}
    from egait import overrides

    sweep, compared = policy_axis.split_comparison(record.variants)
    saved_alphas = record.alphas or sorted({v.env.reward.alpha for v in sweep.values()})
    saved_seeds = record.seeds or sorted({v.seed for v in sweep.values()})
    filled = argparse.Namespace(**vars(args))
    for key, value in (("alpha", saved_alphas), ("seeds", saved_seeds), ("num_envs", record.config.ppo.num_envs),
                       ("total_steps", record.config.total_steps), ("compare", sorted(compared) or None),
                       ("compare_alpha", next(iter(compared.values())).env.reward.alpha if compared else None)):
        if getattr(args, key) is None or key == "total_steps":
            setattr(filled, key, value)
    _, cfg, alphas, seeds, variants = experiment(p, filled, base=record.config)
    changes = [(f"config.{k}", a, b) for k, a, b in overrides.changed_paths(record.config, cfg)]
    changes += [(k, a, b) for k, a, b in (("alphas", saved_alphas, filled.alpha), ("seeds", saved_seeds, filled.seeds))
                if [float(x) for x in a] != [float(x) for x in b]]
    if sorted(variants or {}) != sorted(record.variants or {}):
        changes.append(("variants", sorted(record.variants or {}), sorted(variants or {})))
    else:
        changes += [(f"variants.{n}.{k}", a, b) for n in variants or {}
                    for k, a, b in overrides.changed_paths(record.variants[n], variants[n])]

    def flag_of(what):
        path = what.split(".", 1)[1] if what.startswith("config.") else what
        if cli.set_of(path, args.set):
            return cli.set_of(path, args.set)
        by_key = {"alphas": "--alpha", "seeds": "--seeds", "ppo.num_envs": "--num-envs", "variants": "--compare"}
        flag = by_key.get(path)
        if flag in given:
            return flag
        named = [f"{f} {getattr(args, cli.flag_name(f))}" if f in ("--preset", "--variant") else f
                 for f in given if f in ("--preset", "--variant", "--compare", "--compare-alpha")]
        return " ".join(named) or given[0]

    return cli.blame(changes, flag_of)


def _on_gpu() -> bool:
    import jax

    return jax.default_backend() == "gpu"


def main(argv=None) -> int:
    p = build_parser()
    args = p.parse_args(argv)
    if args.resume:
        record = cli.saved_run(p, "--run-dir", args.run_dir)
        cli.refuse_with_resume(p, args, args.run_dir, resume_changes(p, args, record), other_flags=("--force",))
    import jax

    options = dict(max_minutes=args.max_minutes, snapshot_every_s=args.snapshot_every, progress=not args.no_progress)
    resume_cmd = ["python", cli.typed_path(__file__), "--resume", "--run-dir", args.run_dir]
    try:
        if args.resume:
            r = cli.resume_run(p, "--run-dir", args.run_dir, args.total_steps, **options)
            if r is None:
                return 0
        else:
            preset, cfg, alphas, seeds, variants = experiment(p, args)
            n = len(variants) if variants else len(alphas) * len(seeds)
            print(f"egait sweep: {n} policies (α {args.alpha or DEFAULT_ALPHAS} × seeds {args.seeds or [0]}"
                  f"{', and ' + ', '.join(args.compare) if args.compare else ''}), {cfg.ppo.num_envs} envs each, "
                  f"preset {preset}, on {jax.default_backend()}", flush=True)
            r = cli.start_run(p, cfg, args.run_dir, force=args.force,
                              exists_hint="--resume continues it, --force deletes it and starts over", alphas=alphas,
                              seeds=seeds, variants=variants, **options)
    except FloatingPointError as e:  # training diverged: the last good checkpoint is kept
        print(f"error: {e}", file=sys.stderr)
        return 1
    n = len(r.policy_dirs)
    print(cli.train_summary(r) + (f"; {r.steps_per_s * n:,.0f} env steps/s over all {n} policies"
                                  if r.steps_per_s > 0 else ""))
    for i, (d, m) in enumerate(zip(r.policy_dirs, r.last_metrics)):
        if m:
            ret = r.episode_return(i)
            print(f"  {d}: episode return {'– (no episode ended yet)' if ret is None else f'{ret:.3f}'}, "
                  f"curriculum v_x ≤ {m['curriculum/max_vx']:.1f}")
    print(cli.next_steps(os.path.dirname(os.path.abspath(__file__)), r.policy_dirs, resume_cmd, r.finished,
                         r.total_steps, r.run_dir))
    return 0


if __name__ == "__main__":
    sys.exit(main())
