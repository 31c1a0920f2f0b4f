"""The runner fails safe: every way a process, a thread or a policy file can go wrong ends in
damping on the wire (or sends nothing at all), and says so in the report.

A fake robot on loopback answers each LowCmd with a LowState of the test's choosing and
records every datagram it receives; the tests decode what was sent and assert on it.
"""

import dataclasses
import io
import json
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time

import numpy as np
import pytest

from egait.export import build_onnx, robot_metadata
from egait.hw import runner as runner_module
from egait.hw.onnx_policy import open_policy
from egait.hw.phases import Phase
from egait.hw.policy_file import PolicyFileError, PolicyMetadata, weights_sha256
from egait.hw.protocol import POS_STOP_F, LowState, decode_low_cmd, encode_low_state
from egait.hw.runner import Keyboard, Runner, RunnerConfig, read_log
from egait.hw.safety import SafetyConfig
from egait.obs import ObsSpec
from egait.robots import GO1

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LOOPBACK = "127.0.0.1"
DEFAULT_POSE = np.float32(GO1.default_pose)  # Go1's model order is the SDK order


def make_policy(path, control_dt=0.02, hidden=64, out=12, seed=0) -> str:
    """A random-weight obs → hidden → out policy whose actions stay small (|a| ≲ 0.2)."""
    spec = ObsSpec()
    rng = np.random.default_rng(seed)
    w1 = rng.normal(0.0, 0.02, (spec.size, hidden)).astype(np.float32)
    w2 = rng.normal(0.0, 0.05, (hidden, out)).astype(np.float32)
    meta = robot_metadata(GO1, spec, control_dt, 10.0, "test")
    layers = [(w1, np.zeros(hidden, np.float32)), (w2, np.zeros(out, np.float32))]
    return build_onnx(layers, np.zeros(spec.size), np.ones(spec.size), meta, str(path))


@pytest.fixture(scope="module")
def policy_path(tmp_path_factory):
    return make_policy(tmp_path_factory.mktemp("policy") / "policy.onnx")


def standing(n: int) -> LowState:
    """The n-th reply of a robot standing still in the default pose; tick = 2 ms per reply,
    the gyroscope's noise of a live IMU and the current noise of live motors (tauEst, in its
    1/256 N·m steps): a state, or a motor record, whose sensors never change is stale."""
    s = LowState.zeros()
    s.q[:12] = DEFAULT_POSE
    s.tau_est[:12] = (n + np.arange(12)) % 3 / 256.0
    s.accelerometer = np.array([0.0, 0.0, 9.81], np.float32)
    s.gyroscope = np.array([0.0, 0.0, 1e-4 * (n % 5)], np.float32)
    s.tick = 2 * n
    return s


def _encoded(states):
    """The datagrams of a FakeRobot's `state_of` answer: None, a LowState or a list of them."""
    if states is None:
        return None
    return [encode_low_state(x) for x in states] if isinstance(states, list) else encode_low_state(states)


class FakeRobot:
    """Answers every datagram with `encode_low_state(state_of(n))` (n: datagrams so far;
    None: no reply; a list: one reply per state), or with the raw bytes `reply_of(n)` (bytes,
    a list of them, or None) where that is given, and records (arrival time, bytes) of each
    datagram and the addresses they came from (`senders`)."""

    def __init__(self, state_of=standing, reply_of=None):
        import socket

        self.reply_of = reply_of or (lambda n: _encoded(state_of(n)))
        self.received: list[tuple[float, bytes]] = []
        self.senders: set[tuple[str, int]] = set()
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind((LOOPBACK, 0))
        self._sock.settimeout(0.05)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)

    @property
    def port(self) -> int:
        return self._sock.getsockname()[1]

    def __enter__(self) -> "FakeRobot":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        self._sock.close()

    def _serve(self) -> None:
        import socket

        while not self._stop.is_set():
            try:
                data, addr = self._sock.recvfrom(4096)
            except socket.timeout:
                continue
            self.received.append((time.monotonic(), data))
            self.senders.add(addr)
            replies = self.reply_of(len(self.received))
            for reply in [] if replies is None else replies if isinstance(replies, list) else [replies]:
                self._sock.sendto(reply, addr)

    def commands(self, last: int | None = None) -> list:
        """[(arrival time, LowCmd)] of everything received so far (or of the `last` ones)."""
        received = list(self.received)
        return [(t, decode_low_cmd(d)) for t, d in (received[-last:] if last else received)]


