"""The Go1 MJX environment, 4 envs, its reset and step compiled once for the session
(conftest's `go1_env`)."""

import copy
import dataclasses
from operator import itemgetter

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from egait import randomization as rand
from egait import rewards as rw
from egait.config import EnvConfig, RandomizationConfig
from egait.env import Env, critic_obs_spec
from egait.robots import ROBOTS

B = 4  # conftest's BATCH
# noise and randomization as default; short episodes so that a time-out is reached quickly
CFG = EnvConfig(episode_steps=20)
HEIGHT = critic_obs_spec(CFG).slices()["trunk_height"].start  # the trunk height in the critic observation


@pytest.fixture(scope="module")
def env(go1_env):
    assert go1_env.env.config == CFG
    return go1_env.env


@pytest.fixture(scope="module")
def params(go1_env):
    return go1_env.params


@pytest.fixture(scope="module")
def reset(go1_env):
    return go1_env.reset


@pytest.fixture(scope="module")
def step(go1_env):
    return go1_env.step


@pytest.fixture(scope="module")
def base(env):
    """Batched (trunk-frame linear velocity, angular velocity, projected gravity)."""
    return jax.jit(jax.vmap(env._base))


def keys(seed):
    return jax.random.split(jax.random.PRNGKey(seed), B)


def leaves_equal(a, b, rows=slice(None)):
    return all(np.array_equal(np.asarray(x)[rows], np.asarray(y)[rows], equal_nan=True)
               for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)))


def all_finite(tree, rows=slice(None)):
    return all(np.all(np.isfinite(np.asarray(x)[rows])) for x in jax.tree.leaves(tree)
               if np.issubdtype(np.asarray(x).dtype, np.floating))


def test_default_episode_is_1000_steps():
    assert EnvConfig().episode_steps == 1000
    assert EnvConfig().control_dt * EnvConfig().episode_steps == pytest.approx(20.0)


def test_sizes(env):
    assert env.obs_size == 1620
    # the policy's 54 clean, then lin vel 3, ang vel 3, height, friction, mass, strength, 4 contacts
    assert env.critic_obs_size == 68 == env.critic_spec.step_size
    assert env.critic_spec.names == env.obs_spec.names + (
        "base_lin_vel", "base_ang_vel", "trunk_height", "friction", "added_mass", "motor_strength", "foot_contact")
    assert [t.scale[0] for t in env.critic_spec.terms[6:8]] == [2.0, 0.25]
    assert all(t.noise == 0.0 for t in env.critic_spec.terms)
    assert HEIGHT == 54 + 3 + 3
    assert env.action_size == 12


def test_reset_shapes_and_values(env, params, reset):
    s = reset(params, keys(0))
    obs = jax.vmap(env.observation)(s)
    assert obs.shape == (B, 1620)
    assert s.critic_obs.shape == (B, 68) and s.final_critic_obs.shape == (B, 68)
    assert s.obs_history.shape == (B, 30, 54)
    assert s.action.shape == (B, 12) and s.torques.shape == (B, 12)
    assert all_finite(s)
    np.testing.assert_array_equal(np.asarray(s.episode.step), 0)
    # the history repeats the first (noisy) observation
    h = np.asarray(s.obs_history)
    np.testing.assert_array_equal(h, np.repeat(h[:, :1], 30, axis=1))
    # trunk at the initial height or above it (lifted over longer sampled legs), level
    z = np.asarray(s.data.qpos[:, 2])
    assert np.all(z >= 0.34 - 1e-6) and np.all(z < 0.45)
    np.testing.assert_allclose(np.asarray(s.critic_obs[:, HEIGHT]), z, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(s.data.qpos[:, 3:7]), np.tile([1.0, 0, 0, 0], (B, 1)))
    np.testing.assert_allclose(np.asarray(s.obs_history[:, 0, 2]), -1.0, atol=0.05 + 1e-6)  # gravity z (noisy)
    # the command block is noise-free: command · (2, 2, 0.25)
    np.testing.assert_allclose(np.asarray(s.obs_history[:, -1, 3:6]), np.asarray(s.command) * [2.0, 2.0, 0.25],
                               rtol=1e-6)


