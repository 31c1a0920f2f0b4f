"""Reproduce the paper's Section IV from trained policies and write a report.

    python examples/reproduce.py runs/sweep [more run or policy dirs] --out report

For every policy found (a directory holding policy.npz; a sweep's run directory holds one
per α), in one batched MJX program per experiment:

  1. CoT and tracking vs commanded v_x, 0.1 … 2.5 m/s (Fig. 4a),
  2. CoT (generalized distance) vs commanded ω_z, −2.5 … 2.5 rad/s (Fig. 4b),
  3. gait diagram under a v_x ramp 0 → 2.5 m/s at 0.5 m/s² (Fig. 2 for α 1.0, Fig. 5 for α 0),
  4. circle tracking, v_x 1.0 m/s, ω_z 0.5 rad/s, a semicircle of radius 2 m (Fig. 7),

then writes OUT/report.md (one row per claim: the claim, our measurement, holds or not),
OUT/results.json and the figures (PNG + SVG).
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import numpy as np


def find_policies(paths):
    from egait import trainer

    found = {}
    for p in paths:
        files = [os.path.join(p, "policy.npz")] if os.path.exists(os.path.join(p, "policy.npz")) else sorted(
            glob.glob(os.path.join(p, "*", "policy.npz")))
        for f in files:
            pol = trainer.load_policy(f)
            found[float(pol.metadata.get("alpha", pol.config.env.reward.energy))] = pol
    if not found:
        raise SystemExit(f"no policy.npz found under {paths}")
    return dict(sorted(found.items()))


def run_all(policies, seconds=10.0, settle_s=2.0):
    import jax

    from egait import eval as ev
    from egait import gait as gait_lib
    from egait.env import Env

    alphas = list(policies)
    first = policies[alphas[0]]
    cfg = first.config.env
    dt = cfg.control_dt
    stacked = jax.tree.map(lambda *xs: np.stack([np.asarray(x) for x in xs]), *[p.params for p in policies.values()])
    key = jax.random.PRNGKey(0)

    def run(commands, seconds_total):
        env = Env(ev.eval_config(cfg, seconds_total))
        return env, ev.rollout_many(env, first.nets, stacked, commands, key)

    steps = int(round(seconds / dt))
    out = {"alphas": alphas}
    speeds = np.round(np.arange(0.1, 2.51, 0.1), 2)
    c = np.repeat(np.stack([speeds, 0 * speeds, 0 * speeds], -1)[:, None].astype(np.float32), steps, 1)
    env, ros = run(c, seconds)
    mass = env.robot.nominal_mass
    out["speed"] = {a: ev.summarize(ro, mass, settle_s) for a, ro in zip(alphas, ros)}
    rates = np.round(np.arange(-2.5, 2.51, 0.2), 2)
    c = np.repeat(np.stack([0 * rates, 0 * rates, rates], -1)[:, None].astype(np.float32), steps, 1)
    _, ros = run(c, seconds)
    out["yaw"] = {a: ev.summarize(ro, mass, settle_s, spin=True) for a, ro in zip(alphas, ros)}
    # ramp
    c = ev.ramp_commands(dt, settle_s)
    _, ros = run(c, c.shape[1] * dt)
    out["ramp"] = {a: ro for a, ro in zip(alphas, ros)}
    out["ramp_timeline"] = {a: gait_lib.gait_over_time(ro.contacts[0, int(settle_s / dt):], dt, window_s=2.0)
                            for a, ro in zip(alphas, ros)}
    # circle
    c = ev.circle_commands(dt, settle_s)
    _, ros = run(c, c.shape[1] * dt)
    circles = {a: ev.circle_result(ro, settle_s) for a, ro in zip(alphas, ros)}
    out["circle"] = circles
    return out


def _mean_cot(results, lo, hi):
    v = [r.cot_j_per_m for r in results if lo - 1e-6 <= r.command[0] <= hi + 1e-6 and not r.fell]
    v = [x for x in v if np.isfinite(x)]
    return float(np.mean(v)) if v else float("nan")


WALKS = ("four_beat_walk", "two_beat_walk")
TROTS = ("trot",)
FLY = ("fly_trot",)


def claims(out):
    rows = []
    a = out["speed"]
    if 0.0 in a and 1.0 in a:
        c0, c1 = _mean_cot(a[0.0], 0.5, 2.0), _mean_cot(a[1.0], 0.5, 2.0)
        ratio = c1 / c0 if c0 > 0 else float("nan")
        rows.append(("CoT drops considerably once α_en reaches 1.0 (target: α 1.0 ≤ 0.7× α 0, mean over 0.5–2.0 m/s)",
                     f"mean CoT α0 {c0:.1f} J/m, α1.0 {c1:.1f} J/m, ratio {ratio:.2f}", bool(ratio <= 0.7)))
    if 1.0 in a:
        g = {round(r.command[0], 2): r.gait for r in a[1.0]}
        low = [g[v] for v in g if v <= 0.6]
        mid = [g[v] for v in g if 0.8 <= v <= 1.5]
        high = [g[v] for v in g if v >= 1.8]
        ok = (any(x in WALKS for x in low) and any(x in TROTS + FLY for x in mid) and any(x in FLY for x in high))
        rows.append(("α 1.0 changes gait with speed: walk at low speed → trot → fly-trot at high speed",
                     f"≤0.6 m/s: {_count(low)}; 0.8–1.5: {_count(mid)}; ≥1.8: {_count(high)}", ok))
    if 0.0 in a:
        gaits = [r.gait for r in a[0.0] if r.command[0] >= 0.3]
        frac = np.mean([x in ("pronk", "bound") for x in gaits]) if gaits else float("nan")
        rows.append(("α 0 bounces (pronk/bound) across speeds", f"gaits ≥0.3 m/s: {_count(gaits)}; "
                     f"bouncing fraction {frac:.2f}", bool(frac >= 0.5)))
    if 1.5 in a:
        hi = [r for r in a[1.5] if r.command[0] >= 1.9]
        lost = [r.fell or r.mean_vx < 0.9 * r.command[0] for r in hi]
        rows.append(("α 1.5 loses velocity tracking at high speed (paper: no motion above 1.9 m/s)",
                     "v_x ≥ 1.9: achieved " + ", ".join(f"{r.command[0]:.1f}→{r.mean_vx:.2f}" for r in hi),
                     bool(all(lost)) if lost else False))
    c = out["circle"]
    if 0.0 in c and 1.0 in c:
        rows.append(("α 1.0 accumulates less circle error than α 0 (Fig. 7)",
                     f"Σe α0 {c[0.0].accumulated:.1f} m, α1.0 {c[1.0].accumulated:.1f} m",
                     bool(c[1.0].accumulated < c[0.0].accumulated)))
    return rows


def _count(labels):
    u, n = np.unique(labels, return_counts=True) if labels else ([], [])
    return ", ".join(f"{x} ×{k}" for x, k in zip(u, n)) or "none"


def write_report(out, out_dir):
    from egait import plots

    os.makedirs(out_dir, exist_ok=True)
    figs = []
    curves = {a: plots.SweepCurve(command=np.array([r.command[0] for r in rs]),
                                  cot=np.array([r.cot_j_per_m if not r.fell else np.nan for r in rs]),
                                  achieved=np.array([r.mean_vx for r in rs])) for a, rs in out["speed"].items()}
    figs += plots.plot_cot_vs_speed(curves, os.path.join(out_dir, "cot_vs_speed"))
    curves = {a: plots.SweepCurve(command=np.array([r.command[2] for r in rs]),
                                  cot=np.array([r.cot_j_per_m if not r.fell else np.nan for r in rs]),
                                  achieved=np.array([r.mean_wz for r in rs])) for a, rs in out["yaw"].items()}
    figs += plots.plot_cot_vs_yaw(curves, os.path.join(out_dir, "cot_vs_yaw"))
    for a in (1.0, 0.0):
        if a in out["ramp"]:
            ro = out["ramp"][a]
            start = int(round(2.0 / ro.dt))
            figs += plots.plot_gait_diagram(ro.contacts[0, start:], ro.dt, os.path.join(out_dir, f"gait_alpha_{a:g}"),
                                            command_speed=ro.command[0, start:, 0],
                                            labels=out["ramp_timeline"][a])
    figs += plots.plot_circle({a: c.trajectory for a, c in out["circle"].items()},
                              next(iter(out["circle"].values())).centre, 2.0, os.path.join(out_dir, "circle"))
    rows = claims(out)
    results = {
        "speed_sweep": {str(a): [r.to_dict() for r in rs] for a, rs in out["speed"].items()},
        "yaw_sweep": {str(a): [r.to_dict() for r in rs] for a, rs in out["yaw"].items()},
        "ramp_gaits": {str(a): tl.segments() for a, tl in out["ramp_timeline"].items()},
        "circle": {str(a): c.to_dict() for a, c in out["circle"].items()},
        "claims": [{"claim": c, "measured": m, "holds": h} for c, m, h in rows],
    }
    with open(os.path.join(out_dir, "results.json"), "w") as f:
        json.dump(results, f, indent=1, default=float)
    lines = ["# egait reproduction of Liang, Sun, Zhu et al. (Section IV)", "",
             f"Policies: α_en ∈ {out['alphas']}. Deterministic policy, randomization and noise off, 10 s per command "
             "(2 s settling, 8 s measured). CoT = mean mechanical power Σ|τ||q̇| / net forward speed (J/m); for "
             "spinning, over the paper's generalized distance (0.5 m per rad).", "",
             "| claim | our measurement | holds |", "|---|---|---|"]
    lines += [f"| {c} | {m} | {'yes' if h else 'no'} |" for c, m, h in rows]
    lines += ["", "## CoT vs speed (J/m; F = fell)", "",
              "| v_x cmd | " + " | ".join(f"α {a:g}" for a in out["alphas"]) + " |",
              "|---|" + "---|" * len(out["alphas"])]
    sp = out["speed"]
    for i, v in enumerate(sp[out["alphas"][0]]):
        cells = []
        for a in out["alphas"]:
            r = sp[a][i]
            cells.append(f"{r.cot_j_per_m:.0f} ({r.mean_vx:.2f} m/s, {r.gait}){' F' if r.fell else ''}")
        lines.append(f"| {v.command[0]:.1f} | " + " | ".join(cells) + " |")
    lines += ["", "Figures: " + ", ".join(os.path.basename(f) for f in figs if f.endswith(".png"))]
    with open(os.path.join(out_dir, "report.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    return rows


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs", nargs="+")
    p.add_argument("--out", default="report")
    p.add_argument("--seconds", type=float, default=10.0)
    args = p.parse_args(argv)
    policies = find_policies(args.runs)
    print(f"policies: α {list(policies)}", flush=True)
    out = run_all(policies, seconds=args.seconds)
    rows = write_report(out, args.out)
    for c, m, h in rows:
        print(f"[{'holds' if h else 'does not hold'}] {c}\n    {m}")
    print(f"report: {os.path.join(args.out, 'report.md')}")


if __name__ == "__main__":
    main()
