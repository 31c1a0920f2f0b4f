"""Unitree Go1 low-level UDP protocol (legged_sdk v3.8.x), spoken directly.

What travels on the wire is not the C struct but the vendor library's packed ("refined")
form: a LowCmd is 614 bytes (client → robot) and a LowState 807 bytes (robot → client),
both little-endian, one per datagram, each closed by Unitree's CRC over the first
`(length >> 2) − 1` 32-bit words. In a LowCmd, `tau`, `Kp` and `Kd` travel as int16
`trunc(x · 256)`, `trunc(x · 32)` and `trunc(x · 16)`; `q` and `dq` stay float32. In a
LowState, `tauEst` is int16 / 256 and the battery cell voltages are bytes × 32 mV.

This module has both directions of both messages, so that the runner (encode LowCmd,
decode LowState) and the MuJoCo stand-in (decode LowCmd, encode LowState) share one
definition. Decoders raise only `ProtocolError`, and never accept a bad head, length or CRC.

Motor order on the wire is the SDK's: FR, FL, RR, RL legs, each (hip, thigh, calf), index
3·leg + joint; indices 12..19 exist in the message but not on a Go1. `JointMap` maps
between that order and a model's joint order by joint name.

Imports numpy and the standard library only.
"""

from __future__ import annotations

import array
import dataclasses
import struct
import sys
import zlib
from typing import Sequence

import numpy as np

HEAD = b"\xfe\xef"
HIGHLEVEL = 0xEE
LOWLEVEL = 0xFF
TRIGERLEVEL = 0xF0  # (sic) the SDK's spelling

LOW_CMD_LENGTH = 614
LOW_STATE_LENGTH = 807

POS_STOP_F = 2.146e9  # q = PosStopF switches the position term of the motor law off
VEL_STOP_F = 16000.0  # dq = VelStopF switches the velocity term off

MODE_SERVO = 0x0A  # FOC closed loop: the per-joint PD + feed-forward law
MODE_DAMPING = 0x00  # Unitree's own emergency reaction ("Damping" in comm.h)
MODE_OVERHEAT = 0x08  # reported in MotorState.mode

NUM_MOTORS = 20  # slots in the message
NUM_LEG_MOTORS = 12  # slots a Go1 uses (0..11)

TAU_SCALE = 256.0  # LowCmd.tau and LowState.tauEst: int16 = trunc(N·m · 256)
KP_SCALE = 32.0  # LowCmd.Kp: int16 = trunc(Kp · 32)
KD_SCALE = 16.0  # LowCmd.Kd: int16 = trunc(Kd · 16), resolution 0.0625
# the smallest gains the LowCmd carries as non-zero: a Kp below 1/32 or a Kd below 1/16
# truncates to 0 on the wire
MIN_KP = 1.0 / KP_SCALE  # 0.03125 N·m/rad
MIN_KD = 1.0 / KD_SCALE  # 0.0625 N·m·s/rad
CELL_VOL_SCALE = 32  # LowState.bms.cell_vol: byte · 32 = mV

CRC_POLY = 0x04C11DB7
CRC_XOR_KEY = 0xEDCAB9DE  # the "encrypted" CRC form: ror32(crc ^ key, 8)

LEGS = ("FR", "FL", "RR", "RL")
PARTS = ("hip", "thigh", "calf")
# SDK motor names (quadruped.h): FR_0 … RL_2, index 3·leg + part
SDK_MOTOR_NAMES = tuple(f"{leg}_{j}" for leg in LEGS for j in range(3))

# The 40-byte wirelessRemote block: u8 head[2]; u16 btn; f32 lx, rx, ry, L2, ly; u8 idle[16]
REMOTE_BUTTONS = (
    "R1", "L1", "start", "select", "R2", "L2", "F1", "F2",
    "A", "B", "X", "Y", "up", "right", "down", "left",
)  # fmt: skip


class ProtocolError(ValueError):
    """A datagram that is not a valid message.

    Attributes:
      kind: what was wrong: "type", "length", "head", "level" or "crc".
    """

    def __init__(self, kind: str, message: str):
        super().__init__(message)
        self.kind = kind