@pytest.mark.parametrize("scale, noise", [((0.5, 1.5), 0.0), ((1.0, 1.0), 0.1)])
def test_reset_pose_distribution(env, scale, noise):
    n = 512
    params = env.default_params(config=dataclasses.replace(CFG, reset_joint_scale=scale, reset_joint_noise=noise))
    keys = jax.random.split(jax.random.PRNGKey(3), n)
    qpos, feet = jax.jit(jax.vmap(env.reset_pose, in_axes=(None, 0)))(params, keys)
    qpos, feet = np.asarray(qpos), np.asarray(feet)
    q0 = np.asarray(env.robot.default_pose)
    q = qpos[:, env.layout.qpos_idx]
    lo, hi = np.asarray(env.robot.joint_lower), np.asarray(env.robot.joint_upper)
    assert np.all(q >= lo - 1e-6) and np.all(q <= hi + 1e-6)
    if noise == 0.0:
        # q = q₀ · U(0.5, 1.5) where the joint range allows it, and the draws fill the interval
        inside = (q > lo + 1e-6) & (q < hi - 1e-6)
        ratio = q / q0
        assert np.all(ratio[inside] >= 0.5 - 1e-5) and np.all(ratio[inside] <= 1.5 + 1e-5)
        assert ratio.min() < 0.55 and ratio[inside].max() > 1.45
    else:
        assert np.all(np.abs(q - q0) <= 0.1 + 1e-6) and np.abs(q - q0).max() > 0.09
    # an independent check in C MuJoCo: no foot starts lower than in the default pose, and
    # the lift is no more than needed (the lowest foot is exactly as low as by default)
    m = env.mj_model
    d = mujoco.MjData(m)

    def feet_xyz(qp):
        d.qpos[:] = qp
        mujoco.mj_kinematics(m, d)
        return d.geom_xpos[env.layout.feet].copy()

    default = feet_xyz(env.layout.qpos0)[:, 2].min()
    c_feet = np.array([feet_xyz(qp) for qp in qpos[:64]])
    np.testing.assert_allclose(feet[:64], c_feet, atol=1e-5)  # the returned foot positions, lift included
    lowest = c_feet[:, :, 2].min(axis=1)
    assert np.all(lowest >= default - 1e-5)
    lifted = qpos[:64, 2] > env.robot.init_height + 1e-6
    np.testing.assert_allclose(lowest[lifted], default, atol=1e-5)


@pytest.mark.parametrize("robot", sorted(ROBOTS))
def test_reset_feet_by_leg_kinematics_match_c_mujoco(robot):
    # the reset's feet come from each leg's chain of hinges alone: C MuJoCo's full kinematics of
    # the same configuration (trunk upright anywhere, joints anywhere in their ranges) agree
    e = Env(EnvConfig(robot=robot))
    m, d = e.mj_model, mujoco.MjData(e.mj_model)
    rng = np.random.default_rng(4)
    qpos = np.repeat(e.layout.qpos0[None].astype(np.float64), 16, axis=0)
    qpos[:, :3] = rng.uniform(-5.0, 5.0, (16, 3))
    qpos[:, e.layout.qpos_idx] = rng.uniform(e.layout.joint_lower, e.layout.joint_upper, (16, e.robot.num_joints))
    got = np.asarray(jax.jit(jax.vmap(e._upright_feet))(jnp.asarray(qpos, jnp.float32)))
    for qp, feet in zip(qpos, got):
        d.qpos[:] = qp
        mujoco.mj_kinematics(m, d)
        np.testing.assert_allclose(feet, d.geom_xpos[e.layout.feet], atol=1e-5)


def test_reset_distribution_is_per_policy(env):
    # two policies of one program, two reset ranges: the ranges travel in the traced EnvParams
    p_nominal = env.default_params(config=dataclasses.replace(CFG, reset_joint_scale=(1.0, 1.0),
                                                              reset_joint_noise=0.0))
    p_wide = env.default_params(config=dataclasses.replace(CFG, reset_joint_scale=(0.5, 1.5)))
    stacked = jax.tree.map(lambda a, b: jnp.stack([a, b]), p_nominal, p_wide)
    qpos, _ = jax.jit(jax.vmap(env.reset_pose, in_axes=(0, None)))(stacked, jax.random.PRNGKey(0))
    q0 = np.asarray(env.robot.default_pose)
    np.testing.assert_allclose(np.asarray(qpos[0, env.layout.qpos_idx]), q0, atol=1e-6)
    assert np.abs(np.asarray(qpos[1, env.layout.qpos_idx]) - q0).max() > 0.05


