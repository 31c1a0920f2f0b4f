"""Go1 low-level protocol: known-answer vectors, layout, CRC, scaling, joint order, fuzzing."""

import hashlib
import struct
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from egait.hw.protocol import (
    LOW_CMD_DTYPE,
    LOW_CMD_LENGTH,
    LOW_STATE_DTYPE,
    LOW_STATE_LENGTH,
    MODE_SERVO,
    POS_STOP_F,
    VEL_STOP_F,
    JointMap,
    LegTargetEncoder,
    LowCmd,
    LowState,
    ProtocolError,
    Remote,
    button_mask,
    crc32,
    decode_low_cmd,
    decode_low_state,
    decode_remote,
    decrypt_crc,
    encode_low_cmd,
    encode_low_state,
    encode_remote,
    encrypt_crc,
    from_int16,
    tick_is_older,
    to_int16,
)
from egait.robots import GO1

# the spec's format strings, validated against the vendor library
CMD_FORMAT = "<2sBB2I2IH" + "BffhhhIII" * 20 + "B3s40sII"
STATE_FORMAT = "<2sBB2I2IH" + "13fb" + "Bffhhffhb2I" * 20 + "BBBBiH2b2b10B" + "4h4hI40sII"


def reference_crc32(data: bytes) -> int:
    """The vendor's crc32 exactly as disassembled: bit loop over little-endian words."""
    crc = 0xFFFFFFFF
    for (w,) in struct.iter_unpack("<I", data[: 4 * ((len(data) >> 2) - 1)]):
        for b in range(31, -1, -1):
            top = crc & 0x80000000
            crc = (crc << 1) & 0xFFFFFFFF
            if top:
                crc ^= 0x04C11DB7
            if (w >> b) & 1:
                crc ^= 0x04C11DB7
    return crc


def crc32_mpeg2(data: bytes) -> int:
    """CRC-32/MPEG-2 (MSB-first, init 0xFFFFFFFF, no xorout), byte at a time."""
    crc = 0xFFFFFFFF
    for byte in data:
        crc ^= byte << 24
        for _ in range(8):
            crc = ((crc << 1) ^ 0x04C11DB7) & 0xFFFFFFFF if crc & 0x80000000 else (crc << 1) & 0xFFFFFFFF
    return crc


def random_state(rng) -> LowState:
    s = LowState.zeros()
    s.quaternion = rng.normal(size=4).astype(np.float32)
    s.gyroscope, s.accelerometer, s.rpy = (rng.normal(size=3).astype(np.float32) for _ in range(3))
    s.q, s.dq = rng.normal(size=20).astype(np.float32), rng.normal(size=20).astype(np.float32)
    s.tau_est = (rng.integers(-30000, 30000, 20) / 256).astype(np.float32)
    s.foot_force = rng.integers(-1000, 1000, 4).astype(np.int16)
    s.foot_force_est = rng.integers(-1000, 1000, 4).astype(np.int16)
    s.tick = int(rng.integers(0, 2**32))
    s.motor_mode = rng.integers(0, 256, 20).astype(np.uint8)
    s.motor_temperature = rng.integers(-128, 128, 20).astype(np.int8)
    s.ddq = rng.integers(-1000, 1000, 20).astype(np.float32)
    s.wireless_remote = rng.bytes(40)
    s.bms_cell_vol = tuple(int(v) * 32 for v in rng.integers(0, 256, 10))
    s.bms_current = int(rng.integers(-(2**31), 2**31))
    s.sn, s.version = (1, 2), (3, 4)
    return s


# Known-answer vectors of the specification (produced by the vendor library)


def test_init_cmd_known_answer():
    b = encode_low_cmd(LowCmd.init())
    assert len(b) == LOW_CMD_LENGTH == 614
    assert int.from_bytes(b[610:614], "little") == 0x347FF0E2
    assert hashlib.sha256(b).hexdigest() == "78e8b715423939eb82fbc9f7cef1ed183bceaf60d0c99b2e0f98431d48a7a39b"
    first49 = "feefff00" + "00" * 18 + "0a" + "b9d2ff4e" + "00007a46" + "0000" * 3 + "00" * 12
    assert b[:49].hex() == first49