def is_damping(cmd) -> bool:
    legs = slice(0, 12)
    return bool(
        (cmd.q[legs] == np.float32(POS_STOP_F)).all() and (cmd.kp[legs] == 0).all()
        and (cmd.kd[legs] == 3.0).all() and (cmd.dq[legs] == 0).all() and (cmd.tau[legs] == 0).all()
    )  # fmt: skip


def is_position(cmd) -> bool:
    return bool((cmd.kp[:12] == 20.0).all() and (np.abs(cmd.q[:12]) < 10).all())


EXIT_S = 0.2
RELAXED = SafetyConfig(exit_damping_s=EXIT_S, state_timeout_s=0.25, target_timeout_s=0.25, sender_timeout_s=0.25)


def config(port: int, **kw) -> RunnerConfig:
    # the tests are about the ways out, not about timing: a shared 2-core host may pause a
    # thread for tens of ms, which the default 50 / 60 ms watchdogs (tested on their own) would stop
    safety = kw.pop("safety", RELAXED)
    base = dict(robot_ip=LOOPBACK, robot_port=port, local_ip=LOOPBACK, local_port=0, auto_start=True, hold_s=0.05)
    base.update(kw)
    return RunnerConfig(safety=safety, **base)


def no_keys() -> Keyboard:
    return Keyboard(io.StringIO())


def assert_ends_in_damping(commands, after: float, exit_damping_s: float) -> None:
    """From `after` on (s, monotonic) every datagram is damping, at the full rate for the
    exit damping, and the last datagram on the wire is damping."""
    late = [(t, c) for t, c in commands if t > after]
    assert late and all(is_damping(c) for _, c in late), [is_damping(c) for _, c in late][:20]
    # the final run of damping datagrams: as long as the exit damping, from the 500 Hz sender:
    # at least a quarter of its rate, which a loaded 2-core host still allows (it delays the
    # sender's wake-ups: 83 of 150 datagrams at a load of 13), far above the 50 Hz policy rate
    first = len(commands)
    while first > 0 and is_damping(commands[first - 1][1]):
        first -= 1
    damping = commands[first:]
    assert damping[-1][0] - damping[0][0] >= 0.95 * exit_damping_s
    assert len(damping) >= 0.25 * 500 * exit_damping_s


# 1. Signals: SIGTERM, SIGHUP, Ctrl-Z, Ctrl-\ (and SIGINT) end the run through the exit damping


CHILD = textwrap.dedent(
    """
    import io, json, signal, sys
    from egait.hw.runner import Keyboard, Runner, RunnerConfig
    from egait.hw.safety import SafetyConfig
    # the dispositions of a run from a terminal, whatever this process inherited (nohup ignores
    # SIGHUP, a background job or a service manager SIGINT, and an ignored signal stays
    # ignored across exec)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGHUP, signal.SIG_DFL)
    signal.signal(signal.SIGQUIT, signal.SIG_DFL)  # Ctrl-\\: dies (and dumps core)
    signal.signal(signal.SIGTSTP, signal.SIG_DFL)  # Ctrl-Z: stops, sending nothing
    safety = SafetyConfig(exit_damping_s=0.3, state_timeout_s=0.25, target_timeout_s=0.25, sender_timeout_s=0.25)
    cfg = RunnerConfig(robot_ip="127.0.0.1", robot_port=int(sys.argv[1]), local_ip="127.0.0.1", auto_start=True,
                       hold_s=0.05, safety=safety)
    report = Runner(sys.argv[2], cfg, keyboard=Keyboard(io.StringIO())).run(600.0)  # ended by the signal
    print(json.dumps(report.to_dict()), flush=True)
    """
)

