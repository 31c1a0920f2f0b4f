"""What reaches the robot is what was verified, and nothing the runner meets locks a run out.

On loopback, against a fake robot (`test_runner_failsafe.FakeRobot`) that answers each
LowCmd with a LowState of the test's choosing. Every LowCmd on the wire is decoded here with
the specification's own format string (`struct`, independent of egait's encoder), and the
gains are read as the int16 values the motor driver reads.
"""

import contextlib
import dataclasses
import hashlib
import json
import os
import re
import signal
import struct
import subprocess
import sys
import textwrap
import threading
import time

import numpy as np
import pytest
from test_runner_failsafe import FakeRobot, config, no_keys, rewrite, standing

from egait.export import build_onnx, robot_metadata
from egait.hw.policy_file import PolicyFileError
from egait.hw.protocol import LowState
from egait.hw.report import state_loss, summary_line
from egait.hw.runner import Runner
from egait.obs import ObsSpec
from egait.robots import GO1

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# the spec's LowCmd format (unitree_go1_lowlevel_udp.md §4), validated against the vendor library
CMD_FORMAT = "<2sBB2I2IH" + "BffhhhIII" * 20 + "B3s40sII"
HEADER_FIELDS, MOTOR_FIELDS = 8, 9


MODE, Q, DQ, TAU, KP, KD = range(6)  # a motor record's fields, in the spec's order


@dataclasses.dataclass
class Wire:
    """One LowCmd as the robot reads it: its arrival time and its 12 leg motors [12, 9]:
    mode, q, dq (float32), then tau, Kp, Kd as their raw int16 fields, and 3 reserved."""

    t: float
    legs: np.ndarray

    @property
    def damping(self) -> bool:  # q = PosStopF, dq = 0, Kp 0, Kd 3 · 16
        m = self.legs
        return bool((m[:, MODE] == 0x0A).all() and (m[:, Q] > 2e9).all() and (m[:, DQ] == 0).all()
                    and (m[:, KP] == 0).all() and (m[:, KD] == 48).all() and (m[:, TAU] == 0).all())

    def position(self, kp_raw: int = 640, kd_raw: int = 8) -> bool:  # Kp 20 · 32, Kd 0.5 · 16
        m = self.legs
        return bool((m[:, MODE] == 0x0A).all() and (np.abs(m[:, Q]) < 10).all() and (m[:, KP] == kp_raw).all()
                    and (m[:, KD] == kd_raw).all())


def on_the_wire(robot: FakeRobot) -> list[Wire]:
    out = []
    for t, data in list(robot.received):
        assert len(data) == struct.calcsize(CMD_FORMAT) == 614
        f = struct.unpack(CMD_FORMAT, data)
        out.append(Wire(t, np.array(f[HEADER_FIELDS : HEADER_FIELDS + 20 * MOTOR_FIELDS], np.float64)
                        .reshape(20, MOTOR_FIELDS)[:12]))
    return out


def make_policy(path, robot=GO1, seed=0) -> str:
    """A random-weight obs → 64 → 12 policy whose actions stay small (|a| ≲ 0.2)."""
    spec = ObsSpec()
    rng = np.random.default_rng(seed)
    layers = [(rng.normal(0.0, 0.02, (spec.size, 64)).astype(np.float32), np.zeros(64, np.float32)),
              (rng.normal(0.0, 0.05, (64, 12)).astype(np.float32), np.zeros(12, np.float32))]
    meta = robot_metadata(robot, spec, 0.02, 10.0, "test")
    return build_onnx(layers, np.zeros(spec.size), np.ones(spec.size), meta, str(path))


@pytest.fixture(scope="module")
def policy_path(tmp_path_factory):
    return make_policy(tmp_path_factory.mktemp("policy") / "policy.onnx")


def run(policy, state_of=standing, duration=0.8, **kw):
    """(report, wire, runner) of a run of `duration` s against a FakeRobot answering `state_of`."""
    with FakeRobot(state_of) as robot:
        runner = Runner(policy, config(robot.port, **kw), keyboard=no_keys())
        report = runner.run(duration)
        time.sleep(0.02)
        return report, on_the_wire(robot), runner