def test_damping_with_zero_q_known_answer():
    cmd = LowCmd.init()
    cmd.q[:12], cmd.dq[:12], cmd.kp[:12], cmd.kd[:12], cmd.tau[:12] = 0, 0, 0, 3, 0
    b = encode_low_cmd(cmd)
    assert int.from_bytes(b[610:614], "little") == 0x87808F18
    assert b[22:49].hex() == "0a" + "00000000" * 2 + "0000" + "0000" + "3000" + "00" * 12


def test_crc_known_answers():
    assert crc32(bytes(614)) == 0xE7CD1C3B
    assert encrypt_crc(0x12345678) == 0xA6FFFEEF
    assert decrypt_crc(0xA6FFFEEF) == 0x12345678


@pytest.mark.parametrize(
    "value, scale, wire, back",
    [
        (20.0, 32, 640, 20.0),
        (20.3, 32, 649, 20.28125),
        (0.5, 16, 8, 0.5),
        (0.6, 16, 9, 0.5625),
        (-1.0, 256, -256, -1.0),
        (0.65, 256, 166, 0.6484375),
    ],
)
def test_scaling_examples(value, scale, wire, back):
    assert int(to_int16(value, scale)) == wire
    assert float(from_int16(wire, scale)) == back


def test_scaling_truncates_toward_zero_and_wraps_like_the_library():
    assert to_int16([0.99 / 256, -0.99 / 256], 256).tolist() == [0, 0]
    assert to_int16([-1.5 / 256], 256).tolist() == [-1]
    # beyond ±128 N·m the library keeps the low 16 bits of the int32: 200·256 = 51200 → −14336
    assert to_int16([200.0], 256).tolist() == [51200 - 65536]
    # cvttss2si gives INT32_MIN (low 16 bits 0) for NaN, ±Inf and |x| ≥ 2^31
    assert to_int16([np.nan, np.inf, -np.inf, 1e10], 256).tolist() == [0, 0, 0, 0]


# Layout


def test_layout_matches_spec_offsets_and_format_strings():
    assert struct.calcsize(CMD_FORMAT) == LOW_CMD_DTYPE.itemsize == 614
    assert struct.calcsize(STATE_FORMAT) == LOW_STATE_DTYPE.itemsize == 807
    cmd_offsets = {k: v[1] for k, v in LOW_CMD_DTYPE.fields.items()}
    assert cmd_offsets == {
        "head": 0, "level_flag": 2, "frame_reserve": 3, "sn": 4, "version": 12, "bandwidth": 20,
        "motor": 22, "bms_off": 562, "bms_reserve": 563, "wireless_remote": 566, "reserve": 606, "crc": 610,
    }  # fmt: skip
    assert LOW_CMD_DTYPE["motor"].base.itemsize == 27
    state_offsets = {k: v[1] for k, v in LOW_STATE_DTYPE.fields.items()}
    assert state_offsets == {
        "head": 0, "level_flag": 2, "frame_reserve": 3, "sn": 4, "version": 12, "bandwidth": 20, "imu": 22,
        "motor": 75, "bms": 715, "foot_force": 739, "foot_force_est": 747, "tick": 755,
        "wireless_remote": 759, "reserve": 799, "crc": 803,
    }  # fmt: skip
    assert LOW_STATE_DTYPE["motor"].base.itemsize == 32