# starts the child with every exit signal ignored, as the worst a shell can pass on: the child
# must not depend on what the test suite itself inherited
IGNORING = "import os, signal, sys\n" + "".join(
    f"signal.signal(signal.{s}, signal.SIG_IGN)\n" for s in ("SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT", "SIGTSTP")) + \
    "os.execv(sys.executable, [sys.executable] + sys.argv[1:])\n"


@pytest.mark.parametrize("sig", ["SIGTERM", "SIGHUP", "SIGINT", "SIGQUIT", "SIGTSTP"])
def test_a_signal_ends_the_run_through_the_exit_damping(sig, policy_path):
    env = dict(os.environ, PYTHONPATH=REPO + os.pathsep + os.environ.get("PYTHONPATH", ""))
    with FakeRobot() as robot:
        proc = subprocess.Popen(
            [sys.executable, "-c", IGNORING, "-c", CHILD, str(robot.port), policy_path], stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True, cwd=REPO, env=env,
        )  # fmt: skip
        try:
            # a loaded 2-core host may take tens of seconds to start the child
            deadline = time.monotonic() + 120.0
            while (sum(is_position(c) for _, c in robot.commands(last=100)) < 100 and time.monotonic() < deadline
                   and proc.poll() is None):
                time.sleep(0.05)  # until the policy has driven the robot for 0.2 s
            t_signal = time.monotonic()
            proc.send_signal(getattr(signal, sig))
            out, err = proc.communicate(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        time.sleep(0.05)
        commands = robot.commands()
    assert proc.returncode == 0, err
    report = json.loads(out.strip().splitlines()[-1])
    assert report["stop_reason"] == sig and report["faults"] == [], report
    before = [c for t, c in commands if t < t_signal]
    assert sum(is_position(c) for c in before[-100:]) == 100  # the policy's targets until the signal
    # the runner turns to its exit damping at its next policy tick (20 ms), then closes; 0.1 s
    # leaves a loaded host time to wake the child
    assert_ends_in_damping(commands, t_signal + 0.1, exit_damping_s=0.3)


# 3. The sender thread is supervised; an exception in either thread ends the run in damping


def _fail_after(calls: int, real):
    count = [0]

    def flaky(*args, **kw):
        count[0] += 1
        if count[0] > calls:
            raise RuntimeError("injected fault")
        return real(*args, **kw)

    return flaky


@pytest.mark.parametrize("fallback_fails", [False, True])
def test_sender_exception_ends_the_run_in_damping_as_a_fault(policy_path, monkeypatch, fallback_fails):
    # the sender raises on its 120th state check (0.24 s in); if its own damping fallback
    # fails too, the policy thread sends the exit damping itself
    monkeypatch.setattr(runner_module, "check_state", _fail_after(120, runner_module.check_state))
    if fallback_fails:
        monkeypatch.setattr(Runner, "_send_damping_until_stopped", lambda self: None)
    with FakeRobot() as robot:
        runner = Runner(policy_path, config(robot.port), keyboard=no_keys())
        report = runner.run(3.0)
        commands = robot.commands()
    assert "THREAD" in report.faults and report.stop_reason == "sender thread failed", report
    assert any("sender thread: RuntimeError: injected fault" in e[2] for e in report.fault_events)
    assert report.duration_s < 0.6  # ended at the fault, not after 3 s on a frozen state
    t_fault = runner._t0 + [e[0] for e in report.fault_events if e[1] == ["THREAD"]][0]
    assert any(is_position(c) for t, c in commands if t < t_fault)
    assert_ends_in_damping(commands, t_fault + 0.03, exit_damping_s=EXIT_S)


def test_a_silent_sender_trips_the_policy_loops_watchdog(policy_path, monkeypatch):
    real = runner_module.check_state
    count = [0]

    def stalls_once(*args, **kw):
        count[0] += 1
        if count[0] == 100:
            time.sleep(0.2)  # the sender stops for 200 ms (a blocked call, a stalled thread)
        return real(*args, **kw)

    monkeypatch.setattr(runner_module, "check_state", stalls_once)
    safety = dataclasses.replace(RELAXED, sender_timeout_s=0.1)
    with FakeRobot() as robot:
        runner = Runner(policy_path, config(robot.port, safety=safety), keyboard=no_keys())
        report = runner.run(0.6)
        commands = robot.commands()
    assert report.faults == ["THREAD"] and "sender thread silent" in report.fault_events[0][2], report
    t_trip = runner._t0 + report.fault_events[0][0]
    assert all(is_damping(c) for t, c in commands if t > t_trip)  # damping as soon as it sends again


class FailingKeyboard:
    """A key source whose 15th read raises: an exception inside the policy loop."""

    def __init__(self):
        self.reads = 0

    def keys(self) -> str:
        self.reads += 1
        if self.reads == 15:
            raise OSError("injected fault")
        return ""

    def close(self) -> None:
        pass


def test_policy_loop_exception_ends_the_run_in_damping_as_a_fault(policy_path):
    with FakeRobot() as robot:
        runner = Runner(policy_path, config(robot.port), keyboard=FailingKeyboard())
        report = runner.run(3.0)
        commands = robot.commands()
    assert report.faults == ["THREAD"] and report.stop_reason == "policy loop failed", report
    assert "policy loop: OSError: injected fault" in report.fault_events[0][2]
    assert report.fault_events[0][0] < 0.5
    t_fault = runner._t0 + report.fault_events[0][0]
    assert any(is_position(c) for t, c in commands if t < t_fault)
    assert_ends_in_damping(commands, t_fault + 0.01, exit_damping_s=EXIT_S)


class Misbehaving:
    """Wraps a policy; from inference call `first` on (the 3 probes at load count), returns
    `then(call)` instead of the policy's action."""

    def __init__(self, inner, first: int, then):
        # the file is the wrapped one (its bytes verified); what misbehaves is the inference
        self.inner, self.path, self.metadata, self.session = inner, inner.path, inner.metadata, inner.session
        self.model = inner.model
        self.first, self.then, self.calls = first, then, 0

    def __call__(self, obs):
        self.calls += 1
        return self.inner(obs) if self.calls < self.first else self.then(self.calls)


def inference_error(call: int):
    raise RuntimeError("onnxruntime: injected fault")


def test_nan_action_switches_to_damping(policy_path, tmp_path):
    log_path = str(tmp_path / "nan.npy")
    policy = Misbehaving(open_policy(policy_path), first=4, then=lambda call: np.full(12, np.nan, np.float32))
    with FakeRobot() as robot:
        runner = Runner(policy, config(robot.port, log_path=log_path), keyboard=no_keys())
        report = runner.run(0.6)
        commands = robot.commands()
    assert report.faults == ["NON_FINITE"] and report.fault_events[0][2] == "non-finite action"
    t_fault = runner._t0 + report.fault_events[0][0]
    assert all(is_damping(c) for t, c in commands if t > t_fault + 0.005)  # damping while the run goes on
    records, _ = read_log(log_path)
    policy_rows = records[records["phase"] == Phase.POLICY]
    assert len(policy_rows) == 1 and np.isnan(policy_rows["action"]).all() and np.isnan(policy_rows["target"]).all()
    later = records["phase"][records["t"] > policy_rows["t"][0]]
    assert set(later.tolist()) == {Phase.FAULT, Phase.EXIT}


def test_inference_error_latches_a_policy_fault_and_damps(policy_path):
    with FakeRobot() as robot:
        runner = Runner(Misbehaving(open_policy(policy_path), 12, inference_error), config(robot.port),
                        keyboard=no_keys())
        report = runner.run(0.5)
        commands = robot.commands()
    assert report.faults == ["POLICY"] and "inference failed" in report.fault_events[0][2]
    t_fault = runner._t0 + report.fault_events[0][0]
    assert all(is_damping(c) for t, c in commands if t > t_fault + 0.005)


# 2 and 4. Policy files are checked before the first datagram


def rewrite(src: str, dst, **changes) -> str:
    """A copy of policy file `src` with metadata entries replaced (None: removed); the
    graph, and so the weights hash, stays as exported."""
    import onnx

    model = onnx.load(src)
    props = {p.key: p.value for p in model.metadata_props}
    for key, value in changes.items():
        if value is None:
            props.pop(key, None)
        else:
            props[key] = json.dumps(value)
    onnx.helper.set_model_props(model, props)
    onnx.save(model, str(dst))
    return str(dst)


NAN = float("nan")


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"kp": -20.0}, "metadata kp: must be a finite number in [0.03125, 100] N·m/rad"),
        ({"kp": 1500.0}, "metadata kp: must be a finite number in [0.03125, 100]"),  # would wrap to −548 on the wire
        ({"kp": 150.0}, "metadata kp: must be a finite number in [0.03125, 100]"),  # beyond the Go1's sensible maximum
        ({"kp": 0.01}, "metadata kp: must be a finite number in [0.03125, 100]"),  # would reach the wire as Kp 0
        ({"kd": 0.05}, "metadata kd: must be 0 or a finite number in [0.0625, 10]"),  # would reach the wire as Kd 0
        ({"kp": NAN}, "metadata kp: must be a finite number"),  # would reach the wire as Kp 0
        ({"kd": -0.5}, "metadata kd: must be 0 or a finite number in [0.0625, 10] N·m·s/rad"),
        ({"action_clip": -1.0}, "metadata action_clip: must be a finite number in (0, 100]"),
        ({"default_pose": list(GO1.default_pose[:11])}, "metadata default_pose: must be 12 finite numbers"),
        ({"default_pose": [NAN] + list(GO1.default_pose[1:])}, "metadata default_pose: must be 12 finite numbers"),
        ({"default_pose": [1.0] + list(GO1.default_pose[1:])}, "metadata default_pose: entry 0 must lie in"),
        ({"control_dt": 0.5}, "metadata control_dt: must be a finite number in [0.005, 0.1] s"),
        ({"control_dt": 0.001}, "metadata control_dt: must be a finite number in [0.005, 0.1] s"),  # cannot be held
        ({"estimated_terms": 3}, "metadata estimated_terms: must be a list of distinct names, got 3"),
        ({"estimated_terms": ["friction"]}, "metadata estimated_ranges: must be 1 [low, high] pairs"),
        ({"actuator": "servo"}, "metadata actuator: must be one of ['pd', 'go1_net', 'anydrive_lstm']"),
        ({"torque_limits": [50.0] * 12}, "metadata torque_limits: entry 0 must lie in (0, 23.7]"),
        ({"joint_action_scale": [0.25] * 11 + [-0.25]}, "metadata joint_action_scale: entry 11"),
        ({"robot": "anymal_c"}, "metadata joint_names: must name each of anymal_c's 12 joints"),
        ({"joint_names": ["FR_hip_joint"] * 12}, "metadata joint_names: must name each of go1's 12 joints once"),
        ({"kd": None}, "metadata kd: missing"),
        ({"weights_sha256": "0" * 64}, "metadata weights_sha256: the weights do not match the hash"),
        ({"weights_sha256": "xyz"}, "metadata weights_sha256: must be 64 lowercase hex digits"),
        ({"policy_sha256": "xyz"}, "metadata policy_sha256: must be 64 lowercase hex digits"),
    ],
)  # fmt: skip
def test_policy_metadata_is_checked_field_by_field(policy_path, tmp_path, changes, message):
    bad = rewrite(policy_path, tmp_path / "bad.onnx", **changes)
    with FakeRobot() as robot:
        with pytest.raises(PolicyFileError) as e:
            Runner(bad, config(robot.port)).run(1.0)
        time.sleep(0.02)
        assert robot.received == []  # refused before the first datagram
    assert str(e.value).startswith(f"{bad}: {message}"), str(e.value)
    assert "\n" not in str(e.value)


