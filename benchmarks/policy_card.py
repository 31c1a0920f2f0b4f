r"""What a trained Go1 policy does, measured in three simulators, against the shipping targets.

    python benchmarks/policy_card.py egait/policies/go1_flat \
        --json benchmarks/results/policy_card_go1_flat_cpu.json

The simulators: MJX (the training env: `egait.eval`, randomization and noise off), C MuJoCo
on egait's Go1 model, and C MuJoCo on MuJoCo Menagerie's Go1 (an independent model, its joint
damping, friction loss and armature on; `egait.sim2sim.menagerie_go1_model`, shipped inside egait). The policy
directory must hold policy.npz (for MJX) and policy.onnx (for C MuJoCo; `examples/export.py`).

Per commanded v_x 0.5 / 1.0 / 1.5 / 2.0 m/s (ω̂_z = 0, 10 s, measured after 2 s): the
steady-state v_x, the yaw rate, the cost of transport (J/m), the gait and whether it fell.
Then the ramp v̂_x 0 → 2.5 m/s at 0.5 m/s² from standing (Fig. 2): the speed it reaches and its
gaits along the way. The targets (`TARGETS`): tracking within 5 %, |ω_z| ≤ 0.05 rad/s, no fall,
gaits changing with speed, the ramp walking, no fall on Menagerie's Go1.
"""

from __future__ import annotations

import argparse
import copy
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import numpy as np  # noqa: E402

SPEEDS = (0.5, 1.0, 1.5, 2.0)  # m/s
SECONDS, SETTLE_S = 10.0, 2.0
TARGETS = {"tracking": 0.05, "yaw_rate": 0.05, "ramp_walks_vx": 1.0}
TARGET_TEXT = ("tracking within 5 %, |yaw rate| ≤ 0.05 rad/s at ω̂_z = 0, no fall, gaits changing with speed, "
               "the ramp 0 → 2.5 m/s at 0.5 m/s² from standing reaching ≥ 1.0 m/s, no fall on Menagerie's Go1")


def _row(speed: float, vx: float, wz: float, cot: float, gait: str, fell: bool) -> dict:
    return {"command_vx": speed, "vx": vx, "error": abs(vx - speed) / speed, "yaw_rate": wz, "cot_j_per_m": cot,
            "gait": gait, "fell": fell}


def mjx_rows(policy_dir: str) -> tuple[list[dict], dict]:
    """(speed rows, ramp) in MJX."""
    from egait import eval as ev
    from egait import gait as gait_lib
    from egait import policy_io

    e = ev.Evaluator(policy_io.load_policy(policy_dir), seconds=SECONDS, settle_s=SETTLE_S)
    rows = [_row(r.command[0], r.mean_vx, r.mean_wz, r.cot_j_per_m, r.gait, r.fell) for r in e.speed_sweep(SPEEDS)]
    ro = e.ramp()
    start = int(round(SETTLE_S / ro.dt))
    timeline = gait_lib.gait_over_time(ro.contacts[0, start:], ro.dt, window_s=2.0)
    return rows, _ramp(ro.lin_vel[0, start:, 0], ro.command[0, start:, 0], ro.dt, timeline, bool(ro.fallen[0, -1]))


def mujoco_rows(onnx_path: str, model_fn=None) -> tuple[list[dict], dict]:
    """(speed rows, ramp) in C MuJoCo, on egait's model or `model_fn()`'s."""
    from egait import gait as gait_lib
    from egait import metrics as mt
    from egait.hw.onnx_policy import open_policy
    from egait.sim2sim import Sim2Sim, ramp

    model = model_fn() if model_fn is not None else None
    policy = open_policy(onnx_path)
    # a fresh simulation per run; each gets its own copy of an independent model
    new = lambda: Sim2Sim(policy, model=None if model is None else copy.copy(model))
    rows = []
    for v in SPEEDS:
        log = new().run(np.array([v, 0.0, 0.0]), SECONDS)
        s = int(round(SETTLE_S / log.dt))
        vx = float(np.mean(log.base_lin_vel_body[s:, 0]))
        rows.append(_row(v, vx, float(np.mean(log.base_ang_vel_body[s:, 2])),
                         float(mt.cost_of_transport(log.power[s:], abs(vx))),
                         gait_lib.classify(log.contacts[s:], log.dt).label, log.fell))
    log = new().run(ramp(0.0, 2.5, 5.0, hold_s=0.0), 7.0, stop_on_fall=True)
    timeline = gait_lib.gait_over_time(log.contacts, log.dt, window_s=2.0)
    return rows, _ramp(log.base_lin_vel_body[:, 0], log.command[:, 0], log.dt, timeline, log.fell)