# Wire layouts as numpy structured dtypes (packed, no padding: offsets are those of the
# vendor library's refineCmd / refineState).
_CMD_MOTOR = np.dtype(
    [
        ("mode", "u1"),
        ("q", "<f4"),
        ("dq", "<f4"),
        ("tau", "<i2"),
        ("kp", "<i2"),
        ("kd", "<i2"),
        ("reserve", "<u4", (3,)),
    ]
)
_HEADER = [
    ("head", "u1", (2,)),
    ("level_flag", "u1"),
    ("frame_reserve", "u1"),
    ("sn", "<u4", (2,)),
    ("version", "<u4", (2,)),
    ("bandwidth", "<u2"),
]
LOW_CMD_DTYPE = np.dtype(
    _HEADER
    + [
        ("motor", _CMD_MOTOR, (NUM_MOTORS,)),
        ("bms_off", "u1"),
        ("bms_reserve", "u1", (3,)),
        ("wireless_remote", "u1", (40,)),
        ("reserve", "<u4"),
        ("crc", "<u4"),
    ]
)
_STATE_MOTOR = np.dtype(
    [
        ("mode", "u1"),
        ("q", "<f4"),
        ("dq", "<f4"),
        ("ddq", "<i2"),
        ("tau_est", "<i2"),
        ("q_raw", "<f4"),
        ("dq_raw", "<f4"),
        ("ddq_raw", "<i2"),
        ("temperature", "i1"),
        ("reserve", "<u4", (2,)),
    ]
)
_IMU = np.dtype(
    [
        ("quaternion", "<f4", (4,)),
        ("gyroscope", "<f4", (3,)),
        ("accelerometer", "<f4", (3,)),
        ("rpy", "<f4", (3,)),
        ("temperature", "i1"),
    ]
)
_BMS = np.dtype(
    [
        ("version_h", "u1"),
        ("version_l", "u1"),
        ("status", "u1"),
        ("soc", "u1"),
        ("current", "<i4"),
        ("cycle", "<u2"),
        ("bq_ntc", "i1", (2,)),
        ("mcu_ntc", "i1", (2,)),
        ("cell_vol", "u1", (10,)),
    ]
)
LOW_STATE_DTYPE = np.dtype(
    _HEADER
    + [
        ("imu", _IMU),
        ("motor", _STATE_MOTOR, (NUM_MOTORS,)),
        ("bms", _BMS),
        ("foot_force", "<i2", (4,)),
        ("foot_force_est", "<i2", (4,)),
        ("tick", "<u4"),
        ("wireless_remote", "u1", (40,)),
        ("reserve", "<u4"),
        ("crc", "<u4"),
    ]
)
assert LOW_CMD_DTYPE.itemsize == LOW_CMD_LENGTH and LOW_STATE_DTYPE.itemsize == LOW_STATE_LENGTH
_HEADER_STRUCT = struct.Struct("<2sBB2I2IH")
_CMD_TAIL_STRUCT = struct.Struct("<B3s40sII")
_IMU_STRUCT = struct.Struct("<13fb")
_STATE_TAIL_STRUCT = struct.Struct("<BBBBiH2b2b10B4h4hI40sII")  # bms … crc, from byte 715
assert _STATE_TAIL_STRUCT.size == LOW_STATE_LENGTH - 715


# CRC


_BITREV8 = bytes(int(f"{i:08b}"[::-1], 2) for i in range(256))
_WORD = "I" if array.array("I").itemsize == 4 else "L"


def _bitrev32(x: int) -> int:
    return int.from_bytes(x.to_bytes(4, "big").translate(_BITREV8), "little")


def crc32(data: bytes | bytearray | memoryview, nwords: int | None = None) -> int:
    """Unitree's CRC (legged_sdk `crc32`) of a message buffer.

    MSB-first CRC with polynomial 0x04C11DB7, init 0xFFFFFFFF, no reflection and no final
    XOR, fed with little-endian 32-bit words. Computed here through zlib (the reflected
    CRC-32 with the same polynomial) on the bit-reversed bytes of the big-endian words,
    which gives the same value at C speed.

    Args:
      data: the buffer.
      nwords: number of 32-bit words covered; default `(len(data) >> 2) − 1`, the SDK's
        coverage (LowCmd: bytes 0..607, LowState: bytes 0..799).
    Returns:
      the CRC as an unsigned 32-bit int.
    """
    n = (len(data) >> 2) - 1 if nwords is None else int(nwords)
    if n < 0 or 4 * n > len(data):
        raise ValueError(f"crc32 nwords must be in [0, {len(data) >> 2}], got {n}")
    words = array.array(_WORD, bytes(data[: 4 * n]))
    if sys.byteorder == "little":
        words.byteswap()  # to big-endian words: the MSB-first algorithm reads bit 31 first
    reflected = zlib.crc32(words.tobytes().translate(_BITREV8)) ^ 0xFFFFFFFF
    return _bitrev32(reflected)


