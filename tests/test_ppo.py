"""PPO: GAE and the losses against independent oracles, the normalizer, a tiny pure-JAX task
that must be learned, checkpoints and exact resumption, determinism, vmapping over seeds and
α, sharding over 4 CPU devices, and the Go1 cpu-smoke run end to end."""

import dataclasses
import functools
import json
import os
import subprocess
import sys
import textwrap
from operator import itemgetter

import distrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import struct

from egait import checkpoint, ppo
from egait import networks as nw
from egait.config import NetworkConfig, PPOConfig, TrainConfig

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TESTS = os.path.join(REPO, "tests")


# ---------------------------------------------------------------------------------------------
# a tiny pure-JAX environment of the interface egait.env_interface.Environment


@struct.dataclass
class PointParams:
    alpha: jax.Array  # [] weight of the action cost (named like the Go1 env's α_en)
    episodes: jax.Array  # [] episodes ended so far (updated by update_params after every step)


@struct.dataclass
class PointState:
    pos: jax.Array  # [2]
    target: jax.Array  # [2]
    t: jax.Array  # [] int, steps into the episode
    key: jax.Array
    critic_obs: jax.Array
    final_critic_obs: jax.Array
    reward: jax.Array
    action_cost: jax.Array
    terminated: jax.Array
    truncated: jax.Array
    episode_return: jax.Array
    done_return: jax.Array
    done_length: jax.Array


class PointMass:
    """A point in the plane moves by 0.1 · clip(a, ±1) per step towards a random target.

    reward = 0.1 · (1 − ‖target − pos‖) − α · 0.01 · ‖a‖²; leaving the disc of radius 2 is
    terminal; episodes are cut after 50 steps. Policy obs: (pos, target − pos); critic obs
    adds the time fraction (so the two sizes differ).
    """

    obs_size = 4
    critic_obs_size = 5
    action_size = 2
    episode_steps = 50

    def default_params(self, config=None):
        """α from the config's energy weight (the trainer writes a policy's α there); 0 without one."""
        alpha = 0.0 if config is None else config.reward.alpha
        return PointParams(alpha=jnp.asarray(alpha, jnp.float32), episodes=jnp.zeros((), jnp.int32))

    def _critic(self, pos, target, t):
        return jnp.concatenate([pos, target - pos, (t / self.episode_steps)[None].astype(jnp.float32)])

    def reset(self, params, key):
        k_pos, k_target, k_next = jax.random.split(key, 3)
        pos = jax.random.uniform(k_pos, (2,), minval=-1.0, maxval=1.0)
        target = jax.random.uniform(k_target, (2,), minval=-1.0, maxval=1.0)
        t = jnp.zeros((), jnp.int32)
        critic = self._critic(pos, target, t)
        zero, false = jnp.zeros(()), jnp.zeros((), bool)
        return PointState(pos=pos, target=target, t=t, key=k_next, critic_obs=critic, final_critic_obs=critic,
                          reward=zero, action_cost=zero, terminated=false, truncated=false, episode_return=zero,
                          done_return=zero, done_length=jnp.zeros((), jnp.int32))

    def step(self, params, state, action):
        k_reset, k_next = jax.random.split(state.key)
        a = jnp.clip(action, -1.0, 1.0)
        pos = state.pos + 0.1 * a
        dist = jnp.linalg.norm(state.target - pos)
        cost = 0.01 * jnp.sum(jnp.square(a))
        reward = 0.1 * (1.0 - dist) - params.alpha * cost
        t = state.t + 1
        terminated = jnp.linalg.norm(pos) > 2.0
        truncated = (t >= self.episode_steps) & ~terminated
        done = terminated | truncated
        critic = self._critic(pos, state.target, t)
        ep_return = state.episode_return + reward
        running = PointState(pos=pos, target=state.target, t=t, key=k_next, critic_obs=critic,
                             final_critic_obs=critic, reward=reward, action_cost=cost, terminated=terminated,
                             truncated=truncated, episode_return=ep_return, done_return=jnp.where(done, ep_return, 0.0),
                             done_length=jnp.where(done, t, 0))
        fresh = self.reset(params, k_reset).replace(
            final_critic_obs=critic, reward=reward, action_cost=cost, terminated=terminated, truncated=truncated,
            done_return=running.done_return, done_length=running.done_length)
        return jax.tree.map(lambda x, y: jnp.where(done, x, y), fresh, running)

    def observation(self, state):
        return jnp.concatenate([state.pos, state.target - state.pos])

    def update_params(self, params, states):
        done = states.terminated | states.truncated
        return params.replace(episodes=params.episodes + jnp.sum(done).astype(jnp.int32))

    def metrics(self, states):
        return {"reward/action_cost": jnp.mean(states.action_cost), "env/dist": jnp.mean(
            jnp.linalg.norm(states.target - states.pos, axis=-1))}

    def params_metrics(self, params):
        return {"env/episodes": params.episodes.astype(jnp.float32)}

    def privileged(self, state, terms):
        if terms:
            raise ValueError(f"PointMass has no hidden terms, asked for {terms}")
        return jnp.zeros((0,))


def small_config(num_envs=64, horizon=25, **ppo_kw) -> TrainConfig:
    return TrainConfig(ppo=PPOConfig(num_envs=num_envs, horizon=horizon, minibatches=4, epochs=4, **ppo_kw),
                       network=NetworkConfig(actor_hidden=(64, 64), critic_hidden=(64, 64)), seed=0)


ENV = PointMass()
CFG = small_config()
NETS = nw.make_networks(ENV.action_size, CFG.network)


@pytest.fixture(scope="module")
def init_fn():
    return jax.jit(lambda k: ppo.init_train_state(ENV, NETS, CFG, k))


@pytest.fixture(scope="module")
def train_step():
    return jax.jit(ppo.make_train_step(ENV, NETS, CFG))


def tree_equal(a, b):
    la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
    return (jax.tree.structure(a) == jax.tree.structure(b) and len(la) == len(lb)
            and all(np.asarray(x).dtype == np.asarray(y).dtype and np.array_equal(np.asarray(x), np.asarray(y))
                    for x, y in zip(la, lb)))


# ---------------------------------------------------------------------------------------------
# GAE


def gae_loop(rewards, values, bootstrap, terminated, truncated, gamma, lam, final_values=None):
    """GAE by the definition, one env and one step at a time (float64).

    At step t the next state's value is 0 if the episode terminated, the value of the state
    the episode ended in if it was cut by the time limit (or V(s_t) without final values),
    else V(s_{t+1}) (the bootstrap value after the last step). The λ-trace stops at every
    episode end.
    """
    T, B = np.shape(rewards)
    adv = np.zeros((T, B))
    for b in range(B):
        nxt_adv = 0.0
        for t in reversed(range(T)):
            if terminated[t][b]:
                nv = 0.0
            elif truncated[t][b]:
                nv = values[t][b] if final_values is None else final_values[t][b]
            elif t == T - 1:
                nv = bootstrap[b]
            else:
                nv = values[t + 1][b]
            delta = rewards[t][b] + gamma * nv - values[t][b]
            ended = terminated[t][b] or truncated[t][b]
            nxt_adv = delta + (0.0 if ended else gamma * lam * nxt_adv)
            adv[t, b] = nxt_adv
    return adv, adv + np.asarray(values)


