r"""The circle experiment (Sec. IV-C, Fig. 7) of trained policies: what each one tracks, and why
it misses the circle where it does.

    python benchmarks/circle.py runs/sweep/alpha_0_seed_0 runs/alpha_0.5 runs/sweep/alpha_1_seed_0 \
        runs/sweep/alpha_1.5_seed_0 --json benchmarks/results/circle_cpu.json --figure report/circle_findings

Every policy (a directory holding policy.npz, all of one network layout and env config) settles
2 s at rest, then is commanded v_x 1.0 m/s, ω_z 0.5 rad/s for half a turn (2π s, a semicircle
of radius 2 m), all policies in one compiled MJX program (`egait.eval.circle_many`). Per policy
the JSON gives the paper's accumulated error Σ_t |d(t) − 2 m| from the predefined centre (2 m
left of the spawn pose), and what the robot did instead: the radius and centre of the circle it
traced (least squares), its mean v_x and ω_z over the turn (v_x / ω_z is the radius they make),
the angle it swept about the centre and the heading it turned, where and facing where it started
the turn (its drift while settling), v_x and ω_z over the first second and the rest. The
figure (`egait.plots.plot_circle`, PNG and SVG) draws the same results. Each policy runs from
--starts random resets (the training env's reset: joints ±0.1 rad, a planar push of up to
0.5 m/s), the same for every policy; the first is the start examples/reproduce.py reports,
the others say how much the number depends on it. An existing --json or figure is refused
unless --force.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import numpy as np  # noqa: E402

from egait import cli  # noqa: E402

SETTLE_S = 2.0  # s at rest before the turn, as examples/reproduce.py
VX, WZ = 1.0, 0.5  # the paper's command: m/s, rad/s
FIRST_S = 1.0  # s: the start of the turn, reported apart from the rest


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("policy_dirs", nargs="+", metavar="POLICY_DIR", help="directories holding policy.npz")
    p.add_argument("--json", required=True, help="where to write the record (JSON)")
    p.add_argument("--figure", default=None, help="also draw the figure: PATH.png and PATH.svg")
    p.add_argument("--starts", type=cli.number(1, whole=True), default=8,
                   help="random resets per policy (default 8); the first is examples/reproduce.py's")
    p.add_argument("--force", action="store_true", help="replace an existing --json or figure")
    return p


def _check_args(p: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Refuses, before anything loads, a directory without policy.npz and an output that exists."""
    for d in args.policy_dirs:
        if not os.path.isfile(os.path.join(d, "policy.npz")):
            cli.fail(p, "POLICY_DIR", f"{d} holds no policy.npz")
    outputs = [("--json", args.json)]
    if args.figure is not None:
        base = os.path.splitext(args.figure)[0] if args.figure.endswith((".png", ".svg")) else args.figure
        args.figure = base
        outputs += [("--figure", base + ".png"), ("--figure", base + ".svg")]
    for flag, path in outputs:
        cli.output_path(p, flag, path)
    cli.refuse_existing(p, args.force, *outputs)


def phases(r, first_s: float = FIRST_S) -> list[dict]:
    """Mean v_x (m/s) and ω_z (rad/s) of CircleResult `r` over the turn's first `first_s` and
    over the rest: a policy that starts slowly, or turns before it walks, shows it here."""
    k, n = int(round(first_s / r.dt)), len(r.vx)
    windows = [(0, min(k, n))] + ([(k, n)] if k < n else [])  # a turn shorter than first_s is one phase
    return [{"from_s": lo * r.dt, "to_s": hi * r.dt, "mean_vx": float(np.mean(r.vx[lo:hi])),
             "mean_wz": float(np.mean(r.wz[lo:hi]))} for lo, hi in windows]


# what `over_starts` summarizes, keys of CircleResult.to_dict
PER_START = ("accumulated_error", "swept_deg", "turned_deg", "start_heading_deg", "fit_radius_m",
             "fit_centre_offset_m", "mean_vx", "mean_wz")