def encrypt_crc(crc: int) -> int:
    """The "encrypted" CRC form (legged_sdk `encryptCRC`): ror32(crc ^ 0xEDCAB9DE, 8)."""
    v = (crc ^ CRC_XOR_KEY) & 0xFFFFFFFF
    return ((v >> 8) | (v << 24)) & 0xFFFFFFFF


def decrypt_crc(stored: int) -> int:
    """Inverse of `encrypt_crc`: rol32(stored, 8) ^ 0xEDCAB9DE."""
    v = ((stored << 8) | (stored >> 24)) & 0xFFFFFFFF
    return v ^ CRC_XOR_KEY


# Scaled int16 fields


def to_int16(x, scale: float) -> np.ndarray:
    """Float API value → int16 wire value, as the vendor library converts it.

    The library computes `(int)(x * scale)` in float32 (`cvttss2si`: truncation toward
    zero; NaN, ±Inf and values outside the int32 range give INT32_MIN) and stores the low
    16 bits, so values beyond ±32767/scale wrap around. The runner keeps its values in
    range; the wrap is reproduced so that the stand-in sees what a robot would.

    Args:
      x: value(s) in API units (N·m, N·m/rad, N·m·s/rad).
      scale: TAU_SCALE, KP_SCALE or KD_SCALE.
    Returns:
      int16 array, same shape as x.
    """
    y = np.asarray(x, dtype=np.float32) * np.float32(scale)
    if y.size and -32768.0 < y.min() and y.max() < 32768.0:  # the usual case (False with NaN)
        return y.astype(np.int16)  # float → int casts truncate toward zero
    with np.errstate(invalid="ignore"):
        ok = (y >= -(2.0**31)) & (y < 2.0**31)  # False for NaN
    i = np.where(ok, np.trunc(np.where(ok, y, 0.0)), -(2.0**31)).astype(np.int64)
    return (i & 0xFFFF).astype(np.uint16).view(np.int16)


def from_int16(v, scale: float) -> np.ndarray:
    """int16 wire value → float API value (float32), the inverse scaling of `to_int16`."""
    return (np.asarray(v, dtype=np.float32) / np.float32(scale)).astype(np.float32)


# Messages


def _f32(x, n: int, name: str) -> np.ndarray:
    a = np.array(x, dtype=np.float32).reshape(-1)
    if a.shape != (n,):
        raise ValueError(f"{name} must have {n} entries, got shape {np.shape(x)}")
    return a


@dataclasses.dataclass(eq=False)
class LowCmd:
    """A low-level command in API units (what `UNITREE_LEGGED_SDK::LowCmd` holds).

    Per motor arrays have NUM_MOTORS (20) entries, SDK order; only 0..11 drive a Go1.

    Attributes:
      mode: u8 motor mode (MODE_SERVO 0x0A, MODE_DAMPING 0x00).
      q: target position (rad); POS_STOP_F switches the position term off.
      dq: target velocity (rad/s); VEL_STOP_F switches the velocity term off.
      tau: feed-forward torque (N·m), resolution 1/256.
      kp: position gain (N·m/rad), resolution 1/32.
      kd: velocity gain (N·m·s/rad), resolution 1/16.
      level_flag, frame_reserve, sn, version, bandwidth, bms_off, bms_reserve,
      wireless_remote, reserve, motor_reserve: copied to the wire as they are.
    """

    mode: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    level_flag: int = LOWLEVEL
    frame_reserve: int = 0
    sn: tuple[int, int] = (0, 0)
    version: tuple[int, int] = (0, 0)
    bandwidth: int = 0
    bms_off: int = 0
    bms_reserve: bytes = b"\x00" * 3
    wireless_remote: bytes = b"\x00" * 40
    reserve: int = 0
    motor_reserve: np.ndarray | None = None  # [20, 3] u32, zeros when None

    @classmethod
    def init(cls) -> "LowCmd":
        """The command `UDP::InitCmdData` makes: all 20 motors mode 0x0A, q = PosStopF,
        dq = VelStopF, tau = Kp = Kd = 0 (no torque at all)."""
        return cls(
            mode=np.full(NUM_MOTORS, MODE_SERVO, np.uint8),
            q=np.full(NUM_MOTORS, POS_STOP_F, np.float32),
            dq=np.full(NUM_MOTORS, VEL_STOP_F, np.float32),
            tau=np.zeros(NUM_MOTORS, np.float32),
            kp=np.zeros(NUM_MOTORS, np.float32),
            kd=np.zeros(NUM_MOTORS, np.float32),
        )

    @classmethod
    def legs(cls, q, dq, kp, kd, tau=0.0, mode: int = MODE_SERVO) -> "LowCmd":
        """A command for the 12 leg motors (SDK order); motors 12..19 as InitCmdData.

        Args:
          q: [12] target positions (rad), or POS_STOP_F.
          dq: [12] target velocities (rad/s), or VEL_STOP_F.
          kp: [12] or scalar position gain (N·m/rad).
          kd: [12] or scalar velocity gain (N·m·s/rad).
          tau: [12] or scalar feed-forward torque (N·m).
          mode: motor mode of the 12 leg motors.
        """
        cmd = cls.init()
        n = NUM_LEG_MOTORS
        # slice assignment broadcasts a scalar and rejects a wrong length
        cmd.mode[:n] = mode
        cmd.q[:n] = q
        cmd.dq[:n] = dq
        cmd.kp[:n] = kp
        cmd.kd[:n] = kd
        cmd.tau[:n] = tau
        return cmd


