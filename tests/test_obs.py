"""The observation layout shared by training and hardware: sizes, history order, scaling,
JSON, and the orientation helpers (numpy oracles)."""

import dataclasses
import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from egait import actuator, obs
from egait.obs import ObsSpec, ObsTerm

SPEC = ObsSpec()
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def signals(value, batch=()):
    """One step's raw signals where every element of term k equals value + k / 10."""
    return {t.name: np.full(batch + (t.size,), value + k / 10.0, np.float32) for k, t in enumerate(SPEC.terms)}


def test_sizes_and_order():
    assert SPEC.names == ("gravity", "command", "joint_pos", "joint_vel", "action", "last_action")
    assert [t.size for t in SPEC.terms] == [3, 3, 12, 12, 12, 12]
    assert SPEC.step_size == 54
    assert SPEC.history_len == 30
    assert SPEC.size == 1620
    sl = SPEC.slices()
    assert sl["gravity"] == slice(0, 3) and sl["command"] == slice(3, 6)
    assert sl["joint_pos"] == slice(6, 18) and sl["joint_vel"] == slice(18, 30)
    assert sl["action"] == slice(30, 42) and sl["last_action"] == slice(42, 54)
    assert ObsSpec.for_joints(8, history_len=5).step_size == 3 + 3 + 4 * 8
    assert ObsSpec.for_joints(8, history_len=5).size == 5 * 38


def test_scale_and_noise_vectors():
    s = SPEC.scale_vector(np)
    n = SPEC.noise_vector(np)
    assert s.shape == (54,) and n.shape == (54,) and s.dtype == np.float32
    expect_s = np.concatenate([np.ones(3), [2.0, 2.0, 0.25], np.ones(12), np.full(12, 0.05), np.ones(24)])
    np.testing.assert_allclose(s, expect_s)
    # noise in observation units = noise · scale: gravity 0.05, joint_pos 0.01, joint_vel 1.5 · 0.05
    expect_n = np.concatenate([np.full(3, 0.05), np.zeros(3), np.full(12, 0.01), np.full(12, 0.075), np.zeros(24)])
    np.testing.assert_allclose(n, expect_n, rtol=1e-6)


def test_step_scales_and_concatenates():
    sig = {
        "gravity": np.array([0.1, -0.2, -0.97]),
        "command": np.array([1.0, -0.5, 2.0]),
        "joint_pos": np.arange(12) / 10.0,
        "joint_vel": np.arange(12) * 2.0,
        "action": -np.arange(12.0),
        "last_action": np.ones(12),
    }
    o = SPEC.step(np, **sig)
    assert o.shape == (54,) and o.dtype == np.float32
    np.testing.assert_allclose(o[0:3], [0.1, -0.2, -0.97], rtol=1e-6)
    # command · (2, 2, 0.25)
    np.testing.assert_allclose(o[3:6], [2.0, -1.0, 0.5])
    np.testing.assert_allclose(o[6:18], np.arange(12) / 10.0, rtol=1e-6)
    # joint velocity · 0.05
    np.testing.assert_allclose(o[18:30], np.arange(12) * 0.1, rtol=1e-6)
    np.testing.assert_allclose(o[30:42], -np.arange(12.0))
    np.testing.assert_allclose(o[42:54], 1.0)
    # batched signals
    ob = SPEC.step(np, **{k: np.broadcast_to(v, (2, 5) + v.shape) for k, v in sig.items()})
    assert ob.shape == (2, 5, 54)
    np.testing.assert_allclose(ob[1, 3], o)


def test_step_rejects_missing_or_extra_signals():
    sig = signals(0.0)
    del sig["joint_vel"]
    with pytest.raises(ValueError, match="joint_vel"):
        SPEC.step(np, **sig)
    with pytest.raises(ValueError, match="clock"):
        SPEC.step(np, clock=np.zeros(4), **signals(0.0))


