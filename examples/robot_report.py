"""The paper's Fig. 2 from a hardware-runner log: gait diagram, power, speed and CoT along a run.

    python examples/run_robot.py --policy policy.onnx --target udp --ramp --log runs/robot/ramp.npy
    python examples/robot_report.py runs/robot/ramp.npy          # runs/robot/ramp.report.{png,json}

From the policy ticks of the log (`egait.hw.ticklog`): the foot-force sensors thresholded to
contacts, labelled over time by the simulator's classifier (`egait.gait.gait_over_time`,
2 s windows); the mechanical power Σ|τ·q̇| from the motors' tauEst and dq; the commanded
speed; and the dimensionless cost of transport CoT = P / (m g v), per window and per gait
span, with v the commanded |v̂_x| and, for a run on the stand-in (whose ground truth lies
beside the log, RUN.standin.npy), the trunk's true horizontal speed. CoT is left out (null)
where the speed is below `--min-speed`. The figure goes to PREFIX.png, the numbers to
PREFIX.json (PREFIX: the log without .npy, plus .report); an existing output is refused
unless --force.

Contacts: a foot is in stance where its foot force exceeds `--contact-threshold`: by default
1 (newtons) for the stand-in (a log whose robot address is loopback) and 200 (raw sensor
units, as walk-these-ways) for a real Go1. Mass: the stand-in model's, else the policy's
robot's nominal mass; `--mass` for a robot weighed with its battery and payload.

numpy and matplotlib only (no JAX, no MuJoCo, no onnxruntime): it runs on the robot's computer.
A bad input is one line `error: <what>: <what is allowed>` and exit code 2.
"""

from __future__ import annotations

import argparse
import io
import ipaddress
import json
import math
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from egait import gait as gait_lib  # noqa: E402
from egait import metrics, plots  # noqa: E402
from egait.atomic_file import atomic_write  # noqa: E402
from egait.hw.phases import Phase  # noqa: E402
from egait.hw.ticklog import ground_truth_of, ground_truth_path, log_arrays, read_log  # noqa: E402
from egait.robots import get_robot  # noqa: E402

STANDIN_CONTACT_N = 1.0  # the stand-in's foot forces are newtons (as egait.sim2sim)
GO1_CONTACT_RAW = 200.0  # a Go1's are raw sensor values; walk-these-ways' contact threshold
WINDOW_S = 2.0  # the gait window of examples/reproduce.py's ramp


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="robot_report.py", description=__doc__.split("\n\n")[0])
    p.add_argument("log", help="runner log (.npy) from examples/run_robot.py")
    p.add_argument("--out", default=None, help="output prefix (default: the log without .npy, plus .report)")
    p.add_argument("--force", action="store_true", help="replace existing outputs")
    p.add_argument("--contact-threshold", type=float, default=None,
                   help=f"foot force above which a foot is in stance (default {STANDIN_CONTACT_N:g} N on the "
                        f"stand-in, {GO1_CONTACT_RAW:g} raw on a Go1)")
    p.add_argument("--mass", type=float, default=None, help="robot mass for CoT (kg; default the model's)")
    p.add_argument("--min-speed", type=float, default=0.1, help="slower than this (m/s), no CoT")
    p.add_argument("--window", type=float, default=WINDOW_S, help="gait classification window (s)")
    return p


def on_standin(meta: dict) -> bool:
    """Whether the log's run drove the stand-in: a real Go1 is never on the loopback address."""
    ip = meta.get("config", {}).get("robot_ip", "")
    try:
        return ipaddress.ip_address(ip).is_loopback
    except ValueError:
        return False


def window_bounds(timeline: gait_lib.GaitTimeline, dt: float, n: int) -> list[tuple[int, int]]:
    """[(first, end)) sample indices of each window of `timeline` over `n` samples."""
    w = round(timeline.window_s / dt)
    out = []
    for t in timeline.times:
        a = max(0, round(t / dt - w / 2))
        out.append((a, min(n, a + w)))
    return out


def _cot(power: np.ndarray, speed: np.ndarray | None, mass: float, min_speed: float) -> float | None:
    """Dimensionless CoT mean(P) / (m g mean(v)) of one span; None without a speed or below
    `min_speed` (a NaN speed sample, a tick with no ground truth, is left out)."""
    if speed is None:
        return None
    ok = np.isfinite(speed) & np.isfinite(power)
    if not ok.any():
        return None
    cot = metrics.dimensionless_cot(power[ok], speed[ok], mass, min_speed=min_speed)
    return None if math.isnan(cot) else cot


def _mean(x: np.ndarray | None) -> float | None:
    if x is None or not np.isfinite(x).any():
        return None
    return float(np.nanmean(x))


