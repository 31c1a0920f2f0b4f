"""What the runner trusts, and what it says when it must not: a policy file without its
hashes on a robot, the bytes that were hashed, a second runner for the same robot, frozen
joint encoders, a leg that follows only now and then, a tick that never counts, and fault
reasons that name what was measured.

On loopback against a scripted robot that answers each LowCmd with datagrams of the test's
choosing and records (time, sender, bytes) of every LowCmd; the LowCmds are decoded with
the specification's own format string (`test_runner_wire.on_the_wire`).
"""

import dataclasses
import importlib.util
import os
import shutil
import threading
import time

import numpy as np
import pytest
from test_runner_failsafe import FakeRobot, config, no_keys, rewrite, standing
from test_runner_wire import DEFAULT_THIGH, fault_time, on_the_wire, swapped_front_legs

from egait.export import build_onnx, robot_metadata
from egait.hw.onnx_policy import open_policy
from egait.hw.policy_file import PolicyFileError, check_policy
from egait.hw.protocol import LowState, encode_low_state
from egait.hw.report import fault_lines
from egait.hw.robot_lock import RobotBusyError, RobotLock
from egait.hw.runner import Runner
from egait.obs import ObsSpec
from egait.robots import GO1

_PATH = os.path.join(os.path.dirname(__file__), "..", "examples", "run_robot.py")
_spec = importlib.util.spec_from_file_location("run_robot_trust", _PATH)
run_robot = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(run_robot)


def states(state_of):
    """reply_of for a robot answering `encode_low_state(state_of(n))`."""
    return lambda n: encode_low_state(state_of(n))


def run(policy, reply_of, duration=1.0, **kw):
    """(report, wire, runner) of a run of `duration` s against a FakeRobot answering `reply_of`."""
    with FakeRobot(reply_of=reply_of) as robot:
        runner = Runner(policy, config(robot.port, **kw), keyboard=no_keys())
        report = runner.run(duration)
        time.sleep(0.02)
        return report, on_the_wire(robot), runner


def go1_net_policy(path) -> str:
    """A small random policy trained (so its metadata says) with the Go1 actuator network:
    what --target udp runs without --allow-actuator-mismatch."""
    spec = ObsSpec()
    rng = np.random.default_rng(0)
    layers = [(rng.normal(0.0, 0.02, (spec.size, 32)).astype(np.float32), np.zeros(32, np.float32)),
              (rng.normal(0.0, 0.05, (32, 12)).astype(np.float32), np.zeros(12, np.float32))]
    meta = robot_metadata(GO1, spec, 0.02, 10.0, "test", actuator="go1_net")
    return build_onnx(layers, np.zeros(spec.size), np.ones(spec.size), meta, str(path))


@pytest.fixture(scope="module")
def policy_path(tmp_path_factory):
    return go1_net_policy(tmp_path_factory.mktemp("trust") / "policy.onnx")


def udp_argv(policy: str, port: int, *extra: str) -> list[str]:
    return ["--policy", policy, "--target", "udp", "--robot-ip", "127.0.0.1", "--robot-port", str(port),
            "--local-port", "0", "--auto-start", "--hold", "0.05", "--exit-damping", "0.2", "--no-log", *extra]


# 1. A file without its hashes does not drive a robot


@pytest.mark.parametrize("edit", [{"kp": 5.0}, {"joint_names": swapped_front_legs()}], ids=["kp 5", "FR<->FL"])
def test_a_robot_target_refuses_a_file_whose_hash_was_removed(policy_path, tmp_path, capsys, edit):
    bad = rewrite(policy_path, tmp_path / "edited.onnx", policy_sha256=None, **edit)
    with FakeRobot(reply_of=states(standing)) as robot:
        with pytest.raises(SystemExit) as e:
            run_robot.main(udp_argv(bad, robot.port, "--duration", "0.5"))
        time.sleep(0.05)
        assert robot.received == []  # nothing sent
    out, err = capsys.readouterr()
    assert e.value.code == 2 and out == ""
    assert err.splitlines() == [
        f"run_robot.py: error: --policy: {bad} carries no policy_sha256: its gains, poses, scales, joint order and "
        f"weights are not verified; a robot runs only a file whose hashes match: export it again to a new file "
        f"({run_robot.export_again(bad)}), or pass --skip-hash-check to run it unverified"]


