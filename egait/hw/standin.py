"""MuJoCo stand-in for a Go1: C MuJoCo physics behind the low-level UDP protocol.

A server on 127.0.0.1:8007 that behaves, on the wire, like the Go1's motion controller:
it decodes each LowCmd (614 bytes), applies on every physics step the per-joint motor law
of the latest valid command

    τ = tau + Kp·(q − q_m) + Kd·(dq − dq_m),

with q = PosStopF switching the position term off, dq = VelStopF the velocity term, and any
motor mode other than 0x0A (servo) braking the joint with τ = −brake_kd·dq_m, clips τ to the
motor limits, writes it to the model's torque actuators, and replies with a LowState
(807 bytes) to the sender of the command.

Motors (`StandinConfig.motors`): "pd", that ideal law; or "go1_net", what a real Go1's motor
driver does as walk-these-ways' actuator network models it (`egait.actuator`): a servo
command with its position term on at the gains the network was fitted to (Kp 20, Kd 0.5)
gets the network's torque for its position error and velocity history, plus its feed-forward
tau and Kd·dq; any other command (damping, other gains) the law above. The network's history
advances on every physics step.

Timing: physics runs at the model's timestep (0.005 s) paced to the wall clock, starting
with the first valid command (until then the robot stays frozen in its start pose, so that
it is still standing when a client connects). Replies: exactly one LowState per valid
LowCmd, built from the newest physics state, sent to the address the command came from, as
the real robot answers each command; invalid commands are counted and get no reply.

LowState contents: IMU quaternion (w, x, y, z) and rpy of the trunk, gyroscope = trunk
angular velocity in the trunk frame, accelerometer = trunk specific force in the trunk frame
(≈ (0, 0, 9.81) m/s² at rest), motor q / dq / tauEst (the torque applied) in SDK order,
foot forces = normal contact force on each foot sphere (int16, N), tick = the stand-in's
clock when the reply is sent (µs since it started, the unit of the v3.8.0 SDK's comment;
u32, wraps after 71.6 minutes, which the client's modulo order handles), as a robot's own
clock: each reply has a tick of its own, while its sensors change with each physics step.

Ground truth: with `StandinConfig.log_path`, every reply is recorded there as well
(`egait.hw.ticklog.GROUND_TRUTH_DTYPE`: its tick, the simulation time, the trunk's world
position and linear velocity), which a runner log, holding the tick of the state each of its
records used, joins exactly (`egait.hw.ticklog.ground_truth_of`); the metadata beside it
holds the model's total mass.

Fault injection (for tests): a fraction of the replies can be dropped, delayed or corrupted
(one byte inside the CRC's coverage flipped, so the client sees a CRC error).

Run it alone with `python -m egait.hw.standin [--port 8007]`, so that any client of the
Unitree protocol, the vendor's own library included, can drive it. This is the only module
of egait.hw that imports MuJoCo.
"""

from __future__ import annotations

import dataclasses
import heapq
import math
import select
import signal
import socket
import sys
import threading
import time

import mujoco
import numpy as np

from egait import actuator as act
from egait.hw.protocol import (
    LOW_STATE_LENGTH,
    MODE_SERVO,
    NUM_LEG_MOTORS,
    NUM_MOTORS,
    JointMap,
    LowCmd,
    LowState,
    ProtocolError,
    decode_low_cmd,
    encode_low_state,
    with_tick,
)
from egait.hw.ticklog import GROUND_TRUTH_DTYPE, TickLog
from egait.obs import quat_to_rpy
from egait.robots import GO1, Robot

POS_STOP_THRESHOLD = 2.0e9  # |q| at or above this: position term off (PosStopF = 2.146e9)
VEL_STOP_THRESHOLD = 1.6e4  # |dq| at or above this: velocity term off (VelStopF = 16000)
START_POSES = ("home", "lying")
MOTORS = ("pd", "go1_net")  # the stand-in's motor models (egait.actuator names)
# folded legs of a Go1 lying on the floor (rad, hip / thigh / calf), inside the SDK ranges
LYING_POSE = (0.0, 1.2, -2.7)