def test_gae_three_steps_by_hand():
    # γ = λ = 0.5 (γλ = 0.25), r = (1, 2, 3), V = (0.5, 1, 1.5), V(s_3) = 2
    r = np.array([[1.0], [2.0], [3.0]])
    v = np.array([[0.5], [1.0], [1.5]])
    boot = np.array([2.0])
    no = np.zeros((3, 1), bool)

    # no episode end: δ2 = 3 + 0.5·2 − 1.5 = 2.5, δ1 = 2 + 0.5·1.5 − 1 = 1.75, δ0 = 1 + 0.5·1 − 0.5 = 1
    # A2 = 2.5, A1 = 1.75 + 0.25·2.5 = 2.375, A0 = 1 + 0.25·2.375 = 1.59375
    adv, ret = ppo.gae(r, v, boot, no, no, 0.5, 0.5)
    np.testing.assert_allclose(np.asarray(adv)[:, 0], [1.59375, 2.375, 2.5])
    np.testing.assert_allclose(np.asarray(ret)[:, 0], [2.09375, 3.375, 4.0])

    # s_2 terminal (terminated[1]): δ1 = 2 + 0 − 1 = 1, A1 = 1 (trace cut), A0 = 1 + 0.25·1 = 1.25
    term = no.copy()
    term[1] = True
    adv, _ = ppo.gae(r, v, boot, term, no, 0.5, 0.5)
    np.testing.assert_allclose(np.asarray(adv)[:, 0], [1.25, 1.0, 2.5])

    # time-out after step 1 with V(final obs) = 4: δ1 = 2 + 0.5·4 − 1 = 3, A1 = 3, A0 = 1 + 0.75 = 1.75
    trunc = no.copy()
    trunc[1] = True
    final = np.array([[0.0], [4.0], [0.0]])
    adv, _ = ppo.gae(r, v, boot, no, trunc, 0.5, 0.5, final_values=final)
    np.testing.assert_allclose(np.asarray(adv)[:, 0], [1.75, 3.0, 2.5])
    # without final values V(s_1) = 1 stands in: δ1 = 2 + 0.5·1 − 1 = 1.5, A0 = 1 + 0.375
    adv, _ = ppo.gae(r, v, boot, no, trunc, 0.5, 0.5)
    np.testing.assert_allclose(np.asarray(adv)[:, 0], [1.375, 1.5, 2.5])
    # terminated wins over truncated on the same step
    adv, _ = ppo.gae(r, v, boot, term, term, 0.5, 0.5, final_values=final)
    np.testing.assert_allclose(np.asarray(adv)[:, 0], [1.25, 1.0, 2.5])