def test_encode_low_cmd_matches_struct_packing():
    rng = np.random.default_rng(1)
    for _ in range(20):
        cmd = LowCmd.init()
        cmd.mode = rng.integers(0, 256, 20).astype(np.uint8)
        cmd.q, cmd.dq = rng.normal(size=20).astype(np.float32), rng.normal(size=20).astype(np.float32)
        cmd.tau, cmd.kp, cmd.kd = (rng.uniform(-60, 60, 20).astype(np.float32) for _ in range(3))
        cmd.sn, cmd.version, cmd.bandwidth = (5, 6), (7, 8), 0xC03A
        cmd.wireless_remote = rng.bytes(40)
        args = [b"\xfe\xef", 0xFF, 0, 5, 6, 7, 8, 0xC03A]
        for i in range(20):
            args += [int(cmd.mode[i]), float(cmd.q[i]), float(cmd.dq[i])]
            args += [int(np.float32(cmd.tau[i]) * np.float32(256)), int(np.float32(cmd.kp[i]) * np.float32(32))]
            args += [int(np.float32(cmd.kd[i]) * np.float32(16)), 0, 0, 0]
        args += [0, b"\x00" * 3, cmd.wireless_remote, 0, 0]
        expected = bytearray(struct.pack(CMD_FORMAT, *args))
        expected[-4:] = crc32(expected).to_bytes(4, "little")
        assert encode_low_cmd(cmd) == bytes(expected)


def test_decode_low_state_matches_struct_unpacking():
    rng = np.random.default_rng(2)
    for _ in range(20):
        s = random_state(rng)
        data = encode_low_state(s)
        v = struct.unpack(STATE_FORMAT, data)
        assert v[0] == b"\xfe\xef" and v[1] == 0xFF
        imu = v[8:22]
        d = decode_low_state(data)
        np.testing.assert_array_equal(d.quaternion, imu[0:4])
        np.testing.assert_array_equal(d.gyroscope, imu[4:7])
        np.testing.assert_array_equal(d.accelerometer, imu[7:10])
        np.testing.assert_array_equal(d.rpy, imu[10:13])
        motors = np.array(v[22 : 22 + 11 * 20], dtype=object).reshape(20, 11)
        np.testing.assert_array_equal(d.motor_mode, motors[:, 0].astype(int))
        np.testing.assert_array_equal(d.q, motors[:, 1].astype(np.float32))
        np.testing.assert_array_equal(d.dq, motors[:, 2].astype(np.float32))
        np.testing.assert_array_equal(d.tau_est, motors[:, 4].astype(np.float32) / 256)
        np.testing.assert_array_equal(d.motor_temperature, motors[:, 8].astype(int))
        rest = v[22 + 220 :]
        cell = rest[10:20]
        assert d.bms_cell_vol == tuple(c * 32 for c in cell)
        assert d.bms_current == rest[4]
        np.testing.assert_array_equal(d.foot_force, rest[20:24])
        np.testing.assert_array_equal(d.foot_force_est, rest[24:28])
        assert d.tick == rest[28] == s.tick
        assert d.wireless_remote == rest[29] == s.wireless_remote
        assert d.sn == (1, 2) and d.version == (3, 4)


def test_round_trips():
    rng = np.random.default_rng(3)
    cmd = LowCmd.init()
    cmd.q, cmd.dq = rng.normal(size=20).astype(np.float32), rng.normal(size=20).astype(np.float32)
    cmd.tau = (rng.integers(-3000, 3000, 20) / 256).astype(np.float32)
    cmd.kp = (rng.integers(0, 3000, 20) / 32).astype(np.float32)
    cmd.kd = (rng.integers(0, 300, 20) / 16).astype(np.float32)
    back = decode_low_cmd(encode_low_cmd(cmd))
    for f in ("mode", "q", "dq", "tau", "kp", "kd"):
        np.testing.assert_array_equal(getattr(back, f), getattr(cmd, f))
    assert encode_low_cmd(back) == encode_low_cmd(cmd)
    s = random_state(rng)
    d = decode_low_state(encode_low_state(s))
    for f in ("quaternion", "gyroscope", "accelerometer", "rpy", "q", "dq", "tau_est", "foot_force"):
        np.testing.assert_array_equal(getattr(d, f), getattr(s, f))
    assert encode_low_state(d) == encode_low_state(s)