@dataclasses.dataclass(frozen=True)
class StandinConfig:
    """Options of the stand-in.

    Attributes:
      host, port: where the UDP server binds; port 0 picks a free port.
      start_pose: "home" (the model's keyframe: standing in the default pose) or "lying"
        (legs folded, feet on the floor; the model's trunk has no collision geometry, so
        a robot left limp in this pose sinks through the floor).
      drop_fraction: fraction of replies not sent.
      delay_fraction, delay_s: fraction of replies sent `delay_s` seconds late.
      corrupt_fraction: fraction of replies with one byte flipped (a CRC error).
      brake_kd: damping (N·m·s/rad) of a motor whose mode is not servo (0x0A).
      motors: the motor model, "pd" or "go1_net" (see the module docstring).
      seed: seed of the fault-injection random numbers.
      accept_encrypted: also accept LowCmds with the encrypted CRC form.
      log_path: where the ground truth of every reply goes (.npy); None: not recorded.
    """

    host: str = "127.0.0.1"
    port: int = 8007
    start_pose: str = "home"
    drop_fraction: float = 0.0
    delay_fraction: float = 0.0
    delay_s: float = 0.0
    corrupt_fraction: float = 0.0
    brake_kd: float = 3.0
    motors: str = "pd"
    seed: int = 0
    accept_encrypted: bool = True
    log_path: str | None = None

    def __post_init__(self):
        if not isinstance(self.port, int) or not 0 <= self.port <= 65535:
            raise ValueError(f"StandinConfig.port must be an int in [0, 65535], got {self.port!r}")
        if self.start_pose not in START_POSES:
            raise ValueError(f"StandinConfig.start_pose must be one of {START_POSES}, got {self.start_pose!r}")
        for name in ("drop_fraction", "delay_fraction", "corrupt_fraction"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0.0 <= v <= 1.0):
                raise ValueError(f"StandinConfig.{name} must be in [0, 1], got {v!r}")
        if not (isinstance(self.delay_s, (int, float)) and 0.0 <= self.delay_s <= 10.0):
            raise ValueError(f"StandinConfig.delay_s must be in [0, 10] s, got {self.delay_s!r}")
        if not (isinstance(self.brake_kd, (int, float)) and 0.0 <= self.brake_kd <= 100.0):
            raise ValueError(f"StandinConfig.brake_kd must be in [0, 100] N·m·s/rad, got {self.brake_kd!r}")
        if self.motors not in MOTORS:
            raise ValueError(f"StandinConfig.motors must be one of {list(MOTORS)}, got {self.motors!r}")
        if self.log_path is not None and not (isinstance(self.log_path, str) and self.log_path):
            raise ValueError(f"StandinConfig.log_path must be None or a file name, got {self.log_path!r}")


@dataclasses.dataclass
class StandinStats:
    """Counters of one stand-in run.

    Attributes:
      commands: valid LowCmds received. rejected: invalid datagrams received.
      replies: LowStates sent. dropped, delayed, corrupted: replies so affected.
      steps: physics steps taken. overruns: times physics fell more than 0.1 s behind the
        wall clock and skipped ahead.
    """

    commands: int = 0
    rejected: int = 0
    replies: int = 0
    dropped: int = 0
    delayed: int = 0
    corrupted: int = 0
    steps: int = 0
    overruns: int = 0


def motor_torques(
    cmd: dict[str, np.ndarray], q_m: np.ndarray, dq_m: np.ndarray, brake_kd: float, limits: np.ndarray
) -> np.ndarray:
    """The per-joint motor law of a Go1 motor, for the 12 leg motors (SDK order).

    Args:
      cmd: arrays [12] "mode", "q" (rad), "dq" (rad/s), "tau" (N·m), "kp", "kd".
      q_m, dq_m: [12] measured joint positions (rad) and velocities (rad/s).
      brake_kd: damping (N·m·s/rad) of motors whose mode is not servo.
      limits: [12] symmetric torque limits (N·m).
    Returns:
      [12] torques (N·m), clipped; 0 for a joint whose command has a NaN or Inf.
    """
    pos_on = np.abs(cmd["q"]) < POS_STOP_THRESHOLD
    vel_on = np.abs(cmd["dq"]) < VEL_STOP_THRESHOLD
    with np.errstate(invalid="ignore", over="ignore"):
        tau = (
            cmd["tau"]
            + np.where(pos_on, cmd["kp"] * (cmd["q"] - q_m), 0.0)
            + np.where(vel_on, cmd["kd"] * (cmd["dq"] - dq_m), 0.0)
        )
    tau = np.where(cmd["mode"] == MODE_SERVO, tau, -brake_kd * dq_m)
    # a NaN target reads as "not below the stop threshold"; treat any non-finite field as no torque
    finite = (
        np.isfinite(cmd["q"])
        & np.isfinite(cmd["dq"])
        & np.isfinite(cmd["tau"])
        & np.isfinite(cmd["kp"])
        & np.isfinite(cmd["kd"])
    )
    tau = np.where(finite & np.isfinite(tau), tau, 0.0)
    return np.clip(tau, -limits, limits)


