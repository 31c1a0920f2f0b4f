"""Sim-to-sim: an ONNX policy runs in C MuJoCo; log shapes, observation layout, commands."""

import itertools
import os

import numpy as np
import pytest

from egait import export, obs, robots

pytest.importorskip("mujoco")
pytest.importorskip("onnxruntime")
if not os.path.exists(robots.GO1.mjcf_path):
    pytest.skip(f"the Go1 scene {robots.GO1.mjcf_path} does not exist yet", allow_module_level=True)

from egait import gait, sim2sim
from egait.hw.onnx_policy import open_policy

SPEC = obs.ObsSpec()
J = robots.GO1.num_joints


@pytest.fixture(scope="module")
def policy_path(tmp_path_factory):
    rng = np.random.default_rng(0)
    layers = [
        (rng.normal(0, 0.01, (SPEC.size, 32)), np.zeros(32)),
        (rng.normal(0, 0.01, (32, J)), np.zeros(J)),
    ]
    meta = export.robot_metadata(robots.GO1, SPEC, control_dt=0.02, action_clip=10.0, cfg_hash="test")
    path = str(tmp_path_factory.mktemp("policy") / "random.onnx")
    return export.build_onnx(layers, np.zeros(SPEC.size), np.ones(SPEC.size), meta, path)


def test_random_policy_runs_one_second(policy_path, tmp_path):
    log = sim2sim.run_policy(policy_path, [0.5, 0.0, 0.0], seconds=1.0)
    n = 50
    assert len(log) == n and log.dt == pytest.approx(0.02)
    shapes = {
        "time": (n,),
        "command": (n, 3),
        "base_pos": (n, 3),
        "base_quat": (n, 4),
        "base_lin_vel_world": (n, 3),
        "base_lin_vel_body": (n, 3),
        "base_ang_vel_world": (n, 3),
        "base_ang_vel_body": (n, 3),
        "projected_gravity": (n, 3),
        "q": (n, J),
        "qd": (n, J),
        "tau": (n, J),
        "actions": (n, J),
        "contacts": (n, 4),
        "power": (n,),
    }
    for key, shape in shapes.items():
        value = getattr(log, key)
        assert value.shape == shape, key
        assert np.all(np.isfinite(value)), key
    assert log.contacts.dtype == bool
    np.testing.assert_allclose(np.diff(log.time), 0.02)
    np.testing.assert_allclose(log.command, [[0.5, 0.0, 0.0]] * n)
    # starts from the keyframe: trunk at 0.34 m, upright, default pose, at rest
    assert log.base_pos[0, 2] == pytest.approx(robots.GO1.init_height)
    np.testing.assert_allclose(log.projected_gravity[0], [0, 0, -1], atol=1e-9)
    np.testing.assert_allclose(log.q[0], robots.GO1.default_pose, atol=1e-9)
    # torques within the motor limits, power ≥ 0, a small random policy stands
    assert np.all(np.abs(log.tau) <= np.asarray(robots.GO1.torque_limits) + 1e-9)
    assert np.all(log.power >= 0)
    assert not log.fell and np.isnan(log.fall_time)
    assert log.contacts[-10:].all(), "the feet should be on the floor after 1 s"
    assert gait.classify(log.contacts[10:], log.dt).label == "stand"
    # world and body velocities agree in norm
    np.testing.assert_allclose(
        np.linalg.norm(log.base_lin_vel_world, axis=1), np.linalg.norm(log.base_lin_vel_body, axis=1), atol=1e-9
    )

    loaded = sim2sim.SimLog.load(log.save(str(tmp_path / "run.npz")))
    for key in sim2sim.SimLog.ARRAYS:
        np.testing.assert_array_equal(getattr(loaded, key), getattr(log, key))
    assert loaded.fell == log.fell and loaded.dt == log.dt


class Recorder:
    """A policy that records its inputs and answers with a fixed small action sequence."""

    def __init__(self, metadata):
        self.metadata = metadata
        self.inputs = []

    def __call__(self, x):
        assert x.shape == (1, SPEC.size) and x.dtype == np.float32
        self.inputs.append(x[0].copy())
        k = len(self.inputs)
        return np.full((1, J), 0.01 * k, np.float32)