def test_step_shapes_obs_wiring_and_noise(env, params, reset, step):
    s0 = reset(params, keys(1))
    a1 = jax.random.uniform(jax.random.PRNGKey(2), (B, 12), minval=-1, maxval=1)
    a2 = jax.random.uniform(jax.random.PRNGKey(3), (B, 12), minval=-1, maxval=1)
    s1 = step(params, s0, a1)
    s2 = step(params, s1, a2)
    for s in (s1, s2):
        assert jax.vmap(env.observation)(s).shape == (B, 1620)
        assert s.critic_obs.shape == (B, 68)
        assert all_finite(s)
        assert not np.any(np.asarray(s.terminated | s.truncated))
        assert np.all(np.asarray(s.reward) > 0)
    np.testing.assert_array_equal(np.asarray(s2.episode.step), 2)
    h1, h2 = np.asarray(s1.obs_history), np.asarray(s2.obs_history)
    # shift register: the newest row is appended, the rest moves one row towards the front
    np.testing.assert_array_equal(h2[:, :-1], h1[:, 1:])
    # action blocks: a_{t−1} and a_{t−2} (no noise, scale 1)
    np.testing.assert_allclose(h2[:, -1, 30:42], np.asarray(a2), rtol=1e-6)
    np.testing.assert_allclose(h2[:, -1, 42:54], np.asarray(a1), rtol=1e-6)
    np.testing.assert_array_equal(np.asarray(s2.action), np.asarray(a2))
    np.testing.assert_array_equal(np.asarray(s2.last_action), np.asarray(a1))
    # the critic sees the clean step; the policy's copy differs by at most the noise half-widths
    clean, noisy = np.asarray(s2.critic_obs[:, :54]), h2[:, -1]
    half = env.obs_spec.noise_vector(np)
    assert np.all(np.abs(noisy - clean) <= half + 1e-6)
    assert np.abs(noisy - clean)[:, half > 0].max() > 0.2 * half.max()
    np.testing.assert_array_equal((noisy - clean)[:, half == 0], 0.0)
    # joint state in the observation: (q − q0) and 0.05 q̇, clean in the critic
    q = np.asarray(s2.data.qpos[:, env.layout.qpos_idx])
    qd = np.asarray(s2.data.qvel[:, env.layout.qvel_idx])
    np.testing.assert_allclose(clean[:, 6:18], q - np.asarray(env.robot.default_pose), atol=1e-6)
    np.testing.assert_allclose(clean[:, 18:30], 0.05 * qd, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(np.asarray(s2.joint_vel), qd)
    # privileged part: randomization sample
    np.testing.assert_allclose(np.asarray(s2.critic_obs[:, HEIGHT + 1]), np.asarray(s2.randomization.friction))
    np.testing.assert_allclose(np.asarray(s2.critic_obs[:, HEIGHT + 2]), np.asarray(s2.randomization.added_mass))
    np.testing.assert_allclose(np.asarray(s2.critic_obs[:, HEIGHT + 3]), np.asarray(s2.randomization.motor_strength))


def test_reward_terms_match_the_reward_functions(env, params, reset, step, base):
    s = reset(params, keys(4))
    k = jax.random.PRNGKey(5)
    for _ in range(4):
        k, sub = jax.random.split(k)
        s = step(params, s, jax.random.normal(sub, (B, 12)))
    assert not np.any(np.asarray(s.terminated | s.truncated))
    lin, ang, grav = base(s.data)
    dt = CFG.control_dt
    alpha = float(params.alpha)
    en = rw.energy(s.torques, s.joint_vel, lin[:, 0], ang[:, 2], sigma_lin=1000.0, sigma_ang=500.0, clip_lin=0.2,
                   clip_ang=0.2)
    assert np.all(np.asarray(en) < 1.0)  # the robot is moving: some power
    np.testing.assert_allclose(np.asarray(s.reward_terms["energy"]), dt * alpha * np.asarray(en), rtol=1e-5)
    # the power reported is Σ|τ q̇| averaged over the substeps: non-negative
    assert np.all(np.asarray(s.power) >= 0)
    # tracking: exp(−‖cmd_xy − v_xy‖² / 0.25) · dt
    cmd = np.asarray(s.command)
    f_lin = np.exp(-np.sum((cmd[:, :2] - np.asarray(lin)[:, :2]) ** 2, -1) / 0.25)
    f_ang = np.exp(-(cmd[:, 2] - np.asarray(ang)[:, 2]) ** 2 / 0.25)
    np.testing.assert_allclose(np.asarray(s.reward_terms["tracking_lin_vel"]), dt * f_lin, rtol=1e-5)
    np.testing.assert_allclose(np.asarray(s.reward_terms["tracking_ang_vel"]), dt * 0.5 * f_ang, rtol=1e-5)
    # orientation penalty from the projected gravity
    np.testing.assert_allclose(np.asarray(s.reward_terms["orientation"]),
                               -5.0 * np.sum(np.asarray(grav)[:, :2] ** 2, -1), rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(np.asarray(s.reward_terms["torques"]), -1e-4 * np.sum(np.asarray(s.torques) ** 2, -1),
                               rtol=1e-5)
    # composition: R = (Σ positive terms, already times dt) · exp(Σ negative terms)
    t = s.reward_terms
    pos = np.asarray(t["tracking_lin_vel"] + t["tracking_ang_vel"] + t["energy"])
    np.testing.assert_allclose(np.asarray(s.reward), pos * np.exp(np.asarray(t["aux"])), rtol=1e-5)
    aux = sum(np.asarray(v) for name, v in t.items() if name not in ("tracking_lin_vel", "tracking_ang_vel",
                                                                      "energy", "aux"))
    np.testing.assert_allclose(np.asarray(t["aux"]), aux, rtol=1e-5)


def test_alpha_scales_the_energy_term(env, params, reset, step):
    s = reset(params, keys(6))
    a = jnp.full((B, 12), 0.5, jnp.float32)
    r1 = step(params, s, a)
    r2 = step(params.replace(alpha=jnp.asarray(0.25, jnp.float32)), s, a)
    np.testing.assert_allclose(np.asarray(r2.reward_terms["energy"]), 0.25 / float(params.alpha)
                               * np.asarray(r1.reward_terms["energy"]), rtol=1e-6)
    # everything but the reward is the same
    np.testing.assert_array_equal(np.asarray(r1.data.qpos), np.asarray(r2.data.qpos))


def test_termination_on_the_floor(env, params, reset, step):
    s = reset(params, keys(7))
    # legs in the default pose, so that only the trunk's placement decides
    qpos = s.data.qpos.at[:, env.layout.qpos_idx].set(jnp.asarray(env.robot.default_pose))
    upside_down = jnp.array([0.0, 1.0, 0.0, 0.0])
    qpos = qpos.at[0, 2].set(0.03)  # env 0: level, trunk below the minimal height (and in the floor)
    # env 1: on its side at 9 cm, above the minimal height; the trunk cylinders (radius 0.058, 0.04 off
    # the axis) reach 0.09 − 0.098 = −8 mm: trunk contact with the floor. Its hips turned by 0.4 rad
    # lift the lower feet 6 cm clear of the floor (in the default pose they would start 6 cm deep,
    # whose physics float rounding decides: finite or diverged on the step)
    on_side = jnp.array([np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0])
    qpos = qpos.at[1, 2].set(0.09).at[1, 3:7].set(on_side)
    qpos = qpos.at[1, env.layout.qpos_idx[::3]].set(jnp.array([0.4, -0.4, 0.4, -0.4]))
    qpos = qpos.at[2, 2].set(0.30).at[2, 3:7].set(upside_down)  # env 2: on its back but in the air
    qpos = qpos.at[3, 2].set(0.045).at[3, 3:7].set(upside_down)  # env 3: on its back on the floor
    s = s.replace(data=s.data.replace(qpos=qpos))
    n = step(params, s, jnp.zeros((B, 12)))
    np.testing.assert_array_equal(np.asarray(n.terminated), [True, True, False, True])
    np.testing.assert_array_equal(np.asarray(n.truncated), False)
    np.testing.assert_array_equal(np.asarray(n.diverged), False)
    # the ended envs start over: step 0, initial height (or above); the episode's last critic obs is kept
    np.testing.assert_array_equal(np.asarray(n.episode.step), [0, 0, 1, 0])
    assert np.all(np.asarray(n.data.qpos[:2, 2]) >= 0.34 - 1e-6)
    assert float(n.final_critic_obs[0, HEIGHT]) < 0.05
    assert float(n.final_critic_obs[1, HEIGHT]) == pytest.approx(0.09, abs=0.005)
    np.testing.assert_allclose(np.asarray(n.critic_obs[:2, HEIGHT]), np.asarray(n.data.qpos[:2, 2]), rtol=1e-6)
    np.testing.assert_array_equal(np.asarray(n.done_length), [1, 1, 0, 1])
    ended = np.array([True, True, False, True])
    np.testing.assert_allclose(np.asarray(n.done_return[ended]), np.asarray(n.reward[ended]))
    assert float(n.done_return[2]) == 0.0
    np.testing.assert_array_equal(np.asarray(n.episode.return_sum[ended]), 0.0)
    # the env in the air carries on, upside down
    assert float(n.data.qpos[2, 2]) == pytest.approx(0.30, abs=0.01)
    assert float(n.critic_obs[2, 2]) > 0.9  # projected gravity z: +1 when upside down


def test_truncation_at_the_episode_limit(env, params, reset, step):
    s = reset(params, keys(8))
    dr0 = s.randomization
    total = np.zeros(B)
    for k in range(1, 21):
        s = step(params, s, jnp.zeros((B, 12)))
        total += np.asarray(s.reward)
        assert not np.any(np.asarray(s.terminated)), f"fell at step {k}"
        if k < 20:
            assert not np.any(np.asarray(s.truncated)), f"truncated early at step {k}"
            np.testing.assert_array_equal(np.asarray(s.episode.step), k)
            np.testing.assert_array_equal(np.asarray(s.done_length), 0)
            # the randomization is constant within an episode
            assert leaves_equal(s.randomization, dr0)
    # after exactly 20 steps every env is cut by the time limit and restarted
    np.testing.assert_array_equal(np.asarray(s.truncated), True)
    np.testing.assert_array_equal(np.asarray(s.episode.step), 0)
    np.testing.assert_array_equal(np.asarray(s.done_length), 20)
    np.testing.assert_allclose(np.asarray(s.done_return), total, rtol=1e-5)
    np.testing.assert_array_equal(np.asarray(s.period_end.ended), True)
    # a new episode gets a new randomization sample
    assert np.all(np.asarray(s.randomization.friction) != np.asarray(dr0.friction))
    assert np.all(np.asarray(s.randomization.added_mass) != np.asarray(dr0.added_mass))
    # the bootstrap observation belongs to the ended episode, not to the new one
    assert not np.allclose(np.asarray(s.final_critic_obs), np.asarray(s.critic_obs))


def test_torque_clipping(env, params, reset, step):
    s = reset(params, keys(9))
    lim = np.asarray(env.robot.torque_limits, np.float32)
    thigh = np.array([j % 3 == 1 for j in range(12)])
    for sign in (1.0, -1.0):
        a = jnp.full((B, 12), sign, jnp.float32)
        huge = step(params, s, 1e6 * a)
        at_clip = step(params, s, 10.0 * a)
        # actions are clipped to ±10 before they become targets
        np.testing.assert_array_equal(np.asarray(huge.action), 10.0 * np.asarray(a))
        np.testing.assert_array_equal(np.asarray(huge.torques), np.asarray(at_clip.torques))
        tau = np.asarray(huge.torques)
        assert np.all(np.abs(tau) <= lim)
        # the thighs are driven 2.5 rad away from their target (kp·2.5 = 50 N·m, twice their
        # 23.7 N·m limit, beyond the reach of the damping within one control step): saturated,
        # exactly at the limit, in the direction of the action
        np.testing.assert_array_equal(tau[:, thigh], sign * np.broadcast_to(lim[thigh], (B, 4)))
    # a zero action (hold the default pose) stays well inside the limits
    small = step(params, s, jnp.zeros((B, 12)))
    assert np.all(np.abs(np.asarray(small.torques)) < 0.5 * lim)


def test_randomization_within_range(env, params, reset):
    rc = CFG.randomization
    samples = [reset(params, keys(100 + i)).randomization for i in range(25)]
    dr = jax.tree.map(lambda *x: np.concatenate([np.asarray(v) for v in x]), *samples)  # 100 episodes
    for name, (lo, hi) in [("friction", rc.friction), ("added_mass", rc.added_mass),
                           ("motor_strength", rc.motor_strength)]:
        v = getattr(dr, name)
        assert np.all((v >= lo) & (v <= hi)), name
        # spread over the range, not a constant
        assert v.std() > 0.2 * (hi - lo), name
    np.testing.assert_allclose(dr.gravity, np.broadcast_to([0.0, 0.0, -9.81], (100, 3)), atol=1e-5)
    np.testing.assert_array_equal(dr.restitution, 0.0)
    np.testing.assert_array_equal(dr.lag, 0)
    # the sample reaches the physics model
    one = jax.tree.map(lambda x: jnp.asarray(x[0]), samples[0])
    m = rand.randomized_model(env.mjx_model, one, env.config.randomization, env.layout)
    feet = env.layout.feet
    np.testing.assert_allclose(np.asarray(m.geom_friction[feet, 0]), float(one.friction))
    trunk = env.layout.trunk
    np.testing.assert_allclose(float(m.body_mass[trunk]), env.mj_model.body_mass[trunk] + float(one.added_mass),
                               rtol=1e-6)


def test_released_and_off_randomization():
    rel = Env(EnvConfig(randomization=RandomizationConfig.released()))
    sample = jax.vmap(lambda k: rand.sample(rel.config.randomization, rel.nominal, k))
    dr = sample(jax.random.split(jax.random.PRNGKey(0), 500))
    assert np.all((np.asarray(dr.friction) >= 0.1) & (np.asarray(dr.friction) <= 3.0))
    assert np.all((np.asarray(dr.added_mass) >= -1.0) & (np.asarray(dr.added_mass) <= 3.0))
    offset = np.asarray(dr.gravity) - np.array([0.0, 0.0, -9.81])
    assert np.all(np.abs(offset) <= 1.0 + 1e-5) and offset.std(0).min() > 0.4
    assert np.all((np.asarray(dr.restitution) >= 0.0) & (np.asarray(dr.restitution) <= 0.4))
    np.testing.assert_array_equal(np.asarray(dr.lag), 6)
    first = jax.tree.map(lambda x: x[0], dr)
    m = rand.randomized_model(rel.mjx_model, first, rel.config.randomization, rel.layout)
    np.testing.assert_allclose(np.asarray(m.opt.gravity), np.asarray(dr.gravity[0]))
    off = Env(EnvConfig(randomization=RandomizationConfig.off()))
    d = rand.sample(off.config.randomization, off.nominal, jax.random.PRNGKey(1))
    assert float(d.friction) == pytest.approx(float(off.nominal.friction))
    assert float(d.added_mass) == 0.0 and float(d.motor_strength) == 1.0 and int(d.lag) == 0
    assert rand.randomized_model(off.mjx_model, d, off.config.randomization, off.layout) is off.mjx_model


def test_same_key_same_trajectory(env, params, reset, step):
    actions = jax.random.normal(jax.random.PRNGKey(11), (5, B, 12))

    def run(seed):
        s = reset(params, keys(seed))
        for a in actions:
            s = step(params, s, a)
        return s

    a, b, c = run(20), run(20), run(21)
    assert leaves_equal(a, b)
    assert not np.allclose(np.asarray(a.obs_history), np.asarray(c.obs_history))
    assert not np.allclose(np.asarray(a.data.qpos), np.asarray(c.data.qpos))
    # the envs of one batch differ from one another
    assert not np.allclose(np.asarray(a.data.qpos[0]), np.asarray(a.data.qpos[1]))


def test_diverged_physics_resets_only_that_env(env, params, reset, step):
    s = step(params, reset(params, keys(30)), jnp.zeros((B, 12)))
    bad = s.replace(data=s.data.replace(qvel=s.data.qvel.at[0, 7].set(jnp.nan)))
    a = jnp.full((B, 12), 0.3, jnp.float32)
    clean = step(params, s, a)
    n = step(params, bad, a)
    np.testing.assert_array_equal(np.asarray(n.diverged), [True, False, False, False])
    np.testing.assert_array_equal(np.asarray(n.terminated), [True, False, False, False])
    assert float(env.metrics(n)["env/diverged_resets"]) == 1.0
    assert float(env.metrics(clean)["env/diverged_resets"]) == 0.0
    # env 0 restarted from a finite state, with a zero reward for the broken step
    assert int(n.episode.step[0]) == 0 and float(n.reward[0]) == 0.0
    assert all(float(v[0]) == 0.0 for v in n.reward_terms.values())
    # every value of env 0 is finite again (torques, power and the curriculum's period means
    # included), except the last critic observation of the broken episode, which the rollout
    # discards (a terminal step is not bootstrapped)
    assert all_finite(n.replace(final_critic_obs=n.critic_obs), rows=0)
    assert all(np.isfinite(float(v)) for v in env.metrics(n).values())
    assert np.isfinite(float(n.done_return[0]))
    # the other envs are exactly what they would have been without the NaN
    assert leaves_equal(n, clean, rows=slice(1, None))
    # the env then keeps running normally
    n2 = step(params, n, a)
    assert all_finite(n2) and not np.any(np.asarray(n2.diverged))


def test_huge_but_finite_velocities_count_as_diverged(env, params, reset, step):
    # a diverging simulation is finite for a step or two before it turns NaN; its observations
    # must never reach the policy (or the running normalizer)
    s = step(params, reset(params, keys(31)), jnp.zeros((B, 12)))
    a = jnp.zeros((B, 12))
    blowing_up = s.replace(data=s.data.replace(qvel=s.data.qvel.at[1, 8].set(1e7)))
    n = step(params, blowing_up, a)
    np.testing.assert_array_equal(np.asarray(n.diverged), [False, True, False, False])
    assert int(n.episode.step[1]) == 0 and float(n.reward[1]) == 0.0
    obs = np.asarray(jax.vmap(env.observation)(n))
    assert np.max(np.abs(obs[1])) < 10.0  # the fresh episode's first observation
    # a fast but physical joint speed is not divergence
    fast = s.replace(data=s.data.replace(qvel=s.data.qvel.at[1, 8].set(0.5 * CFG.divergence_qvel)))
    assert not np.any(np.asarray(step(params, fast, a).diverged))


def test_observations_are_clipped_to_the_spec_clip(env, params, reset):
    # joint_vel is scaled by 0.05: 900 rad/s (below the divergence limit) reads 45, and a
    # spec clip of 10 must hold it there in the policy (noise added) and the critic
    # observations. The observations of a step are `_observe`'s: jitted alone, with the
    # module's env given specs of clip 10 (no other physics step to compile)
    small = copy.copy(env)
    small.obs_spec = dataclasses.replace(env.obs_spec, clip=10.0)
    small.critic_spec = dataclasses.replace(env.critic_spec, clip=10.0)
    s = reset(params, keys(32))
    data = s.data.replace(qvel=s.data.qvel.at[:, 8].set(900.0))
    observe = jax.jit(jax.vmap(small._observe))
    noisy, critic = observe(data, s.command, s.action, s.last_action, s.randomization, s.foot_contact, keys(33))
    full_noisy, full_critic = jax.jit(jax.vmap(env._observe))(data, s.command, s.action, s.last_action,
                                                               s.randomization, s.foot_contact, keys(33))
    noisy, critic, full_noisy, full_critic = (np.asarray(x) for x in (noisy, critic, full_noisy, full_critic))
    # the default clip (100) lets 45 through; clip 10 holds the critic's value at 10 and
    # leaves every other value as it was
    assert np.max(np.abs(full_critic)) == pytest.approx(45.0, rel=1e-5)
    assert np.max(np.abs(critic)) == pytest.approx(10.0)
    np.testing.assert_array_equal(critic, np.clip(full_critic, -10.0, 10.0))
    # the policy's value is clipped clean and again with its noise: within the noise of 10
    clean = full_critic[:, :env.obs_spec.step_size]  # the critic's first block: the policy's step, clean
    over = np.abs(clean) > 10.0
    half = env.obs_spec.noise_vector(np)
    assert over.sum() == B and np.all(np.abs(noisy) <= 10.0)
    assert np.all(np.abs(noisy[over]) >= 10.0 - np.broadcast_to(half, over.shape)[over] - 1e-6)
    np.testing.assert_array_equal(noisy[~over], full_noisy[~over])


def _c_mujoco_model(env, dr):
    """The env's C MuJoCo model with one episode's sample of the default randomization written
    in by its meaning: the feet's sliding friction, the added trunk mass, gravity."""
    m = copy.deepcopy(env.mj_model)
    m.geom_friction[env.layout.feet, 0] = float(dr.friction)
    m.body_mass[env.layout.trunk] += float(dr.added_mass)
    m.opt.gravity[:] = np.asarray(dr.gravity, np.float64)
    return m


def _c_mujoco_step(env, m, d, action, dr) -> bool:
    """One control step in C MuJoCo, the control law written out: q* = q₀ + scale · clip(a),
    τ = clip(s · (Kp (q* − q) − Kd q̇), ±τ_max) on each of the 4 substeps. Returns whether no
    constraint (contact, joint limit) was active on any substep."""
    r = env.robot
    qadr, dadr = env.layout.qpos_idx, env.layout.qvel_idx
    target = np.asarray(r.default_pose) + np.asarray(r.joint_action_scale) * np.clip(action, -10.0, 10.0)
    free = True
    for _ in range(env.config.decimation):
        q, qd = d.qpos[qadr], d.qvel[dadr]
        d.ctrl[:] = np.clip(float(dr.motor_strength) * (r.kp * (target - q) - r.kd * qd),
                            -np.asarray(r.torque_limits), np.asarray(r.torque_limits))
        mujoco.mj_step(m, d)
        free = free and d.nefc == 0
    return free


def _c_mujoco_observe(env, m, data, action, last_action, dr, command):
    """The critic observation of the env's state `data` (one env's MJX data after a step) by C
    MuJoCo's geometry: the distances of the feet [4], of the lowest trunk or hip geom and of
    each thigh and calf [8] to the floor (`mj_geomDistance` on MJX's geom poses), the trunk
    frame's velocities and tilt. Returns (critic, feet, trunk, legs)."""
    r = env.robot
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = np.asarray(data.qpos), np.asarray(data.qvel)
    d.geom_xpos[:] = np.asarray(data.geom_xpos)
    d.geom_xmat[:] = np.asarray(data.geom_xmat).reshape(m.ngeom, 9)
    floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    gap = lambda g: mujoco.mj_geomDistance(m, d, int(g), floor, 1.0, None)

    def lowest(names):  # of each body, the lowest geom (but the feet)
        ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n) for n in names]
        return np.array([min(gap(g) for g in range(m.ngeom) if m.geom_bodyid[g] == b and g not in env.layout.feet)
                         for b in ids])

    feet = np.array([gap(g) for g in env.layout.feet])
    rot = np.asarray(data.xmat[env.layout.trunk])  # of the last substep's kinematics, as MJX's geom poses
    tilt = np.zeros(9)
    mujoco.mju_quat2Mat(tilt, d.qpos[3:7])  # the trunk's orientation at the end of the step
    signals = dict(gravity=-tilt.reshape(3, 3)[2], command=command,
                   joint_pos=d.qpos[env.layout.qpos_idx] - np.asarray(r.default_pose),
                   joint_vel=d.qvel[env.layout.qvel_idx],
                   action=action, last_action=last_action, base_lin_vel=rot.T @ d.qvel[:3], base_ang_vel=d.qvel[3:6],
                   trunk_height=d.qpos[2:3], friction=[float(dr.friction)], added_mass=[float(dr.added_mass)],
                   motor_strength=[float(dr.motor_strength)], foot_contact=feet < 0.0)
    critic = env.critic_spec.step(np, **{n: signals[n] for n in env.critic_spec.names})
    return critic, feet, lowest((r.trunk_body,) + r.hip_bodies).min(), lowest(r.thigh_bodies + r.calf_bodies)