def fault_time(runner, report, name: str) -> float:
    """When (monotonic s) the latch first tripped `name`."""
    return runner._t0 + next(t for t, names, _ in report.fault_events if name in names)


# 1. Gains the LowCmd carries and a Go1 can use; the exporter writes no other


@pytest.mark.parametrize("kp, kd, field", [(0.01, 0.5, "kp"), (150.0, 0.5, "kp"), (20.0, 0.05, "kd"),
                                           (20.0, 12.0, "kd")])
def test_gains_the_lowcmd_cannot_carry_are_neither_written_nor_sent(policy_path, tmp_path, kp, kd, field):
    # Kp 0.01 and Kd 0.05 would reach the motors as trunc(0.32) = 0 and trunc(0.8) = 0;
    # Kp 150 and Kd 12 lie beyond what a Go1 is driven with
    with pytest.raises(PolicyFileError, match=f"metadata {field}: must be"):
        make_policy(tmp_path / "p.onnx", dataclasses.replace(GO1, kp=kp, kd=kd))
    assert os.listdir(tmp_path) == []  # no file, no temporary
    edited = rewrite(policy_path, tmp_path / "edited.onnx", kp=kp, kd=kd)
    with FakeRobot() as robot:
        with pytest.raises(PolicyFileError, match=f"edited.onnx: metadata {field}: must be .*Go1's sensible maximum"):
            Runner(edited, config(robot.port)).run(0.5)
        time.sleep(0.02)
        assert robot.received == []


@pytest.mark.parametrize("kp, kd", [(20.0, 0.5), (17.5, 0.75)])
def test_the_gains_on_the_wire_are_the_verified_ones(tmp_path, kp, kd):
    policy = make_policy(tmp_path / "p.onnx", dataclasses.replace(GO1, kp=kp, kd=kd))
    report, wire, _ = run(policy, duration=0.5)
    assert report.faults == [] and report.policy_verified, report.fault_events
    kp_raw, kd_raw = int(kp * 32), int(kd * 16)  # the motor reads Kp = raw / 32, Kd = raw / 16
    position = [w for w in wire if not w.damping]
    assert len(position) > 100 and all(w.position(kp_raw, kd_raw) for w in position)
    assert all(w.damping for w in wire if not w.position(kp_raw, kd_raw))  # nothing else was ever sent


# 1. The hash covers what the runner acts on


def swapped_front_legs():
    names = list(GO1.joint_names)
    return names[3:6] + names[0:3] + names[6:]  # FR ↔ FL: a POWER fault in 1.5 s on the stand-in


EDITS = {
    "kp": 25.0, "kd": 1.0, "action_scale": 0.3, "hip_scale": 0.6, "control_dt": 0.04, "action_clip": 5.0,
    "joint_action_scale": [0.2] * 12, "default_pose": [0.0, 0.8, -1.5] * 4, "torque_limits": [20.0] * 12,
    "joint_names": swapped_front_legs(), "actuator": "go1_net", "config_hash": "edited",
}  # fmt: skip


@pytest.mark.parametrize("key", [*EDITS, "obs_spec", "opset"])
def test_any_edit_after_export_is_refused_before_the_first_datagram(policy_path, tmp_path, key):
    import onnx

    bad = str(tmp_path / "edited.onnx")
    if key == "opset":  # the operators' meaning: same graph, another operator-set version
        model = onnx.load(policy_path)
        model.opset_import[0].version = 18
        onnx.save(model, bad)
    elif key == "obs_spec":
        spec = json.loads(ObsSpec().to_json())
        spec["terms"][3]["scale"] = [0.1] * 12  # joint velocities read 2× larger
        rewrite(policy_path, bad, obs_spec=spec)
    else:
        rewrite(policy_path, bad, **{key: EDITS[key]})
    with FakeRobot() as robot:
        with pytest.raises(PolicyFileError) as e:
            Runner(bad, config(robot.port)).run(0.5)
        time.sleep(0.02)
        assert robot.received == []
    assert str(e.value).startswith(f"{bad}: metadata policy_sha256: its graph, opset or metadata (gains, poses, "
                                   "scales, joint names, …) do not match the hash written at export"), str(e.value)
    assert str(e.value).endswith("the file was changed after export or is corrupted; export it again")


