"""The hardware runner: an exported egait policy driving a Go1 (or the stand-in) over UDP.

Two loops, as in the vendor examples and walk-these-ways:

* the policy loop (the caller's thread) at the policy's control rate (50 Hz): newest
  LowState → observation through `egait.obs` (the ObsSpec of training, with its history
  buffer) → onnxruntime → joint targets → one encoded LowCmd, published with a timestamp;
* the sender thread at 500 Hz: drains the socket (newest LowState), runs the safety
  checks, and sends the newest published command (zero-order hold), or the damping
  command while a fault is latched, before any target exists and on exit.

During a run the objects that exist at its start are frozen out of garbage collection
(`gc.freeze`), so a collection never walks a large heap while both loops wait on the GIL.

Start-up, in phases: WAIT (no LowState yet: damping) → HOLD (hold the measured pose for
`hold_s`) → RAMP (move the target to the default pose on a straight line in joint space,
by at most `ramp_step` rad per joint and tick)
→ READY (hold the default pose until the operator confirms: Enter, the remote's R2, or
`auto_start`) → POLICY. A fault moves to FAULT (damping, latched) until the operator
resets (key r, the remote's reset buttons, or `reset()`), which restarts at HOLD.

All robot constants (joint names and order, default pose, action scale, Kp, Kd, control
period, action clip, ObsSpec) come from the ONNX metadata, so a policy file describes
itself; egait.robots supplies only the vendor's joint limits for the target clamp (and
the model's, where the metadata has none).

Every policy tick is logged (timing, observation, action, targets, faults, the measured
state) to a `.npy` file of structured records that `read_log` (or plain `numpy.load`)
reads, with the run's metadata in a `.json` file beside it; `log_arrays` turns it into the
arrays the evaluation tools (egait.gait, egait.metrics) take.

Imports numpy, the standard library, egait.obs, egait.robots, egait.export and egait.hw;
onnxruntime is imported when the policy is loaded.
"""

from __future__ import annotations

import dataclasses
import enum
import gc
import json
import math
import os
import select
import sys
import threading
import time
from typing import Callable

import numpy as np

from egait.export import OnnxPolicy, load
from egait.hw.protocol import (
    NUM_LEG_MOTORS,
    REMOTE_BUTTONS,
    JointMap,
    LegTargetEncoder,
    LowState,
    button_mask,
    decode_remote,
    encode_low_cmd,
)
from egait.hw.safety import (
    Fault,
    SafetyConfig,
    SafetyLatch,
    check_staleness,
    check_state,
    clamp_targets,
    damping_command,
    joint_limits,
    mechanical_power,
    non_finite,
    position_command,
    ramp,
)
from egait.hw.udp import UdpClient
from egait.obs import ObsSpec, joint_targets, projected_gravity
from egait.robots import get_robot

COMMAND_SOURCES = ("flags", "keyboard", "remote")
OBS_TERMS = ("gravity", "command", "joint_pos", "joint_vel", "action", "last_action")
KEY_HELP = "keys: w/s vx±, a/d vy±, j/l wz±, space zero, Enter start, r reset, x e-stop, Ctrl-C quit"


class Phase(enum.IntEnum):
    """Where the runner is in its sequence (logged per tick)."""

    WAIT = 0  # no LowState yet
    HOLD = 1  # holding the measured pose
    RAMP = 2  # moving to the default pose
    READY = 3  # holding the default pose, waiting for the operator
    POLICY = 4  # the policy drives the robot
    FAULT = 5  # damping, latched
    EXIT = 6  # damping before the socket closes