def report_numbers(records: np.ndarray, meta: dict, truth: np.ndarray | None, contact_threshold: float,
                   mass: float, min_speed: float = 0.1, window_s: float = WINDOW_S) -> tuple[dict, np.ndarray]:
    """The report of one run, as JSON-ready numbers (time from the policy's start; the policy
    ticks back to back, so that a run reset after a fault has its policy stretches joined).

    Args:
      records: [N] runner records (`egait.hw.ticklog.read_log`); only policy ticks count.
      meta: the log's metadata (its "policy" holds control_dt).
      truth: the stand-in's ground truth (`GROUND_TRUTH_DTYPE` records), or None.
      contact_threshold: foot force above which a foot is in stance (N, or raw units).
      mass: robot mass (kg). min_speed: no CoT below this speed (m/s).
      window_s: the gait window (s).
    Returns:
      (numbers, contacts bool [ticks, 4] in LEGS order); numbers: {"dt", "ticks",
      "duration_s", "mass_kg", "contact_threshold", "stance_fraction" [4], "series": {per tick:
      "t", "command_vx", "true_speed" (or None), "power"}, "windows": {per gait window: "t",
      "label", "command_vx", "true_speed", "power", "cot_command", "cot_true"}, "segments":
      [per span of one label: "t_start", "t_end", "label", "command_vx_min", "command_vx_max",
      "true_speed", "power", "cot_command", "cot_true"], "total": {"energy_j",
      "distance_command_m", "distance_true_m", "cot_command", "cot_true"}}; powers in W,
      speeds in m/s, CoT dimensionless, None where not known.
    Raises:
      ValueError: no policy ticks in the log.
    """
    dt = float(meta.get("policy", {}).get("control_dt", 0.02))
    arrays = log_arrays(records, contact_threshold)
    n = len(arrays["time"])
    if n == 0:
        raise ValueError("the log has no policy ticks (the policy never took over)")
    measured = np.isfinite(arrays["tau"]).all(axis=1) & np.isfinite(arrays["qd"]).all(axis=1)
    power = np.full(n, np.nan)
    power[measured] = metrics.mechanical_power(arrays["tau"][measured], arrays["qd"][measured])
    command_vx = arrays["command"][:, 0].astype(np.float64)
    command_speed = np.abs(command_vx)
    true_speed = None
    if truth is not None:
        v = ground_truth_of(records[records["phase"] == Phase.POLICY], truth).astype(np.float64)
        true_speed = np.hypot(v[:, 0], v[:, 1])
    timeline = gait_lib.gait_over_time(arrays["contacts"], dt, window_s=window_s)

    def span(a: int, b: int) -> dict:
        sl = slice(a, b)
        ts = None if true_speed is None else true_speed[sl]
        return {"command_vx": float(np.mean(command_vx[sl])), "true_speed": _mean(ts),
                "power": _mean(power[sl]), "cot_command": _cot(power[sl], command_speed[sl], mass, min_speed),
                "cot_true": _cot(power[sl], ts, mass, min_speed)}

    windows = [{"t": float(t), "label": r.label, **span(a, b)}
               for t, r, (a, b) in zip(timeline.times, timeline.results, window_bounds(timeline, dt, n))]
    segments = []
    for t0, t1, label in timeline.segments(n * dt):
        a, b = max(0, round(t0 / dt)), min(n, round(t1 / dt))
        s = span(a, b)
        segments.append({"t_start": t0, "t_end": t1, "label": label,
                         "command_vx_min": float(np.min(command_vx[a:b])),
                         "command_vx_max": float(np.max(command_vx[a:b])),
                         **{k: v for k, v in s.items() if k != "command_vx"}})
    ok = np.isfinite(power)
    total = {"energy_j": float(np.sum(power[ok]) * dt), "distance_command_m": float(np.sum(command_speed) * dt),
             "distance_true_m": None if true_speed is None else float(np.nansum(true_speed) * dt),
             "cot_command": _cot(power, command_speed, mass, min_speed),
             "cot_true": _cot(power, true_speed, mass, min_speed)}

    def listed(x):
        return None if x is None else [None if not np.isfinite(v) else float(v) for v in x]

    return {
        "dt": dt, "ticks": n, "duration_s": n * dt, "mass_kg": mass, "contact_threshold": contact_threshold,
        "min_speed": min_speed, "window_s": timeline.window_s,
        "series": {"t": listed(np.arange(n) * dt), "command_vx": listed(command_vx),
                   "true_speed": listed(true_speed), "power": listed(power)},
        "stance_fraction": [float(x) for x in np.mean(arrays["contacts"], axis=0)],
        "windows": windows, "segments": segments, "total": total,
    }, arrays["contacts"]  # fmt: skip


