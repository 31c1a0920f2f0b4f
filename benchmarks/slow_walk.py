r"""What a policy does at walking speeds below 0.5 m/s: a slow ramp's gait diagram, and each
foot's duty factor and touch-down phase at steady commands.

    python benchmarks/slow_walk.py egait/policies/go1_flat --figure report/slow_walk_alpha_1 \
        --json benchmarks/results/slow_walk_cpu.json

The paper's Go1 shows a four-beat walk (footfalls FL, FR, RL, RR) from 0 to 0.4 m/s, then a
two-beat walk. Here, in MJX (the evaluation env: randomization and noise off, deterministic
policy, near-nominal start):

  ramp     v̂_x 0 → `--v-max` at `--accel` m/s² after 2 s at rest, then 2 s held: the gait
           diagram with `egait.gait.gait_over_time` labels (2 s windows)
  steady   each of `--speeds` held for 10 s, measured after 2 s: achieved v_x, the duty factor
           of each foot, its touch-down phase relative to FR (stride fractions), the stride
           period and `egait.gait.classify`'s label and reason
"""

from __future__ import annotations

import argparse
import json
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from egait import cli  # noqa: E402  (no JAX: bad flags are reported before JAX starts)

SETTLE_S, STEADY_S = 2.0, 10.0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("policy", help="a policy directory or policy.npz")
    p.add_argument("--speeds", type=cli.number(0.0, above=True), nargs="+", default=[0.1, 0.2, 0.3, 0.4, 0.5])
    p.add_argument("--v-max", type=cli.number(0.0, above=True), default=0.6, help="the ramp's end, m/s")
    p.add_argument("--accel", type=cli.number(0.0, above=True), default=0.05, help="the ramp's slope, m/s²")
    p.add_argument("--figure", default=None, help="the ramp's gait diagram (PNG + SVG; path without suffix)")
    p.add_argument("--json", default=None, help="where to write the results")
    p.add_argument("--force", action="store_true", help="replace existing outputs")
    return p


def foot_table(contacts, dt: float) -> dict:
    """Duty factors, touch-down phases relative to FR, stride period and label of a contact
    timeline bool [T, 4] (FR FL RR RL) sampled every `dt` s."""
    import numpy as np

    from egait import gait

    c = gait.clean_contacts(contacts)
    res = gait.classify(c, dt)
    try:
        duty = gait.duty_factors(c).tolist()
        phase, spread = gait.phase_offsets(c)
        phase, spread = phase.tolist(), spread.tolist()
    except ValueError:
        duty = phase = spread = None
    return {"label": res.label, "reason": res.reason, "stride_period_s": float(res.stride_period),
            "duty_factor": duty, "phase_vs_FR": phase, "phase_consistency": spread,
            "stance_fraction_all_feet": float(np.mean(c.all(axis=1)))}


def main(argv=None) -> int:
    p = build_parser()
    args = p.parse_args(argv)
    cli.refuse_existing(p, args.force, ("--json", args.json), ("--figure", args.figure and args.figure + ".png"))
    import jax
    import numpy as np

    from egait import eval as ev
    from egait import gait, plots, policy_io
    from egait.env import Env

    pol = policy_io.load_policy(args.policy)
    cfg = pol.config.env
    dt = cfg.control_dt
    key = jax.random.PRNGKey(0)
    alpha = cfg.reward.alpha
    # the slow ramp
    ramp = ev.ramp_commands(dt, SETTLE_S, args.v_max, args.accel, hold_s=2.0)
    env = Env(ev.eval_config(cfg, ramp.shape[1] * dt))
    ro = ev.rollout(env, pol.nets, pol.params, ramp, key, alpha)
    start = int(round(SETTLE_S / dt))
    timeline = gait.gait_over_time(ro.contacts[0, start:], dt, window_s=2.0)
    segments = timeline.segments()
    print(f"α {alpha:g}: ramp 0 → {args.v_max:g} m/s at {args.accel:g} m/s²", flush=True)
    for t0, t1, label in segments:
        v0, v1 = args.accel * t0, min(args.accel * t1, args.v_max)
        print(f"  {t0:5.1f}–{t1:5.1f} s  v̂_x {v0:.2f}–{v1:.2f} m/s  {label}")
    if args.figure:
        plots.plot_gait_diagram(ro.contacts[0, start:], dt, args.figure, command_speed=ro.command[0, start:, 0],
                                labels=timeline)
    # steady commands
    steps = int(round(STEADY_S / dt))
    c = np.repeat(np.asarray([[v, 0.0, 0.0] for v in args.speeds], np.float32)[:, None], steps, axis=1)
    env = Env(ev.eval_config(cfg, STEADY_S))
    ro_s = ev.rollout(env, pol.nets, pol.params, c, key, alpha)
    late = ro_s.time >= SETTLE_S
    steady = {}
    print("  v̂_x   v_x   label            duty FR FL RR RL        phase vs FR (FL RR RL)   period")
    for i, v in enumerate(args.speeds):
        row = foot_table(ro_s.contacts[i, late], dt)
        row["mean_vx"] = float(ro_s.lin_vel[i, late, 0].mean())
        steady[str(v)] = row
        duty = " ".join(f"{d:.2f}" for d in row["duty_factor"]) if row["duty_factor"] else "—"
        phase = " ".join(f"{x:.2f}" for x in row["phase_vs_FR"][1:]) if row["phase_vs_FR"] else "—"
        print(f"  {v:4.2f} {row['mean_vx']:5.2f}  {row['label']:15s} {duty:24s} {phase:24s} "
              f"{row['stride_period_s']:.2f} s   ({row['reason']})")
    if args.json:
        from benchmarks.provenance import record_header
        from egait import checkpoint

        record = {**record_header("slow_walk"), "policy": args.policy, "alpha": alpha, "config": vars(args),
                  "ramp_segments": [[float(a), float(b), lab] for a, b, lab in segments], "steady": steady}
        checkpoint.atomic_write(args.json, json.dumps(record, indent=1).encode())
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