def test_exporter_refuses_what_the_runner_refuses(tmp_path):
    spec = ObsSpec()
    layers = [(np.zeros((spec.size, 12), np.float32), np.zeros(12, np.float32))]
    for robot, field in [(dataclasses.replace(GO1, kp=1500.0), "metadata kp"),
                         (dataclasses.replace(GO1, kp=NAN), "metadata kp")]:  # fmt: skip
        meta = robot_metadata(robot, spec, 0.02, 10.0, "t")
        with pytest.raises(PolicyFileError, match=field):
            build_onnx(layers, np.zeros(spec.size), np.ones(spec.size), meta, str(tmp_path / "p.onnx"))
    with pytest.raises(PolicyFileError, match="metadata action_clip"):
        build_onnx(layers, np.zeros(spec.size), np.ones(spec.size), robot_metadata(GO1, spec, 0.02, -1.0, "t"),
                   str(tmp_path / "p.onnx"))  # fmt: skip
    assert not (tmp_path / "p.onnx").exists()
    # a good file carries the hash of its graph, and its metadata reads back typed
    path = build_onnx(layers, np.zeros(spec.size), np.ones(spec.size), robot_metadata(GO1, spec, 0.02, 10.0, "t"),
                      str(tmp_path / "good.onnx"))  # fmt: skip
    meta = open_policy(path).metadata
    with open(path, "rb") as f:
        assert meta["weights_sha256"] == weights_sha256(f.read())
    typed = PolicyMetadata.from_dict(meta)
    assert typed.kp == 20.0 and typed.weights_sha256 == meta["weights_sha256"] and typed.robot is GO1


