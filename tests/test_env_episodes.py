"""A reward or observation term of the wrong shape is refused when the env is built, with one
line naming the term, instead of being broadcast into the reward or the observation."""

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

from egait import obs, rewards
from egait.config import EnvConfig, RandomizationConfig, RewardConfig
from egait.env import Env


# ---------------------------------------------------------------------------------------------
# a term of the wrong shape is refused when the env is built


def test_a_reward_term_of_the_wrong_shape_is_refused_at_construction(monkeypatch):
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
        with monkeypatch.context() as m:
            m.setitem(rewards.TERMS, name, dataclasses.replace(rewards.TERMS[name], fn=fn))
            m.setitem(rewards.POSITIVE_TERMS if rewards.TERMS[name].positive else rewards.AUX_TERMS, name, fn)
            with pytest.raises(ValueError, match=rf"^reward term '{name}' gives shape {shape}"):
                rewards.check_shapes(cfg, 12)
            if name == "orientation":  # and the env refuses to be built with it
                with pytest.raises(ValueError, match=r"^reward term 'orientation' gives shape \(2,\)"):
                    Env(EnvConfig(randomization=RandomizationConfig.off()))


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