def test_history_is_oldest_first_and_flattens_row_major():
    spec = ObsSpec(history_len=4)
    first, a, b, c = (np.full(54, v, np.float32) + np.arange(54, dtype=np.float32) / 100 for v in (1, 2, 3, 4))
    h = spec.init_history(np, first)
    # an episode starts with every row holding the first observation
    assert h.shape == (4, 54)
    for row in h:
        np.testing.assert_array_equal(row, first)
    for x in (a, b, c):
        h = spec.push(np, h, x)
    # oldest first, newest last: [first, a, b, c]
    np.testing.assert_array_equal(h[0], first)
    np.testing.assert_array_equal(h[1], a)
    np.testing.assert_array_equal(h[2], b)
    np.testing.assert_array_equal(h[3], c)
    flat = spec.flatten(h)
    assert flat.shape == (4 * 54,)
    # row-major: step k occupies [54 k, 54 (k + 1))
    np.testing.assert_array_equal(flat[:54], first)
    np.testing.assert_array_equal(flat[54:108], a)
    np.testing.assert_array_equal(flat[-54:], c)
    # one more push drops the oldest
    h = spec.push(np, h, first * 0)
    np.testing.assert_array_equal(h[0], a)
    np.testing.assert_array_equal(h[-1], 0.0)


def test_history_batched_with_jax():
    import jax.numpy as jnp

    spec = ObsSpec(history_len=3)
    steps = [jnp.stack([jnp.full(54, 10.0 * e + t) for e in range(2)]) for t in range(3)]  # [2 envs, 54]
    h = spec.init_history(jnp, steps[0])
    assert h.shape == (2, 3, 54)
    h = spec.push(jnp, h, steps[1])
    h = spec.push(jnp, h, steps[2])
    flat = np.asarray(spec.flatten(h))
    assert flat.shape == (2, 162)
    for e in range(2):
        # rows: t = 0, 1, 2 oldest → newest
        np.testing.assert_array_equal(flat[e].reshape(3, 54)[:, 0], [10.0 * e, 10.0 * e + 1, 10.0 * e + 2])


def test_json_round_trip():
    for spec in (SPEC, ObsSpec.for_joints(8, history_len=7)):
        back = ObsSpec.from_json(spec.to_json())
        assert back == spec
        assert back.size == spec.size
        np.testing.assert_array_equal(back.scale_vector(np), spec.scale_vector(np))


def test_step_clips_every_value():
    spec = dataclasses.replace(SPEC, clip=5.0)
    z = np.zeros(12)
    out = spec.step(np, gravity=[0.0, 0.0, -1.0], command=[4.0, -4.0, 1.0], joint_pos=z,
                    joint_vel=np.full(12, 1e12), action=z, last_action=z)
    sl = spec.slices()
    np.testing.assert_array_equal(out[sl["command"]], [5.0, -5.0, 0.25])  # 8 and −8 clipped
    np.testing.assert_array_equal(out[sl["joint_vel"]], 5.0)
    assert ObsSpec().clip == 100.0  # legged_gym's clip_observations


def test_json_without_clip_reads_the_default():
    d = json.loads(ObsSpec(clip=7.0).to_json())
    assert ObsSpec.from_json(json.dumps(d)).clip == 7.0
    del d["clip"]
    assert ObsSpec.from_json(json.dumps(d)).clip == 100.0


def test_spec_validation():
    with pytest.raises(ValueError, match="clip"):
        ObsSpec(clip=0.0)
    with pytest.raises(ValueError, match="history_len"):
        ObsSpec(history_len=0)
    with pytest.raises(ValueError, match="order"):
        ObsSpec(order="newest_first")
    with pytest.raises(ValueError, match="duplicate"):
        ObsSpec(terms=(ObsTerm("a", 1, (1.0,), 0.0), ObsTerm("a", 1, (1.0,), 0.0)))
    with pytest.raises(ValueError, match="size"):
        ObsTerm("a", 0, (), 0.0)
    with pytest.raises(ValueError, match="scale"):
        ObsTerm("a", 2, (1.0,), 0.0)
    with pytest.raises(ValueError, match="noise"):
        ObsTerm("a", 1, (1.0,), -0.1)