@dataclasses.dataclass(frozen=True)
class RunnerConfig:
    """Options of the runner.

    Attributes:
      robot_ip, robot_port: where LowCmds go (a Go1: 192.168.123.10:8007).
      local_ip, local_port: what the client binds; 0 picks a free port (a Go1 setup
        usually binds 8090, as the vendor examples).
      send_hz: rate of the sender thread (Hz).
      command_source: "flags" (the fixed `command`), "keyboard" or "remote" (sticks).
      command: (v_x m/s, v_y m/s, ω_z rad/s) for "flags", and the start value otherwise.
      max_command: |limit| of each command component (m/s, m/s, rad/s); the full stick
        deflection of the remote maps to it.
      keyboard_step: command change per key press (m/s, m/s, rad/s).
      auto_start: start the policy without operator confirmation (stand-in, tests).
      hold_s: how long the measured pose is held before the ramp (s).
      ramp_step: largest target change per joint and policy tick during the ramp (rad).
      encrypt_crc: send the encrypted CRC form instead of the vendor library's plain one.
      log_path: where the per-tick log goes (.npy; metadata in log_path + ".json"); None: no log.
      confirm_button: remote button that confirms the start (rising edge).
      reset_buttons: remote buttons that, held together, reset a latched fault.
      cpu: pin the process to this CPU core (None: leave as is).
      realtime_priority: run the process's threads under SCHED_FIFO with this priority
        (1..99; needs root or CAP_SYS_NICE), so that other processes cannot delay the loops
        by a scheduler time slice (several ms); None keeps the normal scheduler.
      safety: limits of the safety checks.
    """

    robot_ip: str = "127.0.0.1"
    robot_port: int = 8007
    local_ip: str = ""
    local_port: int = 0
    send_hz: float = 500.0
    command_source: str = "flags"
    command: tuple[float, float, float] = (0.0, 0.0, 0.0)
    max_command: tuple[float, float, float] = (1.0, 0.6, 1.0)
    keyboard_step: tuple[float, float, float] = (0.1, 0.1, 0.1)
    auto_start: bool = False
    hold_s: float = 0.5
    ramp_step: float = 0.05
    encrypt_crc: bool = False
    log_path: str | None = None
    confirm_button: str = "R2"
    reset_buttons: tuple[str, ...] = ("L1", "select")
    cpu: int | None = None
    realtime_priority: int | None = None
    safety: SafetyConfig = dataclasses.field(default_factory=SafetyConfig)

    def __post_init__(self):
        for name in ("robot_port", "local_port"):
            v = getattr(self, name)
            if not isinstance(v, int) or not 0 <= v <= 65535:
                raise ValueError(f"RunnerConfig.{name} must be an int in [0, 65535], got {v!r}")
        if self.robot_port == 0:
            raise ValueError("RunnerConfig.robot_port must be in [1, 65535], got 0")
        if not (isinstance(self.send_hz, (int, float)) and 100.0 <= self.send_hz <= 2000.0):
            raise ValueError(f"RunnerConfig.send_hz must be in [100, 2000] Hz, got {self.send_hz!r}")
        if self.command_source not in COMMAND_SOURCES:
            raise ValueError(
                f"RunnerConfig.command_source must be one of {COMMAND_SOURCES}, got {self.command_source!r}"
            )
        for name in ("command", "max_command", "keyboard_step"):
            v = getattr(self, name)
            if len(v) != 3 or not all(isinstance(x, (int, float)) and math.isfinite(x) for x in v):
                raise ValueError(f"RunnerConfig.{name} must be 3 finite numbers (vx, vy, wz), got {v!r}")
        if any(x < 0 for x in self.max_command) or any(x <= 0 for x in self.keyboard_step):
            raise ValueError("RunnerConfig.max_command must be >= 0 and RunnerConfig.keyboard_step > 0")
        if any(abs(c) > m for c, m in zip(self.command, self.max_command, strict=True)):
            raise ValueError(f"RunnerConfig.command {self.command} must lie within ±max_command {self.max_command}")
        if not (isinstance(self.hold_s, (int, float)) and 0.0 <= self.hold_s <= 60.0):
            raise ValueError(f"RunnerConfig.hold_s must be in [0, 60] s, got {self.hold_s!r}")
        if not (isinstance(self.ramp_step, (int, float)) and 0.0 < self.ramp_step <= 0.05):
            raise ValueError(f"RunnerConfig.ramp_step must be in (0, 0.05] rad, got {self.ramp_step!r}")
        if self.cpu is not None and (not isinstance(self.cpu, int) or self.cpu < 0):
            raise ValueError(f"RunnerConfig.cpu must be None or a CPU index >= 0, got {self.cpu!r}")
        if self.realtime_priority is not None and (
            not isinstance(self.realtime_priority, int) or not 1 <= self.realtime_priority <= 99
        ):
            raise ValueError(
                f"RunnerConfig.realtime_priority must be None or an int in [1, 99], got {self.realtime_priority!r}"
            )
        if (
            self.confirm_button not in REMOTE_BUTTONS
            or not set(self.reset_buttons) <= set(REMOTE_BUTTONS)
            or not self.reset_buttons
        ):
            raise ValueError(f"RunnerConfig.confirm_button / reset_buttons must be names in {REMOTE_BUTTONS}")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


# Policy constants


