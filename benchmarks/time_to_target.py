r"""Wall-clock from launch (compile included) until a go1-flat policy walks, for one or
several training variants trained side by side in one program.

Trains go1-flat (α_en = 1.0 by default) for `--minutes`, keeping a policy snapshot every
`--snapshot-every` seconds stamped with the wall time since launch. `--variants A B ...`
trains the named variants of `egait.policy_axis.VARIANTS` (they differ only in per-policy fields, so they
share one vmapped program and one GPU) instead of the preset alone. Afterwards every
snapshot of every policy is evaluated in one batched MJX program (with `--evaluate-only` on
a run trained earlier, on any machine): the deterministic policy, randomization and noise
off, commanded v_x = 0.5, 1.0, 1.5, 2.0 m/s and −1.0 m/s for 10 s each (2 s settling, then
8 s measured). Per policy it reports when the policy first leaves the standing optimum (mean
|v_x| > 0.3 m/s at v̂_x = 1.0), when it first tracks each command within 10 %, when it first
tracks all four forward ones without falling (the target), and the normalizers' largest std.
The backward command is there because the curriculum may open one direction long before the
other: a policy that stands at every forward command can already walk backward (go1-flat at
α_en = 1.0 did, at 1.3 × 10⁸ env steps).

    python benchmarks/time_to_target.py --minutes 8 --run-dir runs/go1_flat \
        --json benchmarks/results/time_to_target_gpu.json
    python benchmarks/time_to_target.py --variants norm_nominal raw_released --minutes 8 --run-dir runs/variants
    python benchmarks/time_to_target.py --evaluate-only --run-dir runs/go1_flat --json ...
    python benchmarks/time_to_target.py --set ppo.learning_rate=3e-4 --run-dir runs/lr   # any config field (--set)

Wall times of a multi-variant run are shared by its P policies: each trains at about 1/P
of the program's env-steps/s, so compare variants by env steps, and convert to a lone run's
wall time with its own throughput. Also writes RUN_DIR/curve.png (tracking reward, action
std, learning rate and curriculum reach vs env steps, one line per policy).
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

from benchmarks.provenance import device_name, record_header

SPEEDS = (0.5, 1.0, 1.5, 2.0)  # the target's forward commands (m/s)
BACKWARD_VX = -1.0  # evaluated after them, reported as its own milestone (m/s)
LEAVES_STANDING_VX = 0.3  # m/s at v̂_x = 1.0
# what the milestones mean, written into every record that reports them (here and sweep_piece.py)
DEFINITIONS = {
    "target": "all of v_x = 0.5, 1.0, 1.5, 2.0 m/s within 10% over 8 s, no fall",
    "leaves_standing": f"mean |v_x| > {LEAVES_STANDING_VX} m/s at v_x command 1.0",
    "tracks_backward": f"v_x command {BACKWARD_VX:g} within 10%, no fall",
}


def policy_dirs(run_dir: str) -> list[str]:
    """The policy directories of a run, in the order of its config.json."""
    with open(os.path.join(run_dir, "config.json")) as f:
        names = json.load(f)["policies"]
    return [os.path.normpath(os.path.join(run_dir, n)) for n in names]


def _first(snaps: list[dict], pred) -> dict | None:
    return next(({"wall_s": s["wall_s"], "env_steps": s["env_steps"]} for s in snaps if pred(s)), None)


def evaluate_snapshots(run_dir: str, seconds: float = 10.0, settle_s: float = 2.0) -> dict[str, list[dict]]:
    """Evaluates every snapshot (and the final policy.npz) of every policy of the run in one
    compiled program. Returns {policy name: [snapshot result, ...] sorted by wall time}."""
    from egait import checkpoint, policy_io
    from egait import eval as ev
    from egait.env import Env

    dirs = policy_dirs(run_dir)
    owners, paths = [], []
    for d in dirs:
        ps = sorted(glob.glob(os.path.join(d, "snapshots", "policy_*.npz"))) + [os.path.join(d, "policy.npz")]
        paths += ps
        owners += [os.path.relpath(d, run_dir)] * len(ps)
    first = policy_io.load_policy(paths[0])
    cfg = first.config
    _, template = policy_io.policy_template(cfg)
    params, metas = [], []
    for p in paths:
        pr, meta = checkpoint.restore(p, template)
        params.append(pr)
        metas.append(meta)
    stacked = jax.tree.map(lambda *xs: np.stack(xs), *params)
    env = Env(ev.eval_config(cfg.env, seconds))
    steps = int(round(seconds / cfg.env.control_dt))
    cmds = np.repeat(np.array([[v, 0.0, 0.0] for v in SPEEDS + (BACKWARD_VX,)], np.float32)[:, None], steps, axis=1)
    t0 = time.time()
    rollouts = ev.rollout_many(env, first.nets, stacked, cmds, jax.random.PRNGKey(0), float(metas[0]["alpha"]))
    eval_s = time.time() - t0
    out: dict[str, list[dict]] = {os.path.relpath(d, run_dir): [] for d in dirs}
    for owner, p, pr, meta, ro in zip(owners, paths, params, metas, rollouts):
        res = ev.summarize(ro, env.robot.nominal_mass, settle_s)
        out[owner].append({
            "snapshot": os.path.basename(p), "wall_s": meta["wall_s"], "env_steps": meta["env_steps"],
            "iteration": meta["iteration"], "tracks": ev.tracks(res[:len(SPEEDS)]),
            "obs_norm_max_std": float(np.max(np.asarray(pr.obs_norm.std))),
            "results": [{"command_vx": r.command[0], "mean_vx": r.mean_vx, "error": r.tracking_error_vx,
                         "fell": r.fell, "gait": r.gait, "cot": r.cot} for r in res]})
    for snaps in out.values():
        snaps.sort(key=lambda r: r["wall_s"])
    print(f"evaluated {len(paths)} snapshots of {len(dirs)} policies × {cmds.shape[0]} commands in {eval_s:.1f} s",
          flush=True)
    return out


def milestones(snaps: list[dict], rows: list[dict]) -> dict:
    """When a policy first left the standing optimum, tracked each command, tracked all; the
    normalizers' largest std over the run (from its metrics rows)."""
    i1 = SPEEDS.index(1.0)

    def tracked(s, i):
        r = s["results"][i]
        return not r["fell"] and r["error"] <= 0.1

    out = {
        "leaves_standing": _first(snaps, lambda s: abs(s["results"][i1]["mean_vx"]) > LEAVES_STANDING_VX),
        "tracks": {f"{v:g}": _first(snaps, lambda s, i=i: tracked(s, i)) for i, v in enumerate(SPEEDS)},
        "tracks_all": _first(snaps, lambda s: s["tracks"]),
        # snapshots evaluated before the backward command was added have no such result
        "tracks_backward": _first(snaps, lambda s: len(s["results"]) > len(SPEEDS) and tracked(s, len(SPEEDS))),
    }
    for k in ("normalizer/obs_max_std", "normalizer/critic_max_std"):
        vals = [r[k] for r in rows if r.get(k) is not None]
        out[k.replace("/", "_") + "_max"] = max(vals) if vals else None
    last = rows[-1] if rows else {}
    out["last_metrics"] = {k: last.get(k) for k in (
        "env_steps", "iteration", "ppo/learning_rate", "ppo/kl", "ppo/action_std", "reward/tracking_lin_vel",
        "reward/energy", "episode/length", "episode/fall_fraction", "curriculum/max_vx", "curriculum/min_vx",
        "env/power_W")}
    return out