@pytest.mark.parametrize("with_final", [False, True])
@pytest.mark.parametrize("gamma, lam", [(0.99, 0.95), (0.9, 1.0), (0.8, 0.0)])
def test_gae_matches_python_loop(with_final, gamma, lam):
    rng = np.random.default_rng(int(gamma * 100) + int(lam * 10) + with_final)
    T, B = 24, 7
    r = rng.normal(size=(T, B)).astype(np.float32)
    v = rng.normal(size=(T, B)).astype(np.float32)
    boot = rng.normal(size=B).astype(np.float32)
    term = rng.random((T, B)) < 0.1
    trunc = rng.random((T, B)) < 0.1  # some steps are both: terminal wins
    final = rng.normal(size=(T, B)).astype(np.float32) if with_final else None
    adv, ret = ppo.gae(r, v, boot, term, trunc, gamma, lam, final_values=final)
    adv_ref, ret_ref = gae_loop(r, v, boot, term, trunc, gamma, lam, final)
    np.testing.assert_allclose(np.asarray(adv), adv_ref, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(np.asarray(ret), ret_ref, rtol=1e-5, atol=1e-5)


# ---------------------------------------------------------------------------------------------
# losses


def test_surrogate_loss_values_and_clipped_gradients():
    eps = 0.2
    # (ratio, advantage, clipped?): the objective min(ρA, clip(ρ)A) is flat in ρ where clipped
    cases = [
        (1.5, 2.0, True),    # A > 0, ρ > 1 + ε: capped at (1 + ε) A
        (0.5, 2.0, False),   # A > 0, ρ < 1 − ε: ρA is the smaller one, gradient flows
        (0.5, -2.0, True),   # A < 0, ρ < 1 − ε: capped at (1 − ε) A
        (1.5, -2.0, False),  # A < 0, ρ > 1 + ε: ρA is the smaller one
        (1.1, 2.0, False),   # inside the trust region
        (0.9, -2.0, False),
    ]
    for ratio, a, clipped in cases:
        old = jnp.zeros(1)
        lp = jnp.log(jnp.array([ratio]))
        adv = jnp.array([a])
        loss = float(ppo.surrogate_loss(lp, old, adv, eps))
        expect = -min(ratio * a, float(np.clip(ratio, 1 - eps, 1 + eps)) * a)
        assert loss == pytest.approx(expect, rel=1e-6)
        g = float(jax.grad(functools.partial(ppo.surrogate_loss, old_log_prob=old, advantage=adv, clip=eps))(lp)[0])
        if clipped:
            assert g == 0.0, (ratio, a)
        else:
            # d/dlogπ of −ρA = −ρA
            assert g == pytest.approx(-ratio * a, rel=1e-5), (ratio, a)
    # the mean over a batch
    lp = jnp.log(jnp.array([1.5, 0.5]))
    assert float(ppo.surrogate_loss(lp, jnp.zeros(2), jnp.array([2.0, 2.0]), eps)) == pytest.approx(-(2.4 + 1.0) / 2)


def test_value_loss_clipping():
    clip = 0.2
    # V moved 1 away from V_old towards R = 3: unclipped (2 − 3)² = 1, clipped (1.2 − 3)² = 3.24;
    # the max is the clipped one, which does not depend on V: zero gradient
    v, old, ret = jnp.array([2.0]), jnp.array([1.0]), jnp.array([3.0])
    assert float(ppo.value_loss(v, old, ret, clip)) == pytest.approx(3.24)
    assert float(jax.grad(lambda x: ppo.value_loss(x, old, ret, clip))(v)[0]) == 0.0
    # V moved away from R = 0: unclipped 4 > clipped 1.44; gradient 2 (V − R) = 4
    ret0 = jnp.array([0.0])
    assert float(ppo.value_loss(v, old, ret0, clip)) == pytest.approx(4.0)
    assert float(jax.grad(lambda x: ppo.value_loss(x, old, ret0, clip))(v)[0]) == pytest.approx(4.0)
    # within the clip range both terms agree
    v1 = jnp.array([1.1])
    assert float(ppo.value_loss(v1, old, ret, clip)) == pytest.approx(1.9 ** 2)
    # random batch against numpy
    rng = np.random.default_rng(0)
    v, old, ret = (rng.normal(size=50) for _ in range(3))
    clipped = old + np.clip(v - old, -clip, clip)
    expect = np.mean(np.maximum((v - ret) ** 2, (clipped - ret) ** 2))
    assert float(ppo.value_loss(jnp.asarray(v), jnp.asarray(old), jnp.asarray(ret), clip)) == pytest.approx(
        expect, rel=1e-5)


def test_gaussian_kl_matches_distrax():
    rng = np.random.default_rng(1)
    m0, m1 = rng.normal(size=(2, 16, 12)).astype(np.float32)
    s0, s1 = rng.normal(scale=0.5, size=(2, 12)).astype(np.float32)
    got = ppo.gaussian_kl(m0, s0, m1, s1)
    ref = distrax.MultivariateNormalDiag(m0, np.exp(s0) * np.ones_like(m0)).kl_divergence(
        distrax.MultivariateNormalDiag(m1, np.exp(s1) * np.ones_like(m1)))
    assert got.shape == (16,)
    np.testing.assert_allclose(np.asarray(got), np.asarray(ref), rtol=1e-4, atol=1e-5)
    # zero for identical distributions
    np.testing.assert_allclose(np.asarray(ppo.gaussian_kl(m0, s0, m0, s0)), 0.0, atol=1e-6)


def test_adaptive_learning_rate_rule_by_hand():
    cfg = PPOConfig(desired_kl=0.01, lr_bounds=(1e-5, 1e-2))
    lr = jnp.float32(1e-3)
    rule = lambda kl, lr=lr: float(ppo.adapt_learning_rate(lr, jnp.float32(kl), cfg))
    assert rule(0.0) == pytest.approx(1e-3)  # no information: unchanged (rsl_rl's kl > 0 guard)
    assert rule(0.004) == pytest.approx(1.5e-3)  # below half the target: up
    assert rule(0.005) == pytest.approx(1e-3)  # at half the target: unchanged
    assert rule(0.01) == pytest.approx(1e-3)
    assert rule(0.02) == pytest.approx(1e-3)  # at twice the target: unchanged
    assert rule(0.021) == pytest.approx(1e-3 / 1.5)  # above twice the target: down
    assert rule(1e-4, lr=jnp.float32(9e-3)) == pytest.approx(1e-2)  # clipped to the bounds
    assert rule(1.0, lr=jnp.float32(1.2e-5)) == pytest.approx(1e-5)


def test_released_kl_epsilon_makes_identical_policies_differ():
    # log(σ/σ + 1e-5) per action dim: the released code's KL of a policy with itself
    m = jnp.zeros((5, 12))
    s = jnp.full((12,), -0.3)
    np.testing.assert_array_equal(np.asarray(ppo.gaussian_kl(m, s, m, s)), 0.0)
    np.testing.assert_allclose(np.asarray(ppo.gaussian_kl(m, s, m, s, log_eps=1e-5)), 12 * np.log1p(1e-5),
                               rtol=5e-3)  # float32 rounding of log(1 + 1e-5)


@pytest.mark.parametrize("kl_log_eps, factor", [(0.0, 1.0), (1e-5, 1.5)])
def test_first_minibatch_of_an_update_leaves_the_rate_alone(init_fn, kl_log_eps, factor):
    # one epoch of one minibatch: its KL is that of the rollout policy with itself. The exact
    # KL (0) keeps the rate; the released ε makes it 2·log(1 + 1e-5) < target/2 (two action
    # dims) and raises it ×1.5
    base = small_config(kl_log_eps=kl_log_eps)
    cfg = base.replace(ppo=base.ppo.replace(epochs=1, minibatches=1))
    ts = init_fn(jax.random.PRNGKey(0))
    out, m = jax.jit(ppo.make_train_step(ENV, NETS, cfg))(ts)
    assert float(m["ppo/kl"]) == pytest.approx(0.0 if kl_log_eps == 0 else 2 * np.log1p(1e-5), abs=1e-7)
    assert float(ppo.learning_rate(out)) == pytest.approx(cfg.ppo.learning_rate * factor, rel=1e-6)


# ---------------------------------------------------------------------------------------------
# normalizer


def test_normalizer_statistics_match_numpy():
    rng = np.random.default_rng(2)
    D = 5
    batches = [rng.normal(loc=3.0, scale=2.0, size=(n, D)) * rng.uniform(0.5, 2, D) for n in (7, 64, 1, 30)]
    batches.append(rng.normal(size=(4, 6, D)))  # [T, B, D]: leading axes are flattened
    norm = nw.init_normalizer(D)
    upd = jax.jit(nw.update_normalizer, static_argnums=2)
    for b in batches:
        norm = upd(norm, jnp.asarray(b, jnp.float32), 0)
    allx = np.concatenate([b.reshape(-1, D) for b in batches])
    assert float(norm.count) == len(allx)
    assert int(norm.updates) == len(batches)
    np.testing.assert_allclose(np.asarray(norm.mean), allx.mean(0), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(np.asarray(norm.m2) / len(allx), allx.var(0), rtol=1e-4)
    np.testing.assert_allclose(np.asarray(norm.std), np.sqrt(allx.var(0) + nw.NORM_EPS), rtol=1e-4)
    x = rng.normal(size=(3, D))
    np.testing.assert_allclose(np.asarray(nw.normalize(norm, jnp.asarray(x, jnp.float32), clip=100.0)),
                               (x - allx.mean(0)) / np.sqrt(allx.var(0) + nw.NORM_EPS), rtol=1e-4, atol=1e-5)
    # clipping of the normalized value
    big = nw.normalize(norm, jnp.asarray(allx.mean(0) + 1e3, jnp.float32), clip=10.0)
    np.testing.assert_array_equal(np.asarray(big), 10.0)


def test_normalizer_freezes():
    rng = np.random.default_rng(3)
    b1, b2, b3 = (jnp.asarray(rng.normal(i, 1.0, size=(20, 3)), jnp.float32) for i in range(3))
    n = nw.init_normalizer(3)
    n = nw.update_normalizer(n, b1, freeze_after=2)
    n = nw.update_normalizer(n, b2, freeze_after=2)
    frozen = nw.update_normalizer(n, b3, freeze_after=2)
    assert tree_equal(frozen, n)
    both = np.concatenate([np.asarray(b1), np.asarray(b2)])
    np.testing.assert_allclose(np.asarray(frozen.mean), both.mean(0), rtol=1e-5, atol=1e-6)
    assert float(frozen.count) == 40
    # without freezing the third batch counts
    assert float(nw.update_normalizer(n, b3, freeze_after=0).count) == 60


def test_normalizer_across_shards_equals_one_batch():
    rng = np.random.default_rng(4)
    x = jnp.asarray(rng.normal(size=(4, 10, 3)), jnp.float32)  # 4 shards of 10
    norm = nw.init_normalizer(3)
    sharded = jax.vmap(lambda b: nw.update_normalizer(norm, b, axis_name="s"), axis_name="s")(x)
    whole = nw.update_normalizer(norm, x.reshape(40, 3))
    for i in range(4):
        np.testing.assert_allclose(np.asarray(sharded.mean[i]), np.asarray(whole.mean), rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(np.asarray(sharded.m2[i]), np.asarray(whole.m2), rtol=1e-5)
        assert float(sharded.count[i]) == 40


# ---------------------------------------------------------------------------------------------
# the rollout against a hand-written loop


def test_rollout_matches_a_python_loop(init_fn):
    ts = init_fn(jax.random.PRNGKey(0))
    key = jax.random.PRNGKey(9)
    horizon = 4
    # half of the envs are 2 steps from their time limit, so the rollout crosses episode ends
    t0 = jnp.where(jnp.arange(CFG.ppo.num_envs) % 2 == 0, ENV.episode_steps - 2, 0).astype(jnp.int32)
    ts = ts.replace(env_state=ts.env_state.replace(t=t0))
    ep, es, trs, ms, _ = jax.jit(lambda p, e, s, k: ppo.rollout(ENV, NETS, p, e, s, k, horizon))(
        ts.params, ts.env_params, ts.env_state, key)
    # the same steps, one by one, written out here

    @jax.jit
    def manual(e, s, k):
        obs = jax.vmap(ENV.observation)(s)
        dist = nw.distribution(NETS, ts.params, obs)
        action = dist.sample(seed=k)
        nxt = jax.vmap(ENV.step, in_axes=(None, 0, 0))(e, s, action)
        return (obs, action, dist.log_prob(action), nw.value(NETS, ts.params, s.critic_obs),
                nw.value(NETS, ts.params, nxt.final_critic_obs), nxt, ENV.update_params(e, nxt))

    e, s = ts.env_params, ts.env_state
    dones = 0
    for t, k in enumerate(jax.random.split(key, horizon)):
        obs, action, log_prob, val, final_val, nxt, e = manual(e, s, k)
        np.testing.assert_allclose(np.asarray(trs.obs[t]), np.asarray(obs), rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(np.asarray(trs.action[t]), np.asarray(action), rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(np.asarray(trs.log_prob[t]), np.asarray(log_prob), rtol=1e-4, atol=1e-4)
        np.testing.assert_allclose(np.asarray(trs.value[t]), np.asarray(val), rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(np.asarray(trs.final_value[t]), np.asarray(final_val), rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(np.asarray(trs.reward[t]), np.asarray(nxt.reward), rtol=1e-5, atol=1e-6)
        np.testing.assert_array_equal(np.asarray(trs.terminated[t]), np.asarray(nxt.terminated))
        np.testing.assert_array_equal(np.asarray(trs.truncated[t]), np.asarray(nxt.truncated))
        np.testing.assert_allclose(float(ms["reward/total"][t]), float(jnp.mean(nxt.reward)), rtol=1e-5, atol=1e-7)
        dones += int(jnp.sum(nxt.terminated | nxt.truncated))
        s = nxt
    assert trs.obs.shape == (horizon, CFG.ppo.num_envs, ENV.obs_size)
    assert trs.critic_obs.shape == (horizon, CFG.ppo.num_envs, ENV.critic_obs_size)
    # the time-outs: after the second step, in the even envs (no env can leave the disc so soon)
    np.testing.assert_array_equal(np.asarray(trs.truncated[1]), np.arange(CFG.ppo.num_envs) % 2 == 0)
    assert not np.any(np.asarray(trs.terminated))
    assert dones == CFG.ppo.num_envs // 2
    # update_params ran after every step
    assert int(ep.episodes) == dones
    np.testing.assert_allclose(np.asarray(es.pos), np.asarray(s.pos), rtol=1e-5, atol=1e-6)


# ---------------------------------------------------------------------------------------------
# learning


def evaluate(params, key, n=256):
    """Mean return of the deterministic policy over one 50-step episode from n fixed starts."""
    return float(_evaluate(params, key, n))


@functools.partial(jax.jit, static_argnums=2)
def _evaluate(params, key, n):
    e = ENV.default_params()
    s = jax.vmap(ENV.reset, in_axes=(None, 0))(e, jax.random.split(key, n))
    policy = nw.make_policy(NETS, params)

    def body(carry, _):
        s, ret, alive = carry
        nxt = jax.vmap(ENV.step, in_axes=(None, 0, 0))(e, s, policy(jax.vmap(ENV.observation)(s)))
        ret = ret + alive * nxt.reward
        alive = alive * (1.0 - (nxt.terminated | nxt.truncated))
        return (nxt, ret, alive), None

    (_, ret, _), _ = jax.lax.scan(body, (s, jnp.zeros(n), jnp.ones(n)), None, length=ENV.episode_steps)
    return jnp.mean(ret)


def test_tiny_task_is_learned(init_fn, train_step):
    ts = init_fn(jax.random.PRNGKey(0))
    before = evaluate(ts.params, jax.random.PRNGKey(123))
    returns = []
    for _ in range(30):
        ts, m = train_step(ts)
        returns.append(float(m["episode/return"]))
    after = evaluate(ts.params, jax.random.PRNGKey(123))
    # standing still scores Σ 0.1 (1 − d) ≈ 5 (1 − E d) ≈ 0 over 50 steps (E d ≈ 1 for two uniform
    # points in the square); going straight to the target (≤ 28 steps) and staying scores ≈ 4.4
    assert before < 1.0
    assert after > 3.5, (before, after)
    assert after > before + 3.0, (before, after)
    # the training episodes (all envs end theirs on the same iterations) improve too
    ended = [r for r in returns if r != 0.0]
    assert len(ended) >= 10
    assert np.mean(ended[-3:]) > np.mean(ended[:3]) + 2.0, returns
    assert int(ts.iteration) == 30
    assert float(ts.env_steps) == 30 * 64 * 25
    # every env ended at least one 50-step episode per 2 iterations (more if it left the disc)
    assert int(ts.env_params.episodes) >= 15 * 64


# ---------------------------------------------------------------------------------------------
# determinism, checkpoints, resumption


def test_same_seed_same_update_different_seed_differs(init_fn, train_step):
    a, _ = train_step(init_fn(jax.random.PRNGKey(1)))
    b, _ = train_step(init_fn(jax.random.PRNGKey(1)))
    c, _ = train_step(init_fn(jax.random.PRNGKey(2)))
    assert tree_equal(a, b)
    assert not np.allclose(np.asarray(a.params.log_std), np.asarray(c.params.log_std))
    for x, y in zip(jax.tree.leaves(a.params.actor), jax.tree.leaves(c.params.actor)):
        assert not np.allclose(np.asarray(x), np.asarray(y))


def test_checkpoint_round_trip_and_exact_resumption(init_fn, train_step, tmp_path):
    ts = init_fn(jax.random.PRNGKey(3))
    for _ in range(2):
        ts, _ = train_step(ts)
    path = str(tmp_path / "ckpt.npz")
    checkpoint.save(path, ts, {"iteration": int(ts.iteration), "note": "test"})
    assert checkpoint.read_metadata(path) == {"iteration": 2, "note": "test"}
    assert sorted(os.listdir(tmp_path)) == ["ckpt.npz"]  # no temporary file left behind
    template = init_fn(jax.random.PRNGKey(99))  # a fresh state, other values, same structure
    restored, meta = checkpoint.restore(path, template)
    assert meta["iteration"] == 2
    assert tree_equal(restored, jax.device_get(ts))
    restored = jax.tree.map(jnp.asarray, restored)
    # resumed training is the training that never stopped
    a, b = ts, restored
    for _ in range(3):
        a, ma = train_step(a)
        b, mb = train_step(b)
    assert tree_equal(a, b)
    assert tree_equal(ma, mb)
    assert int(b.iteration) == 5


def test_checkpoint_rejects_mismatched_templates(init_fn, tmp_path):
    ts = init_fn(jax.random.PRNGKey(0))
    path = checkpoint.save(str(tmp_path / "c.npz"), ts.params)
    with pytest.raises(ValueError, match="leaves"):
        checkpoint.restore(path, ts)
    other_nets = nw.make_networks(2, NetworkConfig(actor_hidden=(32, 64), critic_hidden=(64, 64)))
    other = jax.tree.map(lambda x: np.zeros(x.shape, x.dtype),
                         jax.eval_shape(lambda k: nw.init_params(k, other_nets, 4, 5), jax.random.PRNGKey(0)))
    with pytest.raises(ValueError, match="leaf 0 is float32\\[64\\], the template expects float32\\[32\\]"):
        checkpoint.restore(path, other)
    wrong_dtype = jax.tree.map(lambda x: np.zeros(x.shape, np.int32), ts.params)
    with pytest.raises(ValueError, match="int32"):
        checkpoint.restore(path, wrong_dtype)


def test_checkpoint_write_is_atomic(tmp_path, monkeypatch):
    path = str(tmp_path / "c.npz")
    checkpoint.save(path, {"a": np.arange(3.0)}, {"v": 1})

    def fail(fd):
        raise OSError("disk full")

    monkeypatch.setattr(os, "fsync", fail)
    with pytest.raises(OSError, match="disk full"):
        checkpoint.save(path, {"a": np.arange(3.0) + 10}, {"v": 2})
    monkeypatch.undo()
    # the old checkpoint is intact and no temporary file remains
    assert sorted(os.listdir(tmp_path)) == ["c.npz"]
    tree, meta = checkpoint.restore(path, {"a": np.zeros(3)})
    assert meta == {"v": 1}
    np.testing.assert_array_equal(tree["a"], np.arange(3.0))


def test_train_fn_scans_steps_like_single_steps(init_fn, train_step):
    cfg2 = CFG.replace(steps_per_call=2)
    fn = ppo.make_train_fn(ENV, NETS, cfg2)
    ts = init_fn(jax.random.PRNGKey(5))
    ref, _ = train_step(ts)
    ref, ref_m = train_step(ref)
    out, m = fn(jax.tree.map(lambda x: jnp.array(x, copy=True), ts))  # the input is donated
    assert int(out.iteration) == 2
    for x, y in zip(jax.tree.leaves(out), jax.tree.leaves(ref)):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-4, atol=1e-5)
    # metrics of the last step
    assert float(m["episode/count"]) == float(ref_m["episode/count"])


# ---------------------------------------------------------------------------------------------
# several policies in one program


def test_vmap_over_seeds_and_alpha(init_fn, train_step):
    k = jax.random.split(jax.random.PRNGKey(7), 2)
    keys = jnp.stack([k[0], k[0], k[1]])  # the first two policies differ only in α
    alphas = jnp.array([0.0, 2.0, 0.5], jnp.float32)
    # stacked per policy, not a vmapped init: on a CPU the vmapped orthogonal initializer's
    # batched QRs can deadlock jaxlib's thread pool (`ppo.init_train_state`)
    init = jax.jit(lambda k, a: ppo.init_train_state(ENV, NETS, CFG, k, a))
    tsv = jax.tree.map(lambda *xs: jnp.stack(xs), *(init(keys[i], alphas[i]) for i in range(3)))
    np.testing.assert_array_equal(np.asarray(tsv.env_params.alpha), np.asarray(alphas))
    assert tsv.env_state.pos.shape == (3, 64, 2)
    outv, mv = jax.jit(jax.vmap(ppo.make_train_step(ENV, NETS, CFG)))(tsv)
    np.testing.assert_array_equal(np.asarray(outv.iteration), 1)
    # each policy of the vmapped program is its own unbatched run
    for i in range(3):
        ts = init_fn(keys[i])
        single = ts.replace(env_params=ts.env_params.replace(alpha=alphas[i]))
        for x, y in zip(jax.tree.leaves(jax.tree.map(itemgetter(i), tsv)), jax.tree.leaves(single)):
            np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-5, atol=1e-6)
        out, m = train_step(single)
        for x, y in zip(jax.tree.leaves(jax.tree.map(itemgetter(i), outv)), jax.tree.leaves(out)):
            np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-4, atol=1e-5)
        np.testing.assert_allclose(float(mv["reward/total"][i]), float(m["reward/total"]), rtol=1e-5)
    # α reaches the env: same key, same first rollout, rewards lower by exactly α · mean cost
    cost = float(mv["reward/action_cost"][0])
    assert cost > 0
    assert float(mv["reward/action_cost"][1]) == pytest.approx(cost, rel=1e-5)
    assert float(mv["reward/total"][0] - mv["reward/total"][1]) == pytest.approx(2.0 * cost, rel=1e-3)
    # ... and so the updates differ
    assert not np.allclose(np.asarray(outv.params.log_std[0]), np.asarray(outv.params.log_std[1]))


def test_trainer_trains_any_environment(tmp_path):
    """`trainer.train` builds the env from `make_env` and knows it only through the interface:
    the tiny task trains, its own metrics are logged and reported, its policy loads."""
    from egait import env_interface, policy_io, train_log, trainer

    assert isinstance(ENV, env_interface.Environment)
    cfg = small_config(num_envs=8, horizon=10).replace(total_steps=8 * 10 * 8, log_every=1, checkpoint_every=4)
    reports = []
    r = trainer.train(cfg, str(tmp_path / "run"), make_env=lambda env_config: PointMass(), progress=False,
                      progress_fn=reports.append)
    assert r.finished and r.iterations == 8 and r.env_steps == 8 * 10 * 8
    rows = train_log.read_metrics(str(tmp_path / "run"))
    assert [row["iteration"] for row in rows] == list(range(1, 9))
    # the callback saw exactly the logged rows, with the loop's counters
    assert [p.metrics[0] for p in reports] == [{k: v for k, v in row.items() if k != "env_steps"} for row in rows]
    assert [p.iteration for p in reports] == list(range(1, 9)) and reports[-1].total_iterations == 8
    # update_params ran after every step and its params carried across calls: the env's own
    # count of ended episodes is the sum of PPO's per-iteration counts; 80 steps per env end
    # every env's first episode (50 steps at most)
    assert rows[-1]["env/episodes"] == sum(row["episode/count"] for row in rows) >= 8
    assert {"env/dist", "reward/action_cost"} <= set(rows[-1])
    # the policy file records the env's sizes, so it loads without the Go1's config
    pol = policy_io.load_policy(str(tmp_path / "run"))
    meta = checkpoint.read_metadata(str(tmp_path / "run" / "policy.npz"))
    assert (meta["obs_size"], meta["critic_obs_size"], meta["action_size"]) == (4, 5, 2)
    assert pol.act(jnp.zeros(4)).shape == (2,) and trainer.load_policy is policy_io.load_policy


class _Clock:
    """A stand-in for the trainer's `time` module: `time()` is a clock that only the train
    function advances, by `iteration_s` per iteration, and every checkpoint write by `write_s`."""

    def __init__(self, iteration_s: float, write_s: float = 0.0):
        self.now, self.iteration_s, self.write_s = 1000.0, iteration_s, write_s

    def time(self) -> float:
        return self.now

    def strftime(self, *a):
        return "now"


def test_a_time_limit_sizes_train_calls_by_measured_time(tmp_path, monkeypatch):
    """With 60 s to go and 10 s per iteration (the compile free), the first call after the
    compile is one iteration (10 s); the next fills the 50 s left but for steps_per_call 4
    (4 iterations, to 50 s), the third the 10 s left (1, to 60 s); nothing more fits. So 6
    iterations, all within the limit, the last of them checkpointed, rows for every call."""
    from egait import train_log, trainer

    clock = _Clock(iteration_s=10.0)
    make = ppo.make_train_fn

    def timed_train_fn(*a, **k):
        fn = make(*a, **k)
        assert a[2].steps_per_call == 1  # one iteration per jitted call: calls are sized on the host

        def call(ts):
            clock.now += clock.iteration_s
            return fn(ts)

        call.lower = fn.lower
        return call

    monkeypatch.setattr(trainer, "time", clock)
    monkeypatch.setattr(trainer.ppo, "make_train_fn", timed_train_fn)
    cfg = small_config(num_envs=8, horizon=10).replace(total_steps=8 * 10 * 100, steps_per_call=4, log_every=1,
                                                       checkpoint_every=100)
    reports = []
    r = trainer.train(cfg, str(tmp_path / "run"), make_env=lambda env_config: PointMass(), progress=False,
                      max_minutes=1.0, progress_fn=reports.append)
    assert (r.iterations, r.finished) == (6, False)
    assert clock.now - 1000.0 == pytest.approx(60.0)
    assert [row["iteration"] for row in train_log.read_metrics(str(tmp_path / "run"))] == [1, 5, 6]
    assert checkpoint.read_metadata(str(tmp_path / "run" / "checkpoint.npz"))["iteration"] == 6
    # the progress report knows the limit: 50 s, 10 s and none left after each call
    assert [p.limit_s for p in reports] == [pytest.approx(50.0), pytest.approx(10.0), pytest.approx(0.0)]


def test_call_sizes_and_the_eta_under_a_time_limit():
    from egait import train_log

    budget = train_log.TimeBudget(t_launch=0.0, max_minutes=1.0)
    assert train_log.TimeBudget(0.0, None).iterations(5.0, 1e9, most=7) == 7
    # 60 s from launch; at 23 s, 37 s are left: 3 iterations of 12 s fit, 4 do not
    assert budget.left_s(23.0) == pytest.approx(37.0)
    assert budget.iterations(12.0, 23.0, most=10) == 3 and budget.iterations(12.0, 23.0, most=2) == 2
    assert budget.iterations(12.0, 70.0, most=10) == 0
    # without a limit: steps_per_call iterations, the last call only what is left; the first one
    # after the compile is one iteration whatever the limit
    free = train_log.TimeBudget(0.0, None)
    sizes = [train_log.call_size(t, left, 4, free, 0.0) for t, left in ((None, 9), (3.0, 8), (3.0, 3), (3.0, 0))]
    assert sizes == [1, 4, 3, 0]
    # a report 20 iterations of 800 steps from the end at 400 steps/s has 40 s to go, unless
    # the limit comes first
    p = train_log.Progress(iteration=80, total_iterations=100, env_steps=0.0, steps_per_s=400.0,
                         metrics=[{"episode/return": 0.0, "ppo/learning_rate": 1e-3, "wall_s": 1.0}],
                         config=small_config(num_envs=8, horizon=100), bar=None, limit_s=15.0)
    assert train_log._eta(p) == (pytest.approx(15.0), True)
    assert train_log._eta(dataclasses.replace(p, limit_s=None)) == (pytest.approx(40.0), False)


def test_shard_train_state_on_one_device(init_fn):
    # the env batch is split along the mesh axis, the rest replicated; the values are unchanged
    ts = init_fn(jax.random.PRNGKey(0))
    mesh = ppo.env_mesh()
    sharded = ppo.shard_train_state(ts, mesh)
    assert sharded.env_state.pos.sharding.spec == jax.sharding.PartitionSpec("data")
    assert sharded.params.log_std.sharding.spec == jax.sharding.PartitionSpec()
    assert tree_equal(jax.device_get(sharded), jax.device_get(ts))


SHARD_SCRIPT = textwrap.dedent("""
    import json, sys
    sys.path.insert(0, {tests!r})
    import jax, jax.numpy as jnp, numpy as np
    from egait import ppo
    from egait import networks as nw
    import test_ppo as T

    assert len(jax.devices()) == 4, jax.devices()
    env = T.PointMass()
    cfg = T.small_config(num_envs=8, horizon=8)
    nets = nw.make_networks(env.action_size, cfg.network)
    dev0 = jax.devices()[0]
    out = {{}}

    def diff(a, b, rtol=1e-4, atol=1e-5):
        # the largest |x − y| / (atol + rtol |y|) over all leaves: ≤ 1 means allclose(rtol, atol)
        worst = 0.0
        for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
            x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
            worst = max(worst, float(np.max(np.abs(x - y) / (atol + rtol * np.abs(y)), initial=0.0)))
        return worst

    # plain: one policy, envs split over the 4 devices
    step = jax.jit(ppo.make_train_step(env, nets, cfg))
    ts = ppo.init_train_state(env, nets, cfg, jax.random.PRNGKey(0))
    ref, _ = step(jax.device_put(ts, dev0))
    sh = ppo.shard_train_state(ts, ppo.env_mesh())
    out["env_shards"] = len(sh.env_state.pos.addressable_shards)
    out["shard_rows"] = sh.env_state.pos.addressable_shards[0].data.shape[0]
    got, _ = step(sh)
    out["plain_params"] = diff(got.params, ref.params)
    out["plain_all"] = diff(got, ref)
    out["plain_kept_sharding"] = got.env_state.pos.sharding.spec == jax.sharding.PartitionSpec("data")

    # policy axis (as the trainer runs it): 2 policies vmapped, envs sharded; the first policy is
    # the state above, so it must reproduce the one-device, one-policy result; the second has
    # another α and rollout key
    other = ts.replace(key=jax.random.PRNGKey(1), env_params=ts.env_params.replace(alpha=jnp.float32(1.0)))
    tsv = jax.tree.map(lambda a, b: jnp.stack([a, b]), ts, other)
    fn = ppo.make_train_fn(env, nets, cfg, num_policies=2)
    gotv, _ = fn(ppo.shard_train_state(tsv, ppo.env_mesh(), policy_axis=True))
    out["policy_axis_params"] = diff(jax.tree.map(lambda x: x[0], gotv.params), ref.params)
    out["policies_differ"] = not np.allclose(np.asarray(gotv.params.log_std[0]), np.asarray(gotv.params.log_std[1]))

    try:
        ppo.shard_train_state(ts.replace(env_state=jax.tree.map(lambda x: x[:6], ts.env_state)), ppo.env_mesh())
        out["indivisible"] = "accepted"
    except ValueError as e:
        out["indivisible"] = str(e)
    print("RESULT " + json.dumps(out))
""")


def test_four_devices_match_one_device(background_runs):
    out = background_runs["shard"].result()
    line = [x for x in out.splitlines() if x.startswith("RESULT ")][-1]
    out = json.loads(line[len("RESULT "):])
    assert out["env_shards"] == 4 and out["shard_rows"] == 2
    assert out["plain_kept_sharding"], out
    # every leaf within rtol 1e-4, atol 1e-5 of the one-device result
    assert out["plain_params"] <= 1.0, out
    assert out["plain_all"] <= 1.0, out
    assert out["policy_axis_params"] <= 1.0, out
    assert out["policies_differ"], out
    assert "divisible" in out["indivisible"], out


# ---------------------------------------------------------------------------------------------
# the Go1 cpu-smoke run end to end (examples/train.py in subprocesses)

# First two iterations (run2); then, side by side, a copy of run2 resumed to four iterations
# (resumed) and an uninterrupted four-iteration run (straight). All compile the same program: the
# persistent compilation cache compiles it once.
GO1_DRIVER = textwrap.dedent("""
    import shutil, subprocess, sys
    train, root, resume = sys.argv[1], sys.argv[2], sys.argv[3] == "1"

    def start(name, *args):
        log = open(f"{root}/{name}.log", "w")
        return subprocess.Popen([sys.executable, train, *args, "--no-progress"], stdout=log,
                                stderr=subprocess.STDOUT)

    if start("run2", "--preset", "cpu-smoke", "--total-steps", "1536", "--run-dir", f"{root}/run2").wait():
        sys.exit("the first run failed")
    runs = []
    if resume:
        shutil.copytree(f"{root}/run2", f"{root}/resumed")
        runs += [start("resumed", "--resume", f"{root}/resumed", "--total-steps", "3072"),
                 start("straight", "--preset", "cpu-smoke", "--total-steps", "3072", "--run-dir", f"{root}/straight")]
    if any([r.wait() for r in runs]):
        sys.exit("a run after the first failed")
""")


def _go1_env(cache_dir):
    env = dict(os.environ)
    env["JAX_PLATFORMS"] = "cpu"
    env["JAX_COMPILATION_CACHE_DIR"] = str(cache_dir)
    env["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"
    env["JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES"] = "-1"
    return env


# ---------------------------------------------------------------------------------------------
# subprocesses of this module start with its first test and run beside the in-process tests


class _Background:
    """A subprocess started early; `result()` waits for it and returns its output."""

    def __init__(self, args, env, cwd, log_path, timeout=600):
        self.log_path, self.timeout = log_path, timeout
        self._log = open(log_path, "w")
        self.proc = subprocess.Popen(args, stdout=self._log, stderr=subprocess.STDOUT, env=env, cwd=cwd)
        self._out = None

    def result(self, extra_logs=()) -> str:
        if self._out is None:
            try:
                self.proc.wait(timeout=self.timeout)
            finally:
                self.stop()
            with open(self.log_path) as f:
                self._out = f.read()
        if self.proc.returncode != 0:
            logs = [self._out] + [open(p).read() for p in extra_logs if os.path.exists(p)]
            raise AssertionError("\n----\n".join(log[-4000:] for log in logs))
        return self._out

    def stop(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        self._log.close()


@pytest.fixture(scope="module", autouse=True)
def background_runs(request, tmp_path_factory):
    """Starts the subprocess runs that the selected tests of this module need (the 4-device
    comparison and the Go1 runs), so that they run while the in-process tests do."""
    wanted = {getattr(item, "originalname", item.name) for item in request.session.items
              if getattr(item, "module", None) is request.module}
    runs = {}
    if "test_four_devices_match_one_device" in wanted:
        d = tmp_path_factory.mktemp("shard")
        env = dict(os.environ)
        env["JAX_PLATFORMS"] = "cpu"
        env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4").strip()
        (d / "shard.py").write_text(SHARD_SCRIPT.format(tests=TESTS))
        runs["shard"] = _Background([sys.executable, str(d / "shard.py")], env, str(d), str(d / "log.txt"))
    if wanted & {"test_cpu_smoke_end_to_end", "test_resume_continues_exactly", "test_training_is_bit_reproducible"}:
        root = tmp_path_factory.mktemp("go1")
        (root / "driver.py").write_text(GO1_DRIVER)
        resume = "1" if wanted & {"test_resume_continues_exactly", "test_training_is_bit_reproducible"} else "0"
        args = [sys.executable, str(root / "driver.py"), os.path.join(REPO, "examples", "train.py"), str(root), resume]
        runs["go1"] = (_Background(args, _go1_env(root / "jax-cache"), REPO, str(root / "driver.log")), root)
    yield runs
    for r in runs.values():
        (r[0] if isinstance(r, tuple) else r).stop()


@pytest.fixture(scope="module")
def go1_runs(background_runs):
    """The directory holding run2 (2 iterations), resumed (a copy of run2 resumed to 4 in a
    process of its own) and straight (4, in a third process)."""
    proc, root = background_runs["go1"]
    proc.result(extra_logs=[str(root / f"{n}.log") for n in ("run2", "resumed", "straight")])
    return root


def _leaves(path):
    with np.load(path) as z:
        return [z[k] for k in sorted(k for k in z.files if k.startswith("leaf_"))]


def test_cpu_smoke_end_to_end(go1_runs):
    from egait import presets, train_log, trainer

    run_dir = go1_runs / "run2"
    log = (go1_runs / "run2.log").read_text()
    assert "done: 2 iterations" in log
    # one steps/s figure: the log line, the metrics row and the summary show the same number
    sps = f"{train_log.read_metrics(str(run_dir))[-1]['train/steps_per_s']:,.0f}"
    assert f"iter      2  steps 1.54e+03  {sps} steps/s" in log
    assert "(finished; compile" in log and f"then {sps} env steps/s per policy" in log
    # the next steps, with the run's own paths
    assert f"python examples/export.py {run_dir}\n" in log or f"python examples/export.py {run_dir} " in log
    assert f"--policy {run_dir}/policy.onnx" in log
    assert f"python examples/train.py --resume {run_dir} --total-steps 3072" in log
    for name in ("config.json", "metrics.jsonl", "checkpoint.npz", "policy.npz"):
        assert (run_dir / name).is_file(), name
    saved = json.loads((run_dir / "config.json").read_text())
    assert TrainConfig.from_dict(saved["config"]) == presets.cpu_smoke().replace(total_steps=1536)
    assert saved["alphas"] == [1.0] and saved["seeds"] == [0]
    rows = train_log.read_metrics(str(run_dir))
    assert [r["iteration"] for r in rows] == [1, 2]
    assert [r["env_steps"] for r in rows] == [768, 1536]
    for r in rows:
        for k, v in r.items():
            assert v is None or np.isfinite(v), k
        assert r["env/diverged_resets"] == 0
        assert r["curriculum/max_vx"] == pytest.approx(1.0)
        # physical observations: the normalizers' largest std stays at signal scale
        assert 0.0 < r["normalizer/obs_max_std"] < 20.0 and 0.0 < r["normalizer/critic_max_std"] < 20.0
    assert checkpoint.read_metadata(str(run_dir / "checkpoint.npz"))["iteration"] == 2
    policy = trainer.load_policy(str(run_dir))
    assert policy.config == presets.cpu_smoke().replace(total_steps=1536)
    assert policy.metadata["iteration"] == 2 and policy.metadata["alpha"] == 1.0
    a = np.asarray(policy.act(jnp.zeros(1620)))
    assert a.shape == (12,) and np.all(np.isfinite(a))
    batch = np.asarray(policy.act(jnp.zeros((3, 1620))))
    assert batch.shape == (3, 12)
    np.testing.assert_allclose(batch, np.broadcast_to(a, (3, 12)), rtol=1e-5, atol=1e-6)
    # loading the file directly is the same as loading the directory
    direct = trainer.load_policy(str(run_dir / "policy.npz"))
    assert tree_equal(direct.params, policy.params)


# what differs between two runs of the same training: the wall-clock timings in the log rows and
# the policy files' stamps (a resumed run also counts one more launch)
TIMING = {"wall_s", "train/steps_per_s", "train/compile_s", "train/wall_s_total", "train/compile_s_total"}
STAMP_TIMING = {"wall_s", "compile_s", "launches"}


def test_resume_continues_exactly(go1_runs):
    from egait import train_log, trainer

    resumed, straight = go1_runs / "resumed", go1_runs / "straight"
    assert "done: 4 iterations" in (go1_runs / "resumed.log").read_text()
    assert "done: 4 iterations" in (go1_runs / "straight.log").read_text()
    # 2 + 2 iterations give exactly the state of 4 uninterrupted iterations
    assert checkpoint.read_metadata(str(resumed / "checkpoint.npz"))["iteration"] == 4
    for name in ("policy.npz", "checkpoint.npz"):
        a, b = _leaves(resumed / name), _leaves(straight / name)
        assert len(a) == len(b)
        for x, y in zip(a, b):
            assert x.dtype == y.dtype and np.array_equal(x, y), name
    pr, ps = trainer.load_policy(str(resumed)), trainer.load_policy(str(straight))
    assert tree_equal(pr.params, ps.params)
    # ... and differs from the state it was resumed from
    assert not tree_equal(pr.params, trainer.load_policy(str(go1_runs / "run2")).params)
    # the resumed log continues the first one, and its new rows equal the uninterrupted run's
    rows_r, rows_s = train_log.read_metrics(str(resumed)), train_log.read_metrics(str(straight))
    assert [r["iteration"] for r in rows_r] == [1, 2, 3, 4]
    for r, s in zip(rows_r[2:], rows_s[2:]):
        assert {k: v for k, v in r.items() if k not in TIMING} == {k: v for k, v in s.items() if k not in TIMING}
    # the resumed run's time is counted over both launches: its totals exceed the second launch's own
    last = rows_r[-1]
    assert last["train/wall_s_total"] > last["wall_s"] and last["train/compile_s_total"] > last["train/compile_s"]
    assert train_log.run_times(rows_r).launches == 2 and train_log.run_times(rows_s).launches == 1


def test_training_is_bit_reproducible(go1_runs):
    # the same config and seed in fresh processes give the same checkpoint, byte for byte, and
    # the same policy and metrics (but for the wall-clock stamps and timings): straight ran 4
    # iterations in one process; resumed ran the same 4, its first 2 in run2's process (a copy
    # of that run) and the last 2 in another
    import hashlib

    from egait import train_log

    straight, resumed = go1_runs / "straight", go1_runs / "resumed"
    digest = lambda p: hashlib.sha256(p.read_bytes()).hexdigest()
    assert digest(straight / "checkpoint.npz") == digest(resumed / "checkpoint.npz")
    for name in ("policy.npz", "train_state.npz"):
        a, b = _leaves(straight / name), _leaves(resumed / name)
        assert len(a) == len(b) and all(x.dtype == y.dtype and x.tobytes() == y.tobytes() for x, y in zip(a, b)), name
        stamp = lambda p, name=name: {k: v for k, v in checkpoint.read_metadata(str(p / name)).items()
                                      if k not in STAMP_TIMING}
        assert stamp(straight) == stamp(resumed), name
    assert checkpoint.read_metadata(str(straight / "policy.npz"))["launches"] == 1
    assert checkpoint.read_metadata(str(resumed / "policy.npz"))["launches"] == 2
    rows = [[{k: v for k, v in r.items() if k not in TIMING} for r in train_log.read_metrics(str(d))]
            for d in (straight, resumed)]
    assert len(rows[0]) == 4 and rows[0] == rows[1]