def over_starts(rs) -> dict:
    """{key of PER_START: {"each": [per start], "median", "min", "max"}} of one policy's
    CircleResults `rs` (None where a start has no fitted circle), how many fell, and each
    start's `phases`."""
    out = {"fell": sum(r.fell for r in rs), "phases": [phases(r) for r in rs]}
    for key in PER_START:
        each = [r.to_dict()[key] for r in rs]
        ok = [x for x in each if x is not None]
        stats = {"median": float(np.median(ok)), "min": float(min(ok)), "max": float(max(ok))} if ok else {}
        out[key] = {"each": each, **stats}
    return out


def error_vs_centre_offset(rs) -> dict:
    """How far the accumulated error follows the distance between the circle a run traced and
    the predefined one (`fit_centre_offset_m`), over the runs `rs` that traced one: Pearson's r
    and the least-squares slope through 0 (m·step per m). A circle of the right radius whose
    centre is δ off has e(t) = δ|cos(θ(t) − ψ)| to first order, Σe ≈ (2/π)·δ·T over a half turn
    of T steps: 200 m·step per m for the paper's 314."""
    pairs = np.array([(d["fit_centre_offset_m"], d["accumulated_error"]) for d in (r.to_dict() for r in rs)
                      if d["fit_centre_offset_m"] is not None])
    if len(pairs) < 2:
        return {"runs": len(pairs)}
    x, y = pairs.T
    return {"runs": len(pairs), "pearson_r": float(np.corrcoef(x, y)[0, 1]),
            "m_step_per_m": float(x @ y / (x @ x))}


def main(argv=None) -> int:
    p = build_parser()
    args = p.parse_args(argv)
    _check_args(p, args)
    from benchmarks.provenance import record_header
    from egait import eval as ev
    from egait import plots, policy_io
    from egait.atomic_file import atomic_write

    policies = [policy_io.load_policy(d) for d in args.policy_dirs]
    alphas = [float(pol.config.env.reward.alpha) for pol in policies]
    if len(set(alphas)) < len(alphas):
        cli.fail(p, "POLICY_DIR", f"two policies share an α_en ({alphas}); give one directory per α")
    print(f"circle: {len(policies)} policies × {args.starts} starts, α_en {alphas} (one MJX program: compile, then "
          "run)…", flush=True)
    t0 = time.monotonic()
    results = ev.circle_many(policies, SETTLE_S, VX, WZ, starts=args.starts)
    wall_s = time.monotonic() - t0
    record = {**record_header("circle"), "config": vars(args), "settle_s": SETTLE_S, "commanded": {"vx": VX, "wz": WZ},
              "definition": "e(t) = |d(t) - R|, d(t) the trunk's distance from the predefined centre (R to the "
                            "left of the spawn pose, the same for every policy), R = vx / wz; accumulated error = "
                            "sum of e(t) over the control steps of the turn (m*step)",
              "starts": args.starts, "wall_s": wall_s, "policies": {}}
    for d, a, rs in zip(args.policy_dirs, alphas, results):
        r = rs[0]
        record["policies"][f"{a:g}"] = {"policy_dir": d, "alpha": a, **r.to_dict(), "phases": phases(r),
                                        "over_starts": over_starts(rs)}
        acc = record["policies"][f"{a:g}"]["over_starts"]["accumulated_error"]
        print(f"α {a:g}: Σe {r.accumulated:.1f} m·step (over {len(rs)} starts {acc['min']:.1f}–{acc['max']:.1f}, "
              f"median {acc['median']:.1f}), swept {np.degrees(r.swept):.0f}°, fit radius {r.fit_radius:.2f} m, "
              f"v_x {r.mean_vx:.3f} m/s, ω_z {r.mean_wz:.3f} rad/s{', FELL' if r.fell else ''}", flush=True)
    record["error_vs_centre_offset"] = error_vs_centre_offset([r for rs in results for r in rs])
    atomic_write(args.json, (json.dumps(record, indent=1) + "\n").encode())
    print(f"wrote {args.json} ({wall_s:.0f} s)", flush=True)
    if args.figure is not None:
        for path in plots.plot_circle({a: rs[0] for a, rs in zip(alphas, results)}, args.figure):
            print(f"wrote {path}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
