"""Hardware runner against the MuJoCo stand-in, on loopback only."""

import gc
import io
import os
import socket
import subprocess
import sys
import textwrap
import threading
import time

import numpy as np
import pytest

from egait.export import build_onnx, robot_metadata
from egait.hw.onnx_policy import open_policy
from egait.hw.protocol import (
    POS_STOP_F,
    JointMap,
    LowState,
    ProtocolError,
    decode_low_cmd,
    encode_low_state,
)
from egait.hw.runner import (
    Keyboard,
    Phase,
    PolicyConstants,
    Runner,
    RunnerConfig,
    TickLog,
    keyboard_command,
    log_arrays,
    log_dtype,
    observation_step,
    read_log,
    remote_command,
    summary_line,
)
from egait.hw.safety import SafetyConfig
from egait.obs import ObsSpec, projected_gravity
from egait.robots import GO1

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LOOPBACK = "127.0.0.1"


def make_policy(path: str, nan: bool = False, seed: int = 0) -> str:
    """A random-weight 1620 → 64 → 12 policy whose actions stay small (|a| ≲ 0.2)."""
    spec = ObsSpec()
    rng = np.random.default_rng(seed)
    w1 = rng.normal(0.0, 0.02, (spec.size, 64)).astype(np.float32)
    b1 = np.full(64, np.nan if nan else 0.0, np.float32)
    w2 = rng.normal(0.0, 0.05, (64, 12)).astype(np.float32)
    meta = robot_metadata(GO1, spec, 0.02, 10.0, "test")
    return build_onnx([(w1, b1), (w2, np.zeros(12, np.float32))], np.zeros(spec.size), np.ones(spec.size), meta, path)


@pytest.fixture(scope="module")
def policy_path(tmp_path_factory):
    return make_policy(str(tmp_path_factory.mktemp("policy") / "policy.onnx"))


@pytest.fixture(scope="module")
def nan_policy_path(tmp_path_factory):
    return make_policy(str(tmp_path_factory.mktemp("policy") / "nan.onnx"), nan=True)


def no_keys() -> Keyboard:
    return Keyboard(io.StringIO())  # not a terminal: never any key


def config(port: int, **kw) -> RunnerConfig:
    safety = kw.pop("safety", SafetyConfig(exit_damping_s=0.2))
    base = dict(robot_ip=LOOPBACK, robot_port=port, local_ip=LOOPBACK, local_port=0, auto_start=True, hold_s=0.2)
    base.update(kw)
    return RunnerConfig(safety=safety, **base)


@pytest.fixture
def standin():
    from egait.hw.standin import Standin, StandinConfig

    servers = []

    def start(**kw):
        s = Standin(StandinConfig(host=LOOPBACK, port=0, **kw)).start()
        servers.append(s)
        return s

    yield start
    for s in servers:
        s.stop()


def is_damping(cmd) -> bool:
    legs = slice(0, 12)
    return (
        bool((cmd.mode[legs] == 0x0A).all())
        and bool((cmd.q[legs] == np.float32(POS_STOP_F)).all())
        and bool((cmd.dq[legs] == 0).all())
        and bool((cmd.kp[legs] == 0).all())
        and bool((cmd.kd[legs] == 3.0).all())
        and bool((cmd.tau[legs] == 0).all())
    )


# Pure parts


