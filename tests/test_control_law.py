"""The control law, written once: the MJX env, the C-MuJoCo sim-to-sim loop and the hardware
runner turn the same observation and action into the same joint targets and torques.

No MJX step is compiled: the env's joint targets and substep torque are called eagerly.
"""

import functools

import numpy as np
import pytest

from egait import actuator as act
from egait import export, robots
from egait import randomization as rand
from egait.config import EnvConfig, RandomizationConfig
from egait.env import Env
from egait.hw.policy_file import PolicyConstants
from egait.hw.policy_step import PolicyStep
from egait.hw.protocol import MODE_SERVO, NUM_MOTORS, LowState
from egait.hw.safety import position_command
from egait.hw.standin import motor_torques, net_motor_torques
from egait.obs import ObsSpec

pytest.importorskip("mujoco")
from egait import sim2sim  # noqa: E402

GO1 = robots.GO1
J = GO1.num_joints
SPEC = ObsSpec.for_joints(J, 3)


def metadata(actuator="pd"):
    return export.robot_metadata(GO1, SPEC, control_dt=0.02, action_clip=10.0, cfg_hash="test", actuator=actuator)


def joint_state(seed):
    rng = np.random.default_rng(seed)
    q = np.asarray(GO1.default_pose) + rng.uniform(-0.2, 0.2, J)
    qd = rng.uniform(-3.0, 3.0, J)
    # an action whose targets stay inside the joint ranges (the runner would clamp others)
    return q.astype(np.float32), qd.astype(np.float32), rng.uniform(-0.6, 0.6, J).astype(np.float32)


@functools.cache
def nominal_env(actuator):
    return Env(EnvConfig(actuator=actuator, randomization=RandomizationConfig.off()))


def env_law(actuator, q, qd, action):
    """The MJX env's (target, first-substep torque) for one action at a joint state."""
    env = nominal_env(actuator)
    dr = rand.sample(env.config.randomization, env.nominal, None)  # nominal: unit strength and gains, no offset
    target = env.joint_targets(action)
    tau, _ = env.motor_torque(target, q, qd, dr, act.init_history(np, J))
    return np.asarray(target), np.asarray(tau)


def sim_law(actuator, q, qd, action):
    """The sim-to-sim loop's (target, first-substep torque) after a reset, at the same state."""
    sim = sim2sim.Sim2Sim(lambda obs: np.zeros((1, J), np.float32), metadata=metadata(actuator))
    sim.reset()
    sim.data.qpos[sim.qpos_adr] = q
    sim.data.qvel[sim.dof_adr] = qd
    target = sim.joint_targets(action)
    return target, sim.torques(target)


