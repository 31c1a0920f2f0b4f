"""Run an exported egait policy on a Unitree Go1, or on the MuJoCo stand-in.

    # the stand-in (default): C MuJoCo in this process, on 127.0.0.1
    python examples/run_robot.py --policy policy.onnx --auto-start --duration 10

    # a real Go1 (low-level mode: L2+A, L2+A, L2+B, L1+L2+START; robot hung up first)
    python examples/run_robot.py --policy policy.onnx --target udp --robot-ip 192.168.123.10 --commands remote

    # the paper's Fig. 2 run: v_x 0 → 2.5 m/s at 0.5 m/s², a hold, back to 0; then its report
    python examples/run_robot.py --policy policy.onnx --target udp --ramp --log runs/robot/ramp.npy
    python examples/robot_report.py runs/robot/ramp.npy

Start-up: the runner holds the measured pose, ramps to the policy's default pose, and waits
for Enter (or R2 on the remote) before the policy takes over. Keys while running: x e-stop,
r reset a fault, Ctrl-C quit; with `--commands keyboard` also w/s v_x, a/d v_y, j/l ω_z,
space zero command. Remote: L2+B e-stop, L1+select reset. The policy's command follows
the operator's (flags, keys, sticks, the ramp) at most at `--accel` m/s² (v_x, v_y) and
`--yaw-accel` rad/s² (ω_z), from 0 when the policy takes over: a key press is a ramp.
`--ramp` ends the run when its profile is over; the e-stop and every fault still damp at once.
Ctrl-C, Ctrl-Z, Ctrl-\\, SIGTERM and SIGHUP (a closed SSH session) all end the run with
`--exit-damping` seconds of damping, even where the shell started it with them ignored (`&`, a
service), except SIGHUP under `nohup` with `--keep-ignored-sighup`; the run says at its start
which signals end it. Never stop it with
`kill -9` (the robot then holds its last command).

Every tick is logged to runs/robot/<time>.npy (read it with `egait.hw.read_log`; plot it with
examples/robot_report.py); on the stand-in its ground truth goes beside it (<time>.standin.npy).

A bad value ends the script before anything is sent, with one line
`error: <flag>: <what is allowed>` and exit code 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import ipaddress
import math
import os
import re
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from egait.cli import OneLineParser, command, typed_path  # noqa: E402
from egait.hw.command_shaping import CommandShaping, SpeedRamp  # noqa: E402
from egait.hw.onnx_policy import open_policy  # noqa: E402
from egait.hw.phases import Phase  # noqa: E402
from egait.hw.policy_file import PolicyFileError, check_policy, unverified_text  # noqa: E402
from egait.hw.report import fault_lines, summary_line  # noqa: E402
from egait.hw.robot_lock import RobotBusyError, RobotLock  # noqa: E402
from egait.hw.runner import Runner, RunnerConfig, fits_policy, key_help  # noqa: E402
from egait.hw.safety import SafetyConfig  # noqa: E402
from egait.hw.ticklog import ground_truth_path  # noqa: E402

# the flag behind each config field, so that a config's own error names what the user typed
FLAG_OF_FIELD = {
    "RunnerConfig.robot_port": "--robot-port",
    "RunnerConfig.local_port": "--local-port",
    "RunnerConfig.send_hz": "--send-hz",
    "RunnerConfig.command": "--vx/--vy/--wz",
    "RunnerConfig.max_command": "--max-command",
    "RunnerConfig.hold_s": "--hold",
    "RunnerConfig.max_target_speed": "--max-target-speed",
    "RunnerConfig.cpu": "--cpu",
    "RunnerConfig.realtime_priority": "--rt-priority",
    "SafetyConfig.power_limit_w": "--power-limit",
    "SafetyConfig.max_roll": "--max-tilt",
    "SafetyConfig.max_pitch": "--max-tilt",
    "SafetyConfig.exit_damping_s": "--exit-damping",
    "StandinConfig.drop_fraction": "--standin-drop",
    "CommandShaping.accel": "--accel",
    "CommandShaping.yaw_accel": "--yaw-accel",
    "SpeedRamp.v_max": "--ramp-vmax",
    "SpeedRamp.hold_s": "--ramp-hold",
    "SpeedRamp.rest_s": "--ramp-rest",
}
# exit codes: a run ended by SIGTERM or SIGHUP reports 128 + the signal's number, as a shell
# does for a process the signal ended; Ctrl-C is the documented way to quit (0); a thread
# that failed is an error (1)
EXIT_CODES = {"SIGTERM": 143, "SIGHUP": 129, "SIGQUIT": 131, "SIGTSTP": 148, "policy loop failed": 1,
              "sender thread failed": 1}


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="run_robot.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--policy", default=None, help="exported .onnx policy (default: the shipped go1_flat)")
    p.add_argument(
        "--target", choices=("standin", "udp"), default="standin", help="standin (default) or a robot over UDP"
    )
    p.add_argument("--robot-ip", default="192.168.123.10", help="robot address for --target udp (IPv4)")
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
    p.add_argument("--accel", type=float, default=0.5,
                   help="largest change of the v_x and v_y commands (m/s², default 0.5 as the paper's ramp)")
    p.add_argument("--yaw-accel", type=float, default=1.0, help="largest change of the ω_z command (rad/s²)")
    p.add_argument("--ramp", action="store_true",
                   help="the paper's Fig. 2 run as the command: rest, v_x 0 → --ramp-vmax at --accel, --ramp-hold s, "
                        "back to 0, rest; the run ends after it")
    p.add_argument("--ramp-vmax", type=float, default=2.5, help="top of the --ramp (m/s)")
    p.add_argument("--ramp-hold", type=float, default=2.0, help="seconds at the top of the --ramp")
    p.add_argument("--ramp-rest", type=float, default=1.0, help="seconds at 0 before and after the --ramp")
    p.add_argument("--auto-start", action="store_true", help="start the policy without confirmation (stand-in only)")
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds (default: until Ctrl-C)")
    p.add_argument("--hold", type=float, default=0.5, help="seconds to hold the measured pose before the ramp")
    p.add_argument("--log", default=None, help="log file (.npy); default runs/robot/<time>.npy")
    p.add_argument("--no-log", action="store_true")
    p.add_argument("--send-hz", type=float, default=500.0)
    p.add_argument("--power-limit", type=float, default=900.0, help="Σ|τ·q̇| limit (W)")
    p.add_argument("--max-tilt", type=float, default=1.0, help="|roll| and |pitch| limit (rad)")
    p.add_argument("--exit-damping", type=float, default=1.0, help="seconds of damping on exit")
    p.add_argument(
        "--max-target-speed", type=float, default=40.0,
        help="per-tick target rate limit, as a joint speed (rad/s; 40 = 0.8 rad per 50 Hz tick)",
    )  # fmt: skip
    p.add_argument("--no-rate-limit", action="store_true", help="turn the target rate limit off")
    p.add_argument("--allow-actuator-mismatch", action="store_true",
                   help="run a policy trained with another actuator model than the target's motors (a real Go1: "
                        "go1_net; the stand-in: --standin-motors)")
    p.add_argument("--skip-hash-check", action="store_true",
                   help="--target udp: run a policy file that lacks policy_sha256 or weights_sha256 (exported "
                        "before egait wrote them), its gains, poses, joint order and weights unverified")
    p.add_argument("--encrypt-crc", action="store_true", help="send the encrypted CRC form")
    p.add_argument("--cpu", type=int, default=None, help="pin the runner to this CPU core")
    p.add_argument("--rt-priority", type=int, default=None, help="SCHED_FIFO priority 1..99 for the runner (root)")
    p.add_argument("--keep-ignored-sighup", action="store_true",
                   help="under nohup: keep SIGHUP ignored, so that the run outlives its SSH session (SIGINT and "
                        "SIGTERM always end it)")
    p.add_argument("--standin-motors", choices=("policy", "pd", "go1_net"), default="policy",
                   help="the stand-in's motor model: ideal PD, the Go1 actuator network (a real Go1's driver), or "
                        "(default) the one the policy trained with")
    p.add_argument("--standin-start-pose", choices=("home", "lying"), default="home")
    p.add_argument("--standin-drop", type=float, default=0.0, help="stand-in: fraction of replies dropped")
    return p


def flag_error(message: str) -> str:
    """A config's ValueError ("RunnerConfig.send_hz must be in …") as "--send-hz: must be in …"."""
    m = re.match(r"(\w+\.\w+)\s*(.*)", message)
    if m and m.group(1) in FLAG_OF_FIELD:
        return f"{FLAG_OF_FIELD[m.group(1)]}: {m.group(2)}"
    return message