@dataclasses.dataclass(frozen=True)
class PolicyConstants:
    """What the runner needs from a policy file (model joint order throughout).

    Attributes:
      spec: the observation layout. joint_map: model order ↔ SDK order.
      default_pose, joint_action_scale: [12] rad and rad per unit action.
      kp, kd: PD gains sent with the targets. control_dt: policy period (s).
      action_clip: |limit| of the raw action. lower, upper: [12] target clamp (rad),
        the intersection of the SDK's and the model's joint ranges.
    """

    spec: ObsSpec
    joint_map: JointMap
    default_pose: np.ndarray
    joint_action_scale: np.ndarray
    kp: float
    kd: float
    control_dt: float
    action_clip: float
    lower: np.ndarray
    upper: np.ndarray

    @classmethod
    def from_metadata(cls, meta: dict) -> "PolicyConstants":
        """From `OnnxPolicy.metadata`; checks that the layout is one the runner can build."""
        spec = ObsSpec.from_json(json.dumps(meta["obs_spec"]))
        if tuple(spec.names) != OBS_TERMS:
            raise ValueError(f"policy observation terms must be {OBS_TERMS}, got {spec.names}")
        names = list(meta["joint_names"])
        if len(names) != NUM_LEG_MOTORS:
            raise ValueError(f"policy must drive {NUM_LEG_MOTORS} joints, got {len(names)}")
        joint_map = JointMap.from_names(names)
        robot = get_robot(meta["robot"])
        # robot arrays are in robot.joint_names order; bring them to the policy's order
        robot_map = JointMap.from_names(robot.joint_names)
        to_policy = lambda v: joint_map.to_model(robot_map.to_sdk(np.asarray(v, np.float32)))  # noqa: E731
        model_lower = (
            np.asarray(meta["joint_lower"], np.float32) if "joint_lower" in meta else to_policy(robot.joint_lower)
        )
        model_upper = (
            np.asarray(meta["joint_upper"], np.float32) if "joint_upper" in meta else to_policy(robot.joint_upper)
        )
        lower, upper = joint_limits(
            to_policy(robot.sdk_joint_lower), to_policy(robot.sdk_joint_upper), model_lower, model_upper
        )
        control_dt = float(meta["control_dt"])
        if not 0.001 <= control_dt <= 0.1:
            raise ValueError(f"policy control_dt must be in [0.001, 0.1] s, got {control_dt}")
        return cls(
            spec=spec,
            joint_map=joint_map,
            default_pose=np.asarray(meta["default_pose"], np.float32),
            joint_action_scale=np.asarray(meta["joint_action_scale"], np.float32),
            kp=float(meta["kp"]),
            kd=float(meta["kd"]),
            control_dt=control_dt,
            action_clip=float(meta["action_clip"]),
            lower=lower,
            upper=upper,
        )


def observation_step(c: PolicyConstants, state: LowState, command, action, last_action) -> np.ndarray:
    """One step of the policy observation from a LowState, exactly as training builds it.

    Args:
      c: the policy's constants.
      state: the newest LowState (SDK order).
      command: [3] (v_x m/s, v_y m/s, ω_z rad/s).
      action, last_action: [12] a_{t−1} and a_{t−2} (model order).
    Returns:
      [step_size] float32, scaled.
    """
    return c.spec.step(
        np,
        gravity=projected_gravity(np, np.asarray(state.quaternion, np.float64)),
        command=np.asarray(command, np.float32),
        joint_pos=c.joint_map.to_model(state.q) - c.default_pose,
        joint_vel=c.joint_map.to_model(state.dq),
        action=action,
        last_action=last_action,
    )


# Log


def log_dtype(step_size: int) -> np.dtype:
    """Record of one policy tick in the log (model joint order; NaN where not defined).

    Fields: t (s since start), phase (Phase), faults (Fault bits latched), period (s since
    the previous tick), compute (s: observation + inference + encode), state_age (s),
    tick (robot ms), command [3], obs [step_size] (this tick's observation step; the policy
    input is the last history_len of them), action [12], target [12] (rad, as sent), q, dq,
    tau_est [12], quat [4], rpy, gyro, acc [3], foot_force [4], power (W), and the sender's
    running counts sent, damping_sent, received, rejected.
    """
    f4 = "<f4"
    return np.dtype(
        [
            ("t", "<f8"),
            ("phase", "u1"),
            ("faults", "<u2"),
            ("period", f4),
            ("compute", f4),
            ("state_age", f4),
            ("tick", "<u4"),
            ("command", f4, (3,)),
            ("obs", f4, (step_size,)),
            ("action", f4, (12,)),
            ("target", f4, (12,)),
            ("q", f4, (12,)),
            ("dq", f4, (12,)),
            ("tau_est", f4, (12,)),
            ("quat", f4, (4,)),
            ("rpy", f4, (3,)),
            ("gyro", f4, (3,)),
            ("acc", f4, (3,)),
            ("foot_force", "<i2", (4,)),
            ("power", f4),
            ("sent", "<u4"),
            ("damping_sent", "<u4"),
            ("received", "<u4"),
            ("rejected", "<u4"),
        ]
    )


class TickLog:
    """Streams records to a `.npy` file whose header is fixed up on close.

    The header reserves room for any record count, so `close` rewrites it in place; a file
    left unclosed (a crash) is still read by `read_log`, which counts records from the size.
    """

    def __init__(self, path: str, dtype: np.dtype, meta: dict):
        self.path = path
        self.dtype = dtype
        self.count = 0
        directory = os.path.dirname(os.path.abspath(path))
        os.makedirs(directory, exist_ok=True)
        self._header_size = len(self._header(10**15, pad_to=0))
        self._f = open(path, "wb")
        self._f.write(self._header(0))
        with open(path + ".json", "w") as f:
            json.dump(meta, f, indent=1, default=str)

    def _header(self, n: int, pad_to: int | None = None) -> bytes:
        descr = np.lib.format.dtype_to_descr(self.dtype)
        text = "{'descr': %r, 'fortran_order': False, 'shape': (%d,), }" % (descr, n)
        size = self._header_size if pad_to is None else pad_to
        body_len = max(size - 10, len(text) + 1)
        body_len += -(10 + body_len) % 64  # numpy aligns the data to 64 bytes
        return (
            b"\x93NUMPY\x01\x00" + body_len.to_bytes(2, "little") + (text.ljust(body_len - 1) + "\n").encode("latin1")
        )

    def write(self, record: np.ndarray) -> None:
        self._f.write(record.tobytes())
        self.count += 1
        if self.count % 50 == 0:
            self._f.flush()

    def close(self, summary: dict | None = None) -> None:
        if self._f.closed:
            return
        self._f.seek(0)
        self._f.write(self._header(self.count))
        self._f.close()
        if summary is not None:
            with open(self.path + ".json") as f:
                meta = json.load(f)
            meta["summary"] = summary
            with open(self.path + ".json", "w") as f:
                json.dump(meta, f, indent=1, default=str)