def test_observation_is_built_exactly_as_obsspec(policy_path):
    c = PolicyConstants.from_metadata(open_policy(policy_path).metadata)
    rng = np.random.default_rng(0)
    s = LowState.zeros()
    quat = rng.normal(size=4)
    s.quaternion = (quat / np.linalg.norm(quat)).astype(np.float32)
    s.q, s.dq = rng.normal(size=20).astype(np.float32), rng.normal(size=20).astype(np.float32)
    a1, a2 = rng.normal(size=12).astype(np.float32), rng.normal(size=12).astype(np.float32)
    cmd = np.array([0.5, -0.2, 0.3], np.float32)
    got = observation_step(c, s, cmd, a1, a2)
    spec = ObsSpec()
    scale = spec.scale_vector(np)
    manual = (
        np.concatenate(
            [
                projected_gravity(np, s.quaternion.astype(np.float64)),
                cmd,
                s.q[:12] - np.float32(GO1.default_pose),
                s.dq[:12],
                a1,
                a2,
            ]
        )
        * scale
    )
    np.testing.assert_allclose(got, manual, rtol=1e-6, atol=1e-7)
    assert got.shape == (54,)
    # upright robot: gravity (0, 0, −1)
    np.testing.assert_allclose(observation_step(c, LowState.zeros(), cmd, a1, a2)[:3], [0, 0, -1])


def test_policy_constants_come_from_metadata(policy_path):
    c = PolicyConstants.from_metadata(open_policy(policy_path).metadata)
    np.testing.assert_allclose(c.default_pose, GO1.default_pose)
    np.testing.assert_allclose(c.joint_action_scale, GO1.joint_action_scale)
    assert (c.kp, c.kd, c.control_dt, c.action_clip) == (20.0, 0.5, 0.02, 10.0)
    assert c.joint_map == JointMap.from_names(GO1.joint_names)
    assert (c.lower >= np.float32(GO1.sdk_joint_lower)).all() and (c.upper <= np.float32(GO1.joint_upper)).all()


def test_command_sources():
    limit = (1.0, 0.6, 1.0)
    cmd = keyboard_command(np.zeros(3), "wwwad" + "j", (0.1, 0.1, 0.1), limit)
    np.testing.assert_allclose(cmd, [0.3, 0.0, 0.1], atol=1e-6)
    assert keyboard_command(cmd, " ", (0.1,) * 3, limit).tolist() == [0, 0, 0]
    np.testing.assert_allclose(keyboard_command(np.zeros(3), "a" * 20, (0.1,) * 3, limit), [0, 0.6, 0], atol=1e-6)
    from egait.hw.protocol import Remote, encode_remote

    np.testing.assert_allclose(remote_command(encode_remote(Remote(lx=0.5, rx=-1.0, ly=0.5)), limit), [0.5, -0.3, 1.0])


@pytest.mark.parametrize(
    "field, value",
    [("robot_port", 0), ("local_port", 70000), ("send_hz", 50.0), ("command_source", "joystick"), ("ramp_step", 0.1),
     ("hold_s", -1.0), ("command", (2.0, 0.0, 0.0)), ("cpu", -1), ("confirm_button", "Q")],
)  # fmt: skip
def test_runner_config_validation_names_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        RunnerConfig(**{field: value})


def test_log_reads_back_after_a_crash(tmp_path):
    path = str(tmp_path / "log.npy")
    dt = log_dtype(54)
    log = TickLog(path, dt, {"config": {}})
    for i in range(7):
        rec = np.zeros((), dt)
        rec["t"] = i
        log.write(rec)
    log._f.flush()  # never closed: the header still says 0 records
    records, meta = read_log(path)
    assert len(records) == 7 and records["t"].tolist() == list(range(7)) and meta == {"config": {}}
    log.close({"ok": 1})
    assert np.load(path).shape == (7,)
    assert read_log(path)[1]["summary"] == {"ok": 1}


# Against the stand-in

# What these runs hold on a loaded 2-core host, where the in-process stand-in and the runner's
# threads share the cores with other work: the sender keeps well above the two datagrams per
# policy period it needs (its 500 Hz is measured by benchmarks/runner_latency.py, not here), and
# a stand-in stalled for tens of milliseconds is not the staleness the tests below are about
# (the staleness tests keep the robot's 50 ms).
SEND_HZ_FLOOR = 250.0
LOADED_STATE_TIMEOUT_S = 0.2


