"""The actuator models (egait.actuator), their wiring into the env's physics, the joint and
contact randomization, the estimator and its export."""


import copy
import math
import os
from operator import itemgetter

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from egait import actuator as act
from egait import export, ppo
from egait import networks as nw
from egait import randomization as rand
from egait.config import EnvConfig, EstimatorConfig, NetworkConfig, PPOConfig, RandomizationConfig, TrainConfig
from egait.env import Env
from egait.hw.onnx_policy import open_policy

NET = act.ActuatorNet.load()

# the reference's known answers (inputs rounded to 4 decimals, hence the tolerance)
KNOWN = [
    ([0.0126, -0.0132, 0.0640, 0.3147, -1.6070, 1.0848], 0.37989),
    ([0.1304, 0.0947, -0.0704, -3.7963, -1.8698, 0.1240], 1.22445),
    ([-0.2325, -0.0219, -0.1246, -2.1968, -1.6328, -0.9489], 2.14704),
    ([0.0412, 0.1043, -0.0129, 4.0994, -1.9956, 1.0545], -3.89433),
    ([0.0903, 0.0094, -0.0743, -2.7652, -1.3732, 0.6606], 2.04228),
]


def loop_net(x):
    """The network written out with Python loops over units: the independent reference."""
    def layer(w, b, v, softsign):
        out = []
        for i in range(w.shape[0]):
            u = float(b[i]) + sum(float(w[i, j]) * v[j] for j in range(w.shape[1]))
            out.append(u / (1.0 + abs(u)) if softsign else u)
        return out

    h = layer(NET.w0, NET.b0, list(x), True)
    h = layer(NET.w1, NET.b1, h, True)
    return layer(NET.w2, NET.b2, h, False)[0]


def test_known_answers():
    x = np.array([k for k, _ in KNOWN], np.float32)
    np.testing.assert_allclose(act.net_torque(np, NET, x), [t for _, t in KNOWN], atol=2e-3)
    # the documented shape of the response: a PD of about 19 N·m/rad near zero, saturating
    for e, tau in ((0.1, -1.9), (-0.1, 1.9), (0.5, -10.0), (1.0, -18.0), (2.0, -21.0)):
        assert float(act.net_torque(np, NET, np.full(6, 0.0, np.float32) + np.r_[[e] * 3, [0] * 3])) \
            == pytest.approx(tau, abs=0.6)