def test_leg_target_encoder_matches_full_encoder():
    rng = np.random.default_rng(4)
    base = LowCmd.legs(np.zeros(12), 0.0, 20.0, 0.5)
    for encrypt in (False, True):
        enc = LegTargetEncoder(base, encrypt)
        for _ in range(10):
            q = rng.normal(size=12).astype(np.float32)
            assert enc.encode(q) == encode_low_cmd(LowCmd.legs(q, 0.0, 20.0, 0.5), encrypt)


# CRC


@pytest.mark.parametrize("length", [614, 807, 129, 1087, 8, 4])
def test_crc_equals_vendor_bit_loop_and_mpeg2_of_swapped_words(length):
    rng = np.random.default_rng(length)
    for _ in range(3):
        data = rng.bytes(length)
        n = (length >> 2) - 1
        swapped = b"".join(data[4 * i : 4 * i + 4][::-1] for i in range(n))
        assert crc32(data) == reference_crc32(data) == crc32_mpeg2(swapped)


def test_crc_coverage_and_explicit_word_count():
    data = bytearray(np.random.default_rng(5).bytes(807))
    c = crc32(data)
    data[800:803] = b"\x00\x00\x00"  # outside the coverage of (807 >> 2) − 1 = 200 words
    assert crc32(data) == c
    assert crc32(data, 200) == c and crc32(data, 0) == 0xFFFFFFFF
    with pytest.raises(ValueError):
        crc32(data, 202)


def test_encrypted_crc_rules():
    cmd = LowCmd.init()
    enc = encode_low_cmd(cmd, encrypt=True)
    assert int.from_bytes(enc[-4:], "little") == encrypt_crc(0x347FF0E2)
    got = decode_low_cmd(enc, accept_encrypted=True)
    # the init command's known answer: every motor mode 0x0A, q = PosStopF (b9d2ff4e), dq = VelStopF
    # (00007a46 = 16000.0), no torque or gains; the head as the known-answer vector above
    pos_stop, vel_stop = struct.unpack("<ff", bytes.fromhex("b9d2ff4e00007a46"))
    np.testing.assert_array_equal(got.mode, 0x0A)
    np.testing.assert_array_equal(got.q, np.float32(pos_stop))
    np.testing.assert_array_equal(got.dq, np.float32(vel_stop))
    assert vel_stop == 16000.0
    for f in ("tau", "kp", "kd"):
        np.testing.assert_array_equal(getattr(got, f), 0.0)
    assert got.level_flag == 0xFF and got.sn == (0, 0) and got.version == (0, 0) and got.bandwidth == 0
    assert encode_low_cmd(got, encrypt=True) == enc
    with pytest.raises(ProtocolError) as e:
        decode_low_cmd(enc, accept_encrypted=False)
    assert e.value.kind == "crc"
    # LowState: plain CRC unless levelFlag is HIGHLEVEL (0xEE), which requires the encrypted form
    s = LowState.zeros()
    s.level_flag = 0x00
    assert decode_low_state(encode_low_state(s)).level_flag == 0
    s.level_flag = 0xEE
    plain = encode_low_state(s)
    with pytest.raises(ProtocolError):
        decode_low_state(plain)
    raw = bytearray(plain)
    raw[-4:] = encrypt_crc(crc32(raw)).to_bytes(4, "little")
    assert decode_low_state(bytes(raw)).level_flag == 0xEE
    # and an encrypted CRC with a low-level flag is rejected
    s.level_flag = 0xFF
    raw = bytearray(encode_low_state(s))
    raw[-4:] = encrypt_crc(crc32(raw)).to_bytes(4, "little")
    with pytest.raises(ProtocolError):
        decode_low_state(bytes(raw))


def test_decode_low_cmd_rejects_wrong_level():
    cmd = LowCmd.init()
    cmd.level_flag = 0xEE
    with pytest.raises(ProtocolError) as e:
        decode_low_cmd(encode_low_cmd(cmd))
    assert e.value.kind == "level"


