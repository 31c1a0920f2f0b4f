"""What an env keeps per episode, against the bugs that users of the neighbouring tools keep
hitting: a randomized term that never reaches the simulation (or the critic), per-episode timers
and histories that run on across a reset, and a reward or observation term of the wrong shape
that is broadcast instead of refused. The steps are conftest's (compiled once per session)."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from egait import actuator as act
from egait import obs, rewards
from egait import randomization as rand
from egait.config import (
    KD_FACTOR_RELEASED,
    KP_FACTOR_RELEASED,
    PRIVILEGED_TERMS,
    EnvConfig,
    RandomizationConfig,
    RewardConfig,
)
from egait.env import Env
from egait.randomization import critic_terms

B = 4  # conftest's BATCH
# every (low, high) range of the config: all its fields but the switch and the friction rule's settings
RANGES = tuple(f.name for f in dataclasses.fields(RandomizationConfig)
               if f.name not in ("enabled", "friction_combine", "ground_friction"))
# the episode sample's field of a range, where the names differ
SAMPLE_FIELD = {"gravity_offset": "gravity", "action_lag": "lag"}
# the PD law's gain factors: the actuator network models the driver's own gains
GAINS = {"kp_factor": KP_FACTOR_RELEASED, "kd_factor": KD_FACTOR_RELEASED}


def keys(seed, n=B):
    return jax.random.split(jax.random.PRNGKey(seed), n)


# ---------------------------------------------------------------------------------------------
# every randomized term reaches the simulation and, where it reads it, the critic


def test_every_range_is_sampled_over_its_interval():
    every = dataclasses.replace(RandomizationConfig.hardware(), **GAINS)
    assert all(every.randomizes(name) for name in RANGES)
    env = Env(EnvConfig(randomization=every))
    dr = jax.jit(jax.vmap(lambda k: rand.sample(env.config.randomization, env.nominal, k)))(keys(0, 400))
    for name in RANGES:
        lo, hi = getattr(every, name)
        v = np.asarray(getattr(dr, SAMPLE_FIELD.get(name, name)))
        if name == "gravity_offset":
            v = v - env.mj_model.opt.gravity
        assert v.min() >= lo and v.max() <= hi and v.std() > 0.2 * (hi - lo), name


def _parted(bundle, terms, ranges):
    """For each term, two copies of one episode's state that differ in that term alone (the
    ends of its range) run 12 steps of the same actions: how far apart their simulations end
    up (max |Δqpos|, 0.1 · max |Δqvel| over the steps) and the two last critic observations."""
    env, params = bundle.env, bundle.params
    base = jax.tree.map(lambda x: x[0], bundle.reset(params, keys(1)))
    states = []
    for name in terms:
        field = SAMPLE_FIELD.get(name, name)
        for v in ranges[name]:
            old = getattr(base.randomization, field)
            new = jnp.asarray(env.mj_model.opt.gravity + v if name == "gravity_offset" else jnp.full_like(old, v),
                              old.dtype)
            states.append(base.replace(randomization=base.randomization.replace(**{field: new})))
    states += [states[-1]] * (-len(states) % B)  # whole batches
    actions = 0.3 * jax.random.normal(jax.random.PRNGKey(2), (12, 12))
    parted, critic = [], []
    for i in range(0, len(states), B):
        s = jax.tree.map(lambda *x: jnp.stack(x), *states[i:i + B])
        path = []
        for a in actions:
            s = bundle.step(params, s, jnp.broadcast_to(a, (B, 12)))
            assert not np.any(np.asarray(s.terminated | s.truncated))
            path.append(np.concatenate([np.asarray(s.data.qpos), 0.1 * np.asarray(s.data.qvel)], axis=1))
        path = np.stack(path, 1)
        parted += [np.abs(path[j] - path[j + 1]).max() for j in range(0, B, 2)]
        critic += [np.asarray(s.critic_obs[j:j + 2]) for j in range(0, B, 2)]
    return dict(zip(terms, parted)), dict(zip(terms, critic))


def test_every_randomized_term_changes_the_simulation_and_the_critic(hardware_env, go1_env):
    # the hardware env randomizes every range but the PD gain factors, which act on the PD law
    # of the Go1 env. Two copies of a state that differ in one term must part (their actions
    # and everything else are the same), and the critic must see the term where it reads it:
    # the sample itself, or mapped to ±1 over its range
    hw = hardware_env.env.config.randomization
    assert [t for t in RANGES if not hw.randomizes(t)] == list(GAINS)
    cases = ((hardware_env, [t for t in RANGES if t not in GAINS], {t: getattr(hw, t) for t in RANGES}),
             (go1_env, list(GAINS), GAINS))
    for bundle, terms, ranges in cases:
        parted, critic = _parted(bundle, terms, ranges)
        slices = bundle.env.critic_spec.slices()
        read = []
        for name in terms:
            assert parted[name] > 1e-4, f"{name} does not reach the simulation ({parted[name]:.1e})"
            field = SAMPLE_FIELD.get(name, name)
            if field in PRIVILEGED_TERMS and field in slices:  # (the critic's "gravity" is the trunk's tilt)
                read.append(field)
                want = ranges[name] if field in ("friction", "added_mass", "motor_strength") else (-1.0, 1.0)
                np.testing.assert_allclose(critic[name][:, slices[field]][:, 0], want, rtol=1e-5, atol=1e-5,
                                           err_msg=field)
        # the critic reads the paper's three terms and the joint and contact terms it randomizes
        assert read == [t for t in terms if t in ("friction", "added_mass", "motor_strength")
                        or t in critic_terms(bundle.env.config)]
    assert critic_terms(hardware_env.env.config) == tuple(t for t in RANGES if t.startswith(("joint_", "foot_")))


# ---------------------------------------------------------------------------------------------
# per-episode timers and histories restart at a reset


def test_per_episode_timers_and_histories_restart_at_a_reset(hardware_env):
    # the Go1 actuator network (its history of the last substeps), lags of up to 6 substeps
    # (the last two actions), legged_gym's air time, a command period of 5 steps
    env, params, reset, step = hardware_env
    cfg = env.config
    period, episode = cfg.resample_steps, cfg.episode_steps
    assert (period, episode) == (5, 20) and cfg.reward.feet_air_time != 0 and cfg.actuator == "go1_net"
    s = reset(params, keys(3))
    for k in keys(4, 7):
        s = step(params, s, 0.3 * jax.random.normal(k, (B, 12)))
    assert not np.any(np.asarray(s.terminated | s.truncated))
    # every env 7 steps into its episode, 2 into its command period, with a history of
    # actuator inputs and actions, and 0.1 s of air time; env 0 then times out, env 1 falls
    s = s.replace(feet_air_time=jnp.full((B, 4), 0.1, jnp.float32), episode=s.episode.replace(
        step=s.episode.step.at[0].set(episode - 1)), data=s.data.replace(qpos=s.data.qpos.at[1, 2].set(0.03)))
    np.testing.assert_array_equal(np.asarray(s.period.length), 2)
    assert np.all(np.abs(np.asarray(s.actuator_history)).max(axis=(1, 2)) > 0)
    assert np.all(np.abs(np.asarray(s.action)).max(axis=1) > 0)
    n = step(params, s, jnp.full((B, 12), 0.2, jnp.float32))
    np.testing.assert_array_equal(np.asarray(n.truncated), [True, False, False, False])
    np.testing.assert_array_equal(np.asarray(n.terminated), [False, True, False, False])
    new, going = slice(0, 2), slice(2, 4)
    # the new episodes start from nothing: command period (its timer and tracking sums),
    # actuator history, the two actions the lag reaches back to, air time, episode counters,
    # the last joint velocities and contacts, an observation history of one repeated row
    for field in ("period.length", "period.lin_sum", "period.ang_sum", "episode.step", "episode.return_sum",
                  "actuator_history", "action", "last_action", "feet_air_time", "joint_vel", "foot_contact"):
        value = n
        for part in field.split("."):
            value = getattr(value, part)
        np.testing.assert_array_equal(np.asarray(value)[new], 0, err_msg=field)
    np.testing.assert_array_equal(np.asarray(n.actuator_history)[new],
                                  np.broadcast_to(act.init_history(np, 12, actuator="go1_net"), (2, 4, 12)))
    h = np.asarray(n.obs_history)[new]
    np.testing.assert_array_equal(h, np.repeat(h[:, -1:], h.shape[1], axis=1))
    # ... and the running ones go on
    np.testing.assert_array_equal(np.asarray(n.period.length)[going], 3)
    np.testing.assert_array_equal(np.asarray(n.episode.step)[going], 8)
    np.testing.assert_array_equal(np.asarray(n.action)[going], np.float32(0.2))
    assert np.all(np.abs(np.asarray(n.actuator_history)[going]).max(axis=(1, 2)) > 0)
    # the command period of a new episode ends 5 steps after its reset; a running one at its
    # own schedule (episode step 10)
    ended = []
    for k in keys(5, period):
        n = step(params, n, 0.3 * jax.random.normal(k, (B, 12)))
        assert not np.any(np.asarray(n.terminated | n.truncated))
        ended.append(np.asarray(n.period_end.ended))
    np.testing.assert_array_equal(np.stack(ended), [[False, False, False, False], [False, False, True, True],
                                                    [False, False, False, False], [False, False, False, False],
                                                    [True, True, False, False]])


# ---------------------------------------------------------------------------------------------
# a term of the wrong shape is refused when the env is built


def test_a_reward_term_of_the_wrong_shape_is_refused_at_construction(tmp_path, monkeypatch):
    cfg = RewardConfig()
    rewards.check_shapes(cfg, 12)  # the shipped terms: one value per env
    wrong = {
        # g_x², g_y² not summed: two values per env
        ("orientation", r"\(2,\)"): lambda x, c: jnp.square(x.projected_gravity[..., :2]),
        # keepdims: [..., 1], broadcast against the others into [..., B]
        ("tracking_lin_vel", r"\(1,\)"): lambda x, c: jnp.exp(-jnp.sum(jnp.square(x.base_lin_vel), -1, keepdims=True)),
        # summed over the batch too: one value however many envs (only a batch shows it)
        ("torques", r"\(\) for inputs of batch shape \(3,\)"): lambda x, c: jnp.sum(jnp.square(x.torques)),
    }
    for (name, shape), fn in wrong.items():
        terms = {**rewards.TERMS, name: dataclasses.replace(rewards.TERMS[name], fn=fn)}
        with pytest.raises(ValueError, match=rf"^reward term '{name}' gives shape {shape}"):
            rewards.check_shapes(cfg, 12, terms=terms)
    # and the env refuses to be built with a term of research code's own of that shape
    (tmp_path / "wrong_terms.py").write_text(
        "import jax.numpy as jnp\nfrom egait.rewards import RewardTerm\n"
        "REWARD_TERMS = (RewardTerm('tilt', lambda x, c: jnp.square(x.projected_gravity[..., :2]), scale=-1.0),)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(ValueError, match=r"^reward term 'tilt' gives shape \(2,\)"):
        Env(EnvConfig(randomization=RandomizationConfig.off(), extensions=("wrong_terms",)))


def test_an_observation_term_of_the_wrong_shape_is_refused_at_construction(monkeypatch):
    def wrong(num_joints):  # the gravity direction declared with 2 values: the env gives 3
        terms = obs.observation_terms("go1_released", num_joints)
        return (obs.ObsTerm("gravity", 2, (1.0, 1.0), 0.05),) + terms[1:]

    monkeypatch.setitem(obs.OBSERVATIONS, "wrong_gravity", wrong)
    with pytest.raises(ValueError, match=r"^observation term 'gravity' must have shape \[\.\.\., 2\], got \(3,\)"):
        Env(EnvConfig(observation="wrong_gravity", randomization=RandomizationConfig.off()))
    spec = obs.ObsSpec()
    signals = {t.name: np.zeros(t.size) for t in spec.terms}
    with pytest.raises(ValueError, match=r"^observation term 'joint_vel' must have shape \[\.\.\., 12\], got \(\)"):
        spec.step(np, **{**signals, "joint_vel": np.float32(0.0)})