def read_log(path: str) -> tuple[np.ndarray, dict]:
    """Reads a runner log.

    Returns:
      (records [N] structured array with the fields of `log_dtype`, metadata dict with
      "config", "policy" and, for a run that ended cleanly, "summary").
    """
    with open(path, "rb") as f:
        np.lib.format.read_magic(f)
        _, _, dtype = np.lib.format.read_array_header_1_0(f)
        offset = f.tell()
        n = (os.path.getsize(path) - offset) // dtype.itemsize
        records = np.fromfile(f, dtype=dtype, count=n)
    meta = {}
    if os.path.exists(path + ".json"):
        with open(path + ".json") as f:
            meta = json.load(f)
    return records, meta


def log_arrays(records: np.ndarray, contact_threshold: float = 1.0, policy_only: bool = True) -> dict[str, np.ndarray]:
    """A runner log as the arrays the evaluation tools take (egait.gait, egait.metrics),
    under the field names of egait.sim2sim's SimLog.

    Args:
      records: from `read_log`.
      contact_threshold: foot force above which a foot is in contact. The stand-in reports
        newtons (1.0 as sim2sim); a real Go1 reports raw sensor values (walk-these-ways
        uses 200).
      policy_only: keep only the ticks in which the policy drove the robot.
    Returns:
      time [N] (s), command [N, 3], base_quat [N, 4], projected_gravity [N, 3],
      base_ang_vel_body [N, 3] (rad/s), q, qd, tau, actions [N, 12], contacts [N, 4] bool
      (FR, FL, RR, RL), power [N] (W, Σ|τ·q̇| of the estimated torques), phase [N].
    """
    r = records[records["phase"] == Phase.POLICY] if policy_only else records
    quat = r["quat"].astype(np.float64)
    return {
        "time": r["t"].astype(np.float64),
        "command": r["command"],
        "base_quat": r["quat"],
        "projected_gravity": projected_gravity(np, quat).astype(np.float32),
        "base_ang_vel_body": r["gyro"],
        "q": r["q"],
        "qd": r["dq"],
        "tau": r["tau_est"],
        "actions": r["action"],
        "contacts": r["foot_force"] > contact_threshold,
        "power": r["power"],
        "phase": r["phase"],
    }


# Operator input


class Keyboard:
    """Single-key input from a terminal without blocking (cbreak mode, restored on close).

    Disabled (no keys, ever) when stdin is not a terminal.
    """

    def __init__(self, stream=None):
        self._fd = None
        self._saved = None
        stream = sys.stdin if stream is None else stream
        try:
            if stream is not None and stream.isatty():
                import termios
                import tty

                self._fd = stream.fileno()
                self._saved = termios.tcgetattr(self._fd)
                tty.setcbreak(self._fd)  # Ctrl-C still raises KeyboardInterrupt
        except (OSError, ValueError, ImportError):
            self._fd = None

    @property
    def enabled(self) -> bool:
        return self._fd is not None

    def keys(self) -> str:
        """Keys pressed since the last call ('' when none)."""
        if self._fd is None:
            return ""
        try:
            if not select.select([self._fd], [], [], 0)[0]:
                return ""
            return os.read(self._fd, 64).decode(errors="ignore")
        except OSError:
            return ""

    def close(self) -> None:
        if self._fd is not None and self._saved is not None:
            import termios

            termios.tcsetattr(self._fd, termios.TCSADRAIN, self._saved)
        self._fd = None


def keyboard_command(command: np.ndarray, keys: str, step, limit) -> np.ndarray:
    """Applies velocity keys (w/s, a/d, j/l, space) to a command [3], clipped to ±limit."""
    cmd = np.array(command, np.float32)
    deltas = {"w": (0, 1), "s": (0, -1), "a": (1, 1), "d": (1, -1), "j": (2, 1), "l": (2, -1)}
    for k in keys:
        if k == " ":
            cmd[:] = 0.0
        elif k in deltas:
            i, sign = deltas[k]
            cmd[i] += sign * step[i]
    return np.clip(cmd, -np.asarray(limit, np.float32), np.asarray(limit, np.float32))