def encode_low_cmd(cmd: LowCmd, encrypt: bool = False) -> bytes:
    """LowCmd → the 614-byte datagram (`refineCmd` + CRC).

    Args:
      cmd: the command in API units.
      encrypt: store the CRC in the "encrypted" form (free-dog's default); the vendor
        library sends it plain, which is the default here.
    Returns:
      614 bytes.
    """
    head = _HEADER_STRUCT.pack(HEAD, cmd.level_flag, cmd.frame_reserve, *cmd.sn, *cmd.version, cmd.bandwidth)
    m = np.zeros(NUM_MOTORS, _CMD_MOTOR)  # one structured block: field writes cost < 1 µs
    m["mode"] = np.asarray(cmd.mode, np.uint8)
    m["q"] = _f32(cmd.q, NUM_MOTORS, "LowCmd.q")
    m["dq"] = _f32(cmd.dq, NUM_MOTORS, "LowCmd.dq")
    m["tau"] = to_int16(_f32(cmd.tau, NUM_MOTORS, "LowCmd.tau"), TAU_SCALE)
    m["kp"] = to_int16(_f32(cmd.kp, NUM_MOTORS, "LowCmd.kp"), KP_SCALE)
    m["kd"] = to_int16(_f32(cmd.kd, NUM_MOTORS, "LowCmd.kd"), KD_SCALE)
    if cmd.motor_reserve is not None:
        m["reserve"] = cmd.motor_reserve
    tail = _CMD_TAIL_STRUCT.pack(cmd.bms_off, bytes(cmd.bms_reserve), bytes(cmd.wireless_remote), cmd.reserve, 0)
    return _seal(bytearray(head + m.tobytes() + tail), encrypt)


class LegTargetEncoder:
    """Encodes LowCmds that differ only in the 12 leg position targets (the runner's hot
    path): everything else is packed once, so each `encode` only writes q and the CRC.

    Args:
      base: the command whose every other field is kept (e.g. `LowCmd.legs(q0, 0, kp, kd)`).
      encrypt: store the CRC in the encrypted form.
    """

    def __init__(self, base: LowCmd, encrypt: bool = False):
        full = encode_low_cmd(base, encrypt)
        self._encrypt = encrypt
        self._prefix = full[:22]
        self._motors = np.frombuffer(full[22:562], _CMD_MOTOR).copy()
        self._tail = full[562:]

    def encode(self, q_legs) -> bytes:
        """[12] leg targets (rad, SDK order) → the 614-byte datagram."""
        m = self._motors.copy()
        m["q"][:NUM_LEG_MOTORS] = q_legs
        return _seal(bytearray(self._prefix + m.tobytes() + self._tail), self._encrypt)


def _seal(raw: bytearray, encrypt: bool) -> bytes:
    """Writes the CRC into the last 4 bytes."""
    crc = crc32(raw)
    raw[-4:] = (encrypt_crc(crc) if encrypt else crc).to_bytes(4, "little")
    return bytes(raw)