def test_policy_io_and_weights_are_checked(policy_path, tmp_path):
    # an output of [batch, 1] (broadcast to all joints) and of [batch, 24]
    for out in (1, 24):
        path = make_policy(tmp_path / f"out{out}.onnx", out=out)
        with pytest.raises(PolicyFileError, match=r"output: must be one float tensor 'actions' of shape \[batch, 12\]"):
            Runner(path)
    # one flipped byte inside the first layer's weights: onnxruntime loads it, the hash does not match
    with open(policy_path, "rb") as f:
        data = bytearray(f.read())
    w1 = np.random.default_rng(0).normal(0.0, 0.02, (ObsSpec().size, 64)).astype(np.float32)
    at = data.find(w1.tobytes()[:64])
    assert at > 0
    data[at + 101] ^= 0x40
    flipped = tmp_path / "flipped.onnx"
    flipped.write_bytes(bytes(data))
    # it would drive the robot
    assert np.isfinite(open_policy(str(flipped))(np.zeros(ObsSpec().size, np.float32))).all()
    with pytest.raises(PolicyFileError, match="weights_sha256: the weights do not match the hash written at export"):
        Runner(str(flipped))
    # a file exported before the hashes existed: refused, unless the config allows it (then reported as unverified)
    legacy_path = rewrite(policy_path, tmp_path / "legacy.onnx", weights_sha256=None, policy_sha256=None)
    # whatever program builds the Runner, a file without its hashes runs only when asked for
    with pytest.raises(PolicyFileError, match="carries no policy_sha256 and no weights_sha256: its gains, poses, "
                                              r"scales, joint order and weights are not verified: refused \(Runner"):
        Runner(legacy_path)
    legacy = Runner(legacy_path, RunnerConfig(allow_unverified=True))
    assert not legacy.policy_verified and Runner(policy_path).policy_verified