@pytest.mark.parametrize("bad", [None, "x" * 807, 807, 1.5, [0] * 807, object()])
def test_decode_rejects_non_bytes(bad):
    for decode in (decode_low_state, decode_low_cmd):
        with pytest.raises(ProtocolError) as e:
            decode(bad)
        assert e.value.kind in ("type", "length")


def test_decode_accepts_bytearray_and_memoryview():
    s = random_state(np.random.default_rng(9))
    b = encode_low_state(s)
    for form in (bytearray(b), memoryview(b), np.frombuffer(b, np.uint8)):
        got = decode_low_state(form)
        assert encode_low_state(got) == b  # every field, as the bytes form decodes it
        np.testing.assert_array_equal(got.q, np.float32(s.q))
        assert got.tick == s.tick


@pytest.mark.parametrize(
    "tick, newest, older",
    [
        (100, 102, True),
        (102, 102, False),  # the same state again (or a robot that leaves the field 0) is not older
        (104, 102, False),
        (0xFFFFFFFE, 3, True),  # just before the u32 wrap, newest just after it
        (3, 0xFFFFFFFE, False),  # across the wrap: newer
        (0, 0x80000001, False),  # more than half the range behind reads as ahead (after a wrap)
    ],
)
def test_tick_order_is_modulo_the_u32_clock(tick, newest, older):
    assert tick_is_older(tick, newest) == older


# Fuzzing


def _fuzz(decode, valid: bytes, n: int, seed: int) -> dict:
    """Decodes n mutated datagrams; returns counts by outcome. Fails on any exception
    other than ProtocolError, and on any accepted datagram that should have been rejected."""
    rng = np.random.default_rng(seed)
    length = len(valid)
    covered = np.r_[0 : 4 * ((length >> 2) - 1), length - 4 : length]  # bytes the CRC protects
    base = np.frombuffer(valid, np.uint8)
    counts = {"accepted": 0, "rejected": 0}
    kinds = rng.integers(0, 5, n)

    def attempt(data: bytes, must_reject: bool):
        try:
            decode(data)
        except ProtocolError:
            counts["rejected"] += 1
            return
        assert not must_reject, f"accepted a bad datagram of {len(data)} bytes"
        counts["accepted"] += 1

    # pre-draw the random material in bulk (numpy), then decode one by one
    lengths = rng.integers(0, 2 * length, n)
    blobs = rng.integers(0, 256, (n, 2 * length), dtype=np.uint8)
    for i in range(n):
        k = kinds[i]
        if k == 0:  # random bytes of a random length
            attempt(blobs[i, : lengths[i]].tobytes(), must_reject=lengths[i] != length)
        elif k == 1:  # the valid datagram truncated or extended
            cut = int(lengths[i])
            data = valid[:cut] if cut < length else valid + blobs[i, : cut - length + 1].tobytes()
            attempt(data, must_reject=True)
        elif k == 2:  # 1..4 bytes corrupted where the CRC protects them
            raw = base.copy()
            where = rng.choice(covered, int(rng.integers(1, 5)), replace=False)
            raw[where] ^= blobs[i, : len(where)] | 1
            attempt(raw.tobytes(), must_reject=True)
        elif k == 3:  # random content, correct head, wrong (unsealed) CRC: rejected w.p. 1 − 2⁻³²
            raw = bytearray(blobs[i, :length].tobytes())
            raw[:2] = b"\xfe\xef"
            attempt(bytes(raw), must_reject=False)
        else:  # random content, correct head and a valid CRC: must decode or be rejected cleanly
            raw = bytearray(blobs[i, :length].tobytes())
            raw[:2] = b"\xfe\xef"
            raw[2] = 0xFF
            raw[-4:] = crc32(raw).to_bytes(4, "little")
            attempt(bytes(raw), must_reject=False)
    return counts