def test_network_against_a_python_loop_and_jax():
    x = np.random.default_rng(0).normal(0.0, [0.3, 0.3, 0.3, 5.0, 5.0, 5.0], (20, 6)).astype(np.float32)
    ref = [loop_net(row) for row in x]
    np.testing.assert_allclose(act.net_torque(np, NET, x), ref, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(np.asarray(act.net_torque(jnp, NET, jnp.asarray(x))), ref, rtol=1e-5, atol=1e-5)


def test_history_is_kept_per_substep_and_starts_at_zero():
    rng = np.random.default_rng(1)
    hist = act.init_history(np, 12)
    assert hist.shape == (4, 12) and not hist.any()
    errs, vels = [], []
    for k in range(4):
        q, target, qd, off = rng.normal(size=12), rng.normal(size=12), rng.normal(size=12), rng.normal(size=12) * 0.02
        tau, hist = act.net_step(np, NET, hist, target, q, qd, off)
        errs.append(q - target + off)
        vels.append(qd)
        e_1 = errs[-2] if k >= 1 else np.zeros(12)
        e_2 = errs[-3] if k >= 2 else np.zeros(12)
        v_1 = vels[-2] if k >= 1 else np.zeros(12)
        v_2 = vels[-3] if k >= 2 else np.zeros(12)
        for j in (0, 7):  # measured minus target, t, t−1, t−2 per joint
            assert tau[j] == pytest.approx(loop_net([errs[-1][j], e_1[j], e_2[j], qd[j], v_1[j], v_2[j]]), abs=1e-5)
        np.testing.assert_allclose(hist, np.stack([errs[-1], e_1, vels[-1], v_1]))


def test_pd_law_by_hand():
    tau = act.pd_torque(np, np.array([1.0]), np.array([0.5]), np.array([2.0]), 20.0, 0.5, np.array([0.01]))
    assert float(tau[0]) == pytest.approx(20.0 * (1.0 - 0.5 + 0.01) - 0.5 * 2.0)


def test_bad_actuator_names_are_one_line_errors():
    with pytest.raises(ValueError, match=r"EnvConfig.actuator must be one of \['pd', 'go1_net', 'anydrive_lstm'\], "
                                         r"got 'ideal'"):
        EnvConfig(actuator="ideal")
    with pytest.raises(ValueError, match=r"models the Go1's motors; robot 'anymal_c' needs one of \['pd', "
                                         r"'anydrive_lstm'\]"):
        EnvConfig(robot="anymal_c", actuator="go1_net")


# ---------------------------------------------------------------------------------------------
# the env


@pytest.fixture(scope="module")
def net_env(hardware_env):
    return hardware_env.env


def test_env_substeps_run_the_network_as_c_mujoco_does(hardware_env):
    """The env's physics (MJX, the step conftest compiles) against a C-MuJoCo loop that applies
    egait.actuator by hand."""
    env, params, reset, step = hardware_env
    s = reset(params, jax.random.split(jax.random.PRNGKey(3), 4))
    dr = s.randomization.replace(lag=jnp.zeros_like(s.randomization.lag),
                                 motor_strength=jnp.full_like(s.randomization.motor_strength, 0.95))
    # targets q₀ + 0.2 on every joint (the previous actions are the reset's zeros: q₀)
    action = jnp.full((4, 12), 0.2, jnp.float32) / jnp.asarray(env.robot.joint_action_scale, jnp.float32)
    n = step(params, s.replace(randomization=dr), action)
    assert not np.any(np.asarray(n.terminated | n.truncated))
    target = np.asarray(env.robot.default_pose) + 0.2
    lim = np.asarray(env.robot.torque_limits)
    for b in range(4):
        one = jax.tree.map(itemgetter(b), dr)
        model = rand.randomized_model(env.mjx_model, one, env.config.randomization, env.layout)
        m = copy.deepcopy(env.mj_model)
        for field, name in (("dof_damping", "joint_damping"), ("dof_frictionloss", "joint_friction"),
                            ("dof_armature", "joint_armature")):
            getattr(m, field)[env.layout.qvel_idx] = float(getattr(one, name))
        m.geom_solref[env.layout.feet] = np.asarray(model.geom_solref)[env.layout.feet]
        m.geom_solimp[env.layout.feet] = np.asarray(model.geom_solimp)[env.layout.feet]
        m.geom_friction[env.layout.feet] = np.asarray(model.geom_friction)[env.layout.feet]
        m.body_mass[:] = np.asarray(model.body_mass)
        m.opt.gravity[:] = np.asarray(one.gravity)
        d = mujoco.MjData(m)
        d.qpos[:], d.qvel[:] = np.asarray(s.data.qpos[b]), np.asarray(s.data.qvel[b])
        d.qacc_warmstart[:] = np.asarray(s.data.qacc_warmstart[b])
        h = act.init_history(np, 12, np.float64)
        for _ in range(env.config.decimation):
            q, qd = d.qpos[env.layout.qpos_idx], d.qvel[env.layout.qvel_idx]
            raw, h = act.net_step(np, NET, h, target, q, qd, np.asarray(one.motor_offset))
            d.ctrl[:] = np.clip(0.95 * raw, -lim, lim)
            mujoco.mj_step(m, d)
        # MJX (float32, its own solver) and C MuJoCo part by ~1e-4 rad over the step, which the
        # network's ~19 N·m/rad turns into ~5e-3 N·m; a wrong sign, offset (0.02 rad ≈ 0.4 N·m) or
        # strength (5 % ≈ 0.1 N·m) is far larger
        np.testing.assert_allclose(np.asarray(n.torques[b]), d.ctrl, atol=2e-2)
        np.testing.assert_allclose(np.asarray(n.actuator_history[b]), h, atol=2e-2)
        np.testing.assert_allclose(np.asarray(n.data.qpos[b]), d.qpos, atol=1e-3)


def test_hardware_randomization_ranges_reach_the_model(net_env):
    env = net_env
    rc = RandomizationConfig.hardware()
    sample = jax.vmap(lambda k: rand.sample(env.config.randomization, env.nominal, k))
    dr = sample(jax.random.split(jax.random.PRNGKey(0), 400))
    for name in ("joint_damping", "joint_friction", "joint_armature", "foot_solref_timeconst",
                 "foot_solref_dampratio", "foot_solimp_dmin", "foot_solimp_dmax", "foot_solimp_width"):
        v, (lo, hi) = np.asarray(getattr(dr, name)), getattr(rc, name)
        assert v.min() >= lo and v.max() <= hi and v.std() > 0.2 * (hi - lo), name
    off = np.asarray(dr.motor_offset)
    assert off.shape == (400, 12) and np.abs(off).max() <= 0.02 and off.std() > 0.008
    np.testing.assert_array_equal(np.asarray(dr.kp_factor), 1.0)
    one = jax.tree.map(lambda x: x[7], dr)
    m = rand.randomized_model(env.mjx_model, one, env.config.randomization, env.layout)
    dofs, feet = env.layout.qvel_idx, env.layout.feet
    np.testing.assert_allclose(np.asarray(m.dof_damping)[dofs], float(one.joint_damping), rtol=1e-6)
    np.testing.assert_allclose(np.asarray(m.dof_frictionloss)[dofs], float(one.joint_friction), rtol=1e-6)
    np.testing.assert_allclose(np.asarray(m.dof_armature)[dofs], float(one.joint_armature), rtol=1e-6)
    np.testing.assert_allclose(np.asarray(m.geom_solimp)[feet, :3],
                               np.broadcast_to([float(one.foot_solimp_dmin), float(one.foot_solimp_dmax),
                                                float(one.foot_solimp_width)], (4, 3)), rtol=1e-6)
    np.testing.assert_allclose(np.asarray(m.geom_solref)[feet],
                               np.broadcast_to([float(one.foot_solref_timeconst),
                                                float(one.foot_solref_dampratio) * (1 - float(one.restitution))],
                                               (4, 2)), rtol=1e-6)
    # the free joint keeps its (zero) passive dynamics
    assert not np.asarray(m.dof_damping)[:6].any() and not np.asarray(m.dof_frictionloss)[:6].any()
    # friction loss is a solver constraint only where it is randomized
    assert Env(EnvConfig()).mj_model.dof_frictionloss.max() == 0.0
    # the privileged terms, scaled to [−1, 1] over their ranges
    state = type("S", (), {"randomization": one})()
    got = np.asarray(env.privileged(state, ("joint_damping", "foot_solimp_dmin")))
    np.testing.assert_allclose(got, [float(one.joint_damping) / 1.0 - 1.0,
                                     (float(one.foot_solimp_dmin) - 0.4575) / 0.4425], rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="kp_factor.*not randomized"):
        env.privileged(state, ("kp_factor",))
    assert env.critic_obs_size == Env(EnvConfig()).critic_obs_size + 8


# ---------------------------------------------------------------------------------------------
# the estimator


def _est_nets(terms=("friction", "restitution")):
    cfg = NetworkConfig(actor_hidden=(32,), critic_hidden=(32,), estimator=EstimatorConfig(terms=terms,
                                                                                           hidden=(32, 16)))
    return nw.make_networks(12, cfg)


def test_estimator_config_errors():
    with pytest.raises(ValueError, match="EstimatorConfig.terms: unknown term 'mass'"):
        EstimatorConfig(terms=("mass",))
    with pytest.raises(ValueError, match="network.estimator.terms: 'restitution' is not randomized"):
        TrainConfig(network=NetworkConfig(estimator=EstimatorConfig(terms=("restitution",))))
    with pytest.raises(ValueError, match=r"RandomizationConfig.joint_damping\[1\] must be in"):
        RandomizationConfig(joint_damping=(0.0, 50.0))


def test_estimator_learns_by_regression_alone():
    nets = _est_nets()
    params = nw.init_params(jax.random.PRNGKey(0), nets, 40, 10)
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(512, 40)).astype(np.float32)
    target = np.stack([np.tanh(obs[:, 0]), 0.5 * obs[:, 1] - 0.2 * obs[:, 2]], -1).astype(np.float32)
    z = np.zeros((512,), np.float32)
    batch = ppo.Batch(obs=jnp.asarray(obs), critic_obs=jnp.zeros((512, 10)), action=jnp.zeros((512, 12)),
                      log_prob=z, mean=jnp.zeros((512, 12)), value=z, advantage=jnp.asarray(rng.normal(size=512)),
                      ret=z, privileged=jnp.asarray(target))
    batch = jax.tree.map(jnp.asarray, batch)
    pc = PPOConfig(num_envs=64, horizon=8, minibatches=4, epochs=5)
    opt = ppo.make_estimator_optimizer(nets)
    state = opt.init(params.estimator)
    before = float(ppo.estimator_loss(nets, params, batch.obs, batch.privileged))
    step = jax.jit(lambda p, s, k: ppo.estimator_update(nets, p, s, batch, k, pc, opt))
    p = params
    for i in range(20):
        p, state, m = step(p, state, jax.random.PRNGKey(i))
    after = float(ppo.estimator_loss(nets, p, batch.obs, batch.privileged))
    assert after < 0.2 * before
    # only the estimator moved
    for a, b in zip(jax.tree.leaves((p.actor, p.critic, p.log_std)), jax.tree.leaves((params.actor, params.critic,
                                                                                        params.log_std))):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    # and PPO's loss sends it no gradient (the actor reads the estimate without gradient)
    g = jax.grad(lambda e: ppo.ppo_loss(params.replace(estimator=e), nets, batch, pc)[0])(params.estimator)
    assert all(float(jnp.abs(x).max()) == 0.0 for x in jax.tree.leaves(g))
    # ... while the actor's output does depend on the estimate
    shifted = params.replace(estimator=jax.tree.map(lambda x: x + 0.5, params.estimator))
    assert not np.allclose(np.asarray(nw.action_mean(nets, params, batch.obs[:4])),
                           np.asarray(nw.action_mean(nets, shifted, batch.obs[:4])))