def test_the_policy_hash_is_of_the_graph_opset_and_canonical_metadata(policy_path, tmp_path):
    import onnx

    model = onnx.load(policy_path)
    props = {p.key: json.loads(p.value) for p in model.metadata_props}
    # an independent oracle: onnx's own serializer for the graph and opset, sorted compact JSON
    entries = {k: v for k, v in props.items() if k != "policy_sha256"}
    parts = [b"egait policy 1", model.graph.SerializeToString(),
             b"".join(o.SerializeToString() for o in model.opset_import),
             json.dumps(entries, sort_keys=True, separators=(",", ":"), ensure_ascii=False).encode()]
    h = hashlib.sha256()
    for part in parts:
        h.update(len(part).to_bytes(8, "little") + part)
    assert props["policy_sha256"] == h.hexdigest()
    # the same values written as other JSON text (spacing, key order) are the same metadata
    onnx.helper.set_model_props(model, {k: json.dumps(v, indent=2) for k, v in reversed(props.items())})
    onnx.save(model, str(tmp_path / "respaced.onnx"))
    assert Runner(str(tmp_path / "respaced.onnx")).policy_verified


# 1. A joint that does not follow its target


def thigh_stuck_from(n0: int):
    def state_of(n: int) -> LowState:
        s = standing(n)
        if n >= n0:
            s.q[1] = DEFAULT_THIGH + 1.5  # FR thigh held 1.5 rad behind (a stuck or miswired leg)
        return s

    return state_of


DEFAULT_THIGH = float(GO1.default_pose[1])


def test_a_joint_far_from_its_target_latches_tracking_and_damps(policy_path):
    report, wire, runner = run(policy_path, thigh_stuck_from(200), duration=1.2)
    assert report.faults == ["TRACKING"], report.fault_events
    reason = report.fault_events[0][2]
    assert re.fullmatch(r"joint 1 at 2.300 rad, 1\.[45]\d\d rad from its target, far on 12 of the last 15 ticks",
                        reason), reason
    t_stuck = wire[199].t  # the 200th reply is the first with the stuck leg
    t_fault = fault_time(runner, report, "TRACKING")
    assert 0.2 <= t_fault - t_stuck <= 0.55  # 12 policy ticks of 20 ms after the leg stopped following
    assert any(w.position() for w in wire if w.t < t_fault)
    assert all(w.damping for w in wire if w.t > t_fault + 0.005)


# 1. A frozen state stream


def frozen_from(n0: int, tick_advances: bool):
    """From reply n0 on, the sensors of reply n0 again and again; the tick frozen too, or not."""
    frozen = standing(n0)

    def state_of(n: int) -> LowState:
        if n < n0:
            return standing(n)
        if not tick_advances:
            return frozen  # the same bytes replayed
        return dataclasses.replace(frozen, tick=2 * n)

    return state_of


@pytest.mark.parametrize("tick_advances, reason", [(False, "no new LowState (by tick) for"),
                                                   (True, "LowState sensors bit-identical for")])
def test_a_frozen_state_stream_trips_state_stale(policy_path, tick_advances, reason):
    report, wire, runner = run(policy_path, frozen_from(200, tick_advances), duration=1.2)
    assert report.faults == ["STATE_STALE"] and report.fault_events[0][2].startswith(reason), report.fault_events
    t_freeze = wire[199].t
    t_fault = fault_time(runner, report, "STATE_STALE")
    assert 0.25 <= t_fault - t_freeze <= 0.45  # state_timeout_s (0.25 s here) after the stream froze
    positions_after = [w for w in wire if w.position() and w.t > t_freeze]
    assert len(positions_after) <= 0.35 * 500  # ~0.25 s of targets from the frozen state, then none
    assert all(w.damping for w in wire if w.t > t_fault + 0.005)
    assert report.repeated > 0 if not tick_advances else report.repeated == 0