def test_fuzz_low_state_100k():
    t = time.perf_counter()
    counts = _fuzz(decode_low_state, encode_low_state(random_state(np.random.default_rng(6))), 100_000, seed=7)
    assert counts["accepted"] + counts["rejected"] == 100_000
    assert 15_000 < counts["accepted"] < 25_000  # exactly the sealed random ones (kind 4)
    assert time.perf_counter() - t < 60


def test_fuzz_low_cmd_20k():
    counts = _fuzz(decode_low_cmd, encode_low_cmd(LowCmd.legs(np.zeros(12), 0, 20, 0.5)), 20_000, seed=8)
    assert counts["accepted"] > 3000


@settings(max_examples=300, deadline=None)
@given(st.binary(min_size=0, max_size=1200))
def test_hypothesis_random_datagrams_raise_only_protocol_error(data):
    for decode in (decode_low_state, decode_low_cmd):
        try:
            decode(data)
        except ProtocolError:
            pass


@settings(max_examples=200, deadline=None)
@given(st.integers(0, LOW_STATE_LENGTH - 1), st.integers(1, 255))
def test_hypothesis_single_byte_flip_never_accepted(pos, flip):
    valid = bytearray(encode_low_state(LowState.zeros()))
    valid[pos] ^= flip
    if 800 <= pos <= 802:  # the three bytes the vendor's CRC does not cover
        decode_low_state(bytes(valid))
        return
    with pytest.raises(ProtocolError):
        decode_low_state(bytes(valid))


# Joint order and the remote


def test_joint_map_go1_is_identity_and_wtw_order_is_the_known_permutation():
    jm = JointMap.from_names(GO1.joint_names)
    assert jm.is_identity
    wtw = [f"{leg}_{part}_joint" for leg in ("FL", "FR", "RL", "RR") for part in ("hip", "thigh", "calf")]
    jm = JointMap.from_names(wtw)
    assert list(jm.sdk_of_model) == [3, 4, 5, 0, 1, 2, 9, 10, 11, 6, 7, 8]
    sdk = np.arange(20.0)
    model = jm.to_model(sdk)
    np.testing.assert_array_equal(model, [3, 4, 5, 0, 1, 2, 9, 10, 11, 6, 7, 8])
    np.testing.assert_array_equal(jm.to_sdk(model), np.arange(12.0))
    assert JointMap.from_names([f"{leg}_{j}" for leg in ("FR", "FL", "RR", "RL") for j in range(3)]).is_identity


def test_joint_map_rejects_bad_names():
    with pytest.raises(ValueError):
        JointMap.from_names(list(GO1.joint_names[:11]) + [GO1.joint_names[0]])
    with pytest.raises(ValueError):
        JointMap.from_names(["XX_hip"] + list(GO1.joint_names[1:]))


def test_remote_round_trip_and_buttons():
    r = Remote(buttons=button_mask("L2") | button_mask("B"), lx=0.5, rx=-0.25, ry=0.0, l2=1.0, ly=-1.0)
    b = encode_remote(r)
    assert len(b) == 40
    assert int.from_bytes(b[2:4], "little") == (1 << 5) | (1 << 9)
    back = decode_remote(b)
    assert back == r and back.pressed("L2", "B") and not back.pressed("L2", "A")
    with pytest.raises(ValueError):
        button_mask("Z")


def test_low_cmd_legs_leaves_motors_12_to_19_as_init():
    cmd = LowCmd.legs(np.ones(12), 0.0, 20.0, 0.5)
    assert (cmd.mode == MODE_SERVO).all()
    np.testing.assert_array_equal(cmd.q[12:], np.float32(POS_STOP_F))
    np.testing.assert_array_equal(cmd.dq[12:], np.float32(VEL_STOP_F))
    np.testing.assert_array_equal(cmd.kp[12:], 0)
    with pytest.raises(ValueError):
        LowCmd.legs(np.ones(11), 0.0, 20.0, 0.5)