def test_observation_history_and_last_actions(policy_path):
    meta = open_policy(policy_path).metadata
    rec = Recorder(meta)
    command = np.array([0.8, -0.1, 0.3])
    log = sim2sim.Sim2Sim(rec).run(command, seconds=0.1)
    assert len(rec.inputs) == 5
    sl = SPEC.slices()
    H = [x.reshape(SPEC.history_len, SPEC.step_size) for x in rec.inputs]
    # first input: every row the first observation
    assert np.all(H[0] == H[0][0])
    np.testing.assert_allclose(H[0][0][sl["command"]], command * [2.0, 2.0, 0.25], rtol=1e-6)
    np.testing.assert_allclose(H[0][0][sl["gravity"]], [0, 0, -1], atol=1e-6)
    np.testing.assert_allclose(H[0][0][sl["joint_pos"]], 0.0, atol=1e-6)
    np.testing.assert_allclose(H[0][0][sl["action"]], 0.0)
    # oldest first: each input is the previous one shifted up by one row, the newest last
    for prev, cur in itertools.pairwise(H):
        np.testing.assert_array_equal(cur[:-1], prev[1:])
    # at step 3 the last action is policy output 3 (0.03) and the one before 2 (0.02)
    np.testing.assert_allclose(H[3][-1][sl["action"]], 0.03, rtol=1e-6)
    np.testing.assert_allclose(H[3][-1][sl["last_action"]], 0.02, rtol=1e-6)
    np.testing.assert_allclose(H[3][-1][sl["joint_vel"]], log.qd[3] * 0.05, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(log.actions[:, 0], 0.01 * np.arange(1, 6), rtol=1e-6)


def test_metadata_is_read_as_the_runner_reads_it(policy_path):
    from egait.hw.policy_file import PolicyFileError

    meta = open_policy(policy_path).metadata
    sim = sim2sim.Sim2Sim(Recorder(meta), metadata={"kp": 25.0, "control_dt": 0.01})
    assert (sim.kp.tolist(), sim.control_dt, sim.substeps) == ([25.0] * J, 0.01, 2)
    np.testing.assert_array_equal(sim.default_pose, np.asarray(meta["default_pose"], np.float64))
    # a gain the LowCmd cannot carry, or a missing field, is refused as the runner refuses it
    with pytest.raises(PolicyFileError, match="metadata kp"):
        sim2sim.Sim2Sim(Recorder(meta), metadata={"kp": -20.0})
    with pytest.raises(PolicyFileError, match="metadata robot: missing"):
        sim2sim.Sim2Sim(Recorder({k: v for k, v in meta.items() if k != "robot"}))
    # a plain callable without metadata runs with the robot's own constants
    bare = sim2sim.Sim2Sim(lambda x: np.zeros((1, J), np.float32))
    assert bare.obs_spec == SPEC and bare.kp.tolist() == [robots.GO1.kp] * J and bare.control_dt == 0.02


def test_command_forms_and_determinism(policy_path):
    runner = sim2sim.Sim2Sim(open_policy(policy_path))
    ramp = runner.run(sim2sim.ramp(0.0, 1.0, seconds=0.2), seconds=0.3)
    np.testing.assert_allclose(ramp.command[:, 0], np.clip(np.arange(15) * 0.02 / 0.2, 0, 1))
    rows = runner.run(np.array([[0.1, 0, 0], [0.2, 0, 0]]), seconds=0.1)
    np.testing.assert_allclose(rows.command[:, 0], [0.1, 0.2, 0.2, 0.2, 0.2])
    a = runner.run([0.5, 0.0, 0.0], seconds=0.2)
    b = runner.run([0.5, 0.0, 0.0], seconds=0.2)
    np.testing.assert_array_equal(a.q, b.q)
    with pytest.raises(ValueError, match="command must be"):
        runner.run(np.zeros((2, 2)), seconds=0.1)
    with pytest.raises(ValueError, match="video_fps"):
        runner.run([0, 0, 0], seconds=0.1, video="x.mp4", video_fps=30)


def test_missing_model_is_a_clear_error(policy_path):
    with pytest.raises(FileNotFoundError, match="MJCF model not found"):
        sim2sim.Sim2Sim(open_policy(policy_path), mjcf_path="/nonexistent/scene.xml")


def test_gl_error_message_names_the_fix():
    msg = str(sim2sim._gl_error(RuntimeError("no display")))
    assert "MUJOCO_GL=egl" in msg and "MUJOCO_GL=osmesa" in msg and "libosmesa6" in msg


def test_play_script_writes_log_plot_and_video(policy_path, tmp_path):
    """examples/play.py end to end, in a fresh process so that MUJOCO_GL applies."""
    import subprocess
    import sys

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"), PYTHONPATH=root)
    args = ["--policy", policy_path, "--vx", "0.5", "--seconds", "0.4", "--log", str(tmp_path / "run.npz")]
    args += ["--gait-plot", str(tmp_path / "gait"), "--video", str(tmp_path / "run.mp4"), "--fps", "25"]
    out = subprocess.run(
        [sys.executable, os.path.join(root, "examples", "play.py"), *args],
        capture_output=True,
        text=True,
        env=env,
        cwd=root,
        timeout=120,
    )
    if out.returncode != 0 and ("OpenGLUnavailable" in out.stderr or "pip install imageio" in out.stderr):
        pytest.skip(f"no offscreen OpenGL or imageio here: {out.stderr.strip().splitlines()[-1]}")
    assert out.returncode == 0, out.stderr
    assert "fell: no" in out.stdout and "mean achieved v_x" in out.stdout
    # rendering says how far it got, and what it wrote
    assert f"video {tmp_path / 'run.mp4'}: 100 % (0.4 of 0.4 s simulated" in out.stdout
    assert f"video: {tmp_path / 'run.mp4'} (0.4 s, rendered in" in out.stdout
    assert sim2sim.SimLog.load(str(tmp_path / "run.npz")).q.shape == (20, J)
    assert os.path.getsize(tmp_path / "gait.png") > 0
    assert os.path.getsize(tmp_path / "run.mp4") > 0