def _ramp(vx: np.ndarray, command: np.ndarray, dt: float, timeline, fell: bool) -> dict:
    """The ramp's record: v_x reached (1-s means), commanded v_x at each gait segment."""
    per_s = max(int(round(1.0 / dt)), 1)
    means = [float(np.mean(vx[i:i + per_s])) for i in range(0, len(vx) - per_s + 1, per_s)]
    segs = [{"t0": a, "t1": b, "gait": g, "command_vx_from": float(command[min(int(a / dt), len(command) - 1)]),
             "command_vx_to": float(command[min(int(b / dt), len(command) - 1)])} for a, b, g in timeline.segments()]
    return {"vx_per_second": means, "max_vx": max(means) if means else float("nan"), "gaits": segs, "fell": fell}


def verdict(rows: list[dict], ramp: dict) -> dict:
    """Each target: holds or not."""
    walking = [r["gait"] for r in rows if not r["fell"]]
    return {
        "tracking_within_5pct": all(r["error"] <= TARGETS["tracking"] and not r["fell"] for r in rows),
        "yaw_rate_within_0.05": all(abs(r["yaw_rate"]) <= TARGETS["yaw_rate"] for r in rows),
        "no_fall": not any(r["fell"] for r in rows) and not ramp["fell"],
        "gaits_change_with_speed": len(set(walking)) > 1 or len({g["gait"] for g in ramp["gaits"]}) > 1,
        "ramp_walks": ramp["max_vx"] >= TARGETS["ramp_walks_vx"],
    }


def table(results: dict) -> str:
    """Markdown: one line per simulator and speed."""
    lines = ["| simulator | v̂_x (m/s) | v_x (m/s) | error | ω_z (rad/s) | CoT (J/m) | gait | fell |",
             "|---|---|---|---|---|---|---|---|"]
    for sim, r in results.items():
        for row in r["speeds"]:
            lines.append(f"| {sim} | {row['command_vx']:g} | {row['vx']:.2f} | {100 * row['error']:.0f} % | "
                         f"{row['yaw_rate']:+.3f} | {row['cot_j_per_m']:.0f} | {row['gait']} | "
                         f"{'yes' if row['fell'] else 'no'} |")
    lines += ["", "| simulator | ramp: max v_x (m/s) | gaits along the ramp (commanded v_x) | targets held |",
              "|---|---|---|---|"]
    for sim, r in results.items():
        gaits = ", ".join(f"{g['gait']} ({g['command_vx_from']:.1f}–{g['command_vx_to']:.1f})"
                          for g in r["ramp"]["gaits"])
        held = ", ".join(k for k, v in r["verdict"].items() if v) or "none"
        lines.append(f"| {sim} | {r['ramp']['max_vx']:.2f}{' (fell)' if r['ramp']['fell'] else ''} | {gaits} | "
                     f"{held} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("policy_dir", help="a directory with policy.npz and policy.onnx")
    from benchmarks.provenance import json_flags

    json_flags(p)
    p.add_argument("--skip-mjx", action="store_true", help="C MuJoCo only (no JAX)")
    args = p.parse_args(argv)
    from benchmarks.provenance import refuse_existing_json

    refuse_existing_json(p, args)
    onnx_path = os.path.join(args.policy_dir, "policy.onnx")
    for path in (onnx_path, os.path.join(args.policy_dir, "policy.npz")):
        if not os.path.isfile(path):
            p.error(f"argument policy_dir: {path} is missing (export it: python examples/export.py {args.policy_dir})")
    from benchmarks.env_throughput import write_json
    from egait.sim2sim import menagerie_go1_model

    sims = {"C MuJoCo, egait Go1": lambda: mujoco_rows(onnx_path),
            "C MuJoCo, Menagerie Go1": lambda: mujoco_rows(onnx_path, menagerie_go1_model)}
    if not args.skip_mjx:
        sims = {"MJX": lambda: mjx_rows(args.policy_dir), **sims}
    results = {}
    for name, fn in sims.items():
        t0 = time.time()
        print(f"{name}: running {len(SPEEDS)} speeds and the ramp…", flush=True)
        rows, ramp = fn()
        results[name] = {"speeds": rows, "ramp": ramp, "verdict": verdict(rows, ramp), "seconds": time.time() - t0}
    print(table(results))
    if args.json:
        write_json(args.json, "policy_card", config=vars(args), policy=args.policy_dir, targets=TARGET_TEXT,
                   results=results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
