"""ANYmal-C on flat ground as legged_gym trains it: the legged_gym observation set against a
hand-built vector, the `anymal-flat` presets, the env's air-time state and additive reward,
the hardware runner refusing the policy, and (slow) both presets training."""

import dataclasses
import importlib.util
import json
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from egait import policy_io, presets, rewards
from egait.config import EnvConfig, NoiseConfig, get_reward_preset
from egait.export import build_onnx, robot_metadata
from egait.hw.onnx_policy import open_policy
from egait.hw.policy_file import PolicyConstants, PolicyFileError, PolicyMetadata
from egait.obs import OBSERVATIONS, ObsSpec, critic_spec, projected_gravity
from egait.policy_axis import check_same_program
from egait.robots import ANYMAL_C, GO1

SPEC = ObsSpec.for_joints(12, 1, "legged_gym")


def legged_gym_by_hand(lin, ang, grav, cmd, dq, qd, act):
    """legged_gym's compute_observations (no heights): each block times its obs scale, concatenated."""
    return np.concatenate([lin * 2.0, ang * 0.25, grav, cmd * np.array([2.0, 2.0, 0.25]), dq * 1.0, qd * 0.05,
                           act]).astype(np.float32)


def test_legged_gym_layout_against_a_hand_built_vector():
    assert SPEC.name == "legged_gym" and SPEC.step_size == 48 and SPEC.size == 48 and SPEC.history_len == 1
    assert SPEC.names == ("base_lin_vel", "base_ang_vel", "gravity", "command", "joint_pos", "joint_vel", "action")
    rng = np.random.default_rng(0)
    sig = dict(base_lin_vel=rng.normal(size=3), base_ang_vel=rng.normal(size=3), gravity=rng.normal(size=3),
               command=rng.normal(size=3), joint_pos=rng.normal(size=12), joint_vel=rng.normal(0, 5, 12),
               action=rng.normal(size=12))
    want = legged_gym_by_hand(sig["base_lin_vel"], sig["base_ang_vel"], sig["gravity"], sig["command"],
                              sig["joint_pos"], sig["joint_vel"], sig["action"])
    np.testing.assert_allclose(SPEC.step(np, **sig), want, rtol=1e-6)
    # legged_gym's noise_scale_vec: noise × obs scale per block (lin 0.1·2, ang 0.2·0.25, gravity
    # 0.05, no command noise, dof_pos 0.01, dof_vel 1.5·0.05, no action noise)
    noise = np.concatenate([[0.2] * 3, [0.05] * 3, [0.05] * 3, [0.0] * 3, [0.01] * 12, [0.075] * 12, [0.0] * 12])
    np.testing.assert_allclose(SPEC.noise_vector(np), noise, rtol=1e-6)
    # the trained spec carries NoiseConfig's half-widths by term (its defaults are legged_gym's)
    assert NoiseConfig().by_term()["base_lin_vel"] == 0.1 and NoiseConfig(enabled=False).by_term() == {}
    trained = policy_io.trained_obs_spec(presets.anymal_flat().env)
    np.testing.assert_allclose(trained.noise_vector(np), noise, rtol=1e-6)
    # the Go1 set is unchanged
    assert ObsSpec().name == "go1_released" and ObsSpec().step_size == 54 and ObsSpec() == ObsSpec.for_joints(12)


def test_observation_registry_and_json():
    assert sorted(OBSERVATIONS) == ["go1_released", "legged_gym"]
    with pytest.raises(ValueError, match=r"^observation set must be one of \['go1_released', 'legged_gym'\], "
                                         r"got 'rsl'$"):
        ObsSpec.for_joints(12, 1, "rsl")
    with pytest.raises(ValueError, match=r"^EnvConfig.observation must be one of \['go1_released', 'legged_gym'\]"):
        EnvConfig(observation="rsl")
    assert ObsSpec.from_json(SPEC.to_json()) == SPEC
    # a file written before the name existed holds the Go1 set
    old = json.loads(ObsSpec().to_json())
    del old["name"]
    assert ObsSpec.from_json(json.dumps(old)).name == "go1_released"


def test_critic_reads_the_base_velocities_once():
    c = critic_spec(SPEC)
    assert c.names[:7] == SPEC.names and c.names.count("base_lin_vel") == 1 and c.names.count("base_ang_vel") == 1
    # 48 + trunk height, friction, added mass, motor strength + 4 foot contacts
    assert c.step_size == 48 + 4 + 4