def net_motor_torques(
    net: act.ActuatorNet, history: np.ndarray, cmd: dict[str, np.ndarray], q_m: np.ndarray, dq_m: np.ndarray,
    brake_kd: float, limits: np.ndarray, gains: tuple[float, float],
) -> tuple[np.ndarray, np.ndarray]:
    """A Go1 motor driver as the actuator network models it, for the 12 leg motors (SDK order).

    Args:
      net: the Go1 actuator network; history: its [4, 12] history (`egait.actuator.net_step`).
      cmd, q_m, dq_m, brake_kd, limits: as for `motor_torques`.
      gains: (Kp, Kd) the network was fitted to: only servo commands at these gains, with the
        position term on, are modeled by the network; the others get `motor_torques`.
    Returns:
      ([12] torques (N·m), clipped, the history for the next physics step).
    """
    law = motor_torques(cmd, q_m, dq_m, brake_kd, limits)
    finite = np.isfinite(cmd["q"]) & np.isfinite(cmd["dq"]) & np.isfinite(cmd["tau"])
    pos_on = finite & (np.abs(cmd["q"]) < POS_STOP_THRESHOLD)
    vel_on = finite & (np.abs(cmd["dq"]) < VEL_STOP_THRESHOLD)
    # the history sees a zero error where the position term is off, as the driver's loop would
    target = np.where(pos_on, cmd["q"], q_m)
    raw, history = act.net_step(np, net, history, target, q_m, dq_m)
    modeled = ((cmd["mode"] == MODE_SERVO) & pos_on & vel_on & np.isclose(cmd["kp"], gains[0])
               & np.isclose(cmd["kd"], gains[1]))
    with np.errstate(invalid="ignore", over="ignore"):
        tau = np.clip(raw + cmd["tau"] + cmd["kd"] * cmd["dq"], -limits, limits)
    return np.where(modeled, tau, law), history


