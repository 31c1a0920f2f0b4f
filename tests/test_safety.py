"""Safety layer: each check against its limit, the damping command, the latch."""

import threading

import numpy as np
import pytest

from egait.hw.protocol import (
    MODE_SERVO,
    POS_STOP_F,
    VEL_STOP_F,
    LowState,
    Remote,
    button_mask,
    decode_low_cmd,
    encode_low_cmd,
    encode_remote,
)
from egait.hw.safety import (
    Fault,
    SafetyConfig,
    SafetyLatch,
    StateLimits,
    check_staleness,
    check_state,
    clamp_targets,
    damping_command,
    estop_pressed,
    implausible,
    is_stale,
    joint_limits,
    limit_rate,
    mechanical_power,
    move_toward,
    non_finite,
    orientation_fault,
    position_command,
    power_count,
    sensor_signature,
    stale_state,
    tracking_fault,
    tracking_window,
)
from egait.robots import GO1


def state(**kw) -> LowState:
    s = LowState.zeros()
    for k, v in kw.items():
        setattr(s, k, v)
    return s


@pytest.mark.parametrize(
    "field, value",
    [
        ("power_limit_w", 0.0),
        ("power_limit_w", float("nan")),
        ("power_ticks", 0),
        ("power_ticks", 2.5),
        ("max_roll", 0.0),
        ("max_pitch", 4.0),
        ("state_timeout_s", -0.01),
        ("target_timeout_s", 0.0),
        ("target_timeout_periods", 1.0),
        ("sender_timeout_s", 0.0),
        ("exit_damping_s", 0.0),
        ("exit_damping_s", float("nan")),
        ("joint_range_margin", -0.1),
        ("joint_speed_factor", 0.5),
        ("quaternion_norm_tol", 0.0),
        ("power_limit_w", True),
        ("damping_kd", 0.0),
        ("damping_kd", 0.05),  # would reach the motors as Kd trunc(0.8) = 0: no damping at all
        ("damping_kd", 5000.0),
        ("tracking_error_rad", 0.0),
        ("tracking_ticks", 0),
        ("tracking_share", 0.0),
        ("tracking_share", 1.5),
        ("frozen_motor_s", 0.0),
        ("estop_buttons", ()),
        ("estop_buttons", ("L2", "Q")),
        ("exit_damping_s", -1.0),
    ],
)
def test_config_validation_names_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        SafetyConfig(**{field: value})


def test_defaults_are_the_documented_limits():
    c = SafetyConfig()
    assert (c.power_ticks, c.max_roll, c.max_pitch, c.state_timeout_s, c.target_timeout(0.02), c.damping_kd) == (
        6, 1.0, 1.0, 0.05, pytest.approx(0.06), 3.0,
    )  # fmt: skip
    assert c.exit_damping_s >= 1.0


def test_target_watchdog_follows_the_policy_period():
    # the default is 3 policy periods, whatever the period: a 12.5 Hz policy can start
    assert SafetyConfig().target_timeout(0.08) == pytest.approx(0.24)
    assert SafetyConfig(target_timeout_periods=5.0).target_timeout(0.02) == pytest.approx(0.1)
    # an explicit watchdog is kept, unless it would trip between two healthy targets
    assert SafetyConfig(target_timeout_s=0.25).target_timeout(0.02) == 0.25
    with pytest.raises(ValueError, match="target_timeout_s must be at least 1.5 policy periods"):
        SafetyConfig(target_timeout_s=0.06).target_timeout(0.08)


def test_joint_limits_are_the_intersection_of_sdk_and_model():
    lo, hi = joint_limits(GO1.sdk_joint_lower, GO1.sdk_joint_upper, GO1.joint_lower, GO1.joint_upper)
    np.testing.assert_allclose(lo[:3], [-0.863, -0.663, -2.721], rtol=1e-6)
    np.testing.assert_allclose(hi[:3], [0.863, 2.966, -0.888], rtol=1e-6)
    assert lo.shape == hi.shape == (12,)
    with pytest.raises(ValueError):
        joint_limits([0.0], [1.0], [2.0], [3.0])