def test_estimator_and_actor_export_as_one_graph(tmp_path):
    terms = ("friction", "restitution", "joint_damping")
    cfg = TrainConfig(env=EnvConfig(actuator="go1_net", randomization=RandomizationConfig.hardware()),
                      network=NetworkConfig(actor_hidden=(32,), critic_hidden=(32,),
                                            estimator=EstimatorConfig(terms=terms, hidden=(32, 16))))
    nets = nw.make_networks(12, cfg.network)
    params = nw.init_params(jax.random.PRNGKey(1), nets, 1620, 76)
    path = export.to_onnx((params, cfg), str(tmp_path / "p.onnx"))
    pol = open_policy(path)
    assert pol.actuator == "go1_net" and pol.estimated_terms == terms
    assert pol.metadata["estimated_ranges"] == [[0.05, 1.5], [0.0, 0.4], [0.0, 2.0]]
    obs = np.random.default_rng(2).normal(size=(5, 1620)).astype(np.float32)
    np.testing.assert_allclose(pol.estimate(obs), np.asarray(nw.estimate(nets, params, jnp.asarray(obs))),
                               atol=1e-5)
    np.testing.assert_allclose(pol(obs), np.asarray(nw.action_mean(nets, params, jnp.asarray(obs))), atol=1e-5)
    assert pol.estimate(obs[0]).shape == (3,)
    # a policy without an estimator (the shipped go1_flat, trained on the actuator network) reports an empty estimate
    shipped = open_policy(str(__import__("egait.policies", fromlist=["x"]).__path__[0] + "/go1_flat/policy.onnx"))
    assert shipped.actuator == "go1_net" and shipped.estimate(obs[:2]).shape == (2, 0)


