"""examples/play.py and the sim-to-sim loop beyond one Go1 policy: the robot a policy's
metadata names (ANYmal-C), the zero and random agents, the viewer's loop (headless), a file
changed after export refused as the runner refuses it, a stale export warned about, no CoT
for a robot that did not move, progress lines for a video."""

import importlib.util
import inspect
import os
import re

import numpy as np
import pytest

from egait import export, obs, robots, sim2sim, viewer
from egait.hw.onnx_policy import open_policy
from egait.robots import ANYMAL_C, GO1

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _load_play():
    spec = importlib.util.spec_from_file_location("example_play", os.path.join(REPO, "examples", "play.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


PLAY = _load_play()


def _random_policy(path, robot, observation, history_len, actuator="pd", scale=0.01):
    spec = obs.ObsSpec.for_joints(robot.num_joints, history_len, observation)
    rng = np.random.default_rng(0)
    layers = [(rng.normal(0, scale, (spec.size, 16)), np.zeros(16)),
              (rng.normal(0, scale, (16, robot.num_joints)), np.zeros(robot.num_joints))]
    meta = export.robot_metadata(robot, spec, control_dt=0.02, action_clip=10.0, cfg_hash="test", actuator=actuator)
    return export.build_onnx(layers, np.zeros(spec.size), np.ones(spec.size), meta, str(path))


@pytest.fixture(scope="module")
def anymal_onnx(tmp_path_factory):
    return _random_policy(tmp_path_factory.mktemp("anymal") / "policy.onnx", ANYMAL_C, "legged_gym", 1,
                          actuator="anydrive_lstm")


def test_an_anymal_policy_plays_on_the_robot_its_metadata_names(anymal_onnx, capsys):
    sim = sim2sim.Sim2Sim(open_policy(anymal_onnx))
    assert sim.robot is ANYMAL_C and sim.actuator == "anydrive_lstm" and sim.num_joints == 12
    log = sim2sim.run_policy(anymal_onnx, [0.5, 0.0, 0.0], seconds=0.5)
    # ANYmal-C starts at its own keyframe height, not the Go1's
    assert log.base_pos[0, 2] == pytest.approx(ANYMAL_C.init_height) and not log.fell
    assert PLAY.main(["--policy", anymal_onnx, "--seconds", "0.4"]) == 0
    out = capsys.readouterr().out
    assert "anymal_c (anydrive_lstm actuator) on flat" in out and "fell: no" in out


def test_the_zero_and_random_agents():
    zero = sim2sim.make_agent("zero", GO1)
    log = sim2sim.Sim2Sim(zero).run([1.0, 0.0, 0.0], seconds=1.0)
    assert not log.actions.any()
    # every action 0: the PD law pulls to the default pose and the robot comes to rest standing,
    # in place, its calves bent further by the load (Kp 20 N·m/rad against the trunk's weight)
    assert log.base_pos[-1, 2] > 0.2 and np.linalg.norm(log.base_pos[-1, :2] - log.base_pos[0, :2]) < 0.1
    assert np.abs(log.qd[-1]).max() < 0.5 and log.contacts[-1].all()
    np.testing.assert_allclose(log.q[-1, [0, 1, 3, 4, 6, 7, 9, 10]], np.asarray(GO1.default_pose)[[0, 1, 3, 4, 6, 7, 9,
                                                                                                   10]], atol=0.1)
    a = sim2sim.Sim2Sim(sim2sim.make_agent("random", ANYMAL_C, "anydrive_lstm", seed=3)).run([0, 0, 0], 0.2)
    b = sim2sim.Sim2Sim(sim2sim.make_agent("random", ANYMAL_C, "anydrive_lstm", seed=3)).run([0, 0, 0], 0.2)
    assert a.actions.shape == (10, 12) and np.abs(a.actions).max() <= 1.0 and a.actions.std() > 0.4
    np.testing.assert_array_equal(a.actions, b.actions)  # seeded
    assert not np.array_equal(a.actions[0], a.actions[1])  # drawn every control step
    with pytest.raises(ValueError, match="'go1_net' models the Go1's motors"):
        sim2sim.make_agent("zero", ANYMAL_C, "go1_net")
    with pytest.raises(ValueError, match=r"agent must be one of \['zero', 'random'\]"):
        sim2sim.make_agent("lazy", GO1)


def test_no_cot_for_a_robot_that_did_not_move(capsys):
    assert PLAY.main(["--agent", "zero", "--seconds", "2"]) == 0
    out = capsys.readouterr().out
    assert re.search(r"mean power: \d+\.\d W; no CoT: the zero agent did not move "
                     r"\(net speed 0\.0\d m/s < 0\.1 m/s\)", out), out
    assert not re.search(r"CoT: \d", out)
    # a random agent flails in place: its trunk jitters, but it goes nowhere
    assert PLAY.main(["--agent", "random", "--robot", "anymal_c", "--actuator", "anydrive_lstm", "--seconds", "2"]) == 0
    out = capsys.readouterr().out
    assert "no CoT: the random agent did not move" in out and not re.search(r"CoT: \d", out)
    # the shipped policy walks at 1 m/s: its CoT is printed
    assert PLAY.main(["--seconds", "2"]) == 0
    assert re.search(r"mean power: \d+\.\d W, CoT: \d+\.\d J/m", capsys.readouterr().out)


def test_a_file_changed_after_export_is_refused_and_a_stale_export_warned_about(tmp_path, capsys):
    import onnx

    path = _random_policy(tmp_path / "policy.onnx", GO1, "go1_released", 30)
    model = onnx.load(path)
    w = onnx.numpy_helper.to_array(model.graph.initializer[4]).copy()  # W0 of the first layer
    w[0, 0] += 1.0
    model.graph.initializer[4].CopyFrom(onnx.numpy_helper.from_array(w, model.graph.initializer[4].name))
    changed = str(tmp_path / "changed.onnx")
    onnx.save(model, changed)  # the metadata, its weights_sha256 included, kept as exported
    with pytest.raises(SystemExit) as e:
        PLAY.main(["--policy", changed, "--seconds", "0.1"])
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert e.value.code == 2
    assert re.match(r"^\S+: error: argument --policy: \S*changed.onnx: metadata weights_sha256: the weights do not "
                    r"match the hash written at export", last), last
    # an export older than the policy.npz beside it: played, with a warning and the command to export again
    (tmp_path / "policy.npz").write_bytes(b"trained on")
    t = os.path.getmtime(path)
    os.utime(tmp_path / "policy.npz", (t + 60, t + 60))
    assert PLAY.main(["--policy", str(tmp_path), "--seconds", "0.1"]) == 0
    out = capsys.readouterr().out
    assert re.search(r"warning: \S*policy.onnx is older than \S*policy.npz \(the run trained on after the export\): "
                     r"this plays the older policy; export it again to play the latest: python \S*export.py \S+ "
                     r"--force", out), out
    os.utime(tmp_path / "policy.npz", (t, t))  # written together, as a checkout writes them: no warning
    assert PLAY.main(["--policy", str(tmp_path), "--seconds", "0.1"]) == 0
    assert "warning" not in capsys.readouterr().out


def test_video_progress_lines(capsys):
    clock = iter(float(t) for t in range(100))
    on_step = PLAY.video_progress("out.mp4", 1.0, 0.02, clock=lambda: next(clock))
    assert all(on_step(k, None) for k in range(50))
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 10
    assert lines[0] == "video out.mp4: 10 % (0.1 of 1.0 s simulated, 1 s so far)"
    assert lines[-1] == "video out.mp4: 100 % (1.0 of 1.0 s simulated, 10 s so far)"


# ---------------------------------------------------------------------------------------------
# the viewer's loop, headless


class FakeViewer:
    """MuJoCo's passive viewer as `viewer.watch` uses it; it presses `keys` (GLFW codes) at
    given syncs and closes after `close_after` syncs."""

    def __init__(self, keys_at, close_after, presses):
        import contextlib

        import mujoco

        self.keys_at, self.close_after, self.press = keys_at, close_after, presses
        self.syncs = 0
        self.opt, self.cam = mujoco.MjvOption(), mujoco.MjvCamera()
        self.lock = contextlib.nullcontext

    def sync(self):
        self.syncs += 1
        for code in self.keys_at.get(self.syncs, ()):
            self.press(code)

    def is_running(self):
        return self.syncs < self.close_after


def test_the_viewer_loop_takes_the_runner_keys_paces_and_stops_when_closed():
    sim = sim2sim.Sim2Sim(sim2sim.make_agent("zero", GO1))
    step, limit = viewer.runner_key_settings()
    assert (step, limit) == ((0.1, 0.1, 0.1), (1.0, 0.6, 1.0))  # the runner's keyboard mode
    keys = viewer.KeyCommands((0.0, 0.0, 0.0), step, limit)
    # after sync 10 (the 10th step), W twice and J once; after sync 20, space
    fake = FakeViewer({10: (ord("W"), ord("W"), ord("J")), 20: (ord(" "),)}, close_after=30, presses=keys.press)
    now, sleeps = [0.0], []
    pace = viewer.RealTime(clock=lambda: now[0], sleep=lambda s: (sleeps.append(s), now.__setitem__(0, now[0] + s)))
    log = viewer.watch(sim, fake, keys, seconds=60.0, pace=pace)
    assert len(log) == 30 and fake.syncs == 30  # the run ends when the window closes
    np.testing.assert_allclose(log.command[:10], 0.0)
    np.testing.assert_allclose(log.command[10:20], [[0.2, 0.0, 0.1]] * 10, atol=1e-6)
    np.testing.assert_allclose(log.command[20:], 0.0)
    # with a clock that only sleeps advance, the loop waits 20 ms per control step after the first
    assert len(sleeps) == 29 and np.allclose(sleeps, 0.02)
    assert fake.opt.geomgroup[3] == 1 and fake.cam.trackbodyid == sim.trunk_id
    # the limits hold: 15 presses of W reach v_x 1.0, of A v_y 0.6; other keys do nothing
    for code in [ord("W")] * 15 + [ord("A")] * 15 + [ord("Q"), 300]:
        keys.press(code)
    np.testing.assert_allclose(keys(0.0), [1.0, 0.6, 0.0], atol=1e-6)


def test_the_viewer_loop_restarts_a_fallen_robot():
    class Limp:  # every joint driven to its lower limit: the robot collapses
        metadata = sim2sim.make_agent("zero", GO1).metadata

        def __call__(self, o):
            return np.full((1, 12), -10.0, np.float32)

    sim = sim2sim.Sim2Sim(Limp())
    keys = viewer.KeyCommands((0.0, 0.0, 0.0), (0.1,) * 3, (1.0,) * 3)
    log = viewer.watch(sim, FakeViewer({}, 150, keys.press), keys, 60.0, viewer.RealTime(sleep=lambda s: None))
    assert log.fell and len(log) == 150
    restarts = np.flatnonzero(np.abs(np.diff(log.base_pos[:, 2])) > 0.05)
    assert restarts.size >= 1 and log.base_pos[restarts[0] + 1, 2] == pytest.approx(GO1.init_height)


def test_no_display_is_one_line_and_the_viewer_api_is_there(monkeypatch, capsys):
    assert "no display (DISPLAY and WAYLAND_DISPLAY are not set)" in viewer.display_problem({}, "linux", "python")
    assert viewer.display_problem({"DISPLAY": ":0"}, "linux", "python") is None
    assert "mjpython" in viewer.display_problem({}, "darwin", "/usr/bin/python3")
    assert viewer.display_problem({}, "darwin", "/opt/bin/mjpython") is None
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(viewer.sys, "platform", "linux")
    with pytest.raises(SystemExit) as e:
        PLAY.main(["--viewer"])
    err = capsys.readouterr().err.strip().splitlines()
    assert e.value.code == 2 and "Traceback" not in "\n".join(err)  # argparse's usage, then the one line
    assert re.match(r"^\S+: error: argument --viewer: no display \(DISPLAY and WAYLAND_DISPLAY are not set\)", err[-1])
    import mujoco.viewer

    params = inspect.signature(mujoco.viewer.launch_passive).parameters
    assert {"model", "data", "key_callback"} <= set(params)


def test_agents_and_policies_do_not_mix(capsys):
    for argv, flag, message in ((["--agent", "zero", "--policy", "p.onnx"], "--agent", "not with --policy"),
                                (["--robot", "anymal_c"], "--robot", "only with --agent"),
                                (["--agent", "zero", "--robot", "anymal_c", "--actuator", "go1_net"], "--actuator",
                                 r"'go1_net' models the Go1's motors; robot 'anymal_c' needs one of"),
                                (["--viewer", "--video", "x.mp4"], "--viewer", "not with --video"),
                                (["--viewer", "--ramp-to", "2"], "--ramp-to", "not with --viewer")):
        with pytest.raises(SystemExit) as e:
            PLAY.main(argv)
        last = capsys.readouterr().err.strip().splitlines()[-1]
        assert e.value.code == 2 and re.search(rf"argument {flag}: .*{message}", last), last
    assert not os.path.exists("x.mp4")
    assert robots.ROBOTS  # (the registry the --robot choices come from)