# ---------------------------------------------------------------------------------------------
# orientation


def quat_to_matrix(q):
    """Rotation matrix of a unit quaternion (w, x, y, z), body → world."""
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def axis_angle_quat(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])


def test_projected_gravity_identity_and_known_rotations():
    np.testing.assert_allclose(obs.projected_gravity(np, np.array([1.0, 0, 0, 0])), [0, 0, -1], atol=1e-12)
    # pitched nose-down by 90° about +y: the body x axis points down, gravity along +x in the body
    q = axis_angle_quat([0, 1, 0], np.pi / 2)
    np.testing.assert_allclose(obs.projected_gravity(np, q), [1, 0, 0], atol=1e-12)
    # rolled 90° about +x: body y axis points up, gravity along −y in the body
    q = axis_angle_quat([1, 0, 0], np.pi / 2)
    np.testing.assert_allclose(obs.projected_gravity(np, q), [0, -1, 0], atol=1e-12)
    # upside down
    np.testing.assert_allclose(obs.projected_gravity(np, np.array([0.0, 1, 0, 0])), [0, 0, 1], atol=1e-12)
    # yaw does not change the gravity direction
    q = axis_angle_quat([0, 0, 1], 1.234)
    np.testing.assert_allclose(obs.projected_gravity(np, q), [0, 0, -1], atol=1e-12)


def test_projected_gravity_matches_rotation_matrix_on_random_quaternions():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(100, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    got = obs.projected_gravity(np, q)
    expect = np.stack([quat_to_matrix(qi).T @ np.array([0, 0, -1.0]) for qi in q])
    np.testing.assert_allclose(got, expect, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(got, axis=1), 1.0, atol=1e-12)


def test_rpy_quat_round_trip():
    rng = np.random.default_rng(1)
    rpy = np.stack([rng.uniform(-np.pi, np.pi, 200), rng.uniform(-1.5, 1.5, 200), rng.uniform(-np.pi, np.pi, 200)],
                   axis=1)
    q = obs.rpy_to_quat(np, rpy)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(obs.quat_to_rpy(np, q), rpy, atol=1e-9)
    # ZYX intrinsic: R = Rz(yaw) · Ry(pitch) · Rx(roll)
    r, p, y = 0.3, -0.4, 1.1
    rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    np.testing.assert_allclose(quat_to_matrix(obs.rpy_to_quat(np, np.array([r, p, y]))), rz @ ry @ rx, atol=1e-12)


def test_joint_targets():
    q0 = np.arange(12) / 10.0
    scale = np.full(12, 0.25)
    a = np.linspace(-20, 20, 12)
    got = actuator.joint_targets(np, a, q0, scale, clip=10.0)
    np.testing.assert_allclose(got, q0 + 0.25 * np.clip(a, -10, 10), rtol=1e-6)


def test_obs_imports_without_jax():
    code = textwrap.dedent(f"""
        import importlib.abc, sys
        class NoJax(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path=None, target=None):
                if name == "jax" or name.startswith("jax.") or name == "jaxlib" or name.startswith("jaxlib."):
                    raise ImportError("jax is blocked in this test: " + name)
                return None
        sys.meta_path.insert(0, NoJax())
        try:
            import jax
        except ImportError:
            pass
        else:
            raise SystemExit("the blocker did not work")
        sys.path.insert(0, {REPO!r})
        import numpy as np
        from egait import obs
        spec = obs.ObsSpec()
        h = spec.init_history(np, np.zeros(spec.step_size))
        assert spec.flatten(h).shape == (1620,)
        assert not any(m == "jax" or m.startswith("jax.") for m in sys.modules), "jax was imported"
        print("ok")
    """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "ok"