def test_estimator_errors_in_the_terms_units():
    from egait.eval import estimator_errors

    # friction over [0.5, 1.5]: scaled ±1 ↔ 0.5 / 1.5; the estimate is off by 0.1 scaled = 0.05
    targets = np.array([[-1.0], [1.0], [0.0], [0.5]])
    (r,) = estimator_errors(targets + 0.1, targets, ("friction",), [(0.5, 1.5)])
    assert r.rmse == pytest.approx(0.05)
    true = 1.0 + 0.5 * targets[:, 0]
    assert r.baseline_rmse == pytest.approx(np.sqrt(np.mean((true - 1.0) ** 2)))
    assert r.r2 == pytest.approx(1.0 - 0.05**2 / np.var(true))
    (guess,) = estimator_errors(np.zeros_like(targets), targets, ("friction",), [(0.5, 1.5)])
    assert guess.rmse == pytest.approx(guess.baseline_rmse)


# ---------------------------------------------------------------------------------------------
# the ANYdrive LSTM (ANYmal-C)

LSTM = act.LSTMActuatorNet.load()
# the reference's known answers: (q* − q, q̇) fed in sequence from zero state → τ N·m
LSTM_INPUTS = [[0.0126, -0.2642], [0.0640, 0.2098], [-0.0536, 0.7232], [0.1304, 1.8942], [-0.0704, -2.5308]]
LSTM_KNOWN = [2.0981, 2.40638, -0.21647, -4.98852, 5.4653]