CLEAR = 1e-5  # m: a geom closer to the floor than this may read either way in float32


def test_flat_rollout_matches_c_mujoco(env, params, reset, step):
    # the env on the floor plane against C MuJoCo, 25 random-action steps of episodes of 20 (an
    # auto-reset on the way). Physics: one control step in C MuJoCo from each of the env's
    # states, at float32 tolerance where no constraint acts (with one solver iteration per
    # substep, MJX's and C MuJoCo's line searches part by up to 1e-4 rad on the ground, and by
    # far more where a joint sits exactly at its limit, which float32 and float64 read apart).
    # Everything the flat path computes from the physics, on every step: the critic observation
    # (trunk-frame velocities, tilt, trunk height, foot contacts), termination and the thigh /
    # calf contacts the reward counts, by C MuJoCo's geometry on MJX's own state
    assert CFG.terrain == "flat" and not CFG.randomization.randomizes("gravity_offset")
    s = reset(params, jax.random.split(jax.random.PRNGKey(70), B))
    actions = 0.5 * np.asarray(jax.random.normal(jax.random.PRNGKey(71), (25, B, 12)))
    collision_scale = dict(CFG.reward.aux_scales)["collision"]
    contact = env.critic_spec.slices()["foot_contact"]
    free = observed = contacts = 0
    for a in actions:
        n = step(params, s, a)
        done = np.asarray(n.terminated | n.truncated)
        for b in range(B):
            dr = jax.tree.map(np.asarray, jax.tree.map(itemgetter(b), s.randomization))
            m = _c_mujoco_model(env, dr)
            if done[b]:
                continue  # the state is the next episode's first (tests of the time-out and falls)
            d = mujoco.MjData(m)
            d.qpos[:], d.qvel[:] = np.asarray(s.data.qpos[b]), np.asarray(s.data.qvel[b])
            d.qacc_warmstart[:] = np.asarray(s.data.qacc_warmstart[b])
            if _c_mujoco_step(env, m, d, a[b], dr):
                np.testing.assert_allclose(np.asarray(n.data.qpos[b]), d.qpos, rtol=1e-5, atol=1e-5)
                np.testing.assert_allclose(np.asarray(n.data.qvel[b]), d.qvel, rtol=1e-4, atol=1e-4)
                free += 1
            one = jax.tree.map(itemgetter(b), n.data)
            critic, feet, trunk, legs = _c_mujoco_observe(env, m, one, a[b], np.asarray(s.action[b]), dr,
                                                          np.asarray(n.command[b]))
            got = np.asarray(n.critic_obs[b])
            unclear = np.abs(feet) <= CLEAR
            critic[contact][unclear] = got[contact][unclear]
            np.testing.assert_allclose(got, critic, rtol=1e-5, atol=1e-5)
            assert trunk > 0.0 and float(one.qpos[2]) > CFG.min_trunk_height  # it did not fall: C MuJoCo agrees
            if np.all(np.abs(legs) > CLEAR):
                assert float(n.reward_terms["collision"][b]) == collision_scale * np.sum(legs < 0.0)
            observed += 1
            contacts += int(np.sum(feet < -CLEAR))
        s = n
    # a third of the steps in the air, the feet on the floor in many, past an auto-reset
    assert free >= 20 and observed >= 90 and contacts > 100 and np.asarray(s.episode.step).max() < 20