# 5. The robot's tick, not the arrival order, says which state is newest


def test_an_older_state_never_replaces_a_newer_one(policy_path, tmp_path):
    def reordering(n: int) -> LowState:
        s = standing(n)
        if n % 7 == 0:  # a reply the network held back: 40 ms older than the one before it
            s.tick -= 40
            s.q[0] = -0.3  # what the robot measured back then
        return s

    log_path = str(tmp_path / "reorder.npy")
    with FakeRobot(reordering) as robot:
        report = Runner(policy_path, config(robot.port, log_path=log_path), keyboard=no_keys()).run(0.6)
        held_back = sum(1 for n in range(1, len(robot.received) + 1) if n % 7 == 0)
    records, _ = read_log(log_path)
    seen = records[records["phase"] != Phase.WAIT]
    assert (np.diff(seen["tick"].astype(np.int64)) >= 0).all()  # never an older state than the tick before
    assert (seen["q"][:, 0] != np.float32(-0.3)).all()
    assert held_back - 3 <= report.reordered <= held_back, (report.reordered, held_back)
    assert 0 < records["reordered"][-1] <= report.reordered  # the log counts them as they happen


# 6. The target watchdog follows the policy's control_dt


def test_a_slow_policy_can_start(tmp_path):
    path = make_policy(tmp_path / "slow.onnx", control_dt=0.08)  # 12.5 Hz: longer than the old fixed 60 ms watchdog
    with FakeRobot() as robot:
        safety = dataclasses.replace(RELAXED, target_timeout_s=None)  # the default: 3 policy periods
        runner = Runner(path, config(robot.port, safety=safety), keyboard=no_keys())
        assert runner.target_timeout_s == pytest.approx(0.24)
        report = runner.run(0.7)
        commands = robot.commands()
    assert report.faults == [] and report.phase == "EXIT", report.fault_events
    assert 11.0 < report.policy_hz < 14.0 and report.policy_ticks >= 8
    records = [c for _, c in commands]
    assert sum(is_position(c) for c in records) > 0.6 * 500 * 0.6  # targets held, never a stale-target damping
    assert all(is_position(c) for c in records[75 : -int(EXIT_S * 500) - 20])  # WAIT and EXIT aside