def _check(data, length: int, what: str, encrypted: str) -> memoryview:
    """Type, length, head and CRC checks shared by both decoders → a byte view of the datagram.

    encrypted: "never" (plain CRC only), "allow" (either form) or "level" (the rule of
    the vendor client: encrypted exactly when levelFlag is HIGHLEVEL).
    """
    try:
        view = memoryview(data).cast("B")
    except TypeError:
        raise ProtocolError("type", f"{what} must be bytes-like, got {type(data).__name__}") from None
    if view.nbytes != length:
        raise ProtocolError("length", f"{what} must be {length} bytes, got {view.nbytes}")
    if view[0] != HEAD[0] or view[1] != HEAD[1]:
        raise ProtocolError("head", f"{what} head must be FE EF, got {bytes(view[:2]).hex(' ').upper()}")
    stored = int.from_bytes(view[-4:], "little")
    crc = crc32(view)
    if encrypted == "never":
        ok = stored == crc
    elif encrypted == "allow":
        ok = stored == crc or decrypt_crc(stored) == crc
    else:
        ok = (decrypt_crc(stored) if view[2] == HIGHLEVEL else stored) == crc
    if not ok:
        raise ProtocolError("crc", f"{what} CRC mismatch: stored {stored:08X}, computed {crc:08X}")
    return view


def decode_low_cmd(data: bytes | bytearray | memoryview, accept_encrypted: bool = True) -> LowCmd:
    """The 614-byte datagram → LowCmd (the robot side; used by the stand-in).

    Args:
      data: one datagram.
      accept_encrypted: also accept the encrypted CRC form (free-dog sends it).
    Returns:
      the command in API units (tau, kp, kd scaled back from int16).
    Raises:
      ProtocolError: wrong type, length, head, levelFlag (must be LOWLEVEL 0xFF) or CRC.
    """
    rec = np.frombuffer(
        _check(data, LOW_CMD_LENGTH, "LowCmd", "allow" if accept_encrypted else "never"), LOW_CMD_DTYPE
    )[0]
    if rec["level_flag"] != LOWLEVEL:
        raise ProtocolError("level", f"LowCmd levelFlag must be 0xFF, got 0x{int(rec['level_flag']):02X}")
    m = rec["motor"]
    return LowCmd(
        mode=m["mode"].copy(),
        q=m["q"].astype(np.float32),
        dq=m["dq"].astype(np.float32),
        tau=from_int16(m["tau"], TAU_SCALE),
        kp=from_int16(m["kp"], KP_SCALE),
        kd=from_int16(m["kd"], KD_SCALE),
        level_flag=int(rec["level_flag"]),
        frame_reserve=int(rec["frame_reserve"]),
        sn=tuple(int(v) for v in rec["sn"]),
        version=tuple(int(v) for v in rec["version"]),
        bandwidth=int(rec["bandwidth"]),
        bms_off=int(rec["bms_off"]),
        bms_reserve=rec["bms_reserve"].tobytes(),
        wireless_remote=rec["wireless_remote"].tobytes(),
        reserve=int(rec["reserve"]),
        motor_reserve=m["reserve"].astype(np.uint32),
    )