class _Go1Sim:
    """The physics side: a Go1 MJCF model, the motor law and the sensor readout."""

    def __init__(self, robot: Robot, start_pose: str, brake_kd: float, motors: str = "pd"):
        self.model = mujoco.MjModel.from_xml_path(robot.mjcf_path)
        self.data = mujoco.MjData(self.model)
        self.brake_kd = brake_kd
        self.net = act.load_network(motors)  # None for "pd"
        self.net_gains = (robot.kp, robot.kd)  # the driver gains the network models
        self.net_history = act.init_history(np, NUM_LEG_MOTORS, np.float64)
        m = self.model
        sdk = JointMap.from_names(robot.joint_names)
        # index arrays in SDK order: which actuator, qpos and qvel entry belongs to each motor
        names = {m.joint(j).name: j for j in range(m.njnt)}
        joints = [names[robot.joint_names[sdk.model_of_sdk[i]]] for i in range(NUM_LEG_MOTORS)]
        self.qadr = np.array([m.jnt_qposadr[j] for j in joints])
        self.vadr = np.array([m.jnt_dofadr[j] for j in joints])
        act_of_joint = {int(m.actuator_trnid[a, 0]): a for a in range(m.nu)}
        if sorted(act_of_joint) != sorted(joints):
            raise ValueError(f"{robot.mjcf_path}: every leg joint needs exactly one actuator")
        self.act = np.array([act_of_joint[j] for j in joints])
        self.gear = m.actuator_gear[self.act, 0].copy()
        self.limits = np.asarray([robot.torque_limits[sdk.model_of_sdk[i]] for i in range(NUM_LEG_MOTORS)])
        self.trunk = m.body(robot.trunk_body).id
        self.feet = [m.geom(g).id for g in robot.foot_geoms]  # LEGS order = SDK foot order
        self._reset(start_pose)
        self.cmd = None  # latest command arrays, None until the first one
        self.tau = np.zeros(NUM_LEG_MOTORS)
        self._force = np.zeros(6)
        self._acc = np.zeros(6)

    def _reset(self, start_pose: str) -> None:
        m, d = self.model, self.data
        key = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "home")
        if key >= 0:
            mujoco.mj_resetDataKeyframe(m, d, key)
        else:
            mujoco.mj_resetData(m, d)
        if start_pose == "lying":
            d.qpos[self.qadr] = np.array(LYING_POSE * 4)
            mujoco.mj_kinematics(m, d)
            lowest = min(d.geom_xpos[g][2] - m.geom_size[g][0] for g in self.feet)
            d.qpos[2] -= lowest  # feet just touching the floor
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)

    def set_command(self, cmd: LowCmd) -> None:
        legs = slice(0, NUM_LEG_MOTORS)
        self.cmd = {
            "mode": cmd.mode[legs].astype(np.int64),
            "q": cmd.q[legs].astype(np.float64),
            "dq": cmd.dq[legs].astype(np.float64),
            "tau": cmd.tau[legs].astype(np.float64),
            "kp": cmd.kp[legs].astype(np.float64),
            "kd": cmd.kd[legs].astype(np.float64),
        }

    def step(self) -> None:
        """One physics step under the latest command."""
        d = self.data
        q_m, dq_m = d.qpos[self.qadr], d.qvel[self.vadr]
        if self.net is None:
            self.tau = motor_torques(self.cmd, q_m, dq_m, self.brake_kd, self.limits)
        else:
            self.tau, self.net_history = net_motor_torques(self.net, self.net_history, self.cmd, q_m, dq_m,
                                                           self.brake_kd, self.limits, self.net_gains)
        d.ctrl[self.act] = self.tau / self.gear
        mujoco.mj_step(self.model, d)

    def state(self) -> LowState:
        """The LowState a Go1 would report now."""
        m, d = self.model, self.data
        s = LowState.zeros()
        quat = d.qpos[3:7] / np.linalg.norm(d.qpos[3:7])
        s.quaternion = quat.astype(np.float32)
        s.rpy = quat_to_rpy(np, quat).astype(np.float32)
        s.gyroscope = d.qvel[3:6].astype(np.float32)  # free joint: angular velocity in the body frame
        # cacc holds the body acceleration minus gravity (MuJoCo starts the RNE recursion
        # at −g), i.e. what an accelerometer reads; XBODY + flg_local=1: in the trunk frame
        # (mjOBJ_BODY would use the inertial frame, rotated 90° on the Go1 trunk)
        mujoco.mj_rnePostConstraint(m, d)
        mujoco.mj_objectAcceleration(m, d, mujoco.mjtObj.mjOBJ_XBODY, self.trunk, self._acc, 1)
        s.accelerometer = self._acc[3:6].astype(np.float32)
        q = np.zeros(NUM_MOTORS, np.float32)
        dq = np.zeros(NUM_MOTORS, np.float32)
        tau = np.zeros(NUM_MOTORS, np.float32)
        q[:NUM_LEG_MOTORS] = d.qpos[self.qadr]
        dq[:NUM_LEG_MOTORS] = d.qvel[self.vadr]
        tau[:NUM_LEG_MOTORS] = self.tau
        s.q, s.dq, s.tau_est = q, dq, tau
        s.motor_mode = np.zeros(NUM_MOTORS, np.uint8)
        if self.cmd is not None:
            s.motor_mode[:NUM_LEG_MOTORS] = self.cmd["mode"]
        s.foot_force = self._foot_forces()
        s.foot_force_est = s.foot_force.copy()
        return s

    def _foot_forces(self) -> np.ndarray:
        """Normal contact force on each foot (N), int16, FR, FL, RR, RL."""
        m, d = self.model, self.data
        out = np.zeros(4)
        for i in range(d.ncon):
            c = d.contact[i]
            for k, g in enumerate(self.feet):
                if c.geom1 == g or c.geom2 == g:
                    mujoco.mj_contactForce(m, d, i, self._force)
                    out[k] += abs(self._force[0])  # contact frame: x is the normal
        return np.clip(np.round(out), 0, 32767).astype(np.int16)