def test_skip_hash_check_runs_an_older_file_saying_what_is_unverified(policy_path, tmp_path, capsys):
    old = rewrite(policy_path, tmp_path / "old.onnx", policy_sha256=None, weights_sha256=None, kp=5.0)
    with FakeRobot(reply_of=states(standing)) as robot:
        code = run_robot.main(udp_argv(old, robot.port, "--duration", "0.6", "--skip-hash-check"))
        time.sleep(0.05)
        wire = on_the_wire(robot)
    out = capsys.readouterr().out
    assert code == 0
    assert (f"warning: {old} carries no policy_sha256 and no weights_sha256: its gains, poses, scales, joint order "
            "and weights are not verified (run as --skip-hash-check asks)") in out, out
    assert any(w.position(kp_raw=160) for w in wire)  # Kp 5 · 32: what the operator chose to run
    # the stand-in runs it, with the same warning
    code = run_robot.main(["--policy", old, "--auto-start", "--duration", "0.3", "--hold", "0.05",
                           "--exit-damping", "0.2", "--no-log"])
    out = capsys.readouterr().out
    assert code == 0 and (f"warning: {old} carries no policy_sha256 and no weights_sha256: its gains, poses, "
                          "scales, joint order and weights are not verified (the stand-in runs it; --target udp "
                          "refuses it)") in out, out


# 7. The hashes are of the bytes the session runs


def test_the_hash_is_checked_on_the_bytes_the_session_runs(policy_path, tmp_path):
    with open(policy_path, "rb") as f:
        data = bytearray(f.read())
    w1 = np.random.default_rng(0).normal(0.0, 0.02, (ObsSpec().size, 32)).astype(np.float32)
    at = data.find(w1.tobytes()[:64])
    assert at > 0
    data[at + 101] ^= 0x40  # one weight changed; the metadata, hashes included, as exported
    path = tmp_path / "swapped.onnx"
    path.write_bytes(bytes(data))
    policy = open_policy(str(path))  # the session runs the changed weights
    shutil.copy(policy_path, path)  # and the file on disk is the exported one again
    with pytest.raises(PolicyFileError, match="weights_sha256: the weights do not match the hash written at export"):
        check_policy(policy)
    assert check_policy(open_policy(str(path)))[1]  # opened now, it is the exported file


# 9. A metadata key written twice


def test_a_metadata_key_written_twice_is_refused(policy_path, tmp_path):
    import onnx

    model = onnx.load(policy_path)
    model.metadata_props.add(key="kp", value="5.0")  # a second kp after the exported one
    onnx.save(model, str(tmp_path / "twice.onnx"))
    assert [p.key for p in onnx.load(str(tmp_path / "twice.onnx")).metadata_props].count("kp") == 2
    with pytest.raises(PolicyFileError) as e:
        open_policy(str(tmp_path / "twice.onnx"))
    assert str(e.value) == (f"{tmp_path / 'twice.onnx'}: metadata kp: appears 2 times; each key must appear once "
                            "(the file was edited after export): export it again")


# 4. One runner per robot on a computer