def test_runner_against_standin_3s(policy_path, standin, tmp_path):
    s = standin()
    log_path = str(tmp_path / "run.npy")
    # default: 1 s of damping on exit
    cfg = config(s.port, log_path=log_path, safety=SafetyConfig(state_timeout_s=LOADED_STATE_TIMEOUT_S))
    report = Runner(policy_path, cfg, keyboard=no_keys()).run(3.0)

    assert report.policy_hz >= 49.0, report
    assert report.send_hz >= SEND_HZ_FLOOR, report
    assert report.crc_errors == 0 and report.rejected == 0 and report.send_errors == 0, report
    assert report.faults == [] and report.state_loss < 0.02, report

    records, meta = read_log(log_path)
    exit_rows = records[records["phase"] == Phase.EXIT]
    records = records[records["phase"] != Phase.EXIT]
    assert len(records) == report.policy_ticks >= 145
    # the log covers the exit damping too: one record per policy period, all after the run's
    assert report.exit_ticks == len(exit_rows) >= 45 and exit_rows["t"].min() > records["t"].max()
    assert np.isnan(exit_rows["target"]).all() and np.isfinite(exit_rows["q"]).all()
    assert report.stop_reason == "duration" and report.policy_verified
    assert 20.0 <= report.period_max_ms < 40.0, report
    phases = records["phase"]
    # phases only move forward; with auto-start READY (and a short RAMP) can pass within one tick
    sequence = [int(p) for i, p in enumerate(phases) if i == 0 or p != phases[i - 1]]
    assert sequence == sorted(sequence) and Phase.HOLD in sequence and sequence[-1] == Phase.POLICY
    policy = records[phases == Phase.POLICY]
    assert len(policy) > 100
    assert np.isfinite(policy["obs"]).all() and np.isfinite(policy["action"]).all()
    c = PolicyConstants.from_metadata(open_policy(policy_path).metadata)
    assert (policy["target"] >= c.lower).all() and (policy["target"] <= c.upper).all()
    assert np.isfinite(policy["compute"]).all()
    # the robot still stands: upright, trunk load on the feet
    assert np.abs(records["rpy"][-1][:2]).max() < 0.2
    assert records["foot_force"][-1].sum() > 80
    assert meta["policy"]["robot"] == "go1" and meta["summary"]["policy_ticks"] == len(records)
    arrays = log_arrays(records)
    assert len(arrays["time"]) == len(policy) and arrays["contacts"].shape == (len(policy), 4)
    assert arrays["contacts"][-10:].all()  # standing: four feet on the floor
    np.testing.assert_allclose(arrays["projected_gravity"][-1], [0, 0, -1], atol=0.2)
    from egait.metrics import mechanical_power

    np.testing.assert_allclose(mechanical_power(arrays["tau"], arrays["qd"]), arrays["power"], rtol=1e-4, atol=1e-4)
    # on exit: damping at the full rate for at least 1 s
    assert report.damping_sent - records["damping_sent"][-1] >= SEND_HZ_FLOOR
    assert exit_rows["damping_sent"][-1] - records["damping_sent"][-1] >= 0.98 * SEND_HZ_FLOOR
    assert is_damping(s.last_command)
    # the stand-in kept real time: 200 Hz physics from the first command to the end
    assert s.stats.overruns == 0 and s.stats.steps >= 0.9 * (report.duration_s + 1.0) / 0.005, s.stats


def test_ramp_from_lying_and_operator_confirmation(policy_path, standin, tmp_path):
    s = standin(start_pose="lying")
    log_path = str(tmp_path / "ramp.npy")
    runner = Runner(policy_path, config(s.port, auto_start=False, hold_s=0.1, log_path=log_path), keyboard=no_keys())
    timer = threading.Timer(1.6, runner.confirm)
    timer.start()
    report = runner.run(2.2)
    timer.cancel()
    records, _ = read_log(log_path)
    phases = records["phase"]
    ramp = records["target"][phases == Phase.RAMP]
    assert len(ramp) >= 15  # lying → default pose is ~1.2 rad on the calves
    steps = np.abs(np.diff(ramp, axis=0))
    assert steps.max() <= 0.05 + 1e-6
    hold = records["target"][phases == Phase.HOLD]
    np.testing.assert_allclose(hold[0], records["q"][phases == Phase.HOLD][0], atol=1e-6)  # holds the measured pose
    ready = records[phases == Phase.READY]
    assert len(ready) > 5 and np.allclose(ready["target"], GO1.default_pose, atol=1e-6)
    assert (phases == Phase.POLICY).sum() > 10  # started only on confirmation
    assert ready["t"].max() >= 1.55
    assert report.faults == []