class Standin:
    """The stand-in server. Use as a context manager, or `start()` / `stop()`, or
    `serve_forever()` from a script.

    Args:
      config: see StandinConfig.
      robot: the robot description (its MJCF, joint names, torque limits).
    """

    def __init__(self, config: StandinConfig = StandinConfig(), robot: Robot = GO1):
        self.config = config
        self.stats = StandinStats()
        self.last_command: LowCmd | None = None
        self.sim = _Go1Sim(robot, config.start_pose, config.brake_kd, config.motors)
        self._rng = np.random.default_rng(config.seed)
        self._delayed: list[tuple[float, int, bytes, tuple]] = []
        self._state_bytes = encode_low_state(self.sim.state())
        self._t_start = time.monotonic()  # the stand-in's clock (LowState.tick) counts from here
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._truth_log: TickLog | None = None
        self._truth = np.zeros((), GROUND_TRUTH_DTYPE)
        try:
            self._sock.bind((config.host, config.port))
            self._sock.setblocking(False)
            if config.log_path is not None:
                m = self.sim.model
                meta = {"what": "stand-in ground truth, one record per LowState reply", "mjcf": robot.mjcf_path,
                        "mass_kg": float(np.sum(m.body_mass)), "timestep_s": float(m.opt.timestep)}
                self._truth_log = TickLog(config.log_path, GROUND_TRUTH_DTYPE, meta)
        except BaseException:
            self._sock.close()
            raise

    @property
    def address(self) -> tuple[str, int]:
        """(host, port) the server is bound to."""
        return self._sock.getsockname()

    @property
    def port(self) -> int:
        return self.address[1]

    def start(self) -> "Standin":
        """Serves in a background thread."""
        self._thread = threading.Thread(target=self.serve_forever, name="egait-standin", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stops serving and closes the socket."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        self._sock.close()
        if self._truth_log is not None:
            self._truth_log.close()

    def __enter__(self) -> "Standin":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def serve_forever(self) -> None:
        """Serves until `stop()`: receive commands, reply, step physics on the wall clock."""
        dt = float(self.sim.model.opt.timestep)
        next_step: float | None = None  # physics is frozen until the first command
        while not self._stop.is_set():
            now = time.monotonic()
            wait = 0.05 if next_step is None else max(0.0, next_step - now)
            if self._delayed:
                wait = min(wait, max(0.0, self._delayed[0][0] - now))
            try:
                readable, _, _ = select.select([self._sock], [], [], wait)
            except (OSError, ValueError):
                return  # socket closed by stop()
            if readable:
                self._receive_all()
            now = time.monotonic()
            if next_step is None and self.sim.cmd is not None:
                next_step = now
            if next_step is not None:
                next_step = self._advance(now, next_step, dt)
            self._send_due(now)

    def _advance(self, now: float, next_step: float, dt: float) -> float:
        """Steps physics up to the wall clock; returns the time of the next step."""
        stepped = False
        while now >= next_step:
            self.sim.step()
            self.stats.steps += 1
            next_step += dt
            stepped = True
            if now - next_step > 0.1:  # far behind (process stalled): skip ahead, don't race
                self.stats.overruns += 1
                next_step = now + dt
        if stepped:
            self._state_bytes = encode_low_state(self.sim.state())
        return next_step

    def _receive_all(self) -> None:
        while True:
            try:
                data, addr = self._sock.recvfrom(4096)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            try:
                cmd = decode_low_cmd(data, accept_encrypted=self.config.accept_encrypted)
            except ProtocolError:
                self.stats.rejected += 1
                continue
            self.stats.commands += 1
            self.last_command = cmd
            self.sim.set_command(cmd)
            self._reply(addr)

    def _reply(self, addr) -> None:
        cfg, rng = self.config, self._rng
        if cfg.drop_fraction and rng.random() < cfg.drop_fraction:
            self.stats.dropped += 1
            return
        tick = int((time.monotonic() - self._t_start) * 1e6) & 0xFFFFFFFF
        data = with_tick(self._state_bytes, tick)
        if self._truth_log is not None:
            self._record_truth(tick)
        if cfg.corrupt_fraction and rng.random() < cfg.corrupt_fraction:
            data = self._corrupt(data)
            self.stats.corrupted += 1
        if cfg.delay_fraction and rng.random() < cfg.delay_fraction:
            heapq.heappush(self._delayed, (time.monotonic() + cfg.delay_s, self.stats.delayed, data, addr))
            self.stats.delayed += 1
            return
        self._sendto(data, addr)

    def _record_truth(self, tick: int) -> None:
        """The ground truth of the reply with `tick`: the physics state its LowState was
        built from (both change only in `_advance`, on this thread)."""
        d, rec = self.sim.data, self._truth
        rec["tick"], rec["sim_time"] = tick, d.time
        rec["base_pos"], rec["base_lin_vel"] = d.qpos[:3], d.qvel[:3]  # free joint: world frame
        self._truth_log.write(rec)

    def _corrupt(self, data: bytes) -> bytes:
        # bytes 2..799 and the CRC field: a flip there is always a CRC error (bytes 800..802
        # are outside the CRC's coverage, bytes 0..1 would be a head error instead)
        covered = list(range(2, LOW_STATE_LENGTH - 7)) + list(range(LOW_STATE_LENGTH - 4, LOW_STATE_LENGTH))
        raw = bytearray(data)
        raw[covered[int(self._rng.integers(len(covered)))]] ^= int(self._rng.integers(1, 256))
        return bytes(raw)

    def _send_due(self, now: float) -> None:
        while self._delayed and self._delayed[0][0] <= now:
            _, _, data, addr = heapq.heappop(self._delayed)
            self._sendto(data, addr)

    def _sendto(self, data: bytes, addr) -> None:
        try:
            self._sock.sendto(data, addr)
            self.stats.replies += 1
        except OSError:
            pass  # the client went away; the next command tells where to answer


# the command-line flag of each StandinConfig field, for its one-line errors
CLI_FLAGS = {
    "StandinConfig.port": "--port",
    "StandinConfig.drop_fraction": "--drop",
    "StandinConfig.delay_fraction": "--delay",
    "StandinConfig.delay_s": "--delay-s",
    "StandinConfig.corrupt_fraction": "--corrupt",
}


def main(argv: list[str] | None = None) -> int:
    """`python -m egait.hw.standin`: serve until Ctrl-C or SIGTERM. A bad value ends it with
    one line naming the flag, exit code 2."""
    from egait.cli import OneLineParser

    p = OneLineParser(
        prog="python -m egait.hw.standin",
        description="MuJoCo Go1 stand-in speaking the Unitree low-level UDP protocol.",
    )
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8007, help="UDP port (default 8007; 0 picks a free one)")
    p.add_argument("--start-pose", choices=START_POSES, default="home")
    p.add_argument("--motors", choices=MOTORS, default="go1_net",
                   help="the Go1 actuator network (default: what a real Go1's motors are modelled by, and what the "
                        "shipped policy trained on) or ideal PD")
    p.add_argument("--drop", type=float, default=0.0, help="fraction of replies dropped")
    p.add_argument("--delay", type=float, default=0.0, help="fraction of replies delayed")
    p.add_argument("--delay-s", type=float, default=0.02, help="delay of a delayed reply (s)")
    p.add_argument("--corrupt", type=float, default=0.0, help="fraction of replies corrupted")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--stats-every", type=float, default=0.0, help="print counters every N s (0: never)")
    args = p.parse_args(argv)
    if not (math.isfinite(args.stats_every) and args.stats_every >= 0):
        p.error(f"--stats-every: must be a finite number of seconds >= 0, got {args.stats_every}")
    try:
        config = StandinConfig(
            host=args.host,
            port=args.port,
            start_pose=args.start_pose,
            drop_fraction=args.drop,
            delay_fraction=args.delay,
            delay_s=args.delay_s,
            corrupt_fraction=args.corrupt,
            motors=args.motors,
            seed=args.seed,
        )
    except ValueError as e:  # "StandinConfig.drop_fraction must be …" as "--drop: must be …"
        field, _, allowed = str(e).partition(" ")
        p.error(f"{CLI_FLAGS.get(field, field)}: {allowed}")
    try:
        standin = Standin(config)
    except OSError as e:
        p.error(f"--host/--port: cannot bind {args.host}:{args.port} ({e.strerror or e})")
    host, port = standin.address
    print(f"egait stand-in listening on {host}:{port}", flush=True)
    signal.signal(signal.SIGTERM, lambda *_: standin._stop.set())
    if args.stats_every > 0:
        threading.Thread(target=_print_stats, args=(standin, args.stats_every), daemon=True).start()
    try:
        standin.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        standin.stop()
        print(f"egait stand-in stopped: {dataclasses.asdict(standin.stats)}", flush=True)
    return 0


def _print_stats(standin: Standin, every_s: float) -> None:
    while not standin._stop.wait(every_s):
        print(dataclasses.asdict(standin.stats), flush=True)


if __name__ == "__main__":
    sys.exit(main())