@dataclasses.dataclass(eq=False)
class LowState:
    """A low-level state in API units (what `UNITREE_LEGGED_SDK::LowState` holds).

    Per motor arrays have NUM_MOTORS (20) entries in SDK order (0..11 are the legs).

    Attributes:
      quaternion: [4] IMU orientation (w, x, y, z).
      gyroscope: [3] body angular velocity (rad/s).
      accelerometer: [3] body specific force (m/s², ≈ (0, 0, 9.81) at rest).
      rpy: [3] roll, pitch, yaw (rad).
      imu_temperature: °C.
      motor_mode: [20] u8.
      q, dq, ddq: [20] rad, rad/s, rad/s².
      tau_est: [20] estimated torque (N·m), resolution 1/256.
      q_raw, dq_raw, ddq_raw: [20] reserved raw values.
      motor_temperature: [20] °C.
      foot_force, foot_force_est: [4] int16 foot sensors (FR, FL, RR, RL).
      tick: u32 robot clock (ms on v3.8.6 firmware).
      wireless_remote: the 40 remote bytes (see `decode_remote`).
      bms_*: battery; bms_cell_vol in mV.
      level_flag, frame_reserve, sn, version, bandwidth, reserve, motor_reserve: as on the wire.
    """

    quaternion: np.ndarray
    gyroscope: np.ndarray
    accelerometer: np.ndarray
    rpy: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tau_est: np.ndarray
    foot_force: np.ndarray
    tick: int = 0
    imu_temperature: int = 0
    motor_mode: np.ndarray | None = None
    ddq: np.ndarray | None = None
    q_raw: np.ndarray | None = None
    dq_raw: np.ndarray | None = None
    ddq_raw: np.ndarray | None = None
    motor_temperature: np.ndarray | None = None
    motor_reserve: np.ndarray | None = None
    foot_force_est: np.ndarray | None = None
    wireless_remote: bytes = b"\x00" * 40
    bms_version: tuple[int, int] = (0, 0)
    bms_status: int = 0
    bms_soc: int = 0
    bms_current: int = 0
    bms_cycle: int = 0
    bms_bq_ntc: tuple[int, int] = (0, 0)
    bms_mcu_ntc: tuple[int, int] = (0, 0)
    bms_cell_vol: tuple[int, ...] = (0,) * 10
    level_flag: int = LOWLEVEL
    frame_reserve: int = 0
    sn: tuple[int, int] = (0, 0)
    version: tuple[int, int] = (0, 0)
    bandwidth: int = 0
    reserve: int = 0

    @classmethod
    def zeros(cls) -> "LowState":
        """A state at rest: identity orientation, all joints 0, nothing measured."""
        z = lambda n: np.zeros(n, np.float32)  # noqa: E731
        return cls(
            quaternion=np.array([1, 0, 0, 0], np.float32),
            gyroscope=z(3),
            accelerometer=z(3),
            rpy=z(3),
            q=z(NUM_MOTORS),
            dq=z(NUM_MOTORS),
            tau_est=z(NUM_MOTORS),
            foot_force=np.zeros(4, np.int16),
        )


def encode_low_state(state: LowState) -> bytes:
    """LowState → the 807-byte datagram (the robot side; used by the stand-in).

    tauEst is stored as int16 trunc(τ · 256) and cell voltages as mV // 32, with a plain
    CRC (what the vendor client accepts for levelFlag ≠ 0xEE).
    """
    buf = np.zeros((), LOW_STATE_DTYPE)
    buf["head"] = np.frombuffer(HEAD, np.uint8)
    buf["level_flag"] = state.level_flag
    buf["frame_reserve"] = state.frame_reserve
    buf["sn"] = state.sn
    buf["version"] = state.version
    buf["bandwidth"] = state.bandwidth
    imu = buf["imu"]
    imu["quaternion"] = _f32(state.quaternion, 4, "LowState.quaternion")
    imu["gyroscope"] = _f32(state.gyroscope, 3, "LowState.gyroscope")
    imu["accelerometer"] = _f32(state.accelerometer, 3, "LowState.accelerometer")
    imu["rpy"] = _f32(state.rpy, 3, "LowState.rpy")
    imu["temperature"] = state.imu_temperature
    m = buf["motor"]
    m["q"] = _f32(state.q, NUM_MOTORS, "LowState.q")
    m["dq"] = _f32(state.dq, NUM_MOTORS, "LowState.dq")
    m["tau_est"] = to_int16(_f32(state.tau_est, NUM_MOTORS, "LowState.tau_est"), TAU_SCALE)
    for field, value in (
        ("mode", state.motor_mode),
        ("ddq", state.ddq),
        ("q_raw", state.q_raw),
        ("dq_raw", state.dq_raw),
        ("ddq_raw", state.ddq_raw),
        ("temperature", state.motor_temperature),
        ("reserve", state.motor_reserve),
    ):
        if value is not None:
            m[field] = value
    bms = buf["bms"]
    bms["version_h"], bms["version_l"] = state.bms_version
    bms["status"] = state.bms_status
    bms["soc"] = state.bms_soc
    bms["current"] = state.bms_current
    bms["cycle"] = state.bms_cycle
    bms["bq_ntc"] = state.bms_bq_ntc
    bms["mcu_ntc"] = state.bms_mcu_ntc
    bms["cell_vol"] = np.asarray(state.bms_cell_vol, np.int64) // CELL_VOL_SCALE
    buf["foot_force"] = np.asarray(state.foot_force, np.int16)
    if state.foot_force_est is not None:
        buf["foot_force_est"] = np.asarray(state.foot_force_est, np.int16)
    buf["tick"] = int(state.tick) & 0xFFFFFFFF
    buf["wireless_remote"] = np.frombuffer(bytes(state.wireless_remote), np.uint8)
    buf["reserve"] = state.reserve
    return _seal(bytearray(buf.tobytes()), encrypt=False)


