"""How ready a policy is for a real Go1: forward-speed tracking and falls in C MuJoCo under
each perturbation of `egait.sim2real.PERTURBATIONS` (ideal PD, the Go1 actuator network,
joint damping, friction loss, stiff foot contact, 30 ms lag, and Menagerie's Go1 as MuJoCo
Playground ships it, from the copy inside egait), 16 perturbed starts per commanded speed.
Prints a line as each row and speed is measured (a full check takes minutes).

    python benchmarks/sim2real.py --policy egait/policies/go1_flat/policy.onnx \\
        --json benchmarks/results/sim2real_go1_flat_cpu.json
    python benchmarks/sim2real.py --policy runs/hw/policy.onnx --run-dir runs/hw   # + the estimator's error

With `--run-dir` (a run whose policy has an estimator) the estimator's error on 256 held-out
episodes of its training distribution is reported too, per term in its own units.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from benchmarks.provenance import record_header  # noqa: E402
from egait.cli import typed_path as cli_path  # noqa: E402


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy", default=None, help="exported .onnx (default: the shipped go1_flat)")
    p.add_argument("--starts", type=int, default=16)
    p.add_argument("--seconds", type=float, default=6.0)
    p.add_argument("--run-dir", default=None, help="also report the estimator's held-out error of this run's policy")
    from benchmarks.provenance import json_flags

    json_flags(p)
    args = p.parse_args(argv)
    from benchmarks.provenance import refuse_existing_json

    refuse_existing_json(p, args)
    from egait import policies, sim2real
    from egait.hw.onnx_policy import open_policy

    args.policy = args.policy or cli_path(policies.onnx_path("go1_flat"))
    policy = open_policy(args.policy)
    t0 = time.time()
    total = len(sim2real.PERTURBATIONS) * len(sim2real.SPEEDS)
    print(f"{len(sim2real.PERTURBATIONS)} perturbations × {len(sim2real.SPEEDS)} speeds, {args.starts} starts of "
          f"{args.seconds:g} s each", flush=True)
    done = []

    def progress(row):
        done.append(row)
        print(f"  [{len(done)}/{total}, {time.time() - t0:.0f} s] {row.name} at {row.speed:g} m/s: "
              f"{100 * row.error:.0f} % ({row.falls}/{row.starts} falls)", flush=True)

    rows = sim2real.check(policy, starts=args.starts, seconds=args.seconds, on_row=progress)
    table = sim2real.format_table(rows)
    print(f"{args.policy} (trained with actuator {policy.actuator!r}), worst tracking error (falls / starts); "
          f"✗ = beyond 15 % or a fall\n{table}")
    estimator = []
    if args.run_dir:
        from egait import eval as ev
        from egait import policy_io

        pol = policy_io.load_policy(args.run_dir)
        terms = pol.config.network.estimator.terms
        est, true = ev.held_out_estimates(pol)
        estimator = ev.estimator_errors(est, true, terms, [getattr(pol.config.env.randomization, t) for t in terms])
        print("estimator on 256 held-out episodes: term, RMSE (guessing the middle), R²")
        for r in estimator:
            print(f"  {r.term:24s} {r.rmse:8.4f} ({r.baseline_rmse:.4f})  R² {r.r2:.2f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({**record_header("sim2real"),
                       "policy": args.policy,
                       "config": {"starts": args.starts, "seconds": args.seconds, "speeds": list(sim2real.SPEEDS),
                                  "start": sim2real.START, "tolerance": 0.15},
                       "wall_s": time.time() - t0, "rows": [dataclasses.asdict(r) for r in rows],
                       "all_passed": all(r.passed for r in rows),
                       "estimator": [dataclasses.asdict(r) for r in estimator]}, f, indent=2)


if __name__ == "__main__":
    main()
