"""Latency of the hardware runner on one CPU core.

Two measurements, with the runner pinned to one core (`--cpu`, default 0):

1. per-tick compute: what the policy loop does between reading a LowState and handing the
   encoded LowCmd to the sender (observation through egait.obs with the 30-step history,
   onnxruntime inference, joint targets, clamp, encode), timed over `--ticks` ticks on
   varying states; p50 / p99, and the parts.
2. loop timing: the real runner against the MuJoCo stand-in (a separate process, on
   another core when there is one) for `--duration` s: policy-loop period jitter
   p99 = p99 of |period − control_dt|, the in-loop compute, and the sender rate.

Targets: compute p99 < 2 ms, jitter p99 < 1 ms.

    python benchmarks/runner_latency.py --json benchmarks/results/runner_latency.json

Without `--policy` it builds a random-weight policy of the default actor size
(1620 → 512 → 256 → 128 → 12, ELU), which costs the same as a trained one.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import platform
import subprocess
import sys
import tempfile
import time

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)

from benchmarks import provenance  # noqa: E402
from egait.export import build_onnx, robot_metadata  # noqa: E402
from egait.hw.onnx_policy import open_policy  # noqa: E402
from egait.hw.protocol import LowState, decode_low_state, encode_low_state  # noqa: E402
from egait.hw.runner import Keyboard, Phase, Runner, RunnerConfig, observation_step, read_log  # noqa: E402
from egait.hw.safety import SafetyConfig  # noqa: E402
from egait.obs import ObsSpec  # noqa: E402
from egait.robots import GO1  # noqa: E402


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def random_policy(path: str, hidden: list[int], seed: int = 0) -> str:
    spec = ObsSpec()
    rng = np.random.default_rng(seed)
    sizes = [spec.size, *hidden, 12]
    layers = []
    for i, (n_in, n_out) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
        scale = 0.01 if i == len(sizes) - 2 else 1.0 / np.sqrt(n_in)  # small actions
        layers.append((rng.normal(0, scale, (n_in, n_out)).astype(np.float32), np.zeros(n_out, np.float32)))
    meta = robot_metadata(GO1, spec, 0.02, 10.0, "benchmark")
    return build_onnx(layers, np.zeros(spec.size), np.ones(spec.size), meta, path)


def percentiles(x_s: list[float]) -> dict:
    a = np.asarray(x_s) * 1e3
    return {"p50_ms": float(np.percentile(a, 50)), "p99_ms": float(np.percentile(a, 99)), "max_ms": float(a.max())}


def bench_compute(policy_path: str, ticks: int) -> dict:
    """Times the runner's own tick work on decoded states, with no network and no sleep."""
    runner = Runner(policy_path, RunnerConfig(), keyboard=Keyboard(io.StringIO()))
    c = runner.constants
    rng = np.random.default_rng(0)
    datagrams = []
    for _ in range(64):
        s = LowState.zeros()
        s.q[:12] = np.float32(GO1.default_pose) + rng.normal(0, 0.05, 12).astype(np.float32)
        s.dq[:12] = rng.normal(0, 1.0, 12).astype(np.float32)
        datagrams.append(encode_low_state(s))
    states = [decode_low_state(d) for d in datagrams]
    step = runner._policy_step
    command = np.zeros(3, np.float32)
    obs_t, inf_t, enc_t, total_t = [], [], [], []
    for i in range(ticks + 100):
        st = states[i % len(states)]
        t0 = time.perf_counter()
        target = step(st, command).target  # observation + history + inference + targets
        t1 = time.perf_counter()
        runner._publish(target)  # clamp + rate limit + SDK order + encode
        t2 = time.perf_counter()
        if i >= 100:  # warm-up excluded
            total_t.append(t2 - t0)
            enc_t.append(t2 - t1)
    # the parts of the policy step, timed apart
    history = c.spec.init_history(np, observation_step(c, states[0], np.zeros(3), np.zeros(12), np.zeros(12)))
    obs = c.spec.flatten(history)
    for i in range(ticks):
        st = states[i % len(states)]
        t0 = time.perf_counter()
        step = observation_step(c, st, np.zeros(3), np.zeros(12, np.float32), np.zeros(12, np.float32))
        history = c.spec.push(np, history, step)
        obs = c.spec.flatten(history)
        t1 = time.perf_counter()
        runner.policy(obs)
        t2 = time.perf_counter()
        obs_t.append(t1 - t0)
        inf_t.append(t2 - t1)
    decode_t = []
    for i in range(ticks):
        t0 = time.perf_counter()
        decode_low_state(datagrams[i % len(datagrams)])
        decode_t.append(time.perf_counter() - t0)
    return {
        "tick_compute": percentiles(total_t),
        "observation": percentiles(obs_t),
        "inference": percentiles(inf_t),
        "encode": percentiles(enc_t),
        "decode_lowstate": percentiles(decode_t),
    }