def test_clamp_targets():
    lo, hi = joint_limits(GO1.sdk_joint_lower, GO1.sdk_joint_upper, GO1.joint_lower, GO1.joint_upper)
    q = np.array([5.0, -5.0, 0.0] * 4)
    c = clamp_targets(q, lo, hi)
    assert (c >= lo).all() and (c <= hi).all()
    np.testing.assert_allclose(c[:3], [0.863, -0.663, -0.888], rtol=1e-6)
    inside = np.asarray(GO1.default_pose, np.float32)
    np.testing.assert_array_equal(clamp_targets(inside, lo, hi), inside)


def test_move_toward_steps_at_most_max_step():
    cur, goal = np.zeros(12), np.linspace(-1, 1, 12)
    steps = 0
    while not np.allclose(cur, goal):
        nxt = move_toward(cur, goal, 0.05)
        assert np.max(np.abs(nxt - cur)) <= 0.05 + 1e-7
        cur, steps = nxt, steps + 1
    assert steps == 20


def test_power_trips_after_exactly_six_consecutive_over_limit_states():
    cfg = SafetyConfig(power_limit_w=100.0)
    hot = state(tau_est=np.full(20, 10.0, np.float32), dq=np.full(20, 1.0, np.float32))  # 12 × 10 W = 120 W
    assert mechanical_power(hot.tau_est, hot.dq) == pytest.approx(120.0)
    count, trips = 0, []
    for _ in range(8):
        faults, count = check_state(hot, count, cfg)
        trips.append(Fault.POWER in faults)
    assert trips == [False] * 5 + [True] * 3
    # one state under the limit resets the count: "consecutive"
    count = 0
    for s in [hot] * 5 + [LowState.zeros()] + [hot] * 5:
        faults, count = check_state(s, count, cfg)
        assert Fault.POWER not in faults


def test_power_count_rules():
    assert power_count(3, 101.0, 100.0) == 4
    assert power_count(3, 100.0, 100.0) == 0
    assert power_count(3, float("nan"), 100.0) == 4  # a NaN power is not "under the limit"
    assert mechanical_power([-2.0] * 12 + [100.0] * 8, [3.0] * 20) == pytest.approx(72.0)  # motors 12..19 ignored


@pytest.mark.parametrize(
    "rpy, fault",
    [
        ((0.0, 0.0, 3.0), False),
        ((0.99, -0.99, 0), False),
        ((1.01, 0, 0), True),
        ((0, -1.01, 0), True),
        ((np.nan, 0, 0), True),
    ],
)
def test_orientation(rpy, fault):
    assert orientation_fault(rpy, 1.0, 1.0) == fault
    faults, _ = check_state(state(rpy=np.array(rpy, np.float32)), 0, SafetyConfig())
    assert (Fault.ORIENTATION in faults) == fault


def test_staleness():
    assert check_staleness(10.0, 9.96, 9.95, 0.05, 0.06) == Fault.NONE
    assert check_staleness(10.0, 9.949, 9.95, 0.05, 0.06) == Fault.STATE_STALE
    assert check_staleness(10.0, 9.96, 9.939, 0.05, 0.06) == Fault.TARGET_STALE
    assert check_staleness(10.0, 9.96, 9.939, 0.05, 0.24) == Fault.NONE  # a 12.5 Hz policy's watchdog
    assert check_staleness(10.0, None, None, 0.05, 0.06) == Fault.NONE  # nothing expected yet
    assert is_stale(1.0, None, 0.05)


def test_a_stream_without_a_new_tick_or_with_frozen_sensors_is_stale():
    assert stale_state(10.0, None, None, 0.05) == ""  # nothing received yet: the target watchdog's case
    assert stale_state(10.0, 9.96, 9.96, 0.05) == ""
    assert stale_state(10.0, 9.94, 9.94, 0.05) == "no new LowState (by tick) for 60 ms"
    assert stale_state(10.0, 9.99, 9.93, 0.05) == "LowState sensors bit-identical for 70 ms"
    a, b = state(), state()
    b.tick = 99  # the tick and the remote are no measurement
    b.wireless_remote = b"\x01" * 40
    assert sensor_signature(a) == sensor_signature(b)
    b.gyroscope = np.array([0.0, 0.0, 1e-6], np.float32)  # an IMU's noise
    assert sensor_signature(a) != sensor_signature(b)


