"""How far one PPO update moves the policy per unit learning rate, with and without the
running observation normalizers: the quantity the adaptive-KL rule steers by.

For each training variant (default: norm_nominal and raw_released of `egait.policy_axis.VARIANTS`)
a fresh go1-flat policy collects one rollout (`--num-envs` × 24 steps); the normalizers fold
it in where the variant updates them (as the train step does); then one PPO update (5 epochs ×
4 minibatches, the released settings) runs at each fixed learning rate of `--lrs`, and the
table gives the mean KL(before ‖ after) of the policy over the rollout's observations. The
adaptive rule keeps that KL near `desired_kl` (0.01): a variant whose KL per unit rate is k
times larger is held at a k times smaller rate.

    python benchmarks/kl_sensitivity.py --num-envs 1024 --json benchmarks/results/kl_sensitivity_cpu.json
    python benchmarks/kl_sensitivity.py --from runs/variants   # the trained policies of a variants run
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import jax
import jax.numpy as jnp

from benchmarks.provenance import device_name, record_header


def measure(variant: str, num_envs: int, lrs, seed: int = 0, policy_dir: str | None = None) -> dict:
    """KL after one update at each learning rate, for a fresh policy of `variant` or, with
    `policy_dir`, for the trained policy there (its normalizer statistics included)."""
    from egait import networks as nw
    from egait import policy_axis, policy_io, ppo, presets
    from egait.env import Env

    cfg = policy_axis.get_variant(variant)(presets.with_overrides(presets.go1_flat(), num_envs=num_envs))
    env = Env(cfg.env)
    nets = nw.make_networks(env.action_size, cfg.network)
    ts = jax.jit(lambda k: ppo.init_train_state(env, nets, cfg, k, env_params=env.default_params(config=cfg.env)))(
        jax.random.PRNGKey(seed))
    if policy_dir is not None:
        trained = policy_io.load_policy(policy_dir)
        if trained.config.network != cfg.network:
            raise SystemExit(f"--from: {policy_dir} has other networks than variant {variant}")
        ts = ts.replace(params=trained.params)
    pc = cfg.ppo
    fixed = pc.replace(adaptive_lr=False)
    optimizer = ppo.make_optimizer(fixed)

    @jax.jit
    def collect(ts):
        k_roll, k_upd = jax.random.split(ts.key)
        params, batch, *_ = ppo.collect_batch(env, nets, pc, ts, k_roll)
        return params, batch, k_upd

    @jax.jit
    def kl_after_update(params, batch, key, lr):
        opt_state = optimizer.init(ppo.trainable(params))
        opt_state.hyperparams["learning_rate"] = lr
        new, _, _ = ppo.update(nets, params, opt_state, batch, key, fixed, optimizer)
        return jnp.mean(ppo.gaussian_kl(batch.mean, params.log_std, nw.action_mean(nets, new, batch.obs),
                                        new.log_std))

    params, batch, key = collect(ts)
    rows = []
    for lr in lrs:
        t0 = time.time()
        kl = float(kl_after_update(params, batch, key, jnp.float32(lr)))
        rows.append({"learning_rate": lr, "kl": kl, "kl_per_lr": kl / lr if lr > 0 else None, "s": time.time() - t0})
    return {"variant": variant, "config": cfg.to_dict(), "obs_norm_max_std": float(jnp.max(params.obs_norm.std)),
            "obs_norm_min_std": float(jnp.min(params.obs_norm.std)), "rows": rows}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--variants", nargs="+", default=["norm_nominal", "raw_released"])
    p.add_argument("--num-envs", type=int, default=1024)
    p.add_argument("--lrs", type=float, nargs="+", default=[1e-5, 1e-4, 1e-3])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--from", dest="run_dir", default=None,
                   help="a variants run (time_to_target.py --variants): start from its policies RUN_DIR/VARIANT")
    from benchmarks.provenance import json_flags

    json_flags(p)
    args = p.parse_args(argv)
    from benchmarks.provenance import refuse_existing_json

    refuse_existing_json(p, args)
    results = [measure(v, args.num_envs, args.lrs, args.seed, args.run_dir and os.path.join(args.run_dir, v))
               for v in args.variants]
    which = f"the policies of {args.run_dir}" if args.run_dir else "a fresh go1-flat policy"
    print(f"one PPO update (5 epochs × 4 minibatches) of {which} on {args.num_envs} envs × 24 steps, {device_name()}")
    print(f"{'variant':<16}" + "".join(f"  KL at lr {lr:.0e}" for lr in args.lrs) + "   normalizer std min–max")
    for r in results:
        print(f"{r['variant']:<16}" + "".join(f"  {row['kl']:>14.5f}" for row in r["rows"])
              + f"   {r['obs_norm_min_std']:.3g}–{r['obs_norm_max_std']:.3g}")
    base = results[0]
    for r in results[1:]:
        ratios = [b["kl"] / max(x["kl"], 1e-12) for b, x in zip(base["rows"], r["rows"])]
        print(f"KL {base['variant']} / {r['variant']}: " + ", ".join(f"{q:.1f}×" for q in ratios))
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, "w") as f:
            json.dump({**record_header("kl_sensitivity"),
                       "num_envs": args.num_envs, "horizon": 24, "from": args.run_dir, "results": results}, f,
                      indent=1)


if __name__ == "__main__":
    main()
