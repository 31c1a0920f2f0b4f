"""Warm start (egait.warm_start) on cpu-smoke-sized configs: a matching layer carried as it
was, an input layer that grew (by the estimate; by history steps), the estimator fresh, the
normalizers' entries carried by name, and the carried actor computing what the source did."""

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from egait import checkpoint, presets
from egait import networks as nw
from egait import warm_start as ws
from egait.config import EstimatorConfig, RandomizationConfig
from egait.env import critic_obs_spec
from egait.policy_io import policy_template, save_policy


def _numbered(params, offset=0.0):
    """`params` with every array filled with distinct values (its index, scaled), so that a
    carried value shows where it came from."""
    leaves, treedef = jax.tree.flatten(params)
    out = []
    for i, x in enumerate(leaves):
        x = np.asarray(x)
        if np.issubdtype(x.dtype, np.floating):
            x = (offset + i + np.arange(x.size, dtype=np.float32).reshape(x.shape) * 1e-3).astype(x.dtype)
        out.append(x)
    return jax.tree.unflatten(treedef, out)


def _count(params, n=1000.0):
    """`params` whose normalizers have seen `n` samples (m2 as a variance of 2 per entry)."""
    def norm(z):
        return z.replace(count=np.float32(n), m2=np.full_like(np.asarray(z.m2), 2.0 * n))
    return params.replace(obs_norm=norm(params.obs_norm), critic_norm=norm(params.critic_norm))


SMALL = presets.cpu_smoke()
# the hardware randomization (new critic terms) and an estimator the actor reads beside its history
GROWN = dataclasses.replace(SMALL, env=dataclasses.replace(SMALL.env, randomization=RandomizationConfig.hardware()),
                            network=dataclasses.replace(SMALL.network,
                                                        estimator=EstimatorConfig(terms=("friction", "joint_damping"))))


def _source(cfg, offset=0.0, path="mem"):
    return ws.Source(path=path, config=cfg, params=_count(_numbered(policy_template(cfg)[1], offset)),
                     iteration=7, env_steps=5376.0)


def test_grown_inputs_and_a_fresh_estimator():
    src = _source(SMALL)
    fresh = _numbered(policy_template(GROWN)[1], offset=100.0)
    c = ws.carry(src, GROWN, fresh)
    obs = 1620  # 30 steps of 54
    a_old, a_new = src.params.actor["params"], c.params.actor["params"]
    # a matching layer: carried as it was
    for layer in ("Dense_1", "Dense_2", "Dense_3"):
        for k in ("kernel", "bias"):
            np.testing.assert_array_equal(a_new[layer][k], a_old[layer][k])
    # the input layer grew by the two estimated terms: the history's rows carried, the new at zero
    k = a_new["Dense_0"]["kernel"]
    assert k.shape == (obs + 2, 128)
    np.testing.assert_array_equal(k[:obs], a_old["Dense_0"]["kernel"])
    np.testing.assert_array_equal(k[obs:], 0.0)
    # the estimator is fresh: the new run's own, untouched
    for x, y in zip(jax.tree.leaves(c.params.estimator), jax.tree.leaves(fresh.estimator)):
        np.testing.assert_array_equal(x, y)
    # the critic's new terms (randomized joint and contact parameters) start at zero, the rest
    # move to their own place by name
    s_old, s_new = critic_obs_spec(SMALL.env).slices(), critic_obs_spec(GROWN.env).slices()
    kc_old, kc_new = src.params.critic["params"]["Dense_0"]["kernel"], c.params.critic["params"]["Dense_0"]["kernel"]
    for name, sl in s_new.items():
        if name in s_old:
            np.testing.assert_array_equal(kc_new[sl], kc_old[s_old[name]])
            np.testing.assert_array_equal(c.params.critic_norm.mean[sl], src.params.critic_norm.mean[s_old[name]])
        else:
            np.testing.assert_array_equal(kc_new[sl], 0.0)
            np.testing.assert_array_equal(c.params.critic_norm.mean[sl], 0.0)
            # variance 1: m2 = count
            np.testing.assert_array_equal(c.params.critic_norm.m2[sl], 1000.0)
    assert sum(n not in s_old for n in s_new) == 8
    np.testing.assert_array_equal(c.params.obs_norm.mean, src.params.obs_norm.mean)
    np.testing.assert_array_equal(c.params.log_std, src.params.log_std)
    assert c.lines[0] == "carried: actor, 8 of 8 arrays; input layer: 1620 of 1622 inputs carried, 2 new at zero"
    assert c.lines[2] == "fresh: estimator (the source has none)"
    assert "8 new at mean 0, variance 1" in c.lines[5]
    json.dumps(c.record)  # config.json takes it
    assert c.record["source_iteration"] == 7 and c.record["groups"] == list(c.lines)