def loop_lstm(inputs):
    """legged_gym's LSTM written out with Python loops over gates and units (PyTorch gate
    order i, f, g, o): the independent reference. inputs: [(e, q̇), ...] of one joint → [τ]."""
    def sig(u):
        return 1.0 / (1.0 + math.exp(-u))

    n = 8
    weights = [(LSTM.w_ih0, LSTM.w_hh0, LSTM.b_ih0, LSTM.b_hh0), (LSTM.w_ih1, LSTM.w_hh1, LSTM.b_ih1, LSTM.b_hh1)]
    h = [[0.0] * n, [0.0] * n]
    c = [[0.0] * n, [0.0] * n]
    out = []
    for e, v in inputs:
        x = [e * float(LSTM.in_scale[0]), v * float(LSTM.in_scale[1])]
        for layer, (w_ih, w_hh, b_ih, b_hh) in enumerate(weights):
            pre = [float(b_ih[r]) + float(b_hh[r]) + sum(float(w_ih[r, j]) * x[j] for j in range(len(x)))
                   + sum(float(w_hh[r, j]) * h[layer][j] for j in range(n)) for r in range(4 * n)]
            for u in range(n):
                i, f, g, o = (pre[gate * n + u] for gate in range(4))
                c[layer][u] = sig(f) * c[layer][u] + sig(i) * math.tanh(g)
                h[layer][u] = sig(o) * math.tanh(c[layer][u])
            x = h[layer]
        out.append((float(LSTM.b_out[0]) + sum(float(LSTM.w_out[0, j]) * x[j] for j in range(n))) * LSTM.out_scale)
    return out


def _run_lstm(xp, inputs, dtype=np.float64):
    """lstm_step over a sequence, one joint per column: inputs [T, 2, J] → τ [T, J]."""
    state = act.init_lstm_state(xp, inputs.shape[-1], dtype)
    taus = []
    for e, v in inputs:
        tau, state = act.lstm_step(xp, LSTM, state, xp.asarray(e, dtype), xp.zeros_like(xp.asarray(e, dtype)),
                                   xp.asarray(v, dtype))
        taus.append(tau)
    return np.asarray(taus)


def test_lstm_known_answers_in_sequence():
    taus = _run_lstm(np, np.asarray(LSTM_INPUTS)[:, :, None])[:, 0]
    # the inputs are given to 4 decimals: ±5e-5 rad at ~43 N·m/rad on the first step is ±2e-3 N·m
    np.testing.assert_allclose(taus, LSTM_KNOWN, atol=3e-3)
    # and the loop reference lands on the same numbers to rounding
    np.testing.assert_allclose(loop_lstm(LSTM_INPUTS), taus, atol=1e-9)


def test_lstm_held_steps_give_the_references_stiffness_and_damping():
    """Held 50 steps: ~90 N·m/rad and ~4.6 N·m·s/rad near zero (the reference's figures)."""
    held = [(0.05, 0.0, 4.70), (0.1, 0.0, 8.96), (0.2, 0.0, 17.45), (0.5, 0.0, 43.15), (0.0, 1.0, -4.60),
            (0.0, 5.0, -25.56)]
    inputs = np.array([[[e for e, _, _ in held], [v for _, v, _ in held]]] * 50)  # [50, 2, 6]: one joint per case
    taus = _run_lstm(np, inputs)[-1]
    np.testing.assert_allclose(taus, [t for _, _, t in held], atol=0.05)


