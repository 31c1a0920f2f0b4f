r"""Why a policy that walks on the ramp stands at some standing starts: step commands from
rest, over many start states, deterministic and sampled, against the ramp.

    python benchmarks/standing_starts.py report/policies/alpha_0_seed_0 egait/policies/go1_flat \
        --json benchmarks/results/standing_starts_cpu.json

For each policy and each commanded v_x of `--speeds`, `--starts` envs start at rest (the
evaluation's near-nominal start, joints at q₀ ± 0.1 rad, one start state per env) and are
measured over the last 6 s of 10 s in three conditions:

  step          the command from the first step, the policy's mean action (the report's
                speed sweep, and how the robot is run)
  step_sampled  the same, with actions sampled from the policy's distribution (as in
                training: its learned action std)
  ramp          the command reached at 0.5 m/s² from rest (the paper's ramp), then held

An env "walks" when it covers at least half the command without falling. Also printed: the
tracking reward exp(−v̂²/σ) that standing earns at each command, the reward's signal for
leaving rest.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from benchmarks.provenance import json_flags, refuse_existing_json  # noqa: E402
from egait import cli  # noqa: E402  (no JAX: bad flags are reported before JAX starts)

CONDITIONS = ("step", "step_sampled", "ramp")
SECONDS, MEASURE_S, ACCEL = 10.0, 6.0, 0.5


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("policies", nargs="+", help="policy directories or policy.npz files")
    p.add_argument("--speeds", type=cli.number(0.0, above=True), nargs="+",
                   default=[1.5, 1.6, 1.7, 1.8, 1.9, 2.0, 2.1, 2.2, 2.3, 2.4, 2.5], help="commanded v_x, m/s")
    p.add_argument("--starts", type=cli.number(1, whole=True), default=16, help="start states per command")
    p.add_argument("--seed", type=cli.number(0, whole=True), default=0)
    json_flags(p)
    return p


def commands(speeds, starts: int, dt: float, condition: str):
    """[len(speeds) · starts, T, 3] commands of `condition` (see the module docstring)."""
    import numpy as np

    t = np.arange(int(round(SECONDS / dt))) * dt
    rows = []
    for v in speeds:
        vx = np.minimum(ACCEL * t, v) if condition == "ramp" else np.full_like(t, v)
        rows += [np.stack([vx, 0 * vx, 0 * vx], -1)] * starts
    return np.asarray(rows, np.float32)


def walks(ro, speeds, starts: int):
    """{v: (fraction of envs that walk, mean v_x over them all)} over the last MEASURE_S."""

    late = ro.time >= SECONDS - MEASURE_S - 1e-9
    vx = ro.lin_vel[:, late, 0].mean(axis=1)
    fell = ro.fallen[:, -1]
    out = {}
    for i, v in enumerate(speeds):
        sl = slice(i * starts, (i + 1) * starts)
        ok = (~fell[sl]) & (vx[sl] >= 0.5 * v)
        out[float(v)] = (float(ok.mean()), float(vx[sl].mean()))
    return out


def measure(policy, speeds, starts: int, seed: int) -> dict:
    """{condition: {v: (walking fraction, mean v_x)}} for one policy."""
    import jax

    from egait import eval as ev
    from egait.env import Env

    cfg = policy.config.env
    env = Env(ev.eval_config(cfg, SECONDS))
    out = {}
    for cond in CONDITIONS:
        ro = ev.rollout(env, policy.nets, policy.params, commands(speeds, starts, cfg.control_dt, cond),
                        jax.random.PRNGKey(seed), cfg.reward.alpha, deterministic=cond != "step_sampled")
        out[cond] = walks(ro, speeds, starts)
    return out


def main(argv=None) -> int:
    p = build_parser()
    args = p.parse_args(argv)
    refuse_existing_json(p, args)
    import math

    from benchmarks.provenance import record_header
    from egait import policy_io

    results = {}
    for path in args.policies:
        pol = policy_io.load_policy(path)
        sigma = pol.config.env.reward.tracking_sigma
        name = f"alpha {pol.config.env.reward.alpha:g} ({path})"
        print(f"{name}: {args.starts} starts per command; walking fraction (mean v_x, m/s)", flush=True)
        m = measure(pol, args.speeds, args.starts, args.seed)
        print(f"  {'v̂_x':>5} {'exp(-v̂²/σ)':>11} " + " ".join(f"{c:>18}" for c in CONDITIONS))
        for v in args.speeds:
            cells = " ".join(f"{m[c][float(v)][0]:>9.2f} ({m[c][float(v)][1]:5.2f})" for c in CONDITIONS)
            print(f"  {v:5.2f} {math.exp(-v * v / sigma):11.1e} {cells}", flush=True)
        results[path] = {"alpha": pol.config.env.reward.alpha, "tracking_sigma": sigma,
                         "standing_tracking_reward": {str(v): math.exp(-v * v / sigma) for v in args.speeds},
                         **{c: {str(v): {"walking_fraction": f, "mean_vx": x} for v, (f, x) in m[c].items()}
                            for c in CONDITIONS}}
    if args.json:
        from egait import checkpoint

        record = {**record_header("standing_starts"), "config": vars(args), "seconds": SECONDS,
                  "measured_s": MEASURE_S, "ramp_accel": ACCEL, "results": results}
        checkpoint.atomic_write(args.json, json.dumps(record, indent=1).encode())
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