def test_tracking_judges_a_window_of_ticks_per_joint():
    target = np.zeros(12)
    q = np.zeros(12)
    q[3], q[7] = 0.9, np.nan  # joint 3 beyond 0.8 rad, joint 7 unreadable
    window = np.zeros((15, 12), bool)
    for _ in range(11):
        window = tracking_window(window, q, target, 0.8)
    assert window[:, 3].sum() == window[:, 7].sum() == 11 and window.sum() == 22
    assert tracking_fault(window, q, target, 0.75) == ""  # 11 of 15 < ceil(0.75 · 15) = 12
    window = tracking_window(window, q, target, 0.8)
    assert tracking_fault(window, q, target, 0.75) == ("joint 3 at 0.900 rad, 0.900 rad from its target, far on 12 "
                                                       "of the last 15 ticks")
    # near on one tick in eight (the old check's count started over each time): still far on ≥ 12 of 15
    window = np.zeros((15, 12), bool)
    q[7] = 0.0
    reasons = []
    for tick in range(40):
        q[3] = 0.0 if tick % 8 == 7 else 1.5
        window = tracking_window(window, q, target, 0.8)
        reasons.append(tracking_fault(window, q, target, 0.75))
    first = next(i for i, r in enumerate(reasons) if r)
    # ticks 0–6 far, 7 near, 8–12 far: the 12th far tick is tick 12
    assert first == 12 and reasons[first].endswith("far on 12 of the last 15 ticks"), reasons
    # the oldest tick leaves the window: after 15 near ticks nothing is far
    q[3] = 0.0
    for _ in range(15):
        window = tracking_window(window, q, target, 0.8)
    assert not window.any() and tracking_fault(window, q, target, 0.75) == ""


def test_non_finite():
    assert not non_finite(np.zeros(3), [1.0, 2.0])
    assert non_finite(np.zeros(3), [1.0, np.nan])
    assert non_finite([np.inf])
    faults, _ = check_state(state(q=np.full(20, np.nan, np.float32)), 0, SafetyConfig())
    assert Fault.NON_FINITE in faults
    faults, _ = check_state(LowState.zeros(), 0, SafetyConfig())
    assert faults == Fault.NONE


def test_estop_from_remote_buttons():
    both = encode_remote(Remote(buttons=button_mask("L2") | button_mask("B")))
    one = encode_remote(Remote(buttons=button_mask("L2")))
    assert estop_pressed(both, ("L2", "B")) and not estop_pressed(one, ("L2", "B"))
    assert not estop_pressed(b"\x00" * 3, ("L2",))  # malformed: no press
    faults, _ = check_state(state(wireless_remote=both), 0, SafetyConfig())
    assert faults == Fault.ESTOP


def test_damping_command():
    cmd = decode_low_cmd(encode_low_cmd(damping_command(3.0)))
    assert (cmd.mode == MODE_SERVO).all()
    np.testing.assert_array_equal(cmd.q[:12], np.float32(POS_STOP_F))
    np.testing.assert_array_equal(cmd.dq[:12], 0.0)
    np.testing.assert_array_equal(cmd.kp[:12], 0.0)
    np.testing.assert_array_equal(cmd.kd[:12], 3.0)
    np.testing.assert_array_equal(cmd.tau[:12], 0.0)
    # motors 12..19 as InitCmdData
    np.testing.assert_array_equal(cmd.dq[12:], np.float32(VEL_STOP_F))
    np.testing.assert_array_equal(cmd.kd[12:], 0.0)
    raw = encode_low_cmd(damping_command(3.0))
    assert raw[22:49].hex() == "0a" + "b9d2ff4e" + "00000000" + "0000" + "0000" + "3000" + "00" * 12


def test_position_command():
    q = np.asarray(GO1.default_pose, np.float32)
    cmd = decode_low_cmd(encode_low_cmd(position_command(q, GO1.kp, GO1.kd)))
    np.testing.assert_array_equal(cmd.q[:12], q)
    np.testing.assert_array_equal(cmd.kp[:12], 20.0)
    np.testing.assert_array_equal(cmd.kd[:12], 0.5)
    np.testing.assert_array_equal(cmd.dq[:12], 0.0)


