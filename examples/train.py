"""Train a Go1 (or ANYmal-C) policy with the paper's adaptive energy reward.

    python examples/train.py                          # go1-flat on a GPU, cpu-smoke otherwise
    python examples/train.py --preset go1-flat --alpha 1.0 --seed 0 --run-dir runs/go1
    python examples/train.py --preset anymal-flat --run-dir runs/anymal             # ANYmal-C, legged_gym's reward
    python examples/train.py --preset anymal-flat-energy --run-dir runs/anymal-en   # ANYmal-C, the paper's reward
    python examples/train.py --preset go1-rough --smoke          # the preset's pipeline, as long as cpu-smoke
    python examples/train.py --set env.terrain=rough_slope --set ppo.learning_rate=3e-4   # any config field
    python examples/train.py --preset go1-hardware --init-from runs/go1   # warm start from a trained policy
    python examples/train.py --resume runs/go1        # continue from the last checkpoint
    python examples/train.py --resume runs/go1 --total-steps 1e9   # train a finished run longer
    tensorboard --logdir runs/go1                     # every metric, live

Writes RUN_DIR/config.json, metrics.jsonl, TensorBoard events, checkpoint.npz (whole
train state, atomic) and policy.npz (the policy, for evaluation and export). A run
directory that already holds a run is left alone: --resume continues it, --force deletes it
and starts over. A resume continues the experiment exactly as saved: of the flags, only
--total-steps (to train longer), --max-minutes, --snapshot-every and --no-progress apply; the
experiment flags (--preset, --smoke, --alpha, --seed, --num-envs, --set) are accepted where they
equal the saved experiment and refused where they would change it.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from egait import cli, presets  # noqa: E402  (no JAX: bad flags are reported before JAX starts)

# the flags that define the experiment: a resume takes them from the run's config.json
EXPERIMENT_FLAGS = ("--preset", "--smoke", "--alpha", "--seed", "--num-envs", "--set")
# the field each dedicated flag sets (a --set of the same field is refused: give it once)
FLAG_FIELDS = {"--alpha": "env.reward.alpha", "--seed": "seed", "--num-envs": "ppo.num_envs",
               "--total-steps": "total_steps"}


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--preset", default=None, choices=sorted(presets.PRESETS),
                   help="default: go1-flat on a GPU, cpu-smoke otherwise")
    p.add_argument("--alpha", type=cli.number(0.0), default=None, help="energy weight α_en (default 1.0)")
    p.add_argument("--seed", type=cli.number(0, 2**32 - 1, whole=True), default=None)
    p.add_argument("--num-envs", type=cli.number(1, whole=True), default=None)
    p.add_argument("--smoke", action="store_true", default=None,
                   help=f"the preset's small form for a CPU: {presets.SMOKE_ENVS} envs, {presets.SMOKE_ITERATIONS} "
                        "iterations (about as long as cpu-smoke); a pipeline check, not a policy that walks")
    cli.set_flag(p)
    p.add_argument("--total-steps", type=cli.number(1, whole=True), default=None, help="env steps, e.g. 2e8")
    p.add_argument("--max-minutes", type=cli.number(0.0, above=True), default=None,
                   help="stop (with a checkpoint) before the next train call would end past this wall time from "
                        "launch, compile included")
    p.add_argument("--snapshot-every", type=cli.number(0.0, above=True), default=None,
                   help="seconds between policy snapshots")
    p.add_argument("--run-dir", default=None, help="a new directory (default: runs/PRESET-DATE-TIME)")
    p.add_argument("--init-from", metavar="POLICY_DIR_OR_TRAIN_STATE", default=None,
                   help="start the new run's parameters from this trained policy where the shapes allow (a policy "
                        "directory, its train_state.npz or policy.npz): matching layers and normalizer entries are "
                        "carried, new inputs and networks fresh, the optimizer fresh (egait.warm_start)")
    p.add_argument("--resume", metavar="RUN_DIR", default=None, help="continue the run in RUN_DIR")
    p.add_argument("--force", action="store_true", help="delete the run in --run-dir and start over")
    p.add_argument("--no-progress", action="store_true")
    return p


def experiment(p: argparse.ArgumentParser, args: argparse.Namespace, base=None):
    """(preset name, TrainConfig) of the flags; `base` (a saved run's config) stands in for
    every experiment flag not given (a resume's check). Bad values are flag errors."""
    import jax

    preset = args.preset or ("go1-flat" if jax.default_backend() == "gpu" else "cpu-smoke")
    cfg = presets.get_preset(preset) if base is None or args.preset else base
    if args.smoke:
        cfg = presets.smoke_form(cfg)
    saved = {} if base is None else {"alpha": base.env.reward.alpha, "seed": base.seed,
                                     "num_envs": base.ppo.num_envs, "total_steps": base.total_steps}
    for flag, key in (("--alpha", "alpha"), ("--seed", "seed"), ("--num-envs", "num_envs"),
                      ("--total-steps", "total_steps")):
        value = getattr(args, key)
        if base is not None and (value is None or key == "total_steps"):
            value = saved[key]  # a resume's check: the saved run's, and its total (a resume may extend it)
        try:
            cfg = presets.with_overrides(cfg, **{key: value})
        except ValueError as e:  # e.g. envs × horizon not divisible into the preset's minibatches
            cli.fail(p, flag, str(e))
    return preset, cli.apply_sets(p, cfg, args.set, {v: k for k, v in FLAG_FIELDS.items() if getattr(
        args, cli.flag_name(k)) is not None})


def resume_changes(p: argparse.ArgumentParser, args: argparse.Namespace, saved) -> dict[str, list]:
    """The fields each given experiment flag would change in the saved config (`saved`, a
    TrainConfig): flag → [(path, saved value, given value)]; empty where they are equal."""
    given = [f for f in EXPERIMENT_FLAGS if getattr(args, cli.flag_name(f)) is not None]
    if not given:
        return {}
    from egait import overrides

    _, wanted = experiment(p, args, base=saved)

    def flag_of(path):
        if cli.set_of(path, args.set):
            return cli.set_of(path, args.set)
        for flag, field in FLAG_FIELDS.items():
            if path == field and flag in given:
                return f"{flag} {getattr(args, cli.flag_name(flag))}"
        return " ".join(f"--preset {args.preset}" if f == "--preset" else f for f in given
                        if f in ("--preset", "--smoke")) or given[0]

    return cli.blame(overrides.changed_paths(saved, wanted), flag_of)


def main(argv=None) -> int:
    p = build_parser()
    args = p.parse_args(argv)
    if args.resume is not None:
        record = cli.saved_run(p, "--resume", args.resume)
        if args.run_dir is not None and os.path.abspath(args.run_dir) == os.path.abspath(args.resume):
            args.run_dir = None  # the run being resumed: not a new one
        cli.refuse_with_resume(p, args, args.resume, resume_changes(p, args, record.config),
                               other_flags=("--run-dir", "--force", "--init-from"))
    import jax

    options = dict(max_minutes=args.max_minutes, snapshot_every_s=args.snapshot_every, progress=not args.no_progress)
    try:
        if args.resume is not None:
            run_dir = args.resume
            result = cli.resume_run(p, "--resume", run_dir, args.total_steps, **options)
            if result is None:
                return 0
            check = presets.pipeline_check_of(record.config)
        else:
            preset, cfg = experiment(p, args)
            cli.check_num_envs(p, cfg.ppo.num_envs)
            if args.init_from is not None:
                from egait import checkpoint, warm_start

                try:
                    options["init_from"] = warm_start.read_source(args.init_from)
                except (FileNotFoundError, checkpoint.CheckpointError) as e:
                    cli.fail(p, "--init-from", str(e))
            run_dir = args.run_dir or os.path.join("runs", f"{preset}{'-smoke' if args.smoke else ''}-"
                                                           f"{time.strftime('%Y%m%d-%H%M%S')}")
            check = f"{preset} --smoke" if args.smoke else (preset if preset in presets.PIPELINE_CHECKS else None)
            print(f"egait: preset {preset}{' (smoke form)' if args.smoke else ''}, {cfg.ppo.num_envs} envs on "
                  f"{jax.default_backend()} ({len(jax.devices())} device(s)), α_en {cfg.env.reward.alpha}, "
                  f"run dir {run_dir}", flush=True)
            result = cli.start_run(p, cfg, run_dir, force=args.force,
                                   exists_hint=f"--resume {run_dir} continues it, --force deletes it and starts over",
                                   **options)
    except FloatingPointError as e:  # training diverged: the last good checkpoint is kept
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(cli.train_summary(result))
    if check is not None:
        print(cli.pipeline_note(check))
    elif jax.default_backend() == "cpu" and not result.finished:  # a GPU preset started here
        print(cli.gpu_preset_on_cpu_note(args.preset or "the run's preset", result))
    print(f"policy: {os.path.join(result.policy_dirs[0], 'policy.npz')}")
    print(cli.next_steps(os.path.dirname(os.path.abspath(__file__)), result.policy_dirs,
                         ["python", cli.typed_path(__file__), "--resume", run_dir], result.finished,
                         result.total_steps, result.run_dir, walks=check is None and result.finished))
    return 0


if __name__ == "__main__":
    sys.exit(main())