def test_the_carried_actor_acts_as_the_source():
    """New inputs at zero: whatever the fresh estimator says, the carried actor's actions are
    the source's on the same history (an independent evaluation of both networks)."""
    def short(cfg):  # 2 history steps: the same networks on a smaller input, quicker to build
        return dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, history_len=2))

    src_cfg, new_cfg, key, n = short(SMALL), short(GROWN), jax.random.PRNGKey(0), 108
    src_nets = nw.make_networks(12, src_cfg.network)
    src_params = nw.init_params(key, src_nets, n, critic_obs_spec(src_cfg.env).step_size)
    src_params = src_params.replace(obs_norm=nw.update_normalizer(src_params.obs_norm,
                                                                  jax.random.normal(key, (64, n)) * 3 + 1))
    src = ws.Source(path="mem", config=src_cfg, params=jax.tree.map(np.asarray, src_params), iteration=None,
                    env_steps=None)
    nets = nw.make_networks(12, new_cfg.network)
    fresh = nw.init_params(jax.random.PRNGKey(1), nets, n, critic_obs_spec(new_cfg.env).step_size)
    carried = jax.tree.map(jnp.asarray, ws.carry(src, new_cfg, fresh).params)
    obs = jax.random.normal(jax.random.PRNGKey(2), (5, n))
    assert np.abs(np.asarray(nw.estimate(nets, carried, obs))).max() > 0  # the estimate is read, and not 0
    np.testing.assert_allclose(nw.action_mean(nets, carried, obs), nw.action_mean(src_nets, src_params, obs),
                               rtol=1e-5, atol=1e-6)


def test_history_that_grew_and_a_layer_that_changed_size():
    """A source of 2 history steps into 3: the newest two steps' rows carry (oldest first in
    the input, so the target's rows 54–161 are the source's 0–107), the oldest step's start at
    zero; a hidden layer of another width is fresh."""
    src_cfg = dataclasses.replace(SMALL, env=dataclasses.replace(SMALL.env, history_len=2))
    new_cfg = dataclasses.replace(SMALL, env=dataclasses.replace(SMALL.env, history_len=3),
                                  network=dataclasses.replace(SMALL.network, actor_hidden=(128, 64, 16)))
    src = _source(src_cfg)
    fresh = _numbered(policy_template(new_cfg)[1], offset=100.0)
    c = ws.carry(src, new_cfg, fresh)
    k = c.params.actor["params"]["Dense_0"]["kernel"]
    np.testing.assert_array_equal(k[54:], src.params.actor["params"]["Dense_0"]["kernel"])
    np.testing.assert_array_equal(k[:54], 0.0)
    np.testing.assert_array_equal(c.params.obs_norm.mean[54:], src.params.obs_norm.mean)
    for layer in ("Dense_2", "Dense_3"):  # 64 → 16 and 16 → 12: shapes changed, the new run's own
        np.testing.assert_array_equal(c.params.actor["params"][layer]["kernel"],
                                      fresh.actor["params"][layer]["kernel"])
    np.testing.assert_array_equal(c.params.actor["params"]["Dense_1"]["kernel"],
                                  src.params.actor["params"]["Dense_1"]["kernel"])
    assert c.lines[0].startswith("partly carried: actor, 5 of 8 arrays; input layer: 108 of 162 inputs carried")


def test_read_source_prefers_the_train_state(tmp_path):
    """A policy directory's train_state.npz (the params its portable state ends with) is read
    before its policy.npz; its config comes from the policy.npz beside it."""
    policy = _numbered(policy_template(SMALL)[1])
    state = _numbered(policy_template(SMALL)[1], offset=50.0)
    save_policy(str(tmp_path / "policy.npz"), policy, SMALL, iteration=3, env_steps=2304.0)
    # a portable state's keys: env_params, env_steps, iteration, ..., params (sorted: params last)
    checkpoint.save(str(tmp_path / "train_state.npz"), {"env_steps": np.float32(2304.0), "iteration": np.int32(3),
                                                        "params": state}, {"iteration": 3, "env_steps": 2304.0})
    got = ws.read_source(str(tmp_path))
    assert got.path == str(tmp_path / "train_state.npz") and got.iteration == 3 and got.config == SMALL
    for x, y in zip(jax.tree.leaves(got.params), jax.tree.leaves(state)):
        np.testing.assert_array_equal(x, y)
    got = ws.read_source(str(tmp_path / "policy.npz"))
    np.testing.assert_array_equal(got.params.log_std, policy.log_std)
    (tmp_path / "policy.npz").unlink()
    with pytest.raises(FileNotFoundError, match="policy.npz is missing"):
        ws.read_source(str(tmp_path / "train_state.npz"))
    with pytest.raises(FileNotFoundError, match="does not exist"):
        ws.read_source(str(tmp_path / "nothing"))


@pytest.mark.slow
def test_train_from_a_trained_policy(tmp_path):
    """The whole path: a one-iteration cpu-smoke run, then a run with an estimator and the
    hardware randomization warm-started from it; config.json records what was carried, and
    after one iteration the carried layers are still near the source's (a fresh init is not)."""
    from egait import trainer
    from egait.run_dirs import read_run

    one = dict(total_steps=SMALL.steps_per_iteration, progress=False)
    trainer.train(SMALL.replace(total_steps=one["total_steps"]), str(tmp_path / "src"), progress=False)
    res = trainer.train(GROWN.replace(total_steps=one["total_steps"]), str(tmp_path / "warm"), progress=False,
                        init_from=str(tmp_path / "src"))
    record = read_run(str(tmp_path / "warm")).init_from
    assert record["source"] == str(tmp_path / "src" / "train_state.npz") and record["source_iteration"] == 1
    assert record["groups"][0].startswith("carried: actor, 8 of 8 arrays")
    src = ws.read_source(str(tmp_path / "src")).params.actor["params"]["Dense_1"]["kernel"]
    got = ws.read_source(res.policy_dirs[0]).params.actor["params"]["Dense_1"]["kernel"]
    assert np.corrcoef(src.ravel(), got.ravel())[0, 1] > 0.95
    # the policy files say so too (for an export, or a warm start from this run)
    assert checkpoint.read_metadata(str(tmp_path / "warm" / "policy.npz"))["init_from"] == record