# 7. A measured state no robot can produce trips the latch


@pytest.mark.parametrize("field, value", [("q", 1e20), ("dq", 500.0), ("accelerometer", NAN)])
def test_implausible_measurements_trip_the_latch(policy_path, field, value):
    def breaks_at_200(n: int) -> LowState:
        s = standing(n)
        if n >= 200:  # 0.4 s in, the policy driving
            arr = getattr(s, field).copy()
            arr[1] = value
            setattr(s, field, arr)
        return s

    with FakeRobot(breaks_at_200) as robot:
        runner = Runner(policy_path, config(robot.port), keyboard=no_keys())
        report = runner.run(0.6)
        commands = [c for _, c in robot.commands()]
    expected = "NON_FINITE" if np.isnan(value) else "IMPLAUSIBLE"
    assert report.faults == [expected], report.fault_events
    if expected == "IMPLAUSIBLE":
        assert "joint 1" in report.fault_events[0][2]
    assert all(is_position(c) for c in commands[150:199])
    assert all(is_damping(c) for c in commands[202:])  # the reply to datagram 200 is read by the next tick


# 8. The per-tick target rate limit


def slam(call: int) -> np.ndarray:
    """A finite action of 1e30 on every joint, alternating in sign."""
    return np.full(12, 1e30 if call % 2 else -1e30, np.float32)


@pytest.mark.parametrize("max_target_speed", [40.0, None])
def test_target_rate_limit_keeps_a_bad_policy_from_slamming_a_joint(policy_path, max_target_speed):
    with FakeRobot() as robot:
        runner = Runner(
            Misbehaving(open_policy(policy_path), 14, slam), config(robot.port, max_target_speed=max_target_speed),
            keyboard=no_keys(),
        )  # fmt: skip
        report = runner.run(0.6)
        q = np.array([c.q[:12] for _, c in robot.commands() if is_position(c)], np.float64)
    jump = float(np.max(np.abs(np.diff(q, axis=0))))
    if max_target_speed is None:  # off, as asked: the policy slams the joints from limit to limit
        assert jump > 2.0 and report.rate_limited_ticks == 0
    else:
        assert jump <= 40.0 * 0.02 + 1e-5, jump
        assert report.rate_limited_ticks >= 10 and report.faults == []
