"""Footfall phases of trained policies at steady forward speeds, in C MuJoCo (no JAX in the loop).

Each policy is exported to ONNX (into a temporary folder; an .onnx file is used as it is) and
run with `egait.sim2sim` on egait's Go1 model from the keyframe, one run per commanded
speed v_x (v_y = ω_z = 0); the first `--settle` seconds are dropped. Per speed it reports
what Hildebrand's gait analysis (`egait.hildebrand`) measures: stride frequency, duty factor
of each foot, touch-down phase of each foot relative to FR (circular mean ± circular standard
deviation over strides), flight and four-foot support fractions, the shortest arc of the
stride holding all four touch-downs (and all four lift-offs), and both labels, `egait.gait.classify`'s (with its
reason) and Hildebrand's. With `--sim mjx` the same runs go through MJX instead, in the
evaluation env of `egait.eval` that the reproduce script's speed sweep uses (one env per
speed, nominal robot, no noise), as a check that both simulators show the same footfalls.

    python benchmarks/gait_phases.py runs/sweep/alpha_0_seed_0 runs/sweep/alpha_1_seed_0 \\
        --json benchmarks/results/gait_phases_cpu.json --plot report/gait_phases.png
    python benchmarks/gait_phases.py runs/sweep/alpha_0_seed_0 runs/sweep/alpha_1_seed_0 --sim mjx \\
        --json benchmarks/results/gait_phases_mjx_cpu.json

An output that exists already is left alone unless --force.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from benchmarks.provenance import record_header  # noqa: E402
from egait import cli  # noqa: E402

SIMULATORS = {"mujoco": "C MuJoCo (egait.sim2sim) on the exported policy, egait's Go1 model, the policy's own "
                        "actuator, from the keyframe",
              "mjx": "MJX, egait.eval's evaluation env (nominal robot, no noise), the policy's own actuator"}
SPEEDS = (0.1, 0.2, 0.3, 0.4, 0.5, 1.0, 1.5, 2.0, 2.5)  # m/s


def analyse_run(command_vx: float, contacts: np.ndarray, dt: float, mean_vx: float, fell: bool) -> dict:
    """Both analyses of one run's contacts (bool [T, 4], the settling time already dropped),
    as JSON values."""
    from egait import gait, hildebrand

    c = gait.classify(contacts, dt)
    h = hildebrand.analyse(contacts, dt)
    return {
        "command_vx": command_vx, "mean_vx": mean_vx, "fell": fell, "analysed_s": len(contacts) * dt,
        "classify": {"label": c.label, "reason": c.reason, "duty_factor": list(c.duty_factor),
                     "phase_offset": list(c.phase_offset), "stride_period_s": c.stride_period,
                     "flight_fraction": c.flight_fraction},
        "hildebrand": h.to_dict(),
    }


def measure_mujoco(onnx_path: str, speeds, seconds: float, settle_s: float) -> list[dict]:
    """One C MuJoCo run per speed (egait.sim2sim, from the keyframe), `analyse_run` of each.

    Args:
      onnx_path: exported policy.
      speeds: commanded v_x (m/s).
      seconds: run length (s); settle_s: dropped from its start (s).
    """
    from egait import sim2sim
    from egait.hw.onnx_policy import open_policy

    sim = sim2sim.Sim2Sim(open_policy(onnx_path))
    rows = []
    for v in speeds:
        log = sim.run(np.array([v, 0.0, 0.0]), seconds)
        start = round(settle_s / log.dt)
        vx = float(log.base_lin_vel_body[start:, 0].mean()) if len(log) > start else float("nan")
        rows.append(analyse_run(v, log.contacts[start:], log.dt, vx, bool(log.fell)))
    return rows


def measure_mjx(policy_path: str, speeds, seconds: float, settle_s: float) -> list[dict]:
    """The same in MJX with the evaluation env of `egait.eval` (one env per speed, as the
    reproduce script's speed sweep runs them), `analyse_run` of each."""
    import jax

    from egait import eval as ev
    from egait import policy_io
    from egait.env import Env

    policy = policy_io.load_policy(policy_path)
    env = Env(ev.eval_config(policy.config.env, seconds))
    dt = policy.config.env.control_dt
    steps = round(seconds / dt)
    commands = np.zeros((len(speeds), steps, 3), np.float32)
    commands[:, :, 0] = np.asarray(speeds, np.float32)[:, None]
    ro = ev.rollout(env, policy.nets, policy.params, commands, jax.random.PRNGKey(0), policy.config.env.reward.alpha)
    start = round(settle_s / dt)
    return [analyse_run(v, ro.contacts[i, start:], dt, float(ro.lin_vel[i, start:, 0].mean()), bool(ro.fallen[i, -1]))
            for i, v in enumerate(speeds)]


def _alpha(path: str) -> float | None:
    """α_en as a policy file (or the one in a directory) records it; None where it does not."""
    from egait import checkpoint

    npz = os.path.join(path, "policy.npz") if os.path.isdir(path) else path
    alpha = checkpoint.read_metadata(npz).get("alpha")
    return None if alpha is None else float(alpha)


def _policy_onnx(path: str, scratch: str) -> tuple[str, float | None]:
    """(an .onnx file for `path`, exported into `scratch` unless it is one; its α_en)."""
    if path.endswith(".onnx"):
        return path, None
    from egait import export

    out = os.path.join(scratch, f"policy_{len(os.listdir(scratch))}.onnx")
    export.to_onnx(os.path.join(path, "policy.npz") if os.path.isdir(path) else path, out)
    return out, _alpha(path)


def _fmt(x: float, spec: str = ".2f") -> str:
    return "nan" if x is None or not np.isfinite(x) else format(x, spec)


def table(policies: list[dict]) -> str:
    """The measurements as aligned text, one line per policy and speed."""
    head = (f"{'α':>4} {'v_cmd':>5} {'v_x':>5} {'f Hz':>5} {'duty FR FL RR RL':>19}  "
            f"{'phase vs FR: FL, RR, RL (± circ. s.d.)':>42} {'flight':>6} {'4-sup':>5} {'TD arc':>6} {'LO arc':>6}  "
            "classify / Hildebrand")
    lines = [head]
    for p in policies:
        for r in p["speeds"]:
            h = r["hildebrand"]
            duty = " ".join(_fmt(d) for d in h["duty_factor"])
            phase = ", ".join(f"{_fmt(m)}±{_fmt(s)}" for m, s in zip(h["phase"][1:], h["phase_spread"][1:]))
            alpha = "?" if p["alpha"] is None else f"{p['alpha']:g}"
            lines.append(f"{alpha:>4} {r['command_vx']:5.2f} {_fmt(r['mean_vx']):>5} "
                         f"{_fmt(1 / h['stride_period_s'] if h['stride_period_s'] else float('nan')):>5} "
                         f"{duty:>19}  {phase:>42} {_fmt(h['flight_fraction']):>6} "
                         f"{_fmt(h['four_support_fraction']):>5} {_fmt(h['touchdown_spread']):>6} "
                         f"{_fmt(h['liftoff_spread']):>6}  "
                         f"{r['classify']['label']} / {h['label']}{'  (fell)' if r['fell'] else ''}")
    return "\n".join(lines)


def plot(policies: list[dict], path: str) -> str:
    """Touch-down phase of FL, RR, RL relative to FR vs commanded speed, one panel per policy,
    error bars the circular standard deviation over strides, at the speeds whose footfalls
    are periodic (Hildebrand's label neither "undetermined" nor "stand"); writes `path`."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(policies), figsize=(4.2 * len(policies), 3.4), sharey=True, squeeze=False)
    for ax, p in zip(axes[0], policies):
        periodic = [r for r in p["speeds"] if r["hildebrand"]["label"] not in ("undetermined", "stand")]
        v = np.array([r["command_vx"] for r in periodic])
        for j, (name, marker) in enumerate((("FL", "o"), ("RR", "s"), ("RL", "^")), start=1):
            m = np.array([r["hildebrand"]["phase"][j] for r in periodic], float)
            s = np.array([r["hildebrand"]["phase_spread"][j] for r in periodic], float)
            m = np.where(m > 0.75, m - 1.0, m)  # touch-downs just before FR's shown as negative lags
            ax.errorbar(v, m, yerr=s, marker=marker, capsize=2, label=name)
        ax.axhline(0.0, color="k", lw=0.8)
        ax.axhspan(-0.1, 0.1, color="0.85", lw=0, label="synchronous with FR (±0.1)")
        ax.set_title("α " + ("?" if p["alpha"] is None else f"{p['alpha']:g}"))
        ax.set_xlabel("commanded v_x (m/s)")
        ax.set_xlim(0.0, 2.6)
        ax.set_ylim(-0.3, 0.8)
    axes[0][0].set_ylabel("touch-down phase after FR (stride)")
    axes[0][0].legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("policies", nargs="+", metavar="POLICY_DIR", help="run/policy directory, policy.npz or .onnx")
    p.add_argument("--json", required=True, help="output JSON")
    p.add_argument("--plot", default=None, help="also write the phases-vs-speed figure (.png)")
    p.add_argument("--speeds", type=cli.number(0.0, 4.0), nargs="+", default=list(SPEEDS), help="v_x (m/s)")
    p.add_argument("--seconds", type=cli.number(0.0, 120.0, above=True), default=12.0, help="run length (s)")
    p.add_argument("--settle", type=cli.number(0.0, 60.0), default=3.0, help="dropped from the start (s)")
    p.add_argument("--sim", choices=("mujoco", "mjx"), default="mujoco",
                   help="C MuJoCo on the exported policy (default), or MJX with egait.eval's env")
    p.add_argument("--force", action="store_true", help="replace outputs that exist")
    args = p.parse_args(argv)
    if args.settle >= args.seconds:
        cli.fail(p, "--settle", f"must be shorter than --seconds ({args.seconds:g}), got {args.settle:g}")
    outputs = (("--json", args.json), ("--plot", args.plot))
    cli.refuse_existing(p, args.force, *outputs)
    for flag, out in outputs:
        if out:
            cli.output_path(p, flag, out)
    for src in args.policies:
        if not os.path.exists(src):
            cli.fail(p, "POLICY_DIR", f"{src} does not exist")
        if os.path.isdir(src) and not os.path.isfile(os.path.join(src, "policy.npz")):
            cli.fail(p, "POLICY_DIR", f"{src} holds no policy.npz")
        if args.sim == "mjx" and src.endswith(".onnx"):
            cli.fail(p, "POLICY_DIR", f"{src}: --sim mjx runs a policy.npz, not an export")

    from egait.atomic_file import atomic_write

    t0 = time.time()
    policies = []
    with tempfile.TemporaryDirectory(prefix="gait-phases-") as scratch:
        for src in args.policies:
            if args.sim == "mjx":
                alpha = _alpha(src)
                rows = measure_mjx(src, args.speeds, args.seconds, args.settle)
            else:
                onnx, alpha = _policy_onnx(src, scratch)
                rows = measure_mujoco(onnx, args.speeds, args.seconds, args.settle)
            policies.append({"policy": src, "alpha": alpha, "speeds": rows})
            print(f"measured {src} (α {alpha}) at {len(args.speeds)} speeds, {time.time() - t0:.0f} s", flush=True)
    print(table(policies))
    record = {**record_header("gait_phases"),
              "config": {"simulator": SIMULATORS[args.sim],
                         "seconds": args.seconds, "settle_s": args.settle, "speeds": list(args.speeds),
                         "reference_foot": "FR", "phase_spread": "circular standard deviation over strides"},
              "wall_s": time.time() - t0, "policies": policies}
    atomic_write(args.json, (json.dumps(record, indent=2) + "\n").encode())
    print(f"wrote {args.json}")
    if args.plot:
        with tempfile.TemporaryDirectory(dir=os.path.dirname(os.path.abspath(args.plot))) as tmp:
            tmp_png = plot(policies, os.path.join(tmp, os.path.basename(args.plot)))
            os.replace(tmp_png, args.plot)
        print(f"wrote {args.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