def test_lstm_step_against_the_loop_in_numpy_and_jax():
    rng = np.random.default_rng(3)
    inputs = np.stack([rng.uniform(-0.3, 0.3, (20, 3)), rng.uniform(-4.0, 4.0, (20, 3))], axis=1)  # [T, 2, J]
    want = np.array([loop_lstm(inputs[:, :, j]) for j in range(3)]).T
    np.testing.assert_allclose(_run_lstm(np, inputs), want, atol=1e-5)
    step = jax.jit(lambda s, e, v: act.lstm_step(jnp, LSTM, s, e, jnp.zeros_like(e), v))
    state, got = act.init_lstm_state(jnp, 3), []
    for e, v in inputs.astype(np.float32):
        tau, state = step(state, e, v)
        got.append(tau)
    # float32: τ of up to ~40 N·m carries ~1e-6 relative rounding
    np.testing.assert_allclose(np.asarray(got), want, rtol=1e-6, atol=1e-5)


def test_lstm_state_layout_and_offset():
    state = act.init_lstm_state(np, 12)
    assert state.shape == act.history_shape("anydrive_lstm", 12) == (2, 2, 12, 8)
    assert act.history_shape("go1_net", 12) == act.history_shape("pd", 12) == (4, 12)
    e, v = np.full(12, 0.1), np.zeros(12)
    tau, new = act.lstm_step(np, LSTM, state, e, np.zeros(12), v)
    # the offset δ adds to the position error, as in the PD law
    tau_off, _ = act.lstm_step(np, LSTM, state, e - 0.02, np.zeros(12), v, np.full(12, 0.02))
    np.testing.assert_allclose(tau_off, tau, atol=1e-12)
    # [layer, (h, c), joint, unit]: layer 1's h gives the torque through the head
    head = (new[1, 0] @ LSTM.w_out.T + LSTM.b_out)[:, 0] * LSTM.out_scale
    np.testing.assert_allclose(head, tau, atol=1e-12)
    assert isinstance(act.load_network("anydrive_lstm"), act.LSTMActuatorNet)
    assert act.load_network("pd") is None


def test_anydrive_lstm_needs_anymal_c():
    with pytest.raises(ValueError, match=r"'anydrive_lstm' models the ANYmal-C's motors; robot 'go1' needs one of "
                                         r"\['pd', 'go1_net'\]"):
        EnvConfig(actuator="anydrive_lstm")
    assert EnvConfig(robot="anymal_c", actuator="anydrive_lstm").actuator == "anydrive_lstm"


def test_anymal_env_resets_to_a_zero_lstm_state():
    env = Env(EnvConfig(robot="anymal_c", actuator="anydrive_lstm"))
    state = jax.jit(env.reset)(env.default_params(), jax.random.PRNGKey(0))  # compiled: faster than eager
    assert state.actuator_history.shape == (2, 2, 12, 8)
    assert not np.any(np.asarray(state.actuator_history))
    # one substep's torque through the env's actuator path equals lstm_step clipped to ±80 N·m
    q, qd = np.zeros(12, np.float32), np.zeros(12, np.float32)
    target = np.full(12, 1.5, np.float32)
    tau, hist = env.motor_torque(target, q, qd, state.randomization, state.actuator_history)
    raw, want_hist = act.lstm_step(np, LSTM, np.zeros((2, 2, 12, 8)), target, q, qd,
                                   np.asarray(state.randomization.motor_offset))
    want = np.clip(float(state.randomization.motor_strength) * raw, -80.0, 80.0)
    np.testing.assert_allclose(np.asarray(tau), want, atol=1e-4)
    np.testing.assert_allclose(np.asarray(hist), want_hist, atol=1e-5)


def test_sim2sim_carries_and_zeroes_the_lstm_state():
    """C-MuJoCo's loop steps the same LSTM (here as a perturbed actuator of the shipped policy)."""
    from egait.sim2sim import Perturbation, Sim2Sim

    policy = open_policy(os.path.join(os.path.dirname(export.__file__), "policies", "go1_flat", "policy.onnx"))
    sim = Sim2Sim(policy, perturbation=Perturbation(actuator="anydrive_lstm"))
    sim.reset()
    q, qd = sim.joint_state()
    state = act.init_lstm_state(np, 12, np.float64)
    assert sim._act_hist.shape == state.shape
    for k in range(3):
        target = q + 0.05 * (k + 1)
        raw, state = act.lstm_step(np, LSTM, state, target, q, qd)
        np.testing.assert_allclose(sim.torques(target), np.clip(raw, -sim.torque_limits, sim.torque_limits))
    sim.reset()
    assert not sim._act_hist.any()