_TICK_OFFSET = 755  # LowState.tick in the 807-byte datagram


def with_tick(datagram: bytes, tick: int) -> bytes:
    """A LowState datagram with its `tick` (u32) replaced and its CRC sealed again (the
    robot side: a reply stamped with the clock of the moment it is sent)."""
    raw = bytearray(datagram)
    raw[_TICK_OFFSET : _TICK_OFFSET + 4] = (int(tick) & 0xFFFFFFFF).to_bytes(4, "little")
    return _seal(raw, encrypt=False)


def tick_is_older(tick: int, newest: int) -> bool:
    """True when LowState tick `tick` is older than `newest` (u32 robot clock).

    The clock wraps (after 49.7 days in ms, 71.6 minutes in µs on firmware that counts
    µs), so ticks compare modulo 2³²: `tick` is older when it lies less than half the
    range behind `newest`. An equal tick is not older (a robot that does not fill the field
    reports 0 throughout).
    """
    behind = (int(newest) - int(tick)) & 0xFFFFFFFF
    return 0 < behind < 0x80000000


def decode_low_state(data: bytes | bytearray | memoryview) -> LowState:
    """The 807-byte datagram → LowState (the client side; used by the runner).

    CRC rule of the vendor client (`UDP::Recv`): plain CRC, except that a levelFlag of
    0xEE (HIGHLEVEL) requires the encrypted form. levelFlag is otherwise not checked.

    Raises:
      ProtocolError: wrong type, length, head or CRC; nothing else.
    """
    view = _check(data, LOW_STATE_LENGTH, "LowState", "level")
    # struct for the scalar fields, one numpy view for the 20 motor records: ~4x faster
    # than reading each field of a structured record
    h = _HEADER_STRUCT.unpack_from(view, 0)
    imu = _IMU_STRUCT.unpack_from(view, 22)
    t = _STATE_TAIL_STRUCT.unpack_from(view, 715)
    m = np.frombuffer(view, _STATE_MOTOR, count=NUM_MOTORS, offset=75)
    f4 = np.float32
    return LowState(
        quaternion=np.array(imu[0:4], f4),
        gyroscope=np.array(imu[4:7], f4),
        accelerometer=np.array(imu[7:10], f4),
        rpy=np.array(imu[10:13], f4),
        imu_temperature=imu[13],
        q=m["q"].astype(f4),
        dq=m["dq"].astype(f4),
        tau_est=from_int16(m["tau_est"], TAU_SCALE),
        foot_force=np.array(t[20:24], np.int16),
        foot_force_est=np.array(t[24:28], np.int16),
        tick=t[28],
        motor_mode=m["mode"].copy(),
        ddq=m["ddq"].astype(f4),
        q_raw=m["q_raw"].astype(f4),
        dq_raw=m["dq_raw"].astype(f4),
        ddq_raw=m["ddq_raw"].astype(f4),
        motor_temperature=m["temperature"].copy(),
        motor_reserve=m["reserve"].copy(),
        wireless_remote=t[29],
        bms_version=(t[0], t[1]),
        bms_status=t[2],
        bms_soc=t[3],
        bms_current=t[4],
        bms_cycle=t[5],
        bms_bq_ntc=t[6:8],
        bms_mcu_ntc=t[8:10],
        bms_cell_vol=tuple(v * CELL_VOL_SCALE for v in t[10:20]),
        level_flag=h[1],
        frame_reserve=h[2],
        sn=h[3:5],
        version=h[5:7],
        bandwidth=h[7],
        reserve=t[30],
    )


# Remote control


_REMOTE_DTYPE = np.dtype(
    [
        ("head", "u1", (2,)),
        ("btn", "<u2"),
        ("lx", "<f4"),
        ("rx", "<f4"),
        ("ry", "<f4"),
        ("l2", "<f4"),
        ("ly", "<f4"),
        ("idle", "u1", (16,)),
    ]
)
assert _REMOTE_DTYPE.itemsize == 40