def test_estop_latches_and_reset_restarts_the_sequence(policy_path, standin, tmp_path):
    s = standin()
    log_path = str(tmp_path / "estop.npy")
    runner = Runner(policy_path, config(s.port, hold_s=0.1, log_path=log_path), keyboard=no_keys())
    timers = [threading.Timer(0.8, runner.estop), threading.Timer(1.3, runner.reset)]
    for t in timers:
        t.start()
    report = runner.run(2.2)
    records, _ = read_log(log_path)
    phases = records["phase"].tolist()
    i_fault = phases.index(Phase.FAULT)
    assert Phase.POLICY in phases[:i_fault]
    after = phases[i_fault:]
    assert Phase.HOLD in after and Phase.POLICY in after[after.index(Phase.HOLD) :]
    fault_rows = records[records["phase"] == Phase.FAULT]
    assert 15 <= len(fault_rows) <= 30 and np.isnan(fault_rows["target"]).all()
    assert [e[1] for e in report.fault_events] == [["ESTOP"]]
    assert report.faults == []  # reset


def test_nan_policy_file_is_refused_before_anything_is_sent(nan_policy_path):
    from egait.hw.policy_file import PolicyFileError

    with pytest.raises(PolicyFileError, match="output: must be finite"):
        Runner(nan_policy_path, config(9))


def test_packet_loss_keeps_running_and_is_reported(policy_path, standin):
    s = standin(drop_fraction=0.1, seed=3)
    safety = SafetyConfig(exit_damping_s=0.2, state_timeout_s=LOADED_STATE_TIMEOUT_S)
    report = Runner(policy_path, config(s.port, safety=safety), keyboard=no_keys()).run(3.0)
    assert report.faults == [], report.fault_events
    assert 0.06 < report.state_loss < 0.14, report
    assert report.policy_hz >= 49.0 and report.send_hz >= SEND_HZ_FLOOR
    assert s.stats.dropped > 100


class CollectingPolicy:
    """Wraps a policy; on one tick runs a full garbage collection and times it."""

    def __init__(self, inner, on_tick: int):
        self.inner, self.path, self.metadata, self.model = inner, inner.path, inner.metadata, inner.model
        self.on_tick, self.ticks, self.pause_s = on_tick, 0, None

    def __call__(self, obs):
        self.ticks += 1
        if self.ticks == self.on_tick:
            t = time.perf_counter()
            gc.collect()
            self.pause_s = time.perf_counter() - t
        return self.inner(obs)


def test_garbage_collection_in_a_large_process_does_not_stall_the_loops(policy_path, standin):
    """A process that holds a JAX or MuJoCo session has ~10^6 tracked objects; a full
    collection then holds the GIL long enough (~0.1–0.5 s) to trip the staleness checks.
    The runner freezes the heap it starts with, so a collection mid-run sees only new objects."""
    heap = [[i] for i in range(1_500_000)]  # ~1.5 × 10^6 tracked lists
    t = time.perf_counter()
    gc.collect()
    unfrozen_pause_s = time.perf_counter() - t
    s = standin()
    policy = CollectingPolicy(open_policy(policy_path), on_tick=60)
    report = Runner(policy, config(s.port), keyboard=no_keys()).run(2.0)
    assert policy.pause_s is not None and policy.pause_s < 0.01, (policy.pause_s, unfrozen_pause_s)
    assert report.faults == [], (report.fault_events, policy.pause_s, unfrozen_pause_s)
    assert gc.get_freeze_count() == 0  # unfrozen again after the run
    del heap