# 2. A tick that jumps never locks the run out


def tick_jump_at(n0: int, kind: str):
    def state_of(n: int) -> LowState:
        s = standing(n)
        if kind == "reboot" and n >= n0:
            s.tick = 2 * (n - n0)  # the robot rebooted: its clock counts from 0 again
        elif kind == "far future" and n == n0:
            s.tick += 2**30  # one CRC-valid state from 12 days ahead
        return s

    return state_of


@pytest.mark.parametrize("kind", ["reboot", "far future"])
def test_after_a_tick_jump_the_run_goes_stale_then_resets(policy_path, kind, capfd):
    with FakeRobot(tick_jump_at(200, kind)) as robot:
        runner = Runner(policy_path, config(robot.port), keyboard=no_keys())
        timer = threading.Timer(1.0, runner.reset)  # the operator resets once the fault shows
        timer.start()
        report = runner.run(1.8)
        timer.cancel()
        time.sleep(0.02)
        wire = on_the_wire(robot)
    assert [names for _, names, _ in report.fault_events] == [["STATE_STALE"]], report.fault_events
    reason = report.fault_events[0][2]
    assert reason.startswith("no new LowState (by tick) for") or reason.startswith("LowState tick jumped"), reason
    assert report.faults == [] and report.tick_jumps == 1, report  # the reset was taken
    assert "reset refused" not in capfd.readouterr().err
    t_reset = runner._t0 + 1.0
    assert sum(w.position() for w in wire if w.t > t_reset) > 100  # the policy drives again
    assert "tick jumps 1" in summary_line(report)


def test_the_client_takes_only_newer_ticks_and_reanchors_after_a_silence():
    import socket

    from egait.hw.protocol import encode_low_state
    from egait.hw.udp import UdpClient

    server = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    server.bind(("127.0.0.1", 0))
    with UdpClient("127.0.0.1", server.getsockname()[1], "127.0.0.1", 0, reanchor_s=0.2) as client:

        def send(*ticks) -> LowState | None:
            for tick in ticks:
                server.sendto(encode_low_state(dataclasses.replace(LowState.zeros(), tick=tick)), client.local_address)
            time.sleep(0.05)
            return client.poll()

        assert send(100, 102).tick == 102
        assert send(102, 102) is None and client.stats.repeated == 2  # duplicates: no new state
        assert send(50) is None and client.stats.reordered == 1  # late
        time.sleep(0.2)  # no new state for longer than reanchor_s: the next other tick is the reference
        assert send(102) is None and client.stats.repeated == 3  # an equal tick never is
        assert send(4).tick == 4 and client.stats.tick_jumps == 1  # e.g. after a reboot
        assert send(6).tick == 6 and client.stats.tick_jumps == 1
    server.close()


# 3. Duplicated replies


def test_duplicated_replies_give_the_state_loss_of_the_replies(policy_path):
    def twice_but_every_fifth(n: int):
        return None if n % 5 == 0 else [standing(n), standing(n)]  # 20 % lost, every reply sent twice

    report, _, _ = run(policy_path, twice_but_every_fifth, duration=0.8)
    assert report.valid > 1.5 * report.sent  # 1.6 replies per command: the old figure read −60 %
    assert 0.15 <= report.state_loss <= 0.25, report
    assert report.repeated >= 0.45 * report.valid
    assert f"state loss {100 * report.state_loss:.1f}%" in summary_line(report)


def test_state_loss_counts_new_states_per_command():
    assert state_loss(1000, 1000, 0) == 0.0
    assert state_loss(1000, 900, 0) == pytest.approx(0.1)
    assert state_loss(1000, 1600, 800) == pytest.approx(0.2)  # every reply twice, 20 % lost
    assert state_loss(1000, 2500, 0) == 0.0 and state_loss(0, 0, 0) == 0.0  # never below 0
    assert state_loss(1000, 1000, 1000) == 1.0  # a frozen tick: no new state at all