def remote_command(wireless_remote: bytes, limit) -> np.ndarray:
    """Velocity command [3] from the remote's sticks, as walk-these-ways maps them:
    v_x = ly, v_y = −lx, ω_z = −rx, each times its limit."""
    r = decode_remote(wireless_remote)
    sticks = np.clip(np.array([r.ly, -r.lx, -r.rx], np.float32), -1.0, 1.0)
    return sticks * np.asarray(limit, np.float32)


# Report


@dataclasses.dataclass
class RunReport:
    """Summary of one run (rates in Hz, times in ms).

    Attributes:
      duration_s: length of the policy loop. policy_ticks, policy_hz: ticks and their rate.
      sent, send_hz, damping_sent: sender datagrams, their rate, how many were damping.
      received, valid, rejected, crc_errors, send_errors: transport counters.
      state_loss: fraction of commands without a valid LowState reply, 1 − valid / sent.
      phase: the phase at the end. faults: names of the faults latched before the exit.
      exit_faults: faults that tripped only during the exit damping (a robot that was
        walking tilts as it sits down; the damping was already being sent).
      fault_events: [(t s since start, names, reason)] every trip of the latch.
      compute_p50_ms, compute_p99_ms: per-tick observation + inference + encode.
      period_jitter_p99_ms: p99 of |tick period − control_dt|.
      log_path: the log file, if any.
    """

    duration_s: float = 0.0
    policy_ticks: int = 0
    policy_hz: float = 0.0
    sent: int = 0
    send_hz: float = 0.0
    damping_sent: int = 0
    received: int = 0
    valid: int = 0
    rejected: int = 0
    crc_errors: int = 0
    send_errors: int = 0
    state_loss: float = 0.0
    phase: str = "WAIT"
    faults: list = dataclasses.field(default_factory=list)
    exit_faults: list = dataclasses.field(default_factory=list)
    fault_events: list = dataclasses.field(default_factory=list)
    compute_p50_ms: float = float("nan")
    compute_p99_ms: float = float("nan")
    period_jitter_p99_ms: float = float("nan")
    log_path: str | None = None

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


# Runner