def test_anymal_flat_presets():
    base, energy = presets.get_preset("anymal-flat"), presets.get_preset("anymal-flat-energy")
    e = base.env
    assert (e.robot, e.actuator, e.observation, e.history_len, e.action_clip) == ("anymal_c", "anydrive_lstm",
                                                                                   "legged_gym", 1, 100.0)
    assert e.episode_steps * e.control_dt == pytest.approx(20.0)
    assert base.network.actor_hidden == base.network.critic_hidden == (128, 64, 32)
    c = e.command
    assert not c.curriculum and (c.fixed_vx, c.vy, c.fixed_wz) == ((-1.0, 1.0), (-1.0, 1.0), (-1.5, 1.5))
    assert e.resample_steps == 200  # 4 s
    assert e.randomization.friction == (0.5, 1.25) and e.randomization.added_mass == (-5.0, 5.0)
    assert base.ppo.num_envs == 4096 and base.num_iterations == 300 and base.total_steps == 300 * 24 * 4096
    assert e.reward == get_reward_preset("legged_gym_anymal_flat")
    assert energy.env.reward == get_reward_preset("paper_anymal") and energy.env.reward.alpha == 1.0
    # the two differ only in the reward, which is static: two programs
    assert dataclasses.replace(energy, env=dataclasses.replace(energy.env, reward=e.reward)) == base
    with pytest.raises(ValueError, match="differs from the base config in env.reward"):
        check_same_program(base, energy)
    # the plain PD law at Kp 80 / Kd 2 instead of the network
    assert e.replace(actuator="pd").actuator == "pd"
    assert (ANYMAL_C.kp, ANYMAL_C.kd) == (80.0, 2.0)


# ---------------------------------------------------------------------------------------------
# the env: one compiled reset and step of ANYmal-C (the plain PD law, which compiles fastest;
# the observation and reward do not depend on the actuator), noise off so the observation is exact


@pytest.fixture(scope="module")
def rollout():
    from egait.env import Env

    cfg = presets.anymal_flat().env.replace(actuator="pd", noise=NoiseConfig(enabled=False))
    env = Env(cfg)
    params = env.default_params()
    reset, step = jax.jit(env.reset), jax.jit(env.step)
    states = [reset(params, jax.random.PRNGKey(3))]
    actions = 0.3 * jax.random.normal(jax.random.PRNGKey(4), (12, 12))
    for a in actions:
        states.append(step(params, states[-1], a))
    return env, states