def test_a_second_runner_for_the_same_robot_is_refused_in_one_line(policy_path, capsys):
    with FakeRobot(reply_of=states(standing)) as robot:
        first = Runner(policy_path, config(robot.port), keyboard=no_keys())
        reports = []
        thread = threading.Thread(target=lambda: reports.append(first.run(3.0)))
        thread.start()
        deadline = time.monotonic() + 30.0
        while len(robot.received) < 100 and time.monotonic() < deadline:
            time.sleep(0.02)
        first_address, port = first._client.local_address, robot.port
        with pytest.raises(SystemExit) as e:  # a second runner, on another local port
            run_robot.main(udp_argv(policy_path, robot.port, "--duration", "0.5"))
        second = Runner(policy_path, config(robot.port), keyboard=no_keys())  # the runner's own lock, no CLI
        with pytest.raises(RobotBusyError):
            second.run(0.5)
        assert thread.is_alive()  # the refusals came while the first was driving
        thread.join(timeout=30.0)
        senders = set(robot.senders)
        # once the first has ended, the robot is free again
        with RobotLock("127.0.0.1", robot.port):
            pass
    out, err = capsys.readouterr()
    assert e.value.code == 2 and out == ""
    lock = RobotLock("127.0.0.1", port).path
    assert [line for line in err.splitlines() if not line.startswith("egait runner: ")] == [  # the first's
        f"run_robot.py: error: --robot-ip/--robot-port: another runner (pid {os.getpid()}) drives "
        f"127.0.0.1:{port} from this computer (lock {lock}); stop it first: two controllers would interleave "
        "their targets"]
    assert senders == {first_address}  # nothing from the second
    assert not os.path.exists(lock)  # the run's lock file goes with it
    assert reports and reports[0].faults == [], reports


