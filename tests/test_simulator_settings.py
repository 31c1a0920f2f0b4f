"""The selectable "as the authors trained" settings: the friction combination rule, the torque
clip and walk-these-ways' curriculum details, each checked against hand-computed values and
read back from what MuJoCo / MJX actually use (conftest's shared Go1 step: the settings are
traced values of EnvParams, so no new compile)."""

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from egait import actuator as act
from egait import curriculum as cur
from egait import policy_axis as pa
from egait import presets
from egait import randomization as rand
from egait.config import RELEASED_TORQUE_CLIP, CommandConfig, EnvConfig, RandomizationConfig
from egait.overrides import apply, parse

B = 4  # conftest's BATCH


def test_settings_validate_and_default_as_before():
    with pytest.raises(ValueError, match="friction_combine must be one of"):
        RandomizationConfig(friction_combine="max")
    with pytest.raises(ValueError, match="ground_friction"):
        RandomizationConfig(ground_friction=0.0)
    with pytest.raises(ValueError, match="torque_clip"):
        EnvConfig(torque_clip=-1.0)
    with pytest.raises(ValueError, match="period_mean must be one of"):
        CommandConfig(period_mean="mean")
    for name in presets.PRESETS:  # no preset's default changed
        env = presets.get_preset(name).env
        assert (env.randomization.friction_combine, env.torque_clip, env.command.period_mean,
                env.start_at_random_step) == ("contact", None, "own_length", False)
    cfg = apply(presets.go1_flat(), [parse(t) for t in (
        "env.randomization.friction_combine=average_with_ground", "env.torque_clip=33.5",
        "env.command.period_mean=full_period", "env.start_at_random_step=true")])
    assert cfg == pa.get_variant("settings_released")(presets.go1_flat())
    assert apply(cfg, [parse("env.torque_clip=none")]).env.torque_clip is None


def test_friction_rule_by_hand():
    avg = RandomizationConfig(friction=(0.1, 3.0), friction_combine="average_with_ground")
    np.testing.assert_allclose(rand.friction_rule(avg), [0.5, 0.5])
    # the released range on a ground of 1.0 acts as [0.55, 2.0]
    np.testing.assert_allclose(rand.contact_friction(np.array([0.1, 3.0]), rand.friction_rule(avg)), [0.55, 2.0])
    np.testing.assert_allclose(rand.friction_rule(avg.replace(ground_friction=0.6)), [0.5, 0.3])
    np.testing.assert_allclose(rand.friction_rule(RandomizationConfig()), [1.0, 0.0])


def _foot_contact_friction(env, geom_friction, mu):
    """The sliding friction of every foot–floor contact C MuJoCo builds in a model with the
    feet's `geom_friction` (the trunk lowered until all four feet press into the floor)."""
    m = env.mj_model.__copy__()
    m.geom_friction[:] = np.asarray(geom_friction)
    d = mujoco.MjData(m)
    d.qpos[:] = env.layout.qpos0
    d.qpos[2] -= 0.03
    mujoco.mj_forward(m, d)
    feet = set(env.layout.feet.tolist())
    got = [d.contact.friction[i, 0] for i in range(d.ncon) if {d.contact.geom1[i], d.contact.geom2[i]} & feet]
    assert len(got) == 4, f"{len(got)} foot contacts"
    return np.array(got)


@pytest.mark.parametrize("combine, expect", [("contact", lambda mu: mu), ("average_with_ground",
                                                                         lambda mu: 0.5 * (mu + 1.0))])
def test_the_contact_uses_the_combined_friction(go1_env, combine, expect):
    """What MuJoCo uses per contact, read back: the foot's priority makes the written value the
    contact's (the floor's own 1.0 would win a max)."""
    env = go1_env.env
    rc = env.config.randomization.replace(friction=(0.1, 3.0), friction_combine=combine)
    dr = rand.sample(rc, env.nominal, jax.random.PRNGKey(0))
    for mu in (0.1, 0.37, 3.0):
        model = rand.randomized_model(env.mjx_model, dr.replace(friction=jnp.float32(mu)), rc, env.layout)
        np.testing.assert_allclose(_foot_contact_friction(env, model.geom_friction, mu), expect(mu), rtol=1e-6)