@pytest.mark.parametrize("actuator", ["pd", "go1_net"])
def test_env_and_sim2sim_agree(actuator):
    q, qd, action = joint_state(1)
    t_env, tau_env = env_law(actuator, q, qd, action)
    t_sim, tau_sim = sim_law(actuator, q, qd, action)
    # the oracle: q* = q₀ + scale · a, written out from the robot's description
    np.testing.assert_allclose(t_env, np.asarray(GO1.default_pose) + np.asarray(GO1.joint_action_scale) * action,
                               rtol=1e-6)
    np.testing.assert_allclose(t_sim, t_env, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(tau_sim, tau_env, rtol=1e-5, atol=1e-4)
    assert np.any(tau_env != 0.0)
    # a far target: the same torques, at the limits for the PD law (the network's softsign
    # output stays far inside them)
    far = np.full(J, 10.0, np.float32)
    _, hot_env = env_law(actuator, q, qd, far)
    _, hot_sim = sim_law(actuator, q, qd, far)
    np.testing.assert_allclose(hot_sim, hot_env, rtol=1e-5, atol=1e-4)
    limits = np.asarray(GO1.torque_limits, np.float32)
    assert np.all(np.abs(hot_env) <= limits)
    if actuator == "pd":
        assert np.sum(np.abs(hot_env) == limits) >= 8, hot_env


@pytest.mark.parametrize("actuator", ["pd", "go1_net"])
def test_runner_target_and_motor_torque_match_the_env(actuator):
    q, qd, action = joint_state(2)
    c = PolicyConstants.from_metadata(metadata(actuator))
    sdk = c.joint_map.to_sdk
    state = LowState(quaternion=np.array([1.0, 0.0, 0.0, 0.0]), gyroscope=np.zeros(3),
                     accelerometer=np.array([0.0, 0.0, 9.81]), rpy=np.zeros(3),
                     q=np.concatenate([sdk(q), np.zeros(NUM_MOTORS - J)]).astype(np.float32),
                     dq=np.concatenate([sdk(qd), np.zeros(NUM_MOTORS - J)]).astype(np.float32),
                     tau_est=np.zeros(NUM_MOTORS, np.float32), foot_force=np.zeros(4, np.int16))
    tick = PolicyStep(c, lambda obs: action)(state, np.zeros(3))
    t_env, tau_env = env_law(actuator, q, qd, action)
    np.testing.assert_allclose(tick.target, t_env, rtol=1e-6, atol=1e-6)
    # the stand-in's motors run the PD law on the command the runner sends, Kp (q* − q) + Kd (0 − q̇),
    # or the actuator network a real Go1's driver is modeled by, from a zero history as the env's
    cmd = position_command(sdk(tick.target), c.kp, c.kd)
    legs = slice(0, J)
    fields = {k: np.asarray(getattr(cmd, k)[legs], np.float64) for k in ("q", "dq", "tau", "kp", "kd")}
    fields["mode"] = np.asarray(cmd.mode[legs])
    assert np.all(fields["mode"] == MODE_SERVO)
    q_m, qd_m, limits = sdk(q).astype(np.float64), sdk(qd).astype(np.float64), sdk(np.asarray(GO1.torque_limits))
    if actuator == "pd":
        tau_motor = motor_torques(fields, q_m, qd_m, 3.0, limits)
    else:
        tau_motor, _ = net_motor_torques(act.ActuatorNet.load(), act.init_history(np, J, np.float64), fields, q_m,
                                         qd_m, 3.0, limits, (GO1.kp, GO1.kd))
    np.testing.assert_allclose(c.joint_map.to_model(tau_motor), tau_env, rtol=1e-5, atol=1e-4)


def test_the_standin_network_motors_model_only_the_commands_the_network_was_fitted_to():
    net, limits = act.ActuatorNet.load(), np.full(J, 33.5)
    rng = np.random.default_rng(3)
    q_m, dq_m, target = rng.uniform(-1, 1, J), rng.uniform(-3, 3, J), rng.uniform(-1, 1, J)
    hist = rng.uniform(-0.5, 0.5, (4, J))
    cmd = {"mode": np.full(J, MODE_SERVO), "q": target, "dq": np.zeros(J), "tau": np.full(J, 0.25),
           "kp": np.full(J, GO1.kp), "kd": np.full(J, GO1.kd)}
    tau, new = net_motor_torques(net, hist, cmd, q_m, dq_m, 3.0, limits, (GO1.kp, GO1.kd))
    # the oracle: the network's formula written out for one joint at a time, plus the feed-forward
    for j in range(J):
        x = np.array([q_m[j] - target[j], hist[0, j], hist[1, j], dq_m[j], hist[2, j], hist[3, j]])
        h = x @ net.w0.T.astype(np.float64) + net.b0
        h = h / (1 + np.abs(h))
        h = h @ net.w1.T.astype(np.float64) + net.b1
        h = h / (1 + np.abs(h))
        assert tau[j] == pytest.approx(float(h @ net.w2[0] + net.b2[0]) + 0.25, rel=1e-5, abs=1e-5)
    np.testing.assert_allclose(new, np.stack([q_m - target, hist[0], dq_m, hist[2]]))
    # damping, other gains, the position term off: the ideal law, the history still advancing
    for other in ({"mode": np.zeros(J)}, {"kp": np.full(J, 40.0)}, {"q": np.full(J, 2.146e9)}):
        c = {**cmd, **other}
        tau_other, h2 = net_motor_torques(net, hist, c, q_m, dq_m, 3.0, limits, (GO1.kp, GO1.kd))
        np.testing.assert_array_equal(tau_other, motor_torques(c, q_m, dq_m, 3.0, limits))
        assert h2.shape == (4, J) and np.array_equal(h2[1], hist[0])


def test_one_mechanical_power():
    tau = np.array([[1.0, -2.0, 3.0], [-0.5, 0.0, 4.0]])
    qd = np.array([[2.0, 3.0, -1.0], [4.0, 7.0, -0.25]])
    # Σ|τ||q̇|: negative work counts as positive
    expected = [2.0 + 6.0 + 3.0, 2.0 + 0.0 + 1.0]
    np.testing.assert_array_equal(act.mechanical_power(np, tau, qd), expected)
    import jax.numpy as jnp

    from egait import metrics
    from egait.hw import safety
    np.testing.assert_allclose(np.asarray(act.mechanical_power(jnp, jnp.asarray(tau), jnp.asarray(qd))), expected)
    np.testing.assert_array_equal(metrics.mechanical_power(tau, qd), expected)
    assert safety.mechanical_power(np.r_[tau[0], np.zeros(17)], np.r_[qd[0], np.ones(17)]) == expected[0]


def test_fell_by_pose_thresholds():
    from egait.metrics import FALL_GRAVITY_Z, FALL_HEIGHT, fell_by_pose
    h = np.array([0.3, FALL_HEIGHT - 1e-3, 0.3, 0.3])
    gz = np.array([-1.0, -1.0, FALL_GRAVITY_Z + 1e-3, np.cos(np.radians(59.0)) * -1.0])
    np.testing.assert_array_equal(fell_by_pose(np, h, gz), [False, True, True, False])