def test_corrupted_replies_are_counted_not_accepted(policy_path, standin):
    s = standin(corrupt_fraction=0.05, seed=4)
    safety = SafetyConfig(exit_damping_s=0.2, state_timeout_s=LOADED_STATE_TIMEOUT_S)
    report = Runner(policy_path, config(s.port, safety=safety), keyboard=no_keys()).run(1.5)
    # every corrupted reply is a CRC error; the last few may still be in flight when the socket closes
    assert s.stats.corrupted > 10 and s.stats.corrupted - 3 <= report.crc_errors <= s.stats.corrupted, report
    assert report.rejected == report.crc_errors
    assert report.faults == []


def _start_standin_process(*args) -> tuple[subprocess.Popen, int]:
    env = dict(os.environ, PYTHONPATH=REPO + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen(
        [sys.executable, "-m", "egait.hw.standin", "--host", LOOPBACK, "--port", "0", *args],
        stdout=subprocess.PIPE, text=True, cwd=REPO, env=env,
    )  # fmt: skip
    line = proc.stdout.readline()
    assert "listening on" in line, line
    return proc, int(line.strip().rsplit(":", 1)[1])


def test_standin_killed_mid_run_damping_within_100ms_and_latched(policy_path):
    proc, port = _start_standin_process("--motors", "pd")  # the test policy's actuator
    runner = Runner(policy_path, config(port, hold_s=0.1), keyboard=no_keys())
    result = {}
    thread = threading.Thread(target=lambda: result.update(report=runner.run(3.0)))
    try:
        thread.start()
        deadline = time.monotonic() + 5.0
        while runner.phase != Phase.POLICY and time.monotonic() < deadline:
            time.sleep(0.01)
        assert runner.phase == Phase.POLICY
        time.sleep(0.3)
        t_kill = time.monotonic()
        proc.kill()
        proc.wait()
        # the robot's port is free now: listen there to see what the runner keeps sending
        sniffer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sniffer.bind((LOOPBACK, port))
        sniffer.settimeout(0.1)
        seen = []
        while time.monotonic() < t_kill + 1.0:
            try:
                data = sniffer.recv(4096)
            except socket.timeout:
                continue
            seen.append((time.monotonic(), data))
        sniffer.close()
    finally:
        if proc.poll() is None:
            proc.kill()
        thread.join()
    report = result["report"]
    stale = [e for e in report.fault_events if "STATE_STALE" in e[1]]
    assert stale, report.fault_events
    assert runner._t0 + stale[0][0] - t_kill < 0.1  # damping from here on
    late = [decode_low_cmd(d) for t, d in seen if t > t_kill + 0.1]
    assert len(late) > 0.8 * 500 * 0.8  # still the full rate
    assert all(is_damping(c) for c in late)
    assert "STATE_STALE" in report.faults  # latched to the end


def test_standin_cli_speaks_the_protocol():
    proc, port = _start_standin_process("--drop", "0", "--motors", "pd")
    try:
        client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        client.bind((LOOPBACK, 0))
        client.settimeout(2.0)
        from egait.hw.protocol import decode_low_state, encode_low_cmd
        from egait.hw.safety import position_command

        hold = encode_low_cmd(position_command(np.float32(GO1.default_pose), 50.0, 2.0))  # stiff: settles fast
        for _ in range(150):  # 0.3 s: the robot drops 1.5 cm onto its feet and settles
            client.sendto(hold, (LOOPBACK, port))
            st = decode_low_state(client.recv(4096))
            time.sleep(0.002)
        np.testing.assert_allclose(st.q[:12], GO1.default_pose, atol=0.2)
        # specific force: gravity's reaction plus the rocking of a soft (Kp 20) stance
        np.testing.assert_allclose(st.accelerometer, [0, 0, 9.81], atol=3.0)
        client.sendto(b"\x00" * 614, (LOOPBACK, port))  # invalid: no reply
        with pytest.raises(socket.timeout):
            client.settimeout(0.3)
            client.recv(4096)
        client.close()
    finally:
        proc.terminate()
        proc.wait(timeout=5)


def test_standin_motor_law_and_sensors(standin):
    from egait.hw.protocol import decode_low_state, encode_low_cmd
    from egait.hw.safety import damping_command, position_command
    from egait.hw.standin import motor_torques

    cmd = {
        "mode": np.full(12, 0x0A),
        "q": np.full(12, 1.0),
        "dq": np.full(12, 2.0),
        "tau": np.full(12, 0.5),
        "kp": np.full(12, 10.0),
        "kd": np.full(12, 1.0),
    }
    lim = np.full(12, 100.0)
    np.testing.assert_allclose(motor_torques(cmd, np.zeros(12), np.zeros(12), 3.0, lim), 0.5 + 10 + 2)
    np.testing.assert_allclose(
        motor_torques({**cmd, "q": np.full(12, POS_STOP_F)}, np.zeros(12), np.zeros(12), 3.0, lim), 0.5 + 2
    )
    np.testing.assert_allclose(
        motor_torques({**cmd, "dq": np.full(12, 16000.0)}, np.zeros(12), np.ones(12), 3.0, lim), 0.5 + 10
    )
    np.testing.assert_allclose(motor_torques({**cmd, "mode": np.zeros(12)}, np.zeros(12), np.ones(12), 3.0, lim), -3.0)
    np.testing.assert_allclose(motor_torques(cmd, np.zeros(12), np.zeros(12), 3.0, np.full(12, 5.0)), 5.0)
    np.testing.assert_allclose(
        motor_torques({**cmd, "q": np.full(12, np.nan)}, np.zeros(12), np.zeros(12), 3.0, lim), 0.0
    )

    s = standin()
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    client.bind((LOOPBACK, 0))
    client.settimeout(1.0)
    hold = encode_low_cmd(position_command(np.float32(GO1.default_pose), 50.0, 2.0))  # stiff: settles fast
    for _ in range(250):  # 0.5 s
        client.sendto(hold, s.address)
        st = decode_low_state(client.recv(4096))
        time.sleep(0.002)
    np.testing.assert_allclose(st.quaternion, [1, 0, 0, 0], atol=0.05)
    np.testing.assert_allclose(st.accelerometer, [0, 0, 9.81], atol=3.0)  # still rocking on Kp 20
    np.testing.assert_allclose(st.gyroscope, 0, atol=0.1)
    assert 100 < st.foot_force.sum() < 150  # 12.7 kg on four feet
    assert st.tick > 400_000 and np.abs(st.tau_est[:12]).max() > 0.5
    damp = encode_low_cmd(damping_command(3.0))
    client.sendto(damp, s.address)
    decode_low_state(client.recv(4096))
    time.sleep(0.05)  # the server counts a reply after sending it
    assert s.stats.commands == 251 and s.stats.replies == 251
    client.close()


def test_egait_hw_imports_without_jax(policy_path, tmp_path):
    """The robot computer has numpy and onnxruntime: the runner needs neither JAX nor onnx
    (the exporter needs onnx, not JAX)."""
    code = textwrap.dedent(
        f"""
        import importlib.abc, sys
        blocked = {{"jax", "jaxlib", "flax", "optax", "mujoco", "onnx"}}
        class Block(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] in blocked:
                    raise ImportError("blocked: " + name)
        sys.meta_path.insert(0, Block())
        for name in ("jax", "onnx"):
            try:
                __import__(name)
            except ImportError:
                pass
            else:
                raise SystemExit("the block did not work")
        import numpy as np
        import egait.hw, egait.hw.runner, egait.hw.safety, egait.hw.udp, egait.hw.protocol, egait.hw.policy_file
        import egait.hw.policy_step, egait.hw.phases, egait.hw.operator, egait.hw.ticklog, egait.hw.report
        import egait.export
        runner = egait.hw.Runner({policy_path!r}, egait.hw.RunnerConfig())  # open_policy + every check
        assert runner.policy_verified and runner.constants.metadata.kp == 20.0
        blocked.discard("onnx")  # the exporter's part: onnx, still no JAX
        from egait.export import build_onnx, robot_metadata
        from egait.obs import ObsSpec
        from egait.robots import GO1
        spec = ObsSpec()
        layers = [(np.zeros((spec.size, 12), np.float32), np.ones(12, np.float32))]
        meta = robot_metadata(GO1, spec, 0.02, 10.0, "t")
        path = build_onnx(layers, np.zeros(spec.size), np.ones(spec.size), meta, {str(tmp_path / "p.onnx")!r})
        policy = egait.hw.open_policy(path)
        assert np.allclose(policy(np.zeros(spec.size, np.float32)), 1.0)
        egait.hw.Runner(policy, egait.hw.RunnerConfig())
        bad = [m for m in sys.modules if m.split(".")[0] in ("jax", "jaxlib", "mujoco")]
        assert not bad, bad
        print("ok")
        """
    )
    env = dict(os.environ, PYTHONPATH=REPO + os.pathsep + os.environ.get("PYTHONPATH", ""))
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip().endswith("ok"), out.stderr


def test_client_counts_bad_datagrams():
    from egait.hw.udp import UdpClient

    server = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    server.bind((LOOPBACK, 0))
    with UdpClient(LOOPBACK, server.getsockname()[1], LOOPBACK, 0) as client:
        good = encode_low_state(LowState.zeros())
        bad_crc = good[:-1] + bytes([good[-1] ^ 1])
        for d in (good, bad_crc, good[:100], b"\x00" * 807, good + b"\x00"):
            server.sendto(d, client.local_address)
        time.sleep(0.05)
        assert client.poll() is not None
        st = client.stats
        assert (st.received, st.valid, st.crc_errors, st.length_errors, st.head_errors) == (5, 1, 1, 2, 1)
        assert client.poll() is None
    server.close()
    with pytest.raises(ProtocolError):
        decode_low_cmd(b"")


def test_shipped_policy_walks_through_the_protocol(standin):
    """The trained go1_flat policy, driven over UDP against the stand-in, moves the trunk at
    about the commanded speed; a tilt while the exit damping lets the walking robot sit down is
    reported as an exit fault, not as a fault of the run."""
    from egait import policies

    s = standin(motors="go1_net")  # the motors the policy trained with, as run_robot.py picks them
    start = s.sim.data.qpos[:2].copy()
    # this test is about the policy: a shared CI host may pause a thread for tens of ms, which
    # the default staleness limits (50 / 60 ms, tested on their own) would rightly stop
    safety = SafetyConfig(exit_damping_s=0.2, state_timeout_s=0.25, target_timeout_s=0.25, sender_timeout_s=0.25)
    # 1 m/s reached at the default 0.5 m/s² (in 2 s), as an operator's command is
    cfg = config(s.port, command=(1.0, 0.0, 0.0), hold_s=0.1, safety=safety)
    runner = Runner(policies.onnx_path("go1_flat"), cfg, keyboard=no_keys())
    report = runner.run(5.0)
    assert report.faults == [] and report.crc_errors == 0, (report.fault_events, s.stats, report)
    assert report.policy_verified  # re-exported with the hash of its graph, opset and metadata
    assert report.rate_limited_ticks == 0  # the limit never holds a trained policy back at 1 m/s
    travelled = float(np.linalg.norm(s.sim.data.qpos[:2] - start))
    assert travelled >= 2.0, travelled  # up to 1 m/s for the 5 s after the start-up ramp
    assert not set(report.exit_faults) & set(report.faults)
    names = {n for _, ns, _ in report.fault_events for n in ns}
    assert names == set(report.exit_faults)
    line = summary_line(report)
    assert ("during the exit damping" in line) == bool(report.exit_faults)