class Runner:
    """Runs a policy on a Go1 (or the stand-in) through the low-level UDP protocol.

    Args:
      policy: an OnnxPolicy or the path of an exported `.onnx` file.
      config: see RunnerConfig.
      keyboard: key source (default: the terminal, when stdin is one).
      on_phase: called with (old, new) Phase on every phase change (e.g. to print).
    """

    def __init__(
        self,
        policy: OnnxPolicy | str,
        config: RunnerConfig = RunnerConfig(),
        keyboard: Keyboard | None = None,
        on_phase: Callable | None = None,
    ):
        self.config = config
        self.policy = load(policy) if isinstance(policy, str) else policy
        self.constants = PolicyConstants.from_metadata(self.policy.metadata)
        self.latch = SafetyLatch()
        self.phase = Phase.WAIT
        self._on_phase = on_phase
        self._keyboard = keyboard
        self._damping = encode_low_cmd(damping_command(config.safety.damping_kd), encrypt=config.encrypt_crc)
        c = self.constants
        self._encoder = LegTargetEncoder(
            position_command(c.joint_map.to_sdk(c.default_pose), c.kp, c.kd), config.encrypt_crc
        )
        self._warm_up()
        self._blank_record = np.zeros((), log_dtype(c.spec.step_size))
        for name in (
            "obs",
            "action",
            "target",
            "q",
            "dq",
            "tau_est",
            "quat",
            "rpy",
            "gyro",
            "acc",
            "state_age",
            "power",
            "compute",
        ):
            self._blank_record[name] = np.nan  # NaN: not measured / not computed this tick
        # shared between the threads; each is replaced whole (atomic in CPython), never mutated
        self._state: tuple[LowState, float] | None = None  # (state, arrival time)
        self._target: tuple[bytes, float] | None = None  # (LowCmd datagram, publish time)
        self._exiting = threading.Event()
        self._stop_sender = threading.Event()
        self._stop_requested = threading.Event()
        self._requests: set[str] = set()
        self._requests_lock = threading.Lock()
        self._client: UdpClient | None = None
        self._send_first = self._send_last = None
        self._damping_sent = 0
        self._t0 = 0.0
        self._t_exit = float("inf")  # when the exit damping began
        self._reset_policy_state()

    def _warm_up(self) -> None:
        """A few inferences before the run: onnxruntime's first calls allocate and are slow."""
        obs = np.zeros(self.constants.spec.size, np.float32)
        for _ in range(3):
            self.policy(obs)

    # operator actions (thread-safe)

    def confirm(self) -> None:
        """Operator confirmation: start the policy when READY."""
        self._request("start")

    def reset(self) -> None:
        """Operator reset of a latched fault (refused while a fault condition persists)."""
        self._request("reset")

    def estop(self) -> None:
        """Software e-stop: latch ESTOP now."""
        self.latch.trip(Fault.ESTOP, "operator e-stop")

    def stop(self) -> None:
        """Ends `run` (damping is sent for exit_damping_s first)."""
        self._stop_requested.set()

    def _request(self, what: str) -> None:
        with self._requests_lock:
            self._requests.add(what)

    def _take_requests(self) -> set[str]:
        with self._requests_lock:
            out, self._requests = self._requests, set()
            return out

    # the run

    def run(self, duration_s: float | None = None) -> RunReport:
        """Runs until `duration_s` (s) passes, `stop()` is called or Ctrl-C; then sends
        damping for `safety.exit_damping_s` at the full rate and closes the socket.

        Returns:
          the RunReport (also stored in the log's .json file).
        """
        cfg = self.config
        if cfg.cpu is not None and hasattr(os, "sched_setaffinity"):
            os.sched_setaffinity(0, {cfg.cpu})
        previous_policy = _set_realtime(cfg.realtime_priority)  # before the sender starts: it inherits
        self._client = UdpClient(cfg.robot_ip, cfg.robot_port, cfg.local_ip, cfg.local_port)
        own_keyboard = self._keyboard is None
        if own_keyboard:
            self._keyboard = Keyboard()
        log = self._open_log()
        # CPython hands the GIL over only every 5 ms by default; the 500 Hz sender and the
        # policy tick must not wait that long for each other
        switch_interval = sys.getswitchinterval()
        sys.setswitchinterval(min(switch_interval, 0.0002))
        # a full collection walks every tracked object with the GIL held: in a process that
        # also holds a JAX or MuJoCo session (~10^6 objects) that stops both loops for half a
        # second, long enough for the staleness checks to trip and the robot to sit down.
        # Frozen objects are skipped, so collections during the run see only its own garbage.
        already_frozen = gc.get_freeze_count() > 0
        gc.freeze()
        self._t0 = time.monotonic()
        sender = threading.Thread(target=self._send_loop, name="egait-sender", daemon=True)
        sender.start()
        periods, computes = [], []
        try:
            self._policy_loop(duration_s, log, periods, computes)
        except KeyboardInterrupt:
            pass
        finally:
            self._t_exit = time.monotonic()
            self._set_phase(Phase.EXIT)
            self._exiting.set()
            _sleep_uninterrupted(cfg.safety.exit_damping_s)
            self._stop_sender.set()
            sender.join(timeout=1.0)
            self._client.close()
            if own_keyboard:
                self._keyboard.close()
            sys.setswitchinterval(switch_interval)
            if not already_frozen:
                gc.unfreeze()
            if previous_policy is not None:
                os.sched_setscheduler(0, *previous_policy)
            report = self._report(periods, computes, log)
            if log is not None:
                log.close(report.to_dict())
        return report

    def _open_log(self) -> TickLog | None:
        if not self.config.log_path:
            return None
        meta = {
            "config": self.config.to_dict(),
            "policy": {"path": self.policy.path, **self.policy.metadata},
            "phases": {p.name: int(p) for p in Phase},
            "faults": {f.name: int(f) for f in Fault if f},
        }
        return TickLog(self.config.log_path, log_dtype(self.constants.spec.step_size), meta)

    def _policy_loop(self, duration_s, log, periods, computes) -> None:
        dt = self.constants.control_dt
        next_t = last = time.monotonic()
        while not self._stop_requested.is_set():
            now = time.monotonic()
            if duration_s is not None and now - self._t0 >= duration_s:
                break
            record, compute = self._tick(now, now - last)
            periods.append(now - last)
            last = now
            if compute is not None:
                computes.append(compute)
            if log is not None:
                log.write(record)
            next_t += dt
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -dt:
                next_t = time.monotonic()  # fell a whole period behind: resync, no burst

    # one policy tick

    def _reset_policy_state(self) -> None:
        n = NUM_LEG_MOTORS
        self._history = None
        self._action = np.zeros(n, np.float32)  # a_{t−1}
        self._last_action = np.zeros(n, np.float32)  # a_{t−2}
        self._hold_pose = None
        self._ramp = None  # [n, 12] waypoints to the default pose
        self._ramp_i = 0
        self._phase_t = 0.0
        self._command = np.asarray(self.config.command, np.float32)
        self._prev_buttons = 0

    def _set_phase(self, new: Phase) -> None:
        old, self.phase = self.phase, new
        if old != new and self._on_phase is not None:
            self._on_phase(old, new)

    def _tick(self, now: float, period: float) -> tuple[np.ndarray, float | None]:
        """One policy tick: inputs, phase logic, publish.

        Returns:
          (log record, compute time in s of a POLICY tick: observation + inference + encode,
          else None).
        """
        rec = self._blank_record.copy()
        entry = self._state
        state = entry[0] if entry is not None else None
        requests = self._take_requests() | self._operator_input(state)
        t_start = time.perf_counter()
        target = None
        if self.latch.tripped:
            self._set_phase(Phase.FAULT)
            if "reset" in requests:
                self._try_reset(now, entry)
        elif state is None:
            self._set_phase(Phase.WAIT)
        else:
            target = self._phase_target(now, state, requests, rec)
        if target is not None and non_finite(target):
            # e.g. a NaN joint angle held as the start pose: never send it
            self.latch.trip(Fault.NON_FINITE, "non-finite joint target")
            target = None
        compute = None
        if target is not None and not self.latch.tripped:
            self._publish(target)
            rec["target"] = target
            if self.phase == Phase.POLICY:
                compute = time.perf_counter() - t_start
                rec["compute"] = compute
        self._fill_record(rec, now, period, entry)
        return rec, compute

    def _phase_target(self, now: float, state: LowState, requests: set[str], rec) -> np.ndarray | None:
        """The start-up sequence and the policy; returns the model-order target or None."""
        c = self.constants
        if self.phase in (Phase.WAIT, Phase.FAULT, Phase.EXIT):
            self._hold_pose = c.joint_map.to_model(state.q).astype(np.float32)
            self._phase_t = now
            self._set_phase(Phase.HOLD)
        if self.phase == Phase.HOLD:
            if now - self._phase_t < self.config.hold_s:
                return self._hold_pose
            self._ramp = ramp(clamp_targets(self._hold_pose, c.lower, c.upper), c.default_pose, self.config.ramp_step)
            self._ramp_i = 0
            self._set_phase(Phase.RAMP)
        if self.phase == Phase.RAMP:
            target = self._ramp[self._ramp_i]
            self._ramp_i += 1
            if self._ramp_i == len(self._ramp):
                self._set_phase(Phase.READY)
            return target
        if self.phase == Phase.READY:
            if not (self.config.auto_start or "start" in requests):
                return c.default_pose
            self._history = None
            self._action[:] = 0.0
            self._last_action[:] = 0.0
            self._set_phase(Phase.POLICY)
        return self._policy_target(state, rec)

    def _policy_target(self, state: LowState, rec) -> np.ndarray | None:
        c = self.constants
        step = observation_step(c, state, self._command, self._action, self._last_action)
        self._history = c.spec.init_history(np, step) if self._history is None else c.spec.push(np, self._history, step)
        obs = c.spec.flatten(self._history)
        rec["obs"] = step
        if non_finite(obs):
            self.latch.trip(Fault.NON_FINITE, "non-finite observation")
            return None
        action = np.asarray(self.policy(obs), np.float32)
        rec["action"] = action
        if non_finite(action):
            self.latch.trip(Fault.NON_FINITE, "non-finite action")
            return None
        target = joint_targets(np, action, c.default_pose, c.joint_action_scale, c.action_clip)
        self._last_action = self._action
        self._action = np.clip(action, -c.action_clip, c.action_clip)
        return target

    def _publish(self, target_model: np.ndarray) -> None:
        """Clamps, reorders to the SDK order, encodes and hands the command to the sender."""
        c = self.constants
        q_sdk = c.joint_map.to_sdk(clamp_targets(target_model, c.lower, c.upper))
        self._target = (self._encoder.encode(q_sdk), time.monotonic())

    def _try_reset(self, now: float, entry) -> None:
        """Clears the latch if the robot is currently in a safe state; restarts at HOLD."""
        if entry is None or now - entry[1] > self.config.safety.state_timeout_s:
            print("egait runner: reset refused: no fresh LowState", file=sys.stderr)
            return
        faults, _ = check_state(entry[0], 0, self.config.safety)
        if faults:
            print(f"egait runner: reset refused: {faults.names()} still present", file=sys.stderr)
            return
        self._target = None  # damping until the next target is published
        self.latch.reset()
        self._reset_policy_state()
        self._set_phase(Phase.WAIT)

    def _operator_input(self, state: LowState | None) -> set[str]:
        """Keyboard and remote: velocity command, start, reset, e-stop."""
        cfg = self.config
        requests = set()
        keys = self._keyboard.keys() if self._keyboard is not None else ""
        if "\n" in keys or "\r" in keys:
            requests.add("start")
        if "r" in keys:
            requests.add("reset")
        if "x" in keys:
            self.estop()
        if cfg.command_source == "keyboard":
            self._command = keyboard_command(self._command, keys, cfg.keyboard_step, cfg.max_command)
        if state is not None:
            remote = decode_remote(state.wireless_remote)
            pressed_now = remote.buttons & ~self._prev_buttons
            self._prev_buttons = remote.buttons
            if remote.pressed(cfg.confirm_button) and pressed_now & button_mask(cfg.confirm_button):
                requests.add("start")
            if remote.pressed(*cfg.reset_buttons):
                requests.add("reset")
            if cfg.command_source == "remote":
                self._command = remote_command(state.wireless_remote, cfg.max_command)
        return requests

    def _fill_record(self, rec, now: float, period: float, entry) -> None:
        c = self.constants
        rec["t"] = now - self._t0
        rec["phase"] = int(self.phase)
        rec["faults"] = int(self.latch.faults)
        rec["period"] = period
        rec["command"] = self._command
        if entry is not None:
            s, t_recv = entry
            rec["state_age"] = now - t_recv
            rec["tick"] = s.tick
            rec["q"] = c.joint_map.to_model(s.q)
            rec["dq"] = c.joint_map.to_model(s.dq)
            rec["tau_est"] = c.joint_map.to_model(s.tau_est)
            rec["quat"], rec["rpy"], rec["gyro"], rec["acc"] = s.quaternion, s.rpy, s.gyroscope, s.accelerometer
            rec["foot_force"] = s.foot_force
            rec["power"] = mechanical_power(s.tau_est, s.dq)
        st = self._client.stats
        rec["sent"], rec["damping_sent"], rec["received"], rec["rejected"] = (
            st.sent,
            self._damping_sent,
            st.valid,
            st.rejected,
        )

    # the sender thread

    def _send_loop(self) -> None:
        """500 Hz: newest LowState in, safety checks, newest command (or damping) out."""
        safety = self.config.safety
        period = 1.0 / self.config.send_hz
        client = self._client
        power_count = 0
        next_t = time.monotonic()
        while not self._stop_sender.is_set():
            now = time.monotonic()
            state = client.poll()
            if state is not None:
                self._state = (state, now)
                faults, power_count = check_state(state, power_count, safety)
                self.latch.trip(faults, now=now)
            target = self._target
            watch_target = target is not None and not self.latch.tripped and not self._exiting.is_set()
            self.latch.trip(
                check_staleness(
                    now, self._state[1] if self._state else None, target[1] if watch_target else None, safety
                ),
                now=now,
            )
            if self.latch.tripped or self._exiting.is_set() or target is None:
                datagram = self._damping
                self._damping_sent += 1
            else:
                datagram = target[0]
            if client.send(datagram):
                self._send_first = self._send_first or now
                self._send_last = now
            next_t += period
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -period:
                next_t = time.monotonic()  # fell behind: resync, no burst

    def _report(self, periods: list, computes: list, log: TickLog | None) -> RunReport:
        st = self._client.stats
        dt = self.constants.control_dt
        p = np.asarray(periods[1:], np.float64)
        c = np.asarray(computes, np.float64)
        sends_span = (self._send_last - self._send_first) if self._send_first else 0.0
        ticks = len(periods)
        loop_span = float(np.sum(p)) if p.size else 0.0
        events = self.latch.events
        during_exit = Fault.NONE
        for e in events:
            if e.time >= self._t_exit:
                during_exit |= e.faults
        return RunReport(
            duration_s=loop_span,
            policy_ticks=ticks,
            policy_hz=(p.size / loop_span) if loop_span > 0 else 0.0,
            sent=st.sent,
            send_hz=((st.sent - 1) / sends_span) if sends_span > 0 else 0.0,
            damping_sent=self._damping_sent,
            received=st.received,
            valid=st.valid,
            rejected=st.rejected,
            crc_errors=st.crc_errors,
            send_errors=st.send_errors,
            state_loss=(1.0 - st.valid / st.sent) if st.sent else 0.0,
            phase=self.phase.name,
            faults=Fault(self.latch.faults & ~during_exit).names(),
            exit_faults=during_exit.names(),
            fault_events=[(e.time - self._t0, e.faults.names(), e.reason) for e in events],
            compute_p50_ms=float(np.percentile(c, 50) * 1e3) if c.size else float("nan"),
            compute_p99_ms=float(np.percentile(c, 99) * 1e3) if c.size else float("nan"),
            period_jitter_p99_ms=float(np.percentile(np.abs(p - dt), 99) * 1e3) if p.size else float("nan"),
            log_path=log.path if log is not None else None,
        )