def _settings(params, cfg: EnvConfig, env):
    """`params` with the per-policy settings of `cfg` (traced: the compiled step is reused)."""
    p = env.default_params(config=cfg)
    return params.replace(friction_rule=p.friction_rule, torque_limits=p.torque_limits,
                          full_period_steps=p.full_period_steps)


def test_mjx_step_applies_the_settings(go1_env):
    """One step of the shared program under each setting: MJX's own contacts carry the
    combined friction, and the actuator force it applied saturates at the clip."""
    env, cfg = go1_env.env, go1_env.env.config
    s = go1_env.reset(go1_env.params, jax.random.split(jax.random.PRNGKey(3), B))
    mu = np.asarray(s.randomization.friction)
    feet = env.layout.feet
    lim = np.asarray(env.robot.torque_limits, np.float32)
    for combine, clip, want_mu, want_lim in (("contact", None, mu, lim),
                                             ("average_with_ground", RELEASED_TORQUE_CLIP, 0.5 * (mu + 1.0),
                                              np.full(12, RELEASED_TORQUE_CLIP, np.float32))):
        c = dataclasses.replace(cfg, torque_clip=clip,
                                randomization=cfg.randomization.replace(friction_combine=combine))
        out = go1_env.step(_settings(go1_env.params, c, env), s, jnp.full((B, 12), 10.0))
        con = out.data.contact if not hasattr(out.data, "_impl") else out.data._impl.contact
        foot = np.isin(np.asarray(con.geom1), feet) | np.isin(np.asarray(con.geom2), feet)
        fr = np.asarray(con.friction)[..., 0]
        for b in range(B):
            np.testing.assert_allclose(fr[b][foot[b]], want_mu[b], rtol=1e-6)
        # the force MJX applied is the torque computed and clipped here (the MJCF's own
        # 23.7 N·m range would cut the released 33.5)
        tau = np.asarray(out.torques)
        np.testing.assert_allclose(np.asarray(out.data.actuator_force), tau, rtol=1e-6)
        assert np.all(np.abs(tau) <= want_lim + 1e-4)
        thigh = np.array([j % 3 == 1 for j in range(12)])
        if clip is None:  # the thighs pulled 2.5 rad from their targets ask for ~50 N·m: at 23.7
            np.testing.assert_allclose(tau[:, thigh], np.broadcast_to(lim[thigh], (B, 4)))
        else:  # at 33.5 the damping of the joints' speed-up keeps some below the clip, not all
            assert np.sum(np.isclose(tau[:, thigh], RELEASED_TORQUE_CLIP)) >= 8
            assert np.all(tau[:, thigh] > lim[thigh] + 2.0)


def test_torque_clip_by_hand(go1_env):
    """The PD law at Kp 20, no damping: 1.5 rad of error asks 30 N·m, above Menagerie's 23.7
    (hip, thigh), below its 35.55 (calf) and below the released 33.5; 3 rad asks 60 N·m."""
    env = go1_env.env
    dr = rand.sample(RandomizationConfig.off(), env.nominal, None)
    zero = np.zeros(12, np.float32)
    hist = act.init_history(np, 12)
    menagerie = act.torque_limits(env.robot.torque_limits, None)
    released = act.torque_limits(env.robot.torque_limits, RELEASED_TORQUE_CLIP)
    np.testing.assert_array_equal(released, np.full(12, 33.5, np.float32))
    for err, lims, want in ((1.5, menagerie, [23.7, 23.7, 30.0]), (1.5, released, [30.0, 30.0, 30.0]),
                            (3.0, menagerie, [23.7, 23.7, 35.55]), (3.0, released, [33.5, 33.5, 33.5])):
        tau, _ = env.motor_torque(zero + err, zero, zero, dr, hist, lims)
        np.testing.assert_allclose(np.asarray(tau), np.tile(want, 4), rtol=1e-6)
        tau, _ = env.motor_torque(zero - err, zero, zero, dr, hist, lims)
        np.testing.assert_allclose(np.asarray(tau), -np.tile(want, 4), rtol=1e-6)


# ---------------------------------------------------------------------------------------------
# walk-these-ways' curriculum details, on hand-made episodes


