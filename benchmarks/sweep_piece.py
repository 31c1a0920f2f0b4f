r"""One piece of a long α sweep: train up to a wall-time limit, evaluate, pack what resumes it.

    python benchmarks/sweep_piece.py --out OUT --max-minutes 7.5                 # the first piece
    python benchmarks/sweep_piece.py --out OUT --from PACK_DIR --max-minutes 7.5  # the next one

The first piece starts the sweep (go1-flat, α_en 0 / 0.5 / 1.0 / 1.5, seed 0, in one vmapped
program, to the authors' 4.8 × 10⁸ env steps per policy); a later one unpacks the previous
piece's pack (`egait.run_pack`) into a fresh run directory and resumes it. Either trains
until the next train call would end past `--max-minutes` from launch (the compile
included), keeping a policy snapshot every `--snapshot-every` seconds, then evaluates every
snapshot in one batched MJX program (`benchmarks/time_to_target.py`: when each policy first
leaves the standing optimum and when it first tracks 0.5–2.0 m/s within 10 % without a fall)
and writes into OUT, all of it what one machine can carry to the next:

    OUT/pack/           the run's pack: config.json + one ≈ 5 MB archive per policy
    OUT/piece.json      device, command, config, throughput, milestones and snapshot results
    OUT/curve.png       training curves of every policy (tracking, action std, learning rate,
                        curriculum reach against env steps)

At most 7 files (with a log written beside them, 8). A piece of a finished sweep says so
and writes nothing. `--run-dir` (default: a new directory under runs/) is kept, snapshots
and all.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from egait import cli, presets  # noqa: E402  (no JAX: bad flags are reported before JAX starts)

DEFAULT_ALPHAS = (0.0, 0.5, 1.0, 1.5)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True, help="folder for the pack, piece.json and curve.png (new or empty)")
    p.add_argument("--from", dest="pack", default=None, metavar="PACK_DIR",
                   help="the previous piece's pack: resume the sweep it holds")
    p.add_argument("--max-minutes", type=cli.number(0.0, above=True), required=True,
                   help="training wall time from launch, compile included (evaluation comes after)")
    p.add_argument("--preset", default="go1-flat", choices=sorted(presets.PRESETS), help="first piece only")
    p.add_argument("--alpha", type=cli.number(0.0), nargs="+", default=list(DEFAULT_ALPHAS),
                   help="first piece only")
    p.add_argument("--num-envs", type=cli.number(1, whole=True), default=None, help="first piece only")
    p.add_argument("--total-steps", type=cli.number(1, whole=True), default=None,
                   help="env steps per policy (default: the preset's; a later piece may only extend it)")
    p.add_argument("--snapshot-every", type=cli.number(0.0, above=True), default=60.0, help="seconds")
    p.add_argument("--run-dir", default=None, help="default runs/piece-DATE-TIME")
    p.add_argument("--no-progress", action="store_true")
    return p


def _check_out(p: argparse.ArgumentParser, out: str) -> None:
    if os.path.exists(out) and (not os.path.isdir(out) or os.listdir(out)):
        cli.fail(p, "--out", f"{out} must be a new or empty directory")


def train_piece(p: argparse.ArgumentParser, args: argparse.Namespace, run_dir: str):
    """Starts or resumes the sweep in `run_dir`; returns the TrainResult (None: finished)."""
    from egait import run_dirs, run_pack, trainer

    options = dict(max_minutes=args.max_minutes, snapshot_every_s=args.snapshot_every, progress=not args.no_progress)
    if args.pack is None:
        cfg = presets.with_overrides(presets.get_preset(args.preset), num_envs=args.num_envs,
                                     total_steps=args.total_steps)
        if len(set(args.alpha)) < len(args.alpha):
            cli.fail(p, "--alpha", f"values must not repeat, got {args.alpha}")
        return trainer.train(cfg, run_dir, alphas=args.alpha, seeds=[cfg.seed], **options)
    for flag, given in (("--preset", args.preset != "go1-flat"), ("--alpha", args.alpha != list(DEFAULT_ALPHAS)),
                        ("--num-envs", args.num_envs is not None)):
        if given:
            cli.fail(p, flag, "the sweep's experiment comes from --from's pack; only --total-steps may extend it")
    try:
        run_pack.unpack(args.pack, run_dir)
        return trainer.resume(run_dir, total_steps=args.total_steps, **options)
    except run_pack.PackError as e:
        cli.fail(p, "--from", str(e))
    except run_dirs.RunFinished as e:
        print(f"the sweep is finished: {e}")
        return None
    except run_dirs.RunError as e:
        cli.fail(p, "--total-steps" if "total_steps" in str(e) else "--from", str(e))


def _write_json(path: str, record: dict) -> None:
    from egait import checkpoint

    checkpoint.atomic_write(path, json.dumps(record, indent=1).encode())


def main(argv=None) -> int:
    p = build_parser()
    args = p.parse_args(argv)
    _check_out(p, args.out)
    run_dir = args.run_dir or os.path.join("runs", time.strftime("piece-%Y%m%d-%H%M%S"))
    t0 = time.time()
    r = train_piece(p, args, run_dir)
    if r is None:
        return 0
    from benchmarks import time_to_target as ttt
    from benchmarks.provenance import record_header
    from egait import run_dirs, run_pack, train_log

    train_s = time.time() - t0
    os.makedirs(args.out, exist_ok=True)
    # the pack first: whatever happens in the evaluation, the sweep can go on
    packed = run_pack.pack(run_dir, os.path.join(args.out, "pack"))
    record = run_dirs.read_run(run_dir)
    n = len(r.policy_dirs)
    piece = {
        **record_header("sweep_piece"),
        "resumed_from": args.pack, "config": record.config.to_dict(), "alphas": record.alphas, "seeds": record.seeds,
        "train": {"policies": n, "iterations": r.iterations, "env_steps_per_policy": r.env_steps,
                  "total_steps": r.total_steps, "finished": r.finished, "wall_s": r.wall_s, "compile_s": r.compile_s,
                  "wall_s_total": r.wall_s_total, "compile_s_total": r.compile_s_total,
                  "steps_per_s_per_policy": r.steps_per_s, "steps_per_s_total": r.steps_per_s * n},
        "pack": {os.path.basename(f): os.path.getsize(f) for f in packed},
        **ttt.DEFINITIONS,
    }
    piece_path = os.path.join(args.out, "piece.json")
    _write_json(piece_path, piece)
    print(f"piece: {r.iterations} iterations, {r.env_steps:.4g} of {r.total_steps:.4g} env steps per policy, "
          f"{r.steps_per_s * n:,.0f} env-steps/s over {n} policies (compile {r.compile_s:.0f} s); "
          f"pack {sum(piece['pack'].values()) / 1e6:.1f} MB in {os.path.join(args.out, 'pack')}", flush=True)
    ttt.plot_curve(run_dir, os.path.join(args.out, "curve.png"))
    snaps = ttt.evaluate_snapshots(run_dir)
    piece["policies"] = {}
    for name, ss in snaps.items():
        m = ttt.milestones(ss, train_log.read_metrics(os.path.join(run_dir, name)))
        piece["policies"][name] = {"milestones": m, "snapshots": ss}
        fmt = lambda e: f"{e['env_steps']:.3g} steps ({e['wall_s']:.0f} s)" if e else "not in this piece"
        print(f"{name}: leaves standing {fmt(m['leaves_standing'])}; tracks all {fmt(m['tracks_all'])}; "
              f"tracks v_x {ttt.BACKWARD_VX:g} {fmt(m['tracks_backward'])}", flush=True)
    piece["evaluate_s"] = time.time() - t0 - train_s
    _write_json(piece_path, piece)
    return 0


if __name__ == "__main__":
    sys.exit(main())