def train_run(args, parser) -> tuple:
    """Trains the preset (or its variants) with snapshots in a new --run-dir; returns
    (TrainConfig, summary)."""
    from egait import cli, policy_axis, presets

    cfg = presets.with_overrides(presets.get_preset(args.preset), alpha=args.alpha, num_envs=args.num_envs or None)
    cfg = cli.apply_sets(parser, cfg, args.set, {"env.reward.alpha": "--alpha"} | (
        {"ppo.num_envs": "--num-envs"} if args.num_envs else {}))
    variants = {v: policy_axis.get_variant(v)(cfg) for v in args.variants} if args.variants else None
    r = cli.start_run(parser, cfg, args.run_dir, force=False, exists_hint="--evaluate-only evaluates it",
                      variants=variants, max_minutes=args.minutes, snapshot_every_s=args.snapshot_every,
                      progress=not args.no_progress)
    return cfg, {"device": device_name(), "policies": len(r.policy_dirs), "iterations": r.iterations,
                 "env_steps_per_policy": r.env_steps, "wall_s": r.wall_s, "compile_s": r.compile_s,
                 "steps_per_s_per_policy": r.steps_per_s, "steps_per_s_total": r.steps_per_s * len(r.policy_dirs)}


def trained_run(run_dir: str) -> tuple:
    """(TrainConfig, training summary dict) of a finished run, read from its files."""
    from egait import policy_io, train_log

    dirs = policy_dirs(run_dir)
    pol = policy_io.load_policy(dirs[0])
    rows = train_log.read_metrics(dirs[0])
    last = rows[-1]
    sps = float(np.median([r["train/steps_per_s"] for r in rows[len(rows) // 2:]]))
    return pol.config, {"device": pol.metadata.get("device", "unknown"), "policies": len(dirs),
                        "iterations": last["iteration"], "env_steps_per_policy": last["env_steps"],
                        "wall_s": last["wall_s"], "compile_s": last["train/compile_s"],
                        "steps_per_s_per_policy": sps, "steps_per_s_total": sps * len(dirs)}


def plot_curve(run_dir: str, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from egait.train_log import read_metrics

    panels = [("reward/tracking_lin_vel", "tracking f_lin", 1 / 0.02), ("ppo/action_std", "action std", 1.0),
              ("ppo/learning_rate", "learning rate", 1.0),
              ("curriculum/max_vx", "curriculum reach |v_x|\n(dashed: backward)", 1.0)]
    fig, axes = plt.subplots(len(panels), 1, figsize=(7, 8), sharex=True)
    for d in policy_dirs(run_dir):
        rows = read_metrics(d)
        x = np.array([r["env_steps"] for r in rows]) / 1e6
        for ax, (key, label, scale) in zip(axes, panels):
            line, = ax.plot(x, [r[key] * scale for r in rows], label=os.path.relpath(d, run_dir))
            ax.set_ylabel(label)
        # the backward reach, dashed in the same colour (the curriculum opens each direction on its own)
        axes[-1].plot(x, [-r["curriculum/min_vx"] for r in rows], "--", color=line.get_color())
    axes[2].set_yscale("log")
    axes[0].legend(fontsize=7)
    axes[-1].set_xlabel("env steps per policy (millions)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--minutes", type=float, default=8.0)
    p.add_argument("--snapshot-every", type=float, default=30.0)
    p.add_argument("--alpha", type=float, default=1.0)
    p.add_argument("--num-envs", type=int, default=None, help="envs per policy")
    p.add_argument("--preset", default="go1-flat")
    p.add_argument("--variants", nargs="+", default=None, help="train these side by side (egait.policy_axis.VARIANTS)")
    p.add_argument("--run-dir", default="runs/go1_flat")
    from benchmarks.provenance import json_flags

    json_flags(p)
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--evaluate-only", action="store_true", help="evaluate the snapshots already in --run-dir")
    from egait import cli

    cli.set_flag(p)
    args = p.parse_args(argv)
    from benchmarks.provenance import refuse_existing_json

    refuse_existing_json(p, args)
    if args.evaluate_only and args.set:
        cli.fail(p, "--set", "not with --evaluate-only (the run's config.json says how it was trained)")
    from egait import train_log

    if args.evaluate_only:
        cfg, train = trained_run(args.run_dir)
    else:
        cfg, train = train_run(args, p)
    print(f"trained {train['policies']} policies, {train['iterations']} iterations, "
          f"{train['env_steps_per_policy']:.3g} env steps each in {train['wall_s']:.0f} s "
          f"(compile {train['compile_s']:.0f} s, {train['steps_per_s_total']:,.0f} env-steps/s in all)", flush=True)
    snaps = evaluate_snapshots(args.run_dir)
    policies = {}
    for name, ss in snaps.items():
        m = milestones(ss, train_log.read_metrics(os.path.join(args.run_dir, name)))
        policies[name] = {"milestones": m, "snapshots": ss}
        print(f"{name}:")
        for s in ss:
            vx = " ".join(f"{r['mean_vx']:.2f}{'F' if r['fell'] else ''}" for r in s["results"])
            print(f"  t={s['wall_s']:6.0f} s  steps={s['env_steps']:.3g}  v_x achieved [{vx}]  "
                  f"{'TRACKS' if s['tracks'] else ''}")
        fmt = lambda e: f"{e['env_steps']:.3g} steps ({e['wall_s']:.0f} s)" if e else "not in the budget"
        print(f"  leaves standing: {fmt(m['leaves_standing'])}; tracks all: {fmt(m['tracks_all'])}; "
              f"tracks v_x {BACKWARD_VX:g}: {fmt(m['tracks_backward'])}; "
              f"obs normalizer max std {m['normalizer_obs_max_std_max']}")
    plot_curve(args.run_dir, os.path.join(args.run_dir, "curve.png"))
    with open(os.path.join(args.run_dir, "config.json")) as f:
        variants = json.load(f).get("variants") or {}
    record = {**record_header("time_to_target"), "device": train["device"], "eval_device": device_name(),
              "config": cfg.to_dict(), "variants": variants, "train": train,
              **DEFINITIONS, "policies": policies}
    # the run keeps its own copy, beside the snapshots it describes
    for path in filter(None, (os.path.join(args.run_dir, "time_to_target.json"), args.json)):
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        with open(path, "w") as f:
            json.dump(record, f, indent=1)


if __name__ == "__main__":
    main()