# 1. Exit signals, inherited ignored or not


CHILD = textwrap.dedent(
    """
    import io, json, signal, sys
    from egait.hw.runner import Keyboard, Runner, RunnerConfig
    from egait.hw.safety import SafetyConfig
    ignored, keep = sys.argv[3].split(","), sys.argv[4] == "keep"
    for name in ("SIGINT", "SIGTERM", "SIGHUP"):  # every disposition the test relies on, set here
        signal.signal(getattr(signal, name), signal.SIG_IGN if name in ignored else signal.SIG_DFL)
    safety = SafetyConfig(exit_damping_s=0.3, state_timeout_s=0.25, target_timeout_s=0.25, sender_timeout_s=0.25)
    cfg = RunnerConfig(robot_ip="127.0.0.1", robot_port=int(sys.argv[1]), local_ip="127.0.0.1", auto_start=True,
                       hold_s=0.05, keep_ignored_sighup=keep, safety=safety)
    report = Runner(sys.argv[2], cfg, keyboard=Keyboard(io.StringIO())).run(60.0)
    print(json.dumps(report.to_dict()), flush=True)
    """
)


@contextlib.contextmanager
def runner_process(*args: str):
    """CHILD with `args`, its output piped; killed on the way out if it is still running."""
    env = dict(os.environ, PYTHONPATH=REPO + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, "-c", CHILD, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=REPO, env=env, restore_signals=True)
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()


def _drives(robot: FakeRobot, n: int, timeout_s: float, after: int = 0) -> bool:
    """Waits until the last n datagrams, all after the first `after`, are position targets;
    False on timeout."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        wire = on_the_wire(robot)
        if len(wire) >= after + n and all(w.position() for w in wire[-n:]):
            return True
        time.sleep(0.05)
    return False


@pytest.mark.parametrize("sig, ignored, keep", [
    ("SIGINT", "SIGINT", "no"),  # a job started with & from a script
    ("SIGTERM", "SIGTERM", "no"),  # a parent that ignores SIGTERM
    ("SIGHUP", "SIGHUP", "no"),  # nohup
    ("SIGTERM", "SIGHUP", "keep"),  # nohup, asked to outlive the SSH session: SIGHUP ignored, SIGTERM ends it
])  # fmt: skip
def test_an_exit_signal_inherited_ignored_still_ends_the_run(policy_path, sig, ignored, keep):
    with FakeRobot() as robot, runner_process(str(robot.port), policy_path, ignored, keep) as proc:
        assert _drives(robot, 100, timeout_s=60.0)
        if keep == "keep":
            proc.send_signal(signal.SIGHUP)  # ignored, as asked: the policy keeps driving
            assert _drives(robot, 100, timeout_s=60.0, after=len(robot.received))
        t_signal = time.monotonic()
        proc.send_signal(getattr(signal, sig))
        out, err = proc.communicate(timeout=60)
        time.sleep(0.05)
        wire = on_the_wire(robot)
    assert proc.returncode == 0, err
    report = json.loads(out.strip().splitlines()[-1])
    assert report["stop_reason"] == sig and report["faults"] == [], report
    started = [line for line in err.splitlines() if line.startswith("egait runner: ")][0]
    if keep == "keep":
        assert report["exit_signals"] == ["SIGINT", "SIGTERM", "SIGQUIT", "SIGTSTP"]
        assert started == ("egait runner: SIGINT, SIGTERM, SIGQUIT, SIGTSTP end the run (with the exit damping); "
                           "SIGHUP stays ignored, as inherited (keep_ignored_sighup)")
    else:
        assert report["exit_signals"] == ["SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT", "SIGTSTP"]
        assert started == "egait runner: SIGINT, SIGTERM, SIGHUP, SIGQUIT, SIGTSTP end the run (with the exit damping)"
    late = [w for w in wire if w.t > t_signal + 0.05]  # within a policy period (20 ms): the exit damping
    assert len(late) >= 0.5 * 500 * (0.3 - 0.05) and all(w.damping for w in late)