def bench_loop(policy_path: str, duration_s: float, cpu: int, standin_cpu: int | None, rt_priority: int | None) -> dict:
    """The runner against a stand-in process; returns the loop timing of the log."""
    env = dict(os.environ, PYTHONPATH=REPO + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen(
        [sys.executable, "-m", "egait.hw.standin", "--port", "0"], stdout=subprocess.PIPE, text=True, cwd=REPO, env=env
    )
    try:
        if standin_cpu is not None:
            os.sched_setaffinity(proc.pid, {standin_cpu})
        port = int(proc.stdout.readline().strip().rsplit(":", 1)[1])
        with tempfile.TemporaryDirectory() as tmp:
            log_path = os.path.join(tmp, "loop.npy")
            cfg = RunnerConfig(
                robot_ip="127.0.0.1", robot_port=port, local_ip="127.0.0.1", local_port=0, auto_start=True,
                hold_s=0.2, log_path=log_path, cpu=cpu, realtime_priority=rt_priority,
                safety=SafetyConfig(exit_damping_s=1.0),
            )  # fmt: skip
            report = Runner(policy_path, cfg, keyboard=Keyboard(io.StringIO())).run(duration_s)
            records, _ = read_log(log_path)
    finally:
        proc.terminate()
        proc.wait(timeout=5)
    records = records[records["phase"] != Phase.EXIT]  # the loop's own ticks, not the exit damping's records
    period = records["period"][1:].astype(np.float64)
    jitter = np.abs(period - 0.02)
    compute = records["compute"][np.isfinite(records["compute"])].astype(np.float64)
    return {
        "policy_hz": report.policy_hz,
        "send_hz": report.send_hz,
        "ticks": report.policy_ticks,
        "period_jitter": percentiles(jitter.tolist()),
        "tick_compute_in_loop": percentiles(compute.tolist()),
        "crc_errors": report.crc_errors,
        "state_loss": report.state_loss,
        "faults": report.faults,
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description="Runner latency on one CPU core.")
    p.add_argument("--policy", default=None, help="exported .onnx (default: a random policy of --hidden)")
    p.add_argument("--hidden", type=int, nargs="+", default=[512, 256, 128])
    p.add_argument("--ticks", type=int, default=5000, help="ticks of the compute measurement")
    p.add_argument("--duration", type=float, default=10.0, help="seconds of the loop measurement")
    p.add_argument("--cpu", type=int, default=0, help="core the runner is pinned to")
    p.add_argument("--rt-priority", type=int, default=None, help="SCHED_FIFO priority for the runner (needs root)")
    from benchmarks.provenance import json_flags

    json_flags(p)
    args = p.parse_args(argv)
    from benchmarks.provenance import refuse_existing_json

    refuse_existing_json(p, args)

    cpus = sorted(os.sched_getaffinity(0))
    if args.cpu not in cpus:
        p.error(f"--cpu {args.cpu} is not available; this process may use {cpus}")
    standin_cpu = next((c for c in cpus if c != args.cpu), None)
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        policy_path = args.policy or random_policy(os.path.join(tmp, "policy.onnx"), args.hidden)
        os.sched_setaffinity(0, {args.cpu})
        normal = (os.sched_getscheduler(0), os.sched_getparam(0))
        if args.rt_priority is not None:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.rt_priority))
        compute = bench_compute(policy_path, args.ticks)
        os.sched_setscheduler(0, *normal)
        os.sched_setaffinity(0, set(cpus))
        loop = bench_loop(policy_path, args.duration, args.cpu, standin_cpu, args.rt_priority)
        policy_meta = open_policy(policy_path).metadata

    rows = [
        ("tick compute (obs + inference + encode)", compute["tick_compute"], 2.0),
        ("  observation + history", compute["observation"], None),
        ("  inference (onnxruntime, 1 thread)", compute["inference"], None),
        ("  clamp + rate limit + encode LowCmd", compute["encode"], None),
        ("decode LowState (sender thread)", compute["decode_lowstate"], None),
        ("tick compute inside the running loop", loop["tick_compute_in_loop"], 2.0),
        ("policy loop period jitter |T - 20 ms|", loop["period_jitter"], 1.0),
    ]
    sched = f"SCHED_FIFO {args.rt_priority}" if args.rt_priority else "normal scheduler"
    print(
        f"device: {cpu_model()}, runner on core {args.cpu} ({sched}), stand-in on core {standin_cpu}, "
        f"load avg before {load_before[0]:.2f}"
    )
    print(f"{'measurement':42s} {'p50 ms':>8s} {'p99 ms':>8s} {'max ms':>8s}  target")
    for name, r, target in rows:
        verdict = "" if target is None else f"p99 < {target} ms: {'yes' if r['p99_ms'] < target else 'NO'}"
        print(f"{name:42s} {r['p50_ms']:8.3f} {r['p99_ms']:8.3f} {r['max_ms']:8.3f}  {verdict}")
    print(
        f"loop: policy {loop['policy_hz']:.2f} Hz, sender {loop['send_hz']:.1f} Hz, "
        f"CRC errors {loop['crc_errors']}, faults {loop['faults'] or 'none'}"
    )

    if args.json:
        out = {
            "benchmark": "runner_latency",
            "device": cpu_model(),
            "cpu_count": os.cpu_count(),
            "runner_cpu": args.cpu,
            "standin_cpu": standin_cpu,
            "load_average_before": load_before,
            "command": " ".join([os.path.basename(sys.executable)] + sys.argv),
            "config": {
                **vars(args),
                "policy_hidden": args.hidden if args.policy is None else None,
                "control_dt": policy_meta["control_dt"],
                "send_hz": 500.0,
            },
            "versions": provenance.versions(),
            "compute": compute,
            "loop": loop,
            "targets": {"tick_compute_p99_ms": 2.0, "period_jitter_p99_ms": 1.0},
            "time": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        }
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