def _set_realtime(priority: int | None):
    """Switches the calling thread to SCHED_FIFO; returns the previous (policy, param), or
    None when nothing changed. Threads started afterwards inherit the policy."""
    if priority is None:
        return None
    previous = (os.sched_getscheduler(0), os.sched_getparam(0))
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError) as e:
        print(f"egait runner: realtime priority not set ({e}); running on the normal scheduler", file=sys.stderr)
        return None
    return previous


def _sleep_uninterrupted(seconds: float) -> None:
    """Sleeps `seconds` even through Ctrl-C (the exit damping must not be cut short)."""
    end = time.monotonic() + seconds
    while True:
        left = end - time.monotonic()
        if left <= 0:
            return
        try:
            time.sleep(left)
        except KeyboardInterrupt:
            continue


def summary_line(report: RunReport) -> str:
    """One human-readable line of a RunReport."""
    return (
        f"policy {report.policy_hz:.1f} Hz ({report.policy_ticks} ticks), sender {report.send_hz:.0f} Hz, "
        f"state loss {100 * report.state_loss:.1f}%, CRC errors {report.crc_errors}, phase {report.phase}, "
        f"faults {report.faults or 'none'}, compute p99 {report.compute_p99_ms:.2f} ms, "
        f"jitter p99 {report.period_jitter_p99_ms:.2f} ms"
        + (f"; during the exit damping: {report.exit_faults}" if report.exit_faults else "")
    )