def figure_png(numbers: dict, contacts: np.ndarray) -> bytes:
    """The report's figure (PNG bytes) of `report_numbers`' output: speed, gait diagram,
    power and CoT over time."""
    plt = plots._pyplot()
    dt, n = numbers["dt"], numbers["ticks"]
    t = np.arange(n) * dt
    series = numbers["series"]
    nan = float("nan")

    def arr(xs):
        return np.array([nan if x is None else x for x in xs], float)

    fig, (ax_v, ax_feet, ax_p, ax_cot) = plt.subplots(4, 1, figsize=(8, 7), sharex=True,
                                                      height_ratios=(1, 1.4, 1, 1))
    spans = [(s["t_start"], s["t_end"], s["label"]) for s in numbers["segments"]]
    plots.shade_gait_spans([ax_v, ax_feet, ax_p, ax_cot], spans)
    ax_v.plot(t, arr(series["command_vx"]), "b-", lw=1.2, label="commanded $\\hat v_x$")
    if series["true_speed"] is not None:
        ax_v.plot(t, arr(series["true_speed"]), "g-", lw=0.8, alpha=0.8, label="true speed (stand-in)")
    ax_v.set_ylabel("speed (m/s)")
    ax_v.legend(fontsize=7, loc="upper left")
    plots.draw_stance_bars(ax_feet, contacts, dt)
    ax_p.plot(t, arr(series["power"]), "k-", lw=0.5, alpha=0.6)
    wt = np.array([w["t"] for w in numbers["windows"]])
    ax_p.plot(wt, arr([w["power"] for w in numbers["windows"]]), "r-", lw=1.2, label=f"{numbers['window_s']:g} s mean")
    ax_p.set_ylabel("Σ|τ·q̇| (W)")
    ax_p.legend(fontsize=7, loc="upper left")
    ax_cot.plot(wt, arr([w["cot_command"] for w in numbers["windows"]]), "bo-", ms=2, lw=1, label="by $\\hat v_x$")
    if series["true_speed"] is not None:
        ax_cot.plot(wt, arr([w["cot_true"] for w in numbers["windows"]]), "go-", ms=2, lw=1, label="by true speed")
    ax_cot.set_ylabel("CoT = P / (m g v)")
    ax_cot.set_xlabel("time since the policy took over (s)")
    ax_cot.legend(fontsize=7, loc="upper left")
    for ax in (ax_v, ax_p, ax_cot):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=plots.DPI, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def output_paths(log: str, out: str | None) -> tuple[str, str]:
    """(PNG, JSON) paths of the report of `log`."""
    prefix = out if out is not None else (log[:-4] if log.endswith(".npy") else log) + ".report"
    return prefix + ".png", prefix + ".json"


def main(argv=None) -> int:
    p = build_parser()
    args = p.parse_args(argv)
    if not os.path.isfile(args.log):
        p.error(f"log: {args.log}: no such file (a runner log, .npy)")
    for name, value in (("--mass", args.mass), ("--contact-threshold", args.contact_threshold)):
        if value is not None and not (math.isfinite(value) and value > 0):
            p.error(f"{name}: must be a finite number > 0, got {value}")
    if not (math.isfinite(args.min_speed) and args.min_speed > 0):
        p.error(f"--min-speed: must be a finite number of m/s > 0, got {args.min_speed}")
    if not (math.isfinite(args.window) and args.window > 0):
        p.error(f"--window: must be a finite number of seconds > 0, got {args.window}")
    png, js = output_paths(args.log, args.out)
    existing = [f for f in (png, js) if os.path.exists(f)]
    if existing and not args.force:
        p.error(f"--out: {existing[0]} exists; pass --force to replace it, or --out elsewhere")
    try:
        records, meta = read_log(args.log)
    except (ValueError, OSError) as e:
        p.error(f"log: {args.log}: not a runner log ({e})")
    if "phase" not in (records.dtype.names or ()):
        p.error(f"log: {args.log}: not a runner log (no phase field)")
    truth_path = ground_truth_path(args.log)
    truth, truth_meta = read_log(truth_path) if os.path.isfile(truth_path) else (None, {})
    standin = on_standin(meta)
    threshold = args.contact_threshold or (STANDIN_CONTACT_N if standin else GO1_CONTACT_RAW)
    if args.mass is not None:
        mass, mass_from = args.mass, "--mass"
    elif "mass_kg" in truth_meta:
        mass, mass_from = float(truth_meta["mass_kg"]), "the stand-in's model"
    else:
        robot = get_robot(meta.get("policy", {}).get("robot", "go1"))
        mass, mass_from = robot.nominal_mass, f"{robot.name}'s nominal mass"
    try:
        numbers, contacts = report_numbers(records, meta, truth, threshold, mass, args.min_speed, args.window)
    except ValueError as e:
        p.error(f"log: {args.log}: {e}")
    numbers.update(log=args.log, target="standin" if standin else "robot", mass_from=mass_from,
                   ground_truth=truth_path if truth is not None else None)
    os.makedirs(os.path.dirname(os.path.abspath(png)), exist_ok=True)
    atomic_write(png, figure_png(numbers, contacts))
    atomic_write(js, (json.dumps(numbers, indent=1) + "\n").encode())
    for s in numbers["segments"]:
        cot = s["cot_true"] if s["cot_true"] is not None else s["cot_command"]
        print(f"{s['t_start']:5.1f}-{s['t_end']:5.1f} s  v̂_x {s['command_vx_min']:.2f}-{s['command_vx_max']:.2f} m/s  "
              f"{gait_lib.DISPLAY_NAMES.get(s['label'], s['label']):15s}  "
              f"P {s['power'] if s['power'] is not None else float('nan'):6.1f} W  "
              f"CoT {cot if cot is not None else float('nan'):.2f}")
    print(f"wrote {png} and {js}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
