"""Run an exported egait policy on a Unitree Go1, or on the MuJoCo stand-in.

    # the stand-in (default): C MuJoCo in this process, on 127.0.0.1
    python examples/run_robot.py --policy policy.onnx --auto-start --duration 10

    # a real Go1 (low-level mode: L2+A, L2+A, L2+B, L1+L2+START; robot hung up first)
    python examples/run_robot.py --policy policy.onnx --target udp --robot-ip 192.168.123.10 --commands remote

Start-up: the runner holds the measured pose, ramps to the policy's default pose, and waits
for Enter (or R2 on the remote) before the policy takes over. Keys while running: w/s v_x,
a/d v_y, j/l ω_z, space zero command, x e-stop, r reset a fault, Ctrl-C quit (damping for
1 s, then exit). Remote: L2+B e-stop, L1+select reset.

Every tick is logged to runs/robot/<time>.npy (read it with `egait.hw.read_log`).
"""

from __future__ import annotations

import argparse
import ipaddress
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from egait.hw.runner import KEY_HELP, Phase, Runner, RunnerConfig, summary_line  # noqa: E402
from egait.hw.safety import SafetyConfig  # noqa: E402


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--policy", default=None, help="exported .onnx policy (default: the shipped go1_flat)")
    p.add_argument(
        "--target", choices=("standin", "udp"), default="standin", help="standin (default) or a robot over UDP"
    )
    p.add_argument("--robot-ip", default="192.168.123.10", help="robot address for --target udp")
    p.add_argument("--robot-port", type=int, default=8007)
    p.add_argument(
        "--local-port", type=int, default=None, help="port to bind (default: 8090 for udp, any for the stand-in)"
    )
    p.add_argument(
        "--commands", choices=("flags", "keyboard", "remote"), default="flags", help="where velocity commands come from"
    )
    p.add_argument("--vx", type=float, default=0.0, help="forward velocity command (m/s)")
    p.add_argument("--vy", type=float, default=0.0, help="lateral velocity command (m/s)")
    p.add_argument("--wz", type=float, default=0.0, help="yaw-rate command (rad/s)")
    p.add_argument("--max-command", type=float, nargs=3, default=(1.0, 0.6, 1.0), metavar=("VX", "VY", "WZ"))
    p.add_argument("--auto-start", action="store_true", help="start the policy without confirmation (stand-in only)")
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds (default: until Ctrl-C)")
    p.add_argument("--hold", type=float, default=0.5, help="seconds to hold the measured pose before the ramp")
    p.add_argument("--log", default=None, help="log file (.npy); default runs/robot/<time>.npy")
    p.add_argument("--no-log", action="store_true")
    p.add_argument("--send-hz", type=float, default=500.0)
    p.add_argument("--power-limit", type=float, default=900.0, help="Σ|τ·q̇| limit (W)")
    p.add_argument("--max-tilt", type=float, default=1.0, help="|roll| and |pitch| limit (rad)")
    p.add_argument("--exit-damping", type=float, default=1.0, help="seconds of damping on exit")
    p.add_argument("--encrypt-crc", action="store_true", help="send the encrypted CRC form")
    p.add_argument("--cpu", type=int, default=None, help="pin the runner to this CPU core")
    p.add_argument("--rt-priority", type=int, default=None, help="SCHED_FIFO priority 1..99 for the runner (root)")
    p.add_argument("--standin-start-pose", choices=("home", "lying"), default="home")
    p.add_argument("--standin-drop", type=float, default=0.0, help="stand-in: fraction of replies dropped")
    args = p.parse_args(argv)
    if args.policy is None:
        from egait import policies

        args.policy = policies.onnx_path("go1_flat")
    return args


def is_loopback(ip: str) -> bool:
    try:
        return ipaddress.ip_address(ip).is_loopback
    except ValueError:
        return False


def main(argv=None) -> int:
    args = parse_args(argv)
    standin = None
    if args.target == "standin":
        from egait.hw.standin import Standin, StandinConfig

        standin = Standin(
            StandinConfig(port=0, start_pose=args.standin_start_pose, drop_fraction=args.standin_drop)
        ).start()
        robot_ip, robot_port, local_ip, local_port = "127.0.0.1", standin.port, "127.0.0.1", 0
        print(f"stand-in on 127.0.0.1:{standin.port}")
    else:
        robot_ip, robot_port, local_ip = args.robot_ip, args.robot_port, ""
        local_port = 8090 if args.local_port is None else args.local_port
        if args.auto_start and not is_loopback(robot_ip):
            print("--auto-start is refused for a real robot: confirm the start with Enter or R2", file=sys.stderr)
            return 2
        print(f"Go1 at {robot_ip}:{robot_port}: robot hung up and in low-level mode? Ctrl-C now if not.")
    if args.local_port is not None:
        local_port = args.local_port
    log_path = (
        None if args.no_log else (args.log or os.path.join("runs", "robot", time.strftime("%Y%m%d-%H%M%S") + ".npy"))
    )
    config = RunnerConfig(
        robot_ip=robot_ip,
        robot_port=robot_port,
        local_ip=local_ip,
        local_port=local_port,
        send_hz=args.send_hz,
        command_source=args.commands,
        command=(args.vx, args.vy, args.wz),
        max_command=tuple(args.max_command),
        auto_start=args.auto_start,
        hold_s=args.hold,
        encrypt_crc=args.encrypt_crc,
        log_path=log_path,
        cpu=args.cpu,
        realtime_priority=args.rt_priority,
        safety=SafetyConfig(
            power_limit_w=args.power_limit,
            max_roll=args.max_tilt,
            max_pitch=args.max_tilt,
            exit_damping_s=args.exit_damping,
        ),
    )

    travel = {}  # stand-in only: where the trunk was when the policy took over and let go

    def on_phase(old: Phase, new: Phase) -> None:
        print(f"phase {old.name} -> {new.name}", flush=True)
        if standin is not None and Phase.POLICY in (old, new):
            travel["start" if new == Phase.POLICY else "end"] = (time.monotonic(), standin.sim.data.qpos[:2].copy())
        if new == Phase.READY and not args.auto_start:
            print("default pose reached: press Enter (or R2 on the remote) to start the policy", flush=True)
        if new == Phase.FAULT:
            print(f"FAULT {runner.latch.faults.names()}: damping; press r (or L1+select) to reset", flush=True)

    runner = Runner(args.policy, config, on_phase=on_phase)
    print(KEY_HELP)
    try:
        report = runner.run(args.duration)
    finally:
        if standin is not None:
            standin.stop()
    print(summary_line(report))
    if "start" in travel:
        (t0, p0), (t1, p1) = travel["start"], travel.get("end", (time.monotonic(), standin.sim.data.qpos[:2]))
        dist = float(np.linalg.norm(p1 - p0))
        print(f"stand-in trunk: {dist:.2f} m in {t1 - t0:.1f} s of policy ({dist / max(t1 - t0, 1e-9):.2f} m/s)")
    if report.fault_events:
        print("faults:", json.dumps(report.fault_events))
    if log_path:
        print(f"log: {log_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