def test_the_robot_lock_is_released_however_its_holder_ends(tmp_path):
    import subprocess
    import sys

    holder = ("import sys, time; from egait.hw.robot_lock import RobotLock\n"
              "with RobotLock('10.0.0.7', 8007, sys.argv[1]):\n    print('held', flush=True); time.sleep(60)\n")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([os.path.dirname(os.path.dirname(__file__)),
                                                       os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.Popen([sys.executable, "-c", holder, str(tmp_path)], stdout=subprocess.PIPE, text=True, env=env)
    try:
        assert proc.stdout.readline().strip() == "held"
        with pytest.raises(RobotBusyError, match=rf"another runner \(pid {proc.pid}\) drives 10.0.0.7:8007"):
            RobotLock("10.0.0.7", 8007, str(tmp_path)).__enter__()
        with RobotLock("10.0.0.7", 8008, str(tmp_path)):  # another robot's is free
            pass
    finally:
        proc.kill()  # SIGKILL: no handler runs, the kernel drops the lock
        proc.wait()
    lock = RobotLock("10.0.0.7", 8007, str(tmp_path))
    assert os.path.exists(lock.path)  # left behind by the killed holder, and free
    with lock:
        with pytest.raises(RobotBusyError, match=rf"another runner \(pid {os.getpid()}\)"):
            RobotLock("10.0.0.7", 8007, str(tmp_path)).__enter__()
    assert os.listdir(tmp_path) == []


# 2. Frozen joint encoders under a live IMU and tick


def motors_frozen_from(n0: int, motors):
    """From reply n0 on, `motors`' records (q, dq, tauEst) as at reply n0; tick and IMU live."""
    frozen = standing(n0)

    def state_of(n: int) -> LowState:
        s = standing(n)
        if n >= n0:
            for i in motors:
                s.q[i], s.dq[i], s.tau_est[i] = frozen.q[i], frozen.dq[i], frozen.tau_est[i]
        return s

    return state_of


@pytest.mark.parametrize("motors, which", [([4], "motor record FL_1"), (range(12), "all 12 motor records")])
def test_frozen_joint_encoders_trip_state_stale(policy_path, motors, which):
    report, wire, runner = run(policy_path, states(motors_frozen_from(300, motors)), duration=1.2)
    assert report.faults == ["STATE_STALE"], report.fault_events
    reason = report.fault_events[0][2]
    assert reason.startswith(f"{which} (q, dq, tauEst) bit-identical for ") and reason.endswith(
        " ms while the tick and the IMU change: a frozen joint encoder"), reason
    t_freeze, t_fault = wire[299].t, fault_time(runner, report, "STATE_STALE")
    assert 0.1 <= t_fault - t_freeze <= 0.3  # frozen_motor_s (0.1 s) after the records froze
    assert sum(w.position() for w in wire if w.t > t_freeze) <= 0.3 * 500
    assert all(w.damping for w in wire if w.t > t_fault + 0.005)


# 5. A leg that follows now and then


def thigh_off_but_one_tick_in_eight(n0: int):
    """From reply n0 on, the FR thigh 1.5 rad behind for 105 replies (~10 policy ticks) of
    every 120: 87.5 % of the time, never 15 policy ticks in a row."""

    def state_of(n: int) -> LowState:
        s = standing(n)
        if n >= n0 and (n - n0) % 120 < 105:
            s.q[1] = DEFAULT_THIGH + 1.5
        return s

    return state_of


def test_tracking_trips_on_an_offset_present_most_of_the_time(policy_path):
    report, wire, runner = run(policy_path, states(thigh_off_but_one_tick_in_eight(300)), duration=2.0)
    assert report.faults == ["TRACKING"], report.fault_events
    assert report.fault_events[0][2].endswith(" of the last 15 ticks")
    t_fault = fault_time(runner, report, "TRACKING")
    assert t_fault - wire[299].t <= 0.8
    assert all(w.damping for w in wire if w.t > t_fault + 0.005)


# 8, 9. What a fault says


def test_a_tick_that_never_counts_is_named(policy_path):
    report, wire, runner = run(policy_path, states(lambda n: dataclasses.replace(standing(n), tick=0)), duration=0.8,
                               hold_s=0.5)  # fmt: skip
    assert report.faults == ["STATE_STALE"] and report.policy_ticks > 0
    lines = fault_lines(report)
    assert len(lines) == 1 and lines[0].startswith("fault at ")
    assert lines[0].endswith("replies repeat tick 0, which has never advanced: a robot whose LowState tick does not "
                             "count cannot run (a new state cannot be told from a replayed one))"), lines
    assert all(w.damping for w in wire if w.t > fault_time(runner, report, "STATE_STALE") + 0.005)


def corrupted(data: bytes) -> bytes:
    return data[:-1] + bytes([data[-1] ^ 1])  # a CRC that does not match


def test_no_valid_lowstate_says_so_with_the_counts(policy_path):
    report, wire, _ = run(policy_path, lambda n: corrupted(encode_low_state(standing(n))), duration=0.5)
    assert report.valid == 0 and wire and all(w.damping for w in wire)
    assert fault_lines(report) == [
        f"no valid LowState in the whole run ({report.crc_errors} datagrams, none a valid LowState "
        f"({report.crc_errors} CRC errors, 0 length errors, 0 head errors)): nothing but damping was sent"]
    # valid, then only CRC errors and short datagrams
    report, _, _ = run(policy_path, lambda n: encode_low_state(standing(n)) if n < 200 else
                       [corrupted(encode_low_state(standing(n))), b"\xfe\xef" * 10], duration=0.8)  # fmt: skip
    reason = report.fault_events[0][2]
    assert report.faults == ["STATE_STALE"] and reason.startswith("no new LowState (by tick) for "), reason
    assert " datagrams, none a valid LowState (" in reason and " CRC errors, " in reason, reason
    assert "length errors, 0 head errors" in reason and not reason.endswith(" 0 length errors, 0 head errors)")


def test_a_tick_jump_is_named_as_the_cause(policy_path):
    def reboot_at_200(n: int) -> LowState:
        s = standing(n)
        if n >= 200:
            s.tick = 2 * (n - 200)  # the robot's clock counts from 0 again
        return s

    report, _, _ = run(policy_path, states(reboot_at_200), duration=0.8)
    reason = report.fault_events[0][2]
    assert report.faults == ["STATE_STALE"], report.fault_events
    assert "tick jumped" in reason, reason


def test_an_orientation_fault_says_what_was_measured(policy_path):
    def tipping_at_200(n: int) -> LowState:
        s = standing(n)
        if n >= 200:
            s.rpy = np.array([1.25, -0.1, 0.0], np.float32)
        return s

    report, _, _ = run(policy_path, states(tipping_at_200), duration=0.6)
    assert report.faults == ["ORIENTATION"], report.fault_events
    assert report.fault_events[0][2] == "roll 1.25 rad, pitch -0.10 rad (limits ±1, ±1 rad)"


def test_a_refusal_is_its_one_line(capsys):
    with pytest.raises(SystemExit) as e:
        run_robot.main(["--duration", "nan", "--no-log"])
    assert e.value.code == 2
    assert capsys.readouterr().err.splitlines() == [
        "run_robot.py: error: --duration: must be a finite number of seconds > 0, got nan"]