def _run_periods(f, done_at, resample_steps, full_steps, start=0):
    """Steps `next_command` through tracking values `f` (f_lin = f_ang), the episode ending at
    step index `done_at` (or never): the PeriodEnds it reports, as (step, mean)."""
    cfg = CommandConfig(curriculum=False)
    state = cur.init(cfg)
    command = jnp.zeros(3)
    period, _ = cur.first_period(jnp.zeros((), jnp.int32))
    ends = []
    for i, v in enumerate(f):
        step = start + i + 1
        command, period, end = cur.next_command(state, command, period, jnp.float32(v), jnp.float32(v),
                                                jnp.int32(step), jnp.asarray(i == done_at), resample_steps,
                                                jax.random.PRNGKey(i), cfg, full_steps)
        if bool(end.ended):
            ends.append((step, float(end.mean_lin)))
            if i == done_at:
                break
    return ends


def test_a_period_cut_short_by_a_fall():
    """Perfect tracking for 3 steps, then a fall: egait's own-length mean counts 1.0 (a
    success), walk-these-ways' full-period mean 3 / 10 (not one)."""
    f = [1.0, 1.0, 1.0]
    assert _run_periods(f, 2, 10, 0) == [(3, pytest.approx(1.0))]
    assert _run_periods(f, 2, 10, 10) == [(3, pytest.approx(0.3))]
    assert cur.full_period_steps(CommandConfig(period_mean="full_period"), 1000, 500) == 500
    assert cur.full_period_steps(CommandConfig(period_mean="full_period"), 300, 500) == 300
    assert cur.full_period_steps(CommandConfig(), 1000, 500) == 0


def test_full_periods_agree_and_a_random_start_shortens_the_first():
    """Whole periods give the same mean under either rule; an episode started at step 7 of
    resample periods of 5 ends its first period after 3 steps (at step 10), which the
    full-period mean counts as 3 / 5 of its tracking."""
    f = [0.9] * 10
    assert _run_periods(f, None, 5, 0) == _run_periods(f, None, 5, 5) == [(5, pytest.approx(0.9)),
                                                                         (10, pytest.approx(0.9))]
    got = _run_periods([0.9] * 8, None, 5, 5, start=7)
    assert got == [(10, pytest.approx(0.9 * 3 / 5)), (15, pytest.approx(0.9))]


def test_random_start_steps():
    steps = np.asarray(cur.random_start_steps(jax.random.PRNGKey(0), 4000, 1000))
    assert steps.dtype == np.int32 and steps.min() >= 0 and steps.max() <= 999
    # uniform: every tenth of the episode holds about a tenth of the envs
    counts = np.bincount(steps // 100, minlength=10)
    assert np.all(np.abs(counts - 400) < 4 * np.sqrt(400))


def test_a_state_saved_before_the_settings_restores(tmp_path, go1_env):
    """A file written before EnvParams had the settings (train_state.npz and checkpoint.npz of
    earlier runs) restores, the settings taken from the run's config; another structure
    still fails, with the first message."""
    from egait import checkpoint, run_dirs

    env = go1_env.env
    new = env.default_params(config=env.config.replace(torque_clip=RELEASED_TORQUE_CLIP))
    old = new.replace(friction_rule=None, torque_limits=None, full_period_steps=None,
                      alpha=jnp.float32(0.5))
    path = str(tmp_path / "train_state.npz")
    checkpoint.save(path, {"env_params": old, "iteration": np.int32(3)})
    tree, _ = run_dirs.restore_saved(path, {"env_params": new, "iteration": np.int32(0)}, new)
    ep = tree["env_params"]
    assert float(ep.alpha) == 0.5 and int(tree["iteration"]) == 3
    np.testing.assert_array_equal(ep.torque_limits, np.full(12, 33.5, np.float32))
    np.testing.assert_array_equal(ep.friction_rule, [1.0, 0.0])
    np.testing.assert_array_equal(ep.curriculum.weights, np.asarray(new.curriculum.weights))
    with pytest.raises(checkpoint.CheckpointError, match="leaves, the template"):
        run_dirs.restore_saved(path, {"env_params": new, "iteration": np.int32(0), "more": np.int32(0)}, new)
