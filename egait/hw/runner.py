"""The hardware runner: an exported egait policy driving a Go1 (or the stand-in) over UDP.

Two loops, as in the vendor examples and walk-these-ways:

* the policy loop (the caller's thread) at the policy's control rate (50 Hz): newest
  LowState → observation through `egait.obs` (the ObsSpec of training, with its history
  buffer) → onnxruntime → joint targets → one encoded LowCmd, published with a timestamp;
* the sender thread at 500 Hz: drains the socket (newest LowState by the robot's tick),
  runs the safety checks, and sends the newest published command (zero-order hold), or the
  damping command while a fault is latched, before any target exists and on exit.

Each loop watches the other: the sender falls back to damping when no target arrives for
`SafetyConfig.target_timeout` (3 policy periods by default), and the policy loop trips
THREAD when the sender is silent for `sender_timeout_s`. A thread that raises, or a sender
that died, ends the run through the exit damping with the fault in the report.

Every way out of `run` that Python can see ends the same way: the duration, `stop()`,
SIGINT, SIGTERM, SIGHUP, SIGQUIT, SIGTSTP (see `egait.hw.exit_signals`: all but SIGHUP are
taken even where they were inherited ignored, and the run says at its start which signals
end it), an
exception in either thread. The
runner sends damping for `exit_damping_s` at the full rate (from this thread, if the sender
is gone), logs it, and only then closes the socket. A `kill -9` cannot be caught: the robot
then holds the last command it received (see the README).

The parts, one module each: `onnx_policy` (opening a policy file), `policy_file` (its
checks and its typed metadata), `policy_step` (observation → action → target), `phases` (the
start-up state machine), `operator` (keys and remote), `safety` (checks, damping, latch), `ticklog` (the
per-tick `.npy` log), `report` (the RunReport), `exit_signals`, `robot_lock` (one runner
per robot); this module holds the configuration, the two threads and the exit path.

During a run the objects that exist at its start are frozen out of garbage collection
(`gc.freeze`), so a collection never walks a large heap while both loops wait on the GIL.

Imports numpy, the standard library, egait.obs, egait.robots, egait.export and egait.hw;
onnxruntime is imported when the policy is loaded.
"""

from __future__ import annotations

import dataclasses
import gc
import math
import os
import sys
import threading
import time
import traceback
from typing import Callable

import numpy as np

from egait.hw.command_shaping import CommandShaping, SpeedRamp
from egait.hw.exit_signals import ExitSignals
from egait.hw.onnx_policy import open_policy
from egait.hw.operator import (  # noqa: F401  (re-exported: the runner's public names)
    COMMAND_SOURCES,
    KEY_HELP,
    Keyboard,
    OperatorInput,
    key_help,
    keyboard_command,
    remote_command,
)
from egait.hw.phases import Phase, StartupSequence
from egait.hw.policy_file import PolicyConstants, PolicyFileError, check_policy, unverified_text  # noqa: F401
from egait.hw.policy_step import PolicyStep, observation_step  # noqa: F401
from egait.hw.protocol import NUM_LEG_MOTORS, REMOTE_BUTTONS, LegTargetEncoder, LowState, encode_low_cmd
from egait.hw.report import RunReport, fault_lines, state_loss, summary_line  # noqa: F401
from egait.hw.robot_lock import RobotBusyError, RobotLock  # noqa: F401
from egait.hw.safety import (
    SILENCE_COUNTERS,
    Fault,
    SafetyConfig,
    SafetyLatch,
    StateLimits,
    body_signature,
    check_staleness,
    check_state,
    clamp_targets,
    damping_command,
    frozen_motors,
    limit_rate,
    mechanical_power,
    motor_records,
    non_finite,
    position_command,
    silence_cause,
    stale_state,
    state_fault_reason,
    tracking_fault,
    tracking_window,
)
from egait.hw.ticklog import TickLog, blank_record, log_arrays, log_dtype, read_log  # noqa: F401
from egait.hw.udp import UdpClient