def test_latch_latches_until_reset():
    latch = SafetyLatch()
    assert not latch.tripped and not latch.trip(Fault.NONE)
    assert latch.trip(Fault.POWER, "hot", now=1.0)
    assert not latch.trip(Fault.POWER, now=2.0)  # already latched: no new event
    assert latch.trip(Fault.ORIENTATION | Fault.POWER, now=3.0)
    assert latch.faults == Fault.POWER | Fault.ORIENTATION
    assert [(e.time, e.faults) for e in latch.events] == [(1.0, Fault.POWER), (3.0, Fault.ORIENTATION)]
    assert latch.events[0].reason == "hot"
    assert latch.reset() == Fault.POWER | Fault.ORIENTATION
    assert not latch.tripped and latch.faults.names() == []


def test_latch_is_thread_safe():
    latch = SafetyLatch()
    bits = [Fault.POWER, Fault.ORIENTATION, Fault.STATE_STALE, Fault.TARGET_STALE, Fault.NON_FINITE, Fault.ESTOP]
    threads = [threading.Thread(target=lambda b=b: [latch.trip(b) for _ in range(200)]) for b in bits]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(latch.events) == 6
    assert sorted(latch.faults.names()) == sorted(b.name for b in bits)


GO1_LIMITS = StateLimits.from_ranges(
    np.minimum(GO1.sdk_joint_lower, GO1.joint_lower), np.maximum(GO1.sdk_joint_upper, GO1.joint_upper),
    GO1.velocity_limits, SafetyConfig(),
)


def standing() -> LowState:
    s = LowState.zeros()
    s.q[:12] = np.float32(GO1.default_pose)
    s.accelerometer = np.array([0, 0, 9.81], np.float32)
    return s


@pytest.mark.parametrize(
    "field, index, value, fault",
    [
        ("q", 1, 1e20, Fault.IMPLAUSIBLE),  # far outside any joint range
        ("q", 2, -2.818 - 0.21, Fault.IMPLAUSIBLE),  # calf beyond its hard range by more than the margin
        ("q", 2, -2.818 - 0.19, Fault.NONE),  # within the margin: a real (folded, lying) robot
        ("q", 0, 1.047 + 0.19, Fault.NONE),  # the SDK's hip range is the wider one here
        ("dq", 5, 40.2, Fault.IMPLAUSIBLE),  # calf: 2 × 20.06 rad/s
        ("dq", 4, -60.0, Fault.NONE),  # thigh: under 2 × 30.1
        ("dq", 4, -60.3, Fault.IMPLAUSIBLE),
        ("accelerometer", 2, np.nan, Fault.NON_FINITE),
        ("gyroscope", 0, np.inf, Fault.NON_FINITE),
        ("quaternion", 0, 0.5, Fault.IMPLAUSIBLE),  # norm 0.5: not an orientation
        ("quaternion", 0, np.nan, Fault.NON_FINITE | Fault.ORIENTATION),
    ],
)  # fmt: skip
def test_measured_state_plausibility(field, index, value, fault):
    s = standing()
    arr = getattr(s, field).copy()
    arr[index] = value
    setattr(s, field, arr)
    if field == "quaternion" and np.isnan(value):
        s.rpy = np.array([np.nan, 0, 0], np.float32)  # the IMU reports both from one estimate
    faults, _ = check_state(s, 0, SafetyConfig(), GO1_LIMITS)
    assert faults == fault
    if fault == Fault.IMPLAUSIBLE:
        assert implausible(s, GO1_LIMITS)  # says why
    assert check_state(standing(), 0, SafetyConfig(), GO1_LIMITS)[0] == Fault.NONE


def test_rate_limit_moves_each_joint_at_most_max_step_and_keeps_small_steps_exact():
    prev = np.float32(GO1.default_pose)
    small = prev + np.float32(0.3)
    out, limited = limit_rate(small, prev, 0.4)
    assert not limited and out.tobytes() == small.astype(np.float32).tobytes()  # bit for bit
    wild = prev + np.array([2.17, -2.17] * 6, np.float32)
    out, limited = limit_rate(wild, prev, 0.4)
    assert limited
    np.testing.assert_allclose(out - prev, [0.4, -0.4] * 6, atol=1e-6)