def check_log_path(p: argparse.ArgumentParser, path: str | None) -> None:
    """Exits 2 unless the log can be written: its directory exists or can be made, and is
    writable (checked before anything runs: the log is opened when the run starts)."""
    if path is None:
        return
    directory = os.path.dirname(os.path.abspath(path))
    existing = directory
    while not os.path.isdir(existing):  # the nearest directory that exists: where one would be made
        existing = os.path.dirname(existing)
    if os.path.isdir(path):
        p.error(f"--log: {path} is a directory; give a file name (.npy)")
    if not os.access(existing, os.W_OK | os.X_OK) or (os.path.exists(path) and not os.access(path, os.W_OK)):
        p.error(f"--log: cannot write {path} ({existing} is not writable); pass --log in a writable directory, "
                "or --no-log")


def check_args(p: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """The values argparse's types let through that no config would check (exits 2)."""
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        p.error(f"--duration: must be a finite number of seconds > 0, got {args.duration}")
    try:
        ip = ipaddress.IPv4Address(args.robot_ip)
    except ValueError:
        p.error(f"--robot-ip: must be an IPv4 address such as 192.168.123.10, got {args.robot_ip!r}")
    if args.target == "udp" and args.auto_start and not ip.is_loopback:
        p.error("--auto-start: refused for a real robot; confirm the start with Enter or R2")
    if args.ramp and args.commands != "flags":
        p.error(f"--ramp: the ramp is the command; leave out --commands {args.commands}")
    if args.ramp and (args.vx, args.vy, args.wz) != (0.0, 0.0, 0.0):
        p.error("--ramp: the ramp is the command; leave out --vx/--vy/--wz")


def export_again(policy_path: str) -> str:
    """The command that exports the policy of `policy_path` again, to a new file under runs/
    (the export beside its policy.npz, a shipped one included, stays)."""
    source = os.path.dirname(os.path.abspath(policy_path))
    name = os.path.join("runs", os.path.basename(source) + ".onnx")
    source = typed_path(source) if os.path.isfile(os.path.join(source, "policy.npz")) else "RUN_DIR"
    script = os.path.join(os.path.dirname(os.path.abspath(__file__)), "export.py")
    if not os.path.isfile(script):  # a robot computer with the runner alone: export where egait trains
        return command("python", "examples/export.py", source, "--out", name) + " (where egait trains)"
    return command("python", typed_path(script), source, "--out", name)


def make_config(args: argparse.Namespace, robot_port: int, local_ip: str, local_port: int) -> RunnerConfig:
    """The RunnerConfig of the command line (raises the configs' ValueErrors)."""
    log_path = (
        None if args.no_log else (args.log or os.path.join("runs", "robot", time.strftime("%Y%m%d-%H%M%S") + ".npy"))
    )
    return RunnerConfig(
        robot_ip="127.0.0.1" if args.target == "standin" else args.robot_ip,
        robot_port=robot_port,
        local_ip=local_ip,
        local_port=local_port,
        send_hz=args.send_hz,
        command_source="ramp" if args.ramp else args.commands,
        command=(args.vx, args.vy, args.wz),
        max_command=tuple(args.max_command),
        command_shaping=CommandShaping(accel=args.accel, yaw_accel=args.yaw_accel),
        speed_ramp=SpeedRamp(v_max=args.ramp_vmax, hold_s=args.ramp_hold, rest_s=args.ramp_rest),
        auto_start=args.auto_start,
        hold_s=args.hold,
        max_target_speed=None if args.no_rate_limit else args.max_target_speed,
        encrypt_crc=args.encrypt_crc,
        log_path=log_path,
        cpu=args.cpu,
        realtime_priority=args.rt_priority,
        keep_ignored_sighup=args.keep_ignored_sighup,
        # the robot target refuses an unverified file before this (unless --skip-hash-check)
        allow_unverified=args.target == "standin" or args.skip_hash_check,
        safety=SafetyConfig(
            power_limit_w=args.power_limit,
            max_roll=args.max_tilt,
            max_pitch=args.max_tilt,
            exit_damping_s=args.exit_damping,
        ),
    )


def main(argv=None) -> int:
    p = build_parser()
    args = p.parse_args(argv)
    check_args(p, args)
    if args.policy is None:
        from egait import policies

        args.policy = policies.onnx_path("go1_flat")
    udp = args.target == "udp"
    local_port = args.local_port if args.local_port is not None else (8090 if udp else 0)
    try:
        # the stand-in's port is known once it runs; until then --robot-port stands in for it
        config = make_config(args, args.robot_port, "" if udp else "127.0.0.1", local_port)
        if not udp:
            from egait.hw.standin import StandinConfig

            standin_config = StandinConfig(port=0, start_pose=args.standin_start_pose, drop_fraction=args.standin_drop,
                                           log_path=config.log_path and ground_truth_path(config.log_path))
    except ValueError as e:
        p.error(flag_error(str(e)))
    except ImportError as e:  # the stand-in is C MuJoCo; a robot computer may have only numpy and onnxruntime
        p.error(f"--target: the stand-in needs {e.name or 'mujoco'} (pip install mujoco); a real Go1 is --target udp")
    check_log_path(p, config.log_path)
    try:
        policy = open_policy(args.policy)
        if not udp:
            # a non-Go1 actuator (an ANYmal-C policy) gets "pd" here and is refused as not a
            # Go1 policy below
            motors = policy.actuator if args.standin_motors == "policy" else args.standin_motors
            standin_config = dataclasses.replace(standin_config, motors=motors if motors in ("pd", "go1_net") else "pd")
        # every check of the policy file, before anything runs; a real Go1's motor driver is what
        # the go1_net actuator network models
        motors = None if args.allow_actuator_mismatch else ("go1_net" if udp else standin_config.motors)
        constants, verified = check_policy(policy, actuator=motors)
        fits_policy(config, constants.control_dt)
    except PolicyFileError as e:
        p.error(f"--policy: {e}")
    except ValueError as e:
        p.error(flag_error(str(e)))
    unverified = "" if verified else unverified_text(args.policy, policy.metadata)
    if unverified and udp and not args.skip_hash_check:
        p.error(f"--policy: {unverified}; a robot runs only a file whose hashes match: export it again to a new "
                f"file ({export_again(args.policy)}), or pass --skip-hash-check to run it unverified")

    standin = None
    if udp:
        try:  # the runner takes the lock for the run; asked here too, a refusal is the only line printed
            with RobotLock(config.robot_ip, config.robot_port):
                pass
        except RobotBusyError as e:
            p.error(f"--robot-ip/--robot-port: {e}")
        print(f"Go1 at {config.robot_ip}:{config.robot_port}: robot hung up and in low-level mode? Ctrl-C now if not.")
    else:
        from egait.hw.standin import Standin

        standin = Standin(standin_config).start()
        config = dataclasses.replace(config, robot_port=standin.port)
        print(f"stand-in on 127.0.0.1:{standin.port}, motors {standin_config.motors}")
    if unverified:
        how = "run as --skip-hash-check asks" if udp else "the stand-in runs it; --target udp refuses it"
        print(f"warning: {unverified} ({how}); to have them checked, export it again to a new file: "
              f"{export_again(args.policy)}")

    travel = {}  # stand-in only: where the trunk was when the policy took over and let go

    def on_phase(old: Phase, new: Phase) -> None:
        print(f"phase {old.name} -> {new.name}", flush=True)
        if standin is not None and Phase.POLICY in (old, new):
            travel["start" if new == Phase.POLICY else "end"] = (time.monotonic(), standin.sim.data.qpos[:2].copy())
        if new == Phase.READY and not args.auto_start:
            print("default pose reached: press Enter (or R2 on the remote) to start the policy", flush=True)
        if new == Phase.FAULT:
            print(f"FAULT {', '.join(runner.latch.faults.names())}: damping; press r (or L1+select) to reset",
                  flush=True)

    if args.ramp:
        r, a = config.speed_ramp, config.command_shaping.accel
        print(f"ramp: v_x 0 -> {r.v_max:g} -> 0 m/s at {a:g} m/s², {r.hold_s:g} s at the top, "
              f"{r.duration_s(a):g} s of policy; then the exit damping")
    try:
        runner = Runner(policy, config, on_phase=on_phase)
        print(key_help(args.commands))
        report = runner.run(args.duration)
    except RobotBusyError as e:  # nothing was sent
        p.error(f"--robot-ip/--robot-port: {e}")
    except OSError as e:  # the log or the socket could not be opened; nothing was sent
        if e.filename:
            p.error(f"--log: cannot write {e.filename} ({e.strerror})")
        p.error(f"--local-port: cannot bind {config.local_ip or '*'}:{config.local_port} ({e.strerror or e})")
    finally:
        if standin is not None:
            standin.stop()
    print(summary_line(report))
    if "start" in travel:
        (t0, p0), (t1, p1) = travel["start"], travel.get("end", (time.monotonic(), standin.sim.data.qpos[:2]))
        dist = float(np.linalg.norm(p1 - p0))
        print(f"stand-in trunk: {dist:.2f} m in {t1 - t0:.1f} s of policy ({dist / max(t1 - t0, 1e-9):.2f} m/s)")
    for line in fault_lines(report):
        print(line)
    if report.log_path:
        print(f"log: {report.log_path}; its report: "
              f"{command('python', 'examples/robot_report.py', typed_path(report.log_path))}")
    return EXIT_CODES.get(report.stop_reason, 0)


if __name__ == "__main__":
    sys.exit(main())