@dataclasses.dataclass(frozen=True)
class RunnerConfig:
    """Options of the runner.

    Attributes:
      robot_ip, robot_port: where LowCmds go (a Go1: 192.168.123.10:8007).
      local_ip, local_port: what the client binds; 0 picks a free port (a Go1 setup
        usually binds 8090, as the vendor examples).
      send_hz: rate of the sender thread (Hz).
      command_source: "flags" (the fixed `command`), "keyboard", "remote" (sticks) or
        "ramp" (`speed_ramp`; the run ends when it is over).
      command: (v_x m/s, v_y m/s, ω_z rad/s) for "flags", and the start value otherwise.
      command_shaping: the accelerations at which the policy's command follows the
        operator's, from 0 when the policy takes over (`egait.hw.command_shaping`).
      speed_ramp: the profile of command_source "ramp" (the paper's Fig. 2 run by default).
      max_command: |limit| of each command component (m/s, m/s, rad/s); the full stick
        deflection of the remote maps to it.
      keyboard_step: command change per key press (m/s, m/s, rad/s).
      auto_start: start the policy without operator confirmation (stand-in, tests).
      hold_s: how long the measured pose is held before the ramp (s).
      ramp_step: largest target change per joint and policy tick during the ramp (rad).
      max_target_speed: the per-tick target rate limit, as a joint speed (rad/s): no joint
        target moves more than max_target_speed · control_dt between two ticks (0.8 rad
        at 50 Hz: 1.4 times the largest step of the shipped policy walking at 2 m/s), so
        that a bad policy cannot slam a joint. None turns it off.
      encrypt_crc: send the encrypted CRC form instead of the vendor library's plain one.
      log_path: where the per-tick log goes (.npy; metadata in log_path + ".json"); None: no log.
      confirm_button: remote button that confirms the start (rising edge).
      reset_buttons: remote buttons that, held together, reset a latched fault.
      cpu: pin the process to this CPU core (None: leave as is).
      realtime_priority: run the process's threads under SCHED_FIFO with this priority
        (1..99; needs root or CAP_SYS_NICE), so that other processes cannot delay the loops
        by a scheduler time slice (several ms); None keeps the normal scheduler.
      keep_ignored_sighup: keep SIGHUP ignored where the process inherited it ignored (a run
        under `nohup` that is to outlive its SSH session); by default SIGHUP ends the run
        like SIGINT and SIGTERM, which are always taken.
      allow_unverified: run a policy file without both hashes (`policy_sha256`,
        `weights_sha256`: an export from before egait wrote them, or a file whose hash was
        removed), its gains, poses, scales, joint order and weights unchecked. Off, such a file
        is refused when the Runner is built, whatever program builds it; `run_robot.py` turns
        it on for the stand-in and for `--skip-hash-check`.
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
    command_shaping: CommandShaping = dataclasses.field(default_factory=CommandShaping)
    speed_ramp: SpeedRamp = dataclasses.field(default_factory=SpeedRamp)
    auto_start: bool = False
    hold_s: float = 0.5
    ramp_step: float = 0.05
    max_target_speed: float | None = 40.0
    encrypt_crc: bool = False
    log_path: str | None = None
    confirm_button: str = "R2"
    reset_buttons: tuple[str, ...] = ("L1", "select")
    cpu: int | None = None
    realtime_priority: int | None = None
    keep_ignored_sighup: bool = False
    allow_unverified: bool = False
    safety: SafetyConfig = dataclasses.field(default_factory=SafetyConfig)

    def __post_init__(self):
        for name in ("robot_port", "local_port"):
            v = getattr(self, name)
            if not _is_int(v) or not 0 <= v <= 65535:
                raise ValueError(f"RunnerConfig.{name} must be an int in [0, 65535], got {v!r}")
        if self.robot_port == 0:
            raise ValueError("RunnerConfig.robot_port must be in [1, 65535], got 0")
        if not (_is_finite(self.send_hz) and 100.0 <= self.send_hz <= 2000.0):
            raise ValueError(f"RunnerConfig.send_hz must be in [100, 2000] Hz, got {self.send_hz!r}")
        if self.command_source not in COMMAND_SOURCES:
            raise ValueError(
                f"RunnerConfig.command_source must be one of {COMMAND_SOURCES}, got {self.command_source!r}"
            )
        for name in ("command", "max_command", "keyboard_step"):
            v = getattr(self, name)
            if len(v) != 3 or not all(_is_finite(x) for x in v):
                raise ValueError(f"RunnerConfig.{name} must be 3 finite numbers (vx, vy, wz), got {v!r}")
        if any(x < 0 for x in self.max_command):
            raise ValueError(f"RunnerConfig.max_command must be 3 numbers >= 0 (vx, vy, wz), got {self.max_command!r}")
        if any(x <= 0 for x in self.keyboard_step):
            raise ValueError(
                f"RunnerConfig.keyboard_step must be 3 numbers > 0 (vx, vy, wz), got {self.keyboard_step!r}"
            )
        for name, kind in (("command_shaping", CommandShaping), ("speed_ramp", SpeedRamp)):
            if not isinstance(getattr(self, name), kind):
                raise ValueError(f"RunnerConfig.{name} must be a {kind.__name__}, got {getattr(self, name)!r}")
        if any(abs(c) > m for c, m in zip(self.command, self.max_command, strict=True)):
            raise ValueError(f"RunnerConfig.command {self.command} must lie within ±max_command {self.max_command}")
        if not (_is_finite(self.hold_s) and 0.0 <= self.hold_s <= 60.0):
            raise ValueError(f"RunnerConfig.hold_s must be in [0, 60] s, got {self.hold_s!r}")
        if not (_is_finite(self.ramp_step) and 0.0 < self.ramp_step <= 0.05):
            raise ValueError(f"RunnerConfig.ramp_step must be in (0, 0.05] rad, got {self.ramp_step!r}")
        if self.max_target_speed is not None and not (
            _is_finite(self.max_target_speed) and 0.0 < self.max_target_speed <= 1000.0
        ):
            raise ValueError(
                f"RunnerConfig.max_target_speed must be None (no rate limit) or in (0, 1000] rad/s, "
                f"got {self.max_target_speed!r}"
            )
        if self.cpu is not None and (not _is_int(self.cpu) or self.cpu < 0):
            raise ValueError(f"RunnerConfig.cpu must be None or a CPU index >= 0, got {self.cpu!r}")
        if self.realtime_priority is not None and (
            not _is_int(self.realtime_priority) or not 1 <= self.realtime_priority <= 99
        ):
            raise ValueError(
                f"RunnerConfig.realtime_priority must be None or an int in [1, 99], got {self.realtime_priority!r}"
            )
        if not isinstance(self.keep_ignored_sighup, bool):
            raise ValueError(f"RunnerConfig.keep_ignored_sighup must be a bool, got {self.keep_ignored_sighup!r}")
        if (
            self.confirm_button not in REMOTE_BUTTONS
            or not set(self.reset_buttons) <= set(REMOTE_BUTTONS)
            or not self.reset_buttons
        ):
            raise ValueError(f"RunnerConfig.confirm_button / reset_buttons must be names in {REMOTE_BUTTONS}")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def fits_policy(config: RunnerConfig, control_dt: float) -> float:
    """Checks that `config` can run a policy of period `control_dt` (s); returns its target
    watchdog (s, `SafetyConfig.target_timeout`).

    Raises:
      ValueError: a target watchdog shorter than 1.5 policy periods, or a sender slower
        than two datagrams per policy period (every target goes out at least twice).
    """
    if config.send_hz * control_dt < 2.0:
        raise ValueError(f"RunnerConfig.send_hz must be at least 2 / control_dt ({2.0 / control_dt:g} Hz for the "
                         f"policy's control_dt {control_dt:g} s), got {config.send_hz!r}")
    return config.safety.target_timeout(control_dt)


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


class Runner:
    """Runs a policy on a Go1 (or the stand-in) through the low-level UDP protocol.

    Every check of the policy file (`egait.hw.policy_file.check_policy`) runs here, before
    a socket exists: a refused file raises `PolicyFileError` and nothing is ever sent.

    Args:
      policy: an OnnxPolicy or the path of an exported `.onnx` file.
      config: see RunnerConfig.
      keyboard: key source (default: the terminal, when stdin is one).
      on_phase: called with (old, new) Phase on every phase change (e.g. to print); an
        exception it raises is reported on stderr and otherwise ignored.
    Raises:
      PolicyFileError: the policy file is refused (one line naming the field).
      ValueError: a RunnerConfig that does not fit the policy (`fits_policy`).
    """

    def __init__(
        self,
        policy,
        config: RunnerConfig = RunnerConfig(),
        keyboard: Keyboard | None = None,
        on_phase: Callable | None = None,
    ):
        self.config = config
        self.policy = open_policy(os.fspath(policy)) if isinstance(policy, (str, os.PathLike)) else policy
        self.constants, self.policy_verified = check_policy(self.policy)
        if not self.policy_verified and not config.allow_unverified:
            why = unverified_text(self.policy.path, self.policy.metadata) or (
                f"{self.policy.path or 'the policy'}: no file bytes to check its hashes against (a policy object "
                "without `model`)")
            raise PolicyFileError(None, f"{why}: refused (RunnerConfig.allow_unverified runs it unchecked)")
        c, safety = self.constants, config.safety
        self.target_timeout_s = fits_policy(config, c.control_dt)
        to_sdk = c.joint_map.to_sdk
        self.state_limits = StateLimits.from_ranges(
            to_sdk(c.range_lower), to_sdk(c.range_upper), to_sdk(c.velocity_limits), safety
        )
        self._max_target_step = None if config.max_target_speed is None else config.max_target_speed * c.control_dt
        self.latch = SafetyLatch()
        self._on_phase = on_phase
        self.sequence = StartupSequence(
            c.default_pose, c.lower, c.upper, config.hold_s, config.ramp_step, config.auto_start, self._phase_changed
        )
        self._policy_step = PolicyStep(c, self.policy)
        self._operator = OperatorInput(
            config.command_source, config.command, config.max_command, config.keyboard_step,
            config.confirm_button, config.reset_buttons, keyboard, config.command_shaping, c.control_dt,
            config.speed_ramp,
        )  # fmt: skip
        self._damping = encode_low_cmd(damping_command(safety.damping_kd), encrypt=config.encrypt_crc)
        self._encoder = LegTargetEncoder(position_command(to_sdk(c.default_pose), c.kp, c.kd), config.encrypt_crc)
        self._blank_record = blank_record(c.spec.step_size)
        # shared between the threads; each is replaced whole (atomic in CPython), never mutated
        self._state: tuple[LowState, float] | None = None  # (state, arrival time)
        self._sensors: tuple[bytes, float] = (b"", 0.0)  # (sensor_signature, when it last changed)
        self._target: tuple[bytes, float] | None = None  # (LowCmd datagram, publish time)
        self._sender_beat = 0.0  # when the sender last sent (or tried to)
        self._exiting = threading.Event()
        self._stop_sender = threading.Event()
        self._stop_requested = threading.Event()
        self._sender_failed = threading.Event()
        self._stop_reason = ""
        self._requests: set[str] = set()
        self._requests_lock = threading.Lock()
        self._client: UdpClient | None = None
        self._send_first = self._send_last = None
        self._damping_sent = 0
        self._last_sent: np.ndarray | None = None  # model-order target of the last LowCmd published
        # per joint and POLICY tick of the last tracking_ticks: far from its target?
        self._far_window = np.zeros((safety.tracking_ticks, NUM_LEG_MOTORS), bool)
        # the sender's own: what arrived by the time the newest state was taken, how many
        # states were taken, each leg motor's record and when it last changed, and since
        # when position targets go out (the frozen-motor check applies from then)
        self._arrived_at_state: dict[str, int] = {}
        self._states_taken = 0
        self._motor_records: np.ndarray | None = None
        self._body: tuple[bytes, float] = (b"", 0.0)  # (body_signature, when it last changed)
        self._motor_changed = np.full(NUM_LEG_MOTORS, -np.inf)
        self._driving_since: float | None = None
        self._rate_limited = 0
        self._exit_ticks = 0
        self._exit_signals: tuple[str, ...] = ()
        self._log_failed = False
        self._t0 = 0.0
        self._t_exit = float("inf")  # when the exit damping began

    @property
    def phase(self) -> Phase:
        """Where the run is (see egait.hw.phases)."""
        return self.sequence.phase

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
        self._stop_reason = self._stop_reason or "stop"
        self._stop_requested.set()

    def _on_signal(self, name: str) -> None:
        # runs in the main thread between two bytecodes: set flags only
        self._stop_reason = self._stop_reason or name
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
        """Runs until `duration_s` (s) passes, `stop()` is called, SIGINT / SIGTERM / SIGHUP /
        SIGQUIT / SIGTSTP arrives (SIGHUP unless `keep_ignored_sighup` keeps an inherited ignore; a line on
        stderr says which end the run) or either thread fails; then sends damping for
        `safety.exit_damping_s` at the full rate and closes the socket.

        Returns:
          the RunReport (also stored in the log's .json file).
        Raises:
          ValueError: `duration_s` is not None or a finite number > 0.
          RuntimeError: the runner has run before (a Runner runs once).
          RobotBusyError: another runner on this computer drives the same robot address
            (`egait.hw.robot_lock`); nothing was sent.
        """
        if duration_s is not None and not (_is_finite(duration_s) and duration_s > 0):
            raise ValueError("Runner.run duration_s must be None or a finite number of seconds > 0, "
                             f"got {duration_s!r}")
        if self._client is not None:
            raise RuntimeError("a Runner runs once: make a new one for the next run")
        # before the log and the socket: a second runner for this robot leaves nothing behind
        with RobotLock(self.config.robot_ip, self.config.robot_port):
            return self._run_locked(duration_s)

    def _run_locked(self, duration_s: float | None) -> RunReport:
        cfg = self.config
        log = self._open_log()  # before the socket: a log that cannot be written stops the run before it starts
        try:
            self._client = UdpClient(cfg.robot_ip, cfg.robot_port, cfg.local_ip, cfg.local_port,
                                     reanchor_s=cfg.safety.state_timeout_s)
        except BaseException:
            if log is not None:
                log.close()
            raise
        own_keyboard = self._operator.keyboard is None
        if own_keyboard:
            self._operator.keyboard = Keyboard()
        restore_scheduling = _enter_run_scheduling(cfg)
        periods, computes = [], []
        sender = threading.Thread(target=self._send_loop, name="egait-sender", daemon=True)
        with ExitSignals(self._on_signal, cfg.keep_ignored_sighup) as signals:
            self._exit_signals = signals.installed
            _warn(f"egait runner: {signals.describe()}")
            self._t0 = self._sender_beat = time.monotonic()
            sender.start()
            try:
                self._policy_loop(duration_s, log, periods, computes, sender)
            except KeyboardInterrupt:  # SIGINT where its handler could not be taken over
                self._stop_reason = self._stop_reason or "SIGINT"
            except Exception as e:
                self._thread_failed("policy loop", e)
            finally:
                self._exit_damping(log, sender)
                self._stop_sender.set()
                sender.join(timeout=1.0)
                self._client.close()
                if own_keyboard:
                    self._operator.keyboard.close()
                    self._operator.keyboard = None
                restore_scheduling()
        report = self._report(periods, computes, log)
        if log is not None:
            try:
                log.close(report.to_dict())
            except OSError as e:
                _warn(f"egait runner: the log could not be closed ({e})")
        return report

    def _open_log(self) -> TickLog | None:
        if not self.config.log_path:
            return None
        meta = {
            "config": self.config.to_dict(),
            "policy": {"path": getattr(self.policy, "path", None), **self.policy.metadata},
            "policy_verified": self.policy_verified,
            "target_timeout_s": self.target_timeout_s,
            "phases": {p.name: int(p) for p in Phase},
            "faults": {f.name: int(f) for f in Fault if f},
        }
        return TickLog(self.config.log_path, log_dtype(self.constants.spec.step_size), meta)

    def _policy_loop(self, duration_s, log, periods, computes, sender: threading.Thread) -> None:
        dt = self.constants.control_dt
        next_t = last = time.monotonic()
        while not self._stop_requested.is_set():
            now = time.monotonic()
            if duration_s is not None and now - self._t0 >= duration_s:
                self._stop_reason = self._stop_reason or "duration"
                break
            if self._sender_stopped(now, sender):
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

    def _sender_stopped(self, now: float, sender: threading.Thread) -> bool:
        """The policy loop's watchdog of the sender: True (end the run) once it died; a
        silent sender trips THREAD (damping from the robot's side as soon as it resumes)."""
        if self._sender_failed.is_set() or not sender.is_alive():
            self.latch.trip(Fault.THREAD, "sender thread stopped", now)
            self._stop_reason = self._stop_reason or "sender thread failed"
            return True
        silent = now - self._sender_beat
        if silent > self.config.safety.sender_timeout_s:
            self.latch.trip(Fault.THREAD, f"sender thread silent for {silent * 1e3:.0f} ms", now)
        return False

    def _thread_failed(self, where: str, error: BaseException) -> None:
        self.latch.trip(Fault.THREAD, f"{where}: {type(error).__name__}: {error}")
        self._stop_reason = self._stop_reason or f"{where} failed"
        _warn(f"egait runner: {where} failed; damping\n" + traceback.format_exc())

    # one policy tick

    def _phase_changed(self, old: Phase, new: Phase) -> None:
        if new == Phase.POLICY:
            self._policy_step.reset()  # as at an episode start in training
            self._far_window[:] = False
        if self._on_phase is not None:
            try:
                self._on_phase(old, new)
            except Exception as e:  # a printing callback after SIGHUP (no terminal) must not stop the damping
                _warn(f"egait runner: on_phase callback failed ({type(e).__name__}: {e})")

    def _tick(self, now: float, period: float) -> tuple[np.ndarray, float | None]:
        """One policy tick: inputs, phase logic, publish.

        Returns:
          (log record, compute time in s of a POLICY tick: observation + inference + encode,
          else None).
        """
        c = self.constants
        rec = self._blank_record.copy()
        entry = self._state
        state = entry[0] if entry is not None else None
        requests = self._take_requests() | self._operator.poll(state.wireless_remote if state is not None else None)
        if "estop" in requests:
            self.estop()
        if "stop" in requests:  # the ramp is over
            self._stop_reason = self._stop_reason or "ramp done"
            self._stop_requested.set()
        t_start = time.perf_counter()
        target = None
        if self.latch.tripped:
            self.sequence.set(Phase.FAULT)
            if "reset" in requests:
                self._try_reset(now, entry)
        elif state is None:
            self.sequence.set(Phase.WAIT)
        else:
            q = c.joint_map.to_model(state.q)
            target = self.sequence.target(now, q, "start" in requests)
            if self.phase == Phase.POLICY:
                self._check_tracking(q)
                out = self._policy_step(state, self._operator.advance())
                rec["obs"] = out.obs
                if out.action is not None:
                    rec["action"] = out.action
                self.latch.trip(out.fault, out.reason)
                target = out.target
        if target is not None and non_finite(target):
            # e.g. a NaN joint angle held as the start pose: never send it
            self.latch.trip(Fault.NON_FINITE, "non-finite joint target")
            target = None
        compute = None
        if target is not None and not self.latch.tripped:
            rec["target"] = self._publish(target)
            if self.phase == Phase.POLICY:
                compute = time.perf_counter() - t_start
                rec["compute"] = compute
        self._fill_record(rec, now, period, entry)
        return rec, compute

    def _check_tracking(self, q: np.ndarray) -> None:
        """TRACKING when a joint stays far from the target sent on the tick before (model order)."""
        if self._last_sent is None:
            return
        safety = self.config.safety
        self._far_window = tracking_window(self._far_window, q, self._last_sent, safety.tracking_error_rad)
        reason = tracking_fault(self._far_window, q, self._last_sent, safety.tracking_share)
        if reason:
            self.latch.trip(Fault.TRACKING, reason)

    def _publish(self, target_model: np.ndarray) -> np.ndarray:
        """Clamps, limits the rate, reorders to the SDK order, encodes and hands the command
        to the sender. Returns the model-order target as sent."""
        c = self.constants
        q = clamp_targets(target_model, c.lower, c.upper)
        if self._max_target_step is not None and self._last_sent is not None:
            q, limited = limit_rate(q, self._last_sent, self._max_target_step)
            self._rate_limited += limited
        self._last_sent = q
        self._target = (self._encoder.encode(c.joint_map.to_sdk(q)), time.monotonic())
        return q

    def _stale(self, now: float) -> str:
        """Why the LowState stream is stale now ('' when fresh), with what arrived instead of
        a new state."""
        entry = self._state
        if entry is None:
            return "no LowState yet"
        reason = stale_state(now, entry[1], self._sensors[1], self.config.safety.state_timeout_s)
        if reason.startswith("no new LowState"):
            st, before = self._client.stats, self._arrived_at_state
            arrived = {k: getattr(st, k) - before.get(k, 0) for k in SILENCE_COUNTERS}
            reason += ": " + silence_cause(entry[0].tick, self._states_taken > 1, arrived)
        return reason

    def _try_reset(self, now: float, entry) -> None:
        """Clears the latch if the robot is currently in a safe state; restarts at WAIT."""
        stale = self._stale(now)
        if stale:
            _warn(f"egait runner: reset refused: no fresh LowState ({stale})")
            return
        faults, _ = check_state(entry[0], 0, self.config.safety, self.state_limits)
        if faults:
            _warn(f"egait runner: reset refused: {faults.names()} still present")
            return
        self._target = None  # damping until the next target is published
        self._last_sent = None  # the next target is the measured pose: nothing to limit against
        self.latch.reset()
        self._policy_step.reset()
        self._operator.reset()
        self.sequence.set(Phase.WAIT)

    def _fill_record(self, rec, now: float, period: float, entry) -> None:
        c = self.constants
        rec["t"] = now - self._t0
        rec["phase"] = int(self.phase)
        rec["faults"] = int(self.latch.faults)
        rec["period"] = period
        rec["command"] = self._operator.command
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
        rec["sent"], rec["damping_sent"], rec["received"], rec["rejected"], rec["reordered"] = (
            st.sent, self._damping_sent, st.valid, st.rejected, st.reordered,
        )  # fmt: skip

    # the exit

    def _exit_damping(self, log: TickLog | None, sender: threading.Thread) -> None:
        """Damping for exit_damping_s, logged; sent from this thread while the sender is gone
        or silent. Never raises: it is what every exit goes through."""
        self._t_exit = time.monotonic()
        self.sequence.set(Phase.EXIT)
        self._exiting.set()
        cfg = self.config
        period, dt = 1.0 / cfg.send_hz, self.constants.control_dt
        end = self._t_exit + cfg.safety.exit_damping_s
        next_record, last = self._t_exit, self._t_exit
        while True:
            now = time.monotonic()
            if now >= end:
                return
            if not sender.is_alive() or now - self._sender_beat > cfg.safety.sender_timeout_s:
                self._send(self._damping, now, damping=True)
            if log is not None and now >= next_record and not self._log_failed:
                next_record += dt
                self._write_exit_record(log, now, now - last)
                last = now
            _sleep_uninterrupted(min(period, end - now))

    def _write_exit_record(self, log: TickLog, now: float, period: float) -> None:
        try:
            rec = self._blank_record.copy()
            self._fill_record(rec, now, period, self._state)
            log.write(rec)
            self._exit_ticks += 1
        except Exception as e:  # a full disk must not cut the exit damping short
            self._log_failed = True
            _warn(f"egait runner: exit damping not logged ({type(e).__name__}: {e})")

    # the sender thread

    def _send(self, datagram: bytes, now: float, damping: bool) -> None:
        if damping:
            self._damping_sent += 1
        if self._client.send(datagram):
            self._send_first = self._send_first or now
            self._send_last = now

    def _send_loop(self) -> None:
        """The sender thread: the 500 Hz loop; if it raises, damping at the same rate until
        stopped (and the policy loop, seeing `_sender_failed`, ends the run)."""
        try:
            self._send_until_stopped()
        except Exception as e:
            self._thread_failed("sender thread", e)
            self._sender_failed.set()
            self._send_damping_until_stopped()

    def _send_damping_until_stopped(self) -> None:
        """The sender's fallback: nothing but the pre-encoded damping datagram. If even this
        fails, the thread ends and the exit path sends the damping itself."""
        period = 1.0 / self.config.send_hz
        try:
            while not self._stop_sender.is_set():
                now = time.monotonic()
                self._send(self._damping, now, damping=True)
                self._sender_beat = now
                time.sleep(period)
        except Exception as e:
            self.latch.trip(Fault.THREAD, f"sender fallback: {type(e).__name__}: {e}")

    def _send_until_stopped(self) -> None:
        """500 Hz: newest LowState in, safety checks, newest command (or damping) out."""
        safety = self.config.safety
        period = 1.0 / self.config.send_hz
        client = self._client
        power_count = 0
        next_t = time.monotonic()
        while not self._stop_sender.is_set():
            now = time.monotonic()
            jumps = client.stats.tick_jumps
            state = client.poll()
            if client.stats.tick_jumps != jumps:
                # taken as the new reference only after state_timeout_s without a new state:
                # the stream was stale, whatever the order of this check and the one below
                self.latch.trip(Fault.STATE_STALE, f"LowState tick jumped (a reboot, a far-future tick): tick "
                                f"{state.tick} taken as the new reference", now=now)
            if state is not None:
                # checked before it is published, so the policy loop never sees a state
                # whose faults are not latched yet
                faults, power_count = check_state(state, power_count, safety, self.state_limits)
                new = Fault(faults & ~self.latch.faults)
                if new:
                    self.latch.trip(faults, state_fault_reason(new, state, safety, self.state_limits), now=now)
                self._take_sensors(state, now)
                self._arrived_at_state = {k: getattr(client.stats, k) for k in SILENCE_COUNTERS}
                self._states_taken += 1
                self._state = (state, now)
            target = self._target
            watch_target = target is not None and not self.latch.tripped and not self._exiting.is_set()
            self._driving_since = (self._driving_since or now) if watch_target else None
            stale = self._stale(now) if self._state is not None else ""
            if not stale and watch_target and now - self._body[1] <= safety.frozen_motor_s:
                # the rest of the stream is live: a motor record that stays is a frozen encoder
                stale = frozen_motors(now, self._motor_changed, self._driving_since, safety.frozen_motor_s)
            if stale:
                self.latch.trip(Fault.STATE_STALE, stale, now=now)
                watch_target = False
            self.latch.trip(
                check_staleness(now, None, target[1] if watch_target else None, safety.state_timeout_s,
                                self.target_timeout_s),
                now=now,
            )
            damping = self.latch.tripped or self._exiting.is_set() or target is None
            self._send(self._damping if damping else target[0], now, damping)
            self._sender_beat = now
            next_t += period
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -period:
                next_t = time.monotonic()  # fell behind: resync, no burst

    def _take_sensors(self, state: LowState, now: float) -> None:
        """Notes when the sensors last changed: all of them, the IMU and feet, and each leg
        motor's record (q, dq, tauEst) (sender thread)."""
        records, body = motor_records(state), body_signature(state)
        if self._motor_records is None:
            self._motor_changed[:] = now
        else:
            self._motor_changed[(records != self._motor_records).any(axis=1)] = now
        if body != self._body[0]:
            self._body = (body, now)
        signature = records.tobytes() + body  # sensor_signature(state)
        if signature != self._sensors[0]:
            self._sensors = (signature, now)
        self._motor_records = records

    def _report(self, periods: list, computes: list, log: TickLog | None) -> RunReport:
        st = self._client.stats
        dt = self.constants.control_dt
        p = np.asarray(periods[1:], np.float64)
        c = np.asarray(computes, np.float64)
        sends_span = (self._send_last - self._send_first) if self._send_first else 0.0
        loop_span = float(np.sum(p)) if p.size else 0.0
        events = self.latch.events
        during_exit = Fault.NONE
        for e in events:
            if e.time >= self._t_exit:
                during_exit |= e.faults
        return RunReport(
            duration_s=loop_span,
            policy_ticks=len(periods),
            policy_hz=(p.size / loop_span) if loop_span > 0 else 0.0,
            sent=st.sent,
            send_hz=((st.sent - 1) / sends_span) if sends_span > 0 else 0.0,
            damping_sent=self._damping_sent,
            received=st.received,
            valid=st.valid,
            rejected=st.rejected,
            crc_errors=st.crc_errors,
            length_errors=st.length_errors,
            head_errors=st.head_errors,
            other_errors=st.other_errors,
            send_errors=st.send_errors,
            reordered=st.reordered,
            repeated=st.repeated,
            tick_jumps=st.tick_jumps,
            state_loss=state_loss(st.sent, st.valid, st.repeated),
            phase=self.phase.name,
            faults=Fault(self.latch.faults & ~during_exit).names(),
            exit_faults=during_exit.names(),
            fault_events=[(e.time - self._t0, e.faults.names(), e.reason) for e in events],
            stop_reason=self._stop_reason,
            compute_p50_ms=float(np.percentile(c, 50) * 1e3) if c.size else float("nan"),
            compute_p99_ms=float(np.percentile(c, 99) * 1e3) if c.size else float("nan"),
            period_jitter_p99_ms=float(np.percentile(np.abs(p - dt), 99) * 1e3) if p.size else float("nan"),
            period_max_ms=float(np.max(p) * 1e3) if p.size else float("nan"),
            rate_limited_ticks=self._rate_limited,
            exit_ticks=self._exit_ticks,
            exit_signals=list(self._exit_signals),
            policy_verified=self.policy_verified,
            log_path=log.path if log is not None else None,
        )


def _enter_run_scheduling(cfg: RunnerConfig) -> Callable[[], None]:
    """CPU pinning, SCHED_FIFO, the GIL switch interval and a frozen heap for the run;
    returns the function that undoes what it can (the pinning stays)."""
    if cfg.cpu is not None and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {cfg.cpu})
    previous_policy = _set_realtime(cfg.realtime_priority)  # before the sender starts: it inherits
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

    def restore() -> None:
        sys.setswitchinterval(switch_interval)
        if not already_frozen:
            gc.unfreeze()
        if previous_policy is not None:
            os.sched_setscheduler(0, *previous_policy)

    return restore


def _set_realtime(priority: int | None):
    """Switches the calling thread to SCHED_FIFO; returns the previous (policy, param), or
    None when nothing changed. Threads started afterwards inherit the policy."""
    if priority is None:
        return None
    previous = (os.sched_getscheduler(0), os.sched_getparam(0))
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError) as e:
        _warn(f"egait runner: realtime priority not set ({e}); running on the normal scheduler")
        return None
    return previous


def _sleep_uninterrupted(seconds: float) -> None:
    """Sleeps `seconds` even through a KeyboardInterrupt (the exit damping must not be cut short)."""
    end = time.monotonic() + seconds
    while True:
        left = end - time.monotonic()
        if left <= 0:
            return
        try:
            time.sleep(left)
        except KeyboardInterrupt:
            continue


def _warn(text: str) -> None:
    """A line on stderr; a terminal that went away (SIGHUP) is not an error of the run."""
    try:
        print(text, file=sys.stderr, flush=True)
    except (OSError, ValueError):
        pass
