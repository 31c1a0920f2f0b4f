"""Wall-clock from launch (compile included) until a go1-flat policy walks.

Trains go1-flat (α_en = 1.0 by default) for `--minutes`, keeping a policy snapshot every
`--snapshot-every` seconds stamped with the wall time since launch. Afterwards every
snapshot is evaluated in one batched MJX program (with `--evaluate-only` on a run that
`examples/train.py --snapshot-every S` trained, on any machine): the deterministic policy, randomization
and noise off, commanded v_x = 0.5, 1.0, 1.5, 2.0 m/s for 10 s each (2 s settling, then
8 s measured). The target is met by the first snapshot that tracks every command within
10 % (|mean v_x − command| ≤ 0.1 · command) without falling.

    python benchmarks/time_to_target.py --minutes 8 --run-dir runs/go1_flat --json benchmarks/results/time_to_target_gpu.json
    python benchmarks/time_to_target.py --evaluate-only --run-dir runs/go1_flat --json ...

Also writes RUN_DIR/curve.png (tracking reward, curriculum reach and steps/s vs wall time).
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import jax
import numpy as np

from benchmarks.env_throughput import device_name

SPEEDS = (0.5, 1.0, 1.5, 2.0)


def evaluate_snapshots(run_dir: str, seconds: float = 10.0, settle_s: float = 2.0) -> list[dict]:
    from egait import checkpoint
    from egait import eval as ev
    from egait import trainer
    from egait.env import Env

    paths = sorted(glob.glob(os.path.join(run_dir, "snapshots", "policy_*.npz")))
    paths.append(os.path.join(run_dir, "policy.npz"))
    first = trainer.load_policy(paths[0])
    cfg = first.config
    _, template = trainer.policy_template(cfg)
    params, metas = [], []
    for p in paths:
        pr, meta = checkpoint.restore(p, template)
        params.append(pr)
        metas.append(meta)
    stacked = jax.tree.map(lambda *xs: np.stack(xs), *params)
    env = Env(ev.eval_config(cfg.env, seconds))
    steps = int(round(seconds / cfg.env.control_dt))
    cmds = np.repeat(np.array([[v, 0.0, 0.0] for v in SPEEDS], np.float32)[:, None], steps, axis=1)
    t0 = time.time()
    rollouts = ev.rollout_many(env, first.nets, stacked, cmds, jax.random.PRNGKey(0), float(metas[0]["alpha"]))
    eval_s = time.time() - t0
    out = []
    for p, meta, ro in zip(paths, metas, rollouts):
        res = ev.summarize(ro, env.robot.nominal_mass, settle_s)
        out.append({"snapshot": os.path.basename(p), "wall_s": meta["wall_s"], "env_steps": meta["env_steps"],
                    "iteration": meta["iteration"], "tracks": ev.tracks(res),
                    "results": [{"command_vx": r.command[0], "mean_vx": r.mean_vx, "error": r.tracking_error_vx,
                                 "fell": r.fell, "gait": r.gait, "cot": r.cot} for r in res]})
    out.sort(key=lambda r: r["wall_s"])
    print(f"evaluated {len(paths)} snapshots × {len(SPEEDS)} commands in {eval_s:.1f} s", flush=True)
    return out


def train_run(args) -> tuple:
    """Trains the preset with snapshots; returns (TrainConfig, training summary dict)."""
    from egait import presets, trainer

    cfg = presets.with_overrides(presets.get_preset(args.preset), alpha=args.alpha, num_envs=args.num_envs or None)
    r = trainer.train(cfg, args.run_dir, max_minutes=args.minutes, snapshot_every_s=args.snapshot_every,
                      progress=not args.no_progress)
    return cfg, {"device": device_name(), "iterations": r.iterations, "env_steps": r.env_steps, "wall_s": r.wall_s,
                 "compile_s": r.compile_s, "steps_per_s": r.steps_per_s}


def trained_run(run_dir: str) -> tuple:
    """(TrainConfig, training summary dict) of a finished run, read from its files."""
    from egait import trainer

    pol = trainer.load_policy(run_dir)
    rows = trainer.read_metrics(run_dir)
    last = rows[-1]
    return pol.config, {"device": pol.metadata.get("device", "unknown"), "iterations": last["iteration"],
                        "env_steps": last["env_steps"], "wall_s": last["wall_s"],
                        "compile_s": last["train/compile_s"],
                        "steps_per_s": float(np.median([r["train/steps_per_s"] for r in rows[len(rows) // 2:]]))}


def plot_curve(run_dir: str, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from egait.trainer import read_metrics

    rows = read_metrics(run_dir)
    t = np.array([r["wall_s"] for r in rows])
    fig, axes = plt.subplots(3, 1, figsize=(6, 6), sharex=True)
    axes[0].plot(t, [r["reward/tracking_lin_vel"] / 0.02 for r in rows])
    axes[0].set_ylabel("tracking f_lin")
    axes[1].plot(t, [r["curriculum/max_vx"] for r in rows])
    axes[1].set_ylabel("curriculum max v_x")
    axes[2].plot(t, [r["train/steps_per_s"] / 1e3 for r in rows])
    axes[2].set_ylabel("k env-steps/s")
    axes[2].set_xlabel("wall time since launch (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--minutes", type=float, default=8.0)
    p.add_argument("--snapshot-every", type=float, default=30.0)
    p.add_argument("--alpha", type=float, default=1.0)
    p.add_argument("--num-envs", type=int, default=None)
    p.add_argument("--preset", default="go1-flat")
    p.add_argument("--run-dir", default="runs/go1_flat")
    p.add_argument("--json", default=None)
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--evaluate-only", action="store_true", help="evaluate the snapshots already in --run-dir")
    args = p.parse_args(argv)
    if args.evaluate_only:
        cfg, train = trained_run(args.run_dir)
    else:
        cfg, train = train_run(args)
    print(f"trained {train['iterations']} iterations, {train['env_steps']:.3g} env steps in {train['wall_s']:.0f} s "
          f"(compile {train['compile_s']:.0f} s, {train['steps_per_s']:,.0f} env-steps/s)", flush=True)
    snaps = evaluate_snapshots(args.run_dir)
    hit = next((s for s in snaps if s["tracks"]), None)
    for s in snaps:
        vx = " ".join(f"{r['mean_vx']:.2f}{'F' if r['fell'] else ''}" for r in s["results"])
        print(f"  t={s['wall_s']:6.0f} s  steps={s['env_steps']:.3g}  v_x achieved [{vx}]  "
              f"{'TRACKS' if s['tracks'] else ''}")
    print(f"time to target: {hit['wall_s']:.0f} s" if hit else "target not reached in the budget")
    plot_curve(args.run_dir, os.path.join(args.run_dir, "curve.png"))
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, "w") as f:
            json.dump({"benchmark": "time_to_target", "device": train["device"], "eval_device": device_name(),
                       "command": " ".join(sys.argv), "config": cfg.to_dict(), "train": train,
                       "target": "all of v_x = 0.5, 1.0, 1.5, 2.0 m/s within 10% over 8 s, no fall",
                       "time_to_target_s": hit["wall_s"] if hit else None, "snapshots": snaps}, f, indent=1)


if __name__ == "__main__":
    main()