@dataclasses.dataclass(frozen=True)
class Remote:
    """The wireless remote as LowState reports it.

    Attributes:
      buttons: u16 bit field, bit i = REMOTE_BUTTONS[i].
      lx, rx, ry, l2, ly: stick and trigger axes, nominally in [−1, 1].
    """

    buttons: int = 0
    lx: float = 0.0
    rx: float = 0.0
    ry: float = 0.0
    l2: float = 0.0
    ly: float = 0.0

    def pressed(self, *names: str) -> bool:
        """True when every named button (see REMOTE_BUTTONS) is held."""
        return all(self.buttons & button_mask(n) for n in names)


def button_mask(name: str) -> int:
    """Bit of the named button in `Remote.buttons` (names: REMOTE_BUTTONS)."""
    try:
        return 1 << REMOTE_BUTTONS.index(name)
    except ValueError:
        raise ValueError(f"button must be one of {REMOTE_BUTTONS}, got {name!r}") from None


def decode_remote(data: bytes) -> Remote:
    """The 40-byte wirelessRemote block → Remote (non-finite axes read as 0)."""
    if len(data) != 40:
        raise ProtocolError("length", f"wirelessRemote must be 40 bytes, got {len(data)}")
    r = np.frombuffer(bytes(data), _REMOTE_DTYPE)[0]
    axes = np.nan_to_num(
        np.array([r["lx"], r["rx"], r["ry"], r["l2"], r["ly"]], np.float64), nan=0.0, posinf=0.0, neginf=0.0
    )
    return Remote(int(r["btn"]), *(float(a) for a in axes))


def encode_remote(remote: Remote) -> bytes:
    """Remote → the 40-byte wirelessRemote block (for tests and the stand-in)."""
    r = np.zeros((), _REMOTE_DTYPE)
    r["btn"] = remote.buttons
    for name in ("lx", "rx", "ry", "l2", "ly"):
        r[name] = getattr(remote, name)
    return r.tobytes()


# Joint order


def _sdk_index(name: str) -> int:
    """SDK motor index of a joint name such as "FR_hip_joint", "FL_thigh", "RR_2" or "RL_calf"."""
    parts = name.replace("-", "_").split("_")
    if len(parts) < 2 or parts[0].upper() not in LEGS:
        raise ValueError(f"joint name must start with a leg {LEGS}, got {name!r}")
    leg = LEGS.index(parts[0].upper())
    part = parts[1].lower()
    aliases = {"hip": 0, "abduction": 0, "abad": 0, "0": 0, "thigh": 1, "1": 1, "calf": 2, "knee": 2, "2": 2}
    if part not in aliases:
        raise ValueError(f"joint name {name!r} names no hip/thigh/calf part")
    return 3 * leg + aliases[part]


@dataclasses.dataclass(frozen=True)
class JointMap:
    """Maps per-joint arrays between a model's joint order and the SDK motor order.

    Attributes:
      sdk_of_model: [12] SDK index of each model joint.
      model_of_sdk: [12] model index of each SDK motor.
    """

    sdk_of_model: tuple[int, ...]
    model_of_sdk: tuple[int, ...]

    @classmethod
    def from_names(cls, joint_names: Sequence[str]) -> "JointMap":
        """From the model's 12 joint names (e.g. `Robot.joint_names`, the ONNX metadata)."""
        sdk = [_sdk_index(n) for n in joint_names]
        if sorted(sdk) != list(range(NUM_LEG_MOTORS)):
            raise ValueError(f"joint names must name each of the 12 Go1 motors once, got {list(joint_names)}")
        inverse = [0] * NUM_LEG_MOTORS
        for model_i, sdk_i in enumerate(sdk):
            inverse[sdk_i] = model_i
        return cls(tuple(sdk), tuple(inverse))

    @property
    def is_identity(self) -> bool:
        return self.sdk_of_model == tuple(range(NUM_LEG_MOTORS))

    def to_model(self, sdk_values) -> np.ndarray:
        """[..., ≥12] SDK-order values (extra slots ignored) → [..., 12] model order."""
        return np.asarray(sdk_values)[..., list(self.sdk_of_model)]

    def to_sdk(self, model_values) -> np.ndarray:
        """[..., 12] model-order values → [..., 12] SDK order."""
        return np.asarray(model_values)[..., list(self.model_of_sdk)]