def test_env_observation_is_the_legged_gym_vector(rollout):
    env, states = rollout
    assert env.obs_size == 48 and env.critic_obs_size == 56
    idx = env.layout.qpos_idx
    for s in states[1:]:
        lin, ang, _ = (np.asarray(v) for v in env.base_velocity(s))
        # the observation's gravity is the trunk quaternion's (the env's base_velocity reads the
        # rotation matrix of the last substep's kinematics)
        grav = projected_gravity(np, np.asarray(s.data.qpos[3:7]))
        q = np.asarray(s.data.qpos)[idx]
        qd = np.asarray(s.data.qvel)[env.layout.qvel_idx]
        want = legged_gym_by_hand(lin, ang, grav, np.asarray(s.command), q - np.asarray(ANYMAL_C.default_pose), qd,
                                  np.asarray(s.action))
        np.testing.assert_allclose(np.asarray(env.observation(s)), want, rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(np.asarray(s.critic_obs)[:48], want, rtol=1e-5, atol=1e-5)


def test_env_carries_air_time_and_adds_the_reward(rollout):
    env, states = rollout
    dt = env.config.control_dt
    assert float(jnp.sum(states[0].feet_air_time)) == 0.0
    for prev, s in zip(states[:-1], states[1:]):
        if bool(s.terminated | s.truncated):
            np.testing.assert_array_equal(np.asarray(s.feet_air_time), 0.0)  # a fresh episode
            continue
        want = rewards.next_feet_air_time(prev.feet_air_time, s.foot_contact, prev.foot_contact, dt)
        np.testing.assert_allclose(np.asarray(s.feet_air_time), np.asarray(want), atol=1e-6)
        t = {k: float(v) for k, v in s.reward_terms.items()}
        assert set(t) == set(rewards.term_names(env.config.reward))
        total = sum(v for k, v in t.items() if k != "aux")
        assert float(s.reward) == pytest.approx(max(total, 0.0), abs=1e-6)
    # the feet leave the ground and land again in these twelve steps
    assert max(float(jnp.max(s.feet_air_time)) for s in states) > 0.0


def test_sim2sim_builds_the_legged_gym_observation():
    # C MuJoCo reads the observation set from the policy's metadata and feeds it the base velocities
    from egait.sim2sim import Sim2Sim

    spec = policy_io.trained_obs_spec(presets.anymal_flat().env)
    seen = []

    def policy(obs):
        seen.append(np.array(obs[0]))
        return 0.1 * np.ones((1, 12), np.float32)

    sim = Sim2Sim(policy, robot=ANYMAL_C, metadata=robot_metadata(ANYMAL_C, spec, 0.02, 100.0, "t"))
    log = sim.run((0.5, 0.2, 0.3), seconds=0.1, stop_on_fall=False)
    assert len(seen) == 5 and seen[0].shape == (48,)
    for k in range(5):
        last = log.actions[k - 1] if k else np.zeros(12)
        want = legged_gym_by_hand(log.base_lin_vel_body[k], log.base_ang_vel_body[k], log.projected_gravity[k],
                                  log.command[k], log.q[k] - np.asarray(ANYMAL_C.default_pose), log.qd[k], last)
        np.testing.assert_allclose(seen[k], want, rtol=1e-5, atol=1e-6)


# ---------------------------------------------------------------------------------------------
# the hardware runner is Go1-only

_RUN_ROBOT = os.path.join(os.path.dirname(__file__), "..", "examples", "run_robot.py")


def _policy_file(path, robot, spec):
    layers = [(np.zeros((spec.size, 12), np.float32), np.zeros(12, np.float32))]
    return build_onnx(layers, np.zeros(spec.size), np.ones(spec.size),
                      robot_metadata(robot, spec, 0.02, 100.0, "t", actuator="pd"), str(path))


def test_runner_refuses_policies_not_of_the_go1_set(tmp_path, capsys):
    spec = policy_io.trained_obs_spec(presets.anymal_flat().env)
    anymal = _policy_file(tmp_path / "anymal.onnx", ANYMAL_C, spec)
    go1_lg = _policy_file(tmp_path / "go1_lg.onnx", GO1, spec)
    # the export's checks take both (sim-to-sim and the exporter read any robot's policy) ...
    for robot in (ANYMAL_C, GO1):
        m = PolicyMetadata.from_dict(robot_metadata(robot, spec, 0.02, 100.0, "t"))
        assert m.obs_spec.name == "legged_gym"
    # ... the runner neither
    for robot in (ANYMAL_C, GO1):
        with pytest.raises(PolicyFileError, match=r"metadata obs_spec: the hardware runner is Go1-only: the "
                                                  r"observation set must be 'go1_released', got 'legged_gym'"):
            PolicyConstants.from_metadata(robot_metadata(robot, spec, 0.02, 100.0, "t"))
    spec_ = importlib.util.spec_from_file_location("run_robot", _RUN_ROBOT)
    run_robot = importlib.util.module_from_spec(spec_)
    spec_.loader.exec_module(run_robot)
    for path in (anymal, go1_lg):
        with pytest.raises(SystemExit) as e:
            run_robot.main(["--policy", path, "--no-log"])
        err = capsys.readouterr().err.strip().splitlines()
        assert e.value.code == 2 and len([ln for ln in err if "error" in ln]) == 1
        assert err[-1].startswith(f"run_robot.py: error: --policy: {path}: metadata obs_spec: the hardware runner "
                                  "is Go1-only"), err


# ---------------------------------------------------------------------------------------------
# both presets train (each compiles its own ANYmal-C train step: about a minute on a CPU)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["anymal-flat", "anymal-flat-energy"])
def test_anymal_flat_trains(name, tmp_path):
    from egait import train_log, trainer

    cfg = presets.get_preset(name)
    cfg = cfg.replace(ppo=cfg.ppo.replace(num_envs=4, horizon=8, minibatches=2),
                      network=cfg.network.replace(actor_hidden=(16,), critic_hidden=(16,)),
                      total_steps=4 * 8 * 2, steps_per_call=1, log_every=1)
    r = trainer.train(cfg, str(tmp_path / "run"), progress=False, progress_fn=lambda p: None)
    rows = train_log.read_metrics(r.policy_dirs[0])
    assert [row["iteration"] for row in rows] == [1, 2]
    for row in rows:
        for k in ("loss/total", "loss/policy", "loss/value", "loss/entropy", "reward/total"):
            assert np.isfinite(row[k]), (k, row[k])
    terms = {k[len("reward/"):] for k in rows[-1] if k.startswith("reward/")} - {"total"}
    assert terms == set(rewards.term_names(cfg.env.reward))
    assert trainer.load_policy(r.policy_dirs[0]).config == cfg
    # the exported policy records legged_gym's set (and passes the exporter's parity check)
    from egait.export import to_onnx

    onnx_policy = open_policy(to_onnx(r.policy_dirs[0], str(tmp_path / "policy.onnx")))
    assert onnx_policy.metadata["obs_spec"]["name"] == "legged_gym" and onnx_policy.metadata["robot"] == "anymal_c"
    assert onnx_policy.metadata["actuator"] == "anydrive_lstm"
    assert onnx_policy(np.zeros((1, 48), np.float32)).shape == (1, 12)
