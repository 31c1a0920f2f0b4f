"""The paper's reward: every term against hand-computed numbers, the composition, and the
energy term against a numpy re-implementation."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from egait import rewards as rw
from egait.config import PAPER_AUX_TERMS, RELEASED_AUX_SCALES, REWARD_PRESETS, RewardConfig, get_reward_preset

CFG = RewardConfig()
DT = 0.02


def hand_inputs(**changes) -> rw.RewardInputs:
    """Two joints and four feet with small numbers, so every term is computable by hand."""
    kw = dict(
        command=jnp.array([1.0, 0.5, 0.3]),
        base_pos=jnp.array([0.5, -0.2, 0.31]),
        base_quat=jnp.array([1.0, 0.0, 0.0, 0.0]),
        base_height=jnp.array(0.31),
        base_lin_vel=jnp.array([0.8, 0.1, 0.2]),
        base_ang_vel=jnp.array([0.1, -0.2, 0.5]),
        projected_gravity=jnp.array([0.1, -0.2, -0.97]),
        joint_pos=jnp.array([0.95, -1.9]),
        joint_vel=jnp.array([2.0, -1.0]),
        last_joint_vel=jnp.array([1.0, 1.0]),
        torques=jnp.array([3.0, -4.0]),
        action=jnp.array([0.5, -0.5]),
        last_action=jnp.array([0.2, 0.1]),
        last_last_action=jnp.array([0.0, 0.3]),
        joint_action_scale=jnp.array([0.125, 0.25]),
        joint_lower=jnp.array([-1.0, -2.0]),
        joint_upper=jnp.array([1.0, 2.0]),
        step=jnp.array(5),
        collisions=jnp.array(2),
        foot_contact=jnp.array([True, False, False, False]),
        last_foot_contact=jnp.array([False, True, False, False]),
        foot_vel_xy=jnp.array([[0.1, 0.2], [0.3, 0.0], [1.0, 1.0], [2.0, 0.0]]),
        foot_pos=jnp.array([[0.7, -0.1, 0.02], [0.7, -0.3, 0.0], [0.3, -0.1, 0.05], [0.3, -0.3, 0.0]]),
        foot_height=jnp.array([0.0, 0.0, 0.03, 0.0]),
        feet_air_time=jnp.array([0.7, 0.4, 0.6, 0.0]),
        dt=DT,
    )
    kw.update(changes)
    return rw.RewardInputs(**kw)


# Every unscaled term of `hand_inputs()`, worked out by hand.
HAND = {
    # ‖(1, 0.5) − (0.8, 0.1)‖² = 0.2² + 0.4² = 0.2; exp(−0.2 / 0.25)
    "tracking_lin_vel": math.exp(-0.8),
    # (0.3 − 0.5)² = 0.04; exp(−0.04 / 0.25)
    "tracking_ang_vel": math.exp(-0.16),
    # P = |3·2| + |−4·−1| = 10 W; divider = 1000·max(0.8, 0.2) + 500·max(0.5, 0.2) = 1050
    "energy": math.exp(-10.0 / 1050.0),
    # v_z² = 0.2²
    "lin_vel_z": 0.04,
    # 0.1² + 0.2²
    "ang_vel_xy": 0.05,
    # g_x² + g_y² = 0.1² + 0.2²
    "orientation": 0.05,
    # 3² + 4²
    "torques": 25.0,
    # 2² + 1²
    "dof_vel": 5.0,
    # ((1 − 2)/0.02)² + ((1 + 1)/0.02)² = 50² + 100² = 2500 + 10000
    "dof_acc": 12500.0,
    # (0.2 − 0.5)² + (0.1 + 0.5)² = 0.09 + 0.36
    "action_rate": 0.45,
    # (0.125·0.3)² + (0.25·(−0.6))² = 0.0375² + 0.15² = 0.00140625 + 0.0225
    "action_smoothness_1": 0.02390625,
    # a − 2a' + a'' = (0.5 − 0.4 + 0, −0.5 − 0.2 + 0.3) = (0.1, −0.4);
    # scaled (0.0125, −0.1); 0.00015625 + 0.01
    "action_smoothness_2": 0.01015625,
    # two thigh/calf bodies touch
    "collision": 2.0,
    # soft range: mid 0 ± 0.9·half = ±0.9 and ±1.8; excursions 0.95 − 0.9 + (−1.8 − (−1.9)) = 0.05 + 0.1
    "dof_pos_limits": 0.15,
    # feet in contact now or before: 0 and 1; ‖v‖² = 0.01 + 0.04 and 0.09
    "feet_slip": 0.14,
    # feet 0 and 1 touch down after 0.7 and 0.4 s in the air (feet 2, 3 are still in the air):
    # (0.7 + 0.02 − 0.5) + (0.4 + 0.02 − 0.5) = 0.22 − 0.08; the command ‖(1, 0.5)‖ > 0.1
    "feet_air_time": 0.14,
}


@pytest.mark.parametrize("name", sorted(HAND))
def test_every_term_by_hand(name):
    got = float(rw.TERMS[name].fn(hand_inputs(), CFG))
    assert got == pytest.approx(HAND[name], rel=1e-5, abs=1e-7)


def test_registry_is_every_term_once():
    # every registered term has a hand value above, and the config's scales are keyed by it
    assert set(rw.TERMS) == set(HAND)
    assert list(rw.POSITIVE_TERMS) == ["tracking_lin_vel", "tracking_ang_vel", "energy", "feet_air_time"]
    # a positive term's scale field: its name, α_en (`alpha`) for the energy term
    assert [rw.scale(RewardConfig(), n) for n in rw.POSITIVE_TERMS] == [1.0, 0.5, 1.0, 0.0]
    assert rw.scale(RewardConfig(alpha=0.25), "energy") == 0.25
    assert list(RELEASED_AUX_SCALES) == list(rw.AUX_TERMS)
    assert dict(RewardConfig().aux_scales) == RELEASED_AUX_SCALES
    assert all(s < 0 for s in RELEASED_AUX_SCALES.values())
    with pytest.raises(ValueError, match="unknown term 'gait_clock'"):
        RewardConfig(aux_scales=(("gait_clock", -1.0),))


@pytest.mark.parametrize("cfg", [CFG, RewardConfig.paper_aux(), RewardConfig(aux_scales=(("collision", 0.0),))])
def test_term_names_are_the_logged_terms(cfg):
    _, terms = rw.compute_reward(hand_inputs(), cfg, jnp.asarray(1.0))
    assert tuple(terms) == rw.term_names(cfg)


def test_terms_are_zero_at_rest():
    # trunk level and still, joints inside the soft range, no contacts: every penalty is 0
    zeros2 = jnp.zeros(2)
    x = hand_inputs(base_lin_vel=jnp.zeros(3), base_ang_vel=jnp.zeros(3),
                    projected_gravity=jnp.array([0.0, 0.0, -1.0]), joint_pos=zeros2, joint_vel=zeros2,
                    last_joint_vel=zeros2, torques=zeros2, action=zeros2, last_action=zeros2,
                    last_last_action=zeros2, collisions=jnp.array(0), foot_contact=jnp.zeros(4, bool),
                    last_foot_contact=jnp.zeros(4, bool))
    for name, fn in rw.AUX_TERMS.items():
        assert float(fn(x, CFG)) == 0.0, name
    # and a perfectly tracked command with no power gives the full positive reward
    x = x.replace(command=jnp.zeros(3))
    assert float(rw.tracking_lin_vel(x, CFG)) == 1.0
    assert float(rw.tracking_ang_vel(x, CFG)) == 1.0
    assert float(rw.energy_term(x, CFG)) == 1.0


def test_compose_released_scales_by_hand():
    alpha = 0.8
    reward, terms = rw.compute_reward(hand_inputs(), CFG, jnp.asarray(alpha))
    # Σ s_k f_k over the twelve released auxiliary terms, with the hand values above
    aux = (-0.02 * 0.04 - 0.001 * 0.05 - 5.0 * 0.05 - 1e-4 * 25.0 - 1e-4 * 5.0 - 2.5e-7 * 12500.0
           - 0.01 * 0.45 - 0.1 * 0.02390625 - 0.1 * 0.01015625 - 5.0 * 2.0 - 10.0 * 0.15 - 0.04 * 0.14)
    assert aux == pytest.approx(-11.770481250)
    pos = 1.0 * HAND["tracking_lin_vel"] + 0.5 * HAND["tracking_ang_vel"] + alpha * HAND["energy"]
    expected = DT * pos * math.exp(aux)
    assert float(reward) == pytest.approx(expected, rel=1e-5)
    assert float(terms["aux"]) == pytest.approx(aux, rel=1e-6)
    # positive terms are reported times dt, negative ones as s_k f_k
    assert float(terms["tracking_lin_vel"]) == pytest.approx(DT * HAND["tracking_lin_vel"], rel=1e-6)
    assert float(terms["tracking_ang_vel"]) == pytest.approx(DT * 0.5 * HAND["tracking_ang_vel"], rel=1e-6)
    assert float(terms["energy"]) == pytest.approx(DT * alpha * HAND["energy"], rel=1e-6)
    for name, scale in RELEASED_AUX_SCALES.items():
        assert float(terms[name]) == pytest.approx(scale * HAND[name], rel=1e-5, abs=1e-9), name
    assert set(terms) == {"tracking_lin_vel", "tracking_ang_vel", "energy", "aux", *RELEASED_AUX_SCALES}


def test_compose_paper_aux_by_hand():
    cfg = RewardConfig.paper_aux()
    reward, terms = rw.compute_reward(hand_inputs(), cfg, jnp.asarray(1.0))
    # orientation −5·0.05, action rate −0.01·0.45, collision −5·2, joint limits −10·0.15
    aux = -0.25 - 0.0045 - 10.0 - 1.5
    pos = HAND["tracking_lin_vel"] + 0.5 * HAND["tracking_ang_vel"] + 1.0 * HAND["energy"]
    assert float(reward) == pytest.approx(DT * pos * math.exp(aux), rel=1e-5)
    assert set(terms) == {"tracking_lin_vel", "tracking_ang_vel", "energy", "aux", *PAPER_AUX_TERMS}


def test_compose_no_aux_and_zero_scales():
    # a zero scale removes a term; with none left the factor is exp(0) = 1
    cfg = RewardConfig(aux_scales=(("collision", 0.0),))
    reward, terms = rw.compute_reward(hand_inputs(), cfg, jnp.asarray(0.0))
    assert "collision" not in terms
    assert float(terms["aux"]) == 0.0
    # α = 0: only tracking, 0.02 · (e^−0.8 + 0.5 e^−0.16)
    assert float(reward) == pytest.approx(0.02 * (math.exp(-0.8) + 0.5 * math.exp(-0.16)), rel=1e-6)
    # tracking scales other than the defaults enter linearly
    cfg2 = RewardConfig(tracking_lin_vel=2.0, tracking_ang_vel=0.0, aux_scales=())
    reward2, _ = rw.compute_reward(hand_inputs(), cfg2, jnp.asarray(0.0))
    assert float(reward2) == pytest.approx(0.02 * 2.0 * math.exp(-0.8), rel=1e-6)


def test_paper_aux_has_exactly_the_four_paper_terms():
    cfg = RewardConfig.paper_aux()
    assert set(cfg.aux) == {"collision", "action_rate", "orientation", "dof_pos_limits"}
    assert len(cfg.aux_scales) == 4
    for name, scale in cfg.aux.items():
        assert scale == RELEASED_AUX_SCALES[name]
    # keyword overrides still apply
    assert RewardConfig.paper_aux(alpha=0.5).alpha == 0.5


def test_alpha_is_traced_and_batched():
    x = hand_inputs()
    f = jax.jit(jax.vmap(lambda a: rw.compute_reward(x, CFG, a)[0]))
    alphas = jnp.array([0.0, 0.5, 1.0])
    got = np.asarray(f(alphas))
    aux = float(rw.compute_reward(x, CFG, 0.0)[1]["aux"])
    base = HAND["tracking_lin_vel"] + 0.5 * HAND["tracking_ang_vel"]
    expected = [DT * (base + a * HAND["energy"]) * math.exp(aux) for a in (0.0, 0.5, 1.0)]
    np.testing.assert_allclose(got, expected, rtol=1e-5)


def test_terms_are_shape_polymorphic():
    # stack the hand inputs into a [2, 3] batch; every env gets the same values
    x = hand_inputs()
    xb = jax.tree.map(lambda v: jnp.broadcast_to(v, (2, 3) + jnp.shape(v)), x)
    reward, terms = rw.compute_reward(xb, CFG, jnp.asarray(0.8))
    single, _ = rw.compute_reward(x, CFG, jnp.asarray(0.8))
    assert reward.shape == (2, 3)
    np.testing.assert_allclose(np.asarray(reward), float(single), rtol=1e-6)
    for name, v in terms.items():
        assert v.shape == (2, 3), name


def test_action_smoothness_masks():
    x = hand_inputs()
    s1 = [float(rw.action_smoothness_1(x.replace(step=jnp.array(k)), CFG)) for k in (0, 1, 2)]
    s2 = [float(rw.action_smoothness_2(x.replace(step=jnp.array(k)), CFG)) for k in (0, 1, 2)]
    # first differences need one previous target: masked on step 0 only
    assert s1[0] == 0.0
    assert s1[1] == pytest.approx(HAND["action_smoothness_1"]) and s1[2] == pytest.approx(HAND["action_smoothness_1"])
    # second differences need two: masked on steps 0 and 1
    assert s2[0] == 0.0 and s2[1] == 0.0
    assert s2[2] == pytest.approx(HAND["action_smoothness_2"])
    # batched steps mask per env
    xb = jax.tree.map(lambda v: jnp.broadcast_to(v, (3,) + jnp.shape(v)), x).replace(step=jnp.array([0, 1, 2]))
    np.testing.assert_allclose(np.asarray(rw.action_smoothness_2(xb, CFG)), [0.0, 0.0, HAND["action_smoothness_2"]],
                               rtol=1e-6)


def test_feet_slip_counts_feet_in_contact_now_or_before():
    # only the last two (fast) feet in contact: 1² + 1² + 2² = 6
    x = hand_inputs(foot_contact=jnp.array([False, False, True, False]),
                    last_foot_contact=jnp.array([False, False, False, True]))
    assert float(rw.feet_slip(x, CFG)) == pytest.approx(6.0)
    x = hand_inputs(foot_contact=jnp.zeros(4, bool), last_foot_contact=jnp.zeros(4, bool))
    assert float(rw.feet_slip(x, CFG)) == 0.0


def test_dof_pos_limits_uses_the_soft_fraction():
    # soft fraction 0.5: ranges ±0.5 and ±1.0; joint at 0.95 and −1.9 exceed by 0.45 + 0.9
    cfg = RewardConfig(soft_dof_pos_limit=0.5)
    assert float(rw.dof_pos_limits(hand_inputs(), cfg)) == pytest.approx(1.35, rel=1e-6)
    # an asymmetric range: [0, 2] → mid 1, soft ±0.9 → [0.1, 1.9]; q = 0 is 0.1 below
    x = hand_inputs(joint_pos=jnp.array([0.0, 1.0]), joint_lower=jnp.array([0.0, 0.0]),
                    joint_upper=jnp.array([2.0, 2.0]))
    assert float(rw.dof_pos_limits(x, CFG)) == pytest.approx(0.1, rel=1e-5)


# ---------------------------------------------------------------------------------------------
# the energy term


def energy_np(tau, qd, vx, wz, sl=1000.0, sa=500.0, cl=0.2, ca=0.2):
    power = np.sum(np.abs(tau) * np.abs(qd), axis=-1)
    div = sl * np.maximum(np.abs(vx), cl) + sa * np.maximum(np.abs(wz), ca)
    return np.exp(-power / div)


def random_energy_inputs(rng, batch, dtype):
    tau = rng.normal(0, 8, batch + (12,)).astype(dtype)
    qd = rng.normal(0, 5, batch + (12,)).astype(dtype)
    vx = rng.normal(0, 1, batch).astype(dtype)
    wz = rng.normal(0, 1, batch).astype(dtype)
    return tau, qd, vx, wz


@pytest.mark.parametrize("batch", [(), (7,), (3, 5)])
def test_energy_matches_numpy_float32(batch):
    rng = np.random.default_rng(len(batch))
    tau, qd, vx, wz = random_energy_inputs(rng, batch, np.float32)
    got = rw.energy(tau, qd, vx, wz)
    assert got.shape == batch and got.dtype == jnp.float32
    np.testing.assert_allclose(np.asarray(got), energy_np(tau, qd, vx, wz), rtol=2e-6, atol=1e-7)
    # other σ and clamps are honoured
    got = rw.energy(tau, qd, vx, wz, sigma_lin=300.0, sigma_ang=50.0, clip_lin=0.5, clip_ang=1.0)
    np.testing.assert_allclose(np.asarray(got), energy_np(tau, qd, vx, wz, 300.0, 50.0, 0.5, 1.0), rtol=2e-6,
                               atol=1e-7)


@pytest.mark.parametrize("batch", [(), (4, 3)])
def test_energy_matches_numpy_float64(batch):
    rng = np.random.default_rng(10 + len(batch))
    tau, qd, vx, wz = random_energy_inputs(rng, batch, np.float64)
    with jax.enable_x64(True):
        got = rw.energy(jnp.asarray(tau), jnp.asarray(qd), jnp.asarray(vx), jnp.asarray(wz))
        assert got.dtype == jnp.float64
        np.testing.assert_allclose(np.asarray(got), energy_np(tau, qd, vx, wz), rtol=1e-13)


def test_energy_clamps_at_standstill():
    tau = jnp.array([10.0, -5.0, 0.0])
    qd = jnp.array([2.0, 4.0, 100.0])
    # P = 20 + 20 + 0 = 40 W; standstill divider = 1000·0.2 + 500·0.2 = 300
    expected = math.exp(-40.0 / 300.0)
    assert float(rw.energy(tau, qd, 0.0, 0.0)) == pytest.approx(expected, rel=1e-6)
    # anything slower than the clamps gives the same divider, in either direction
    for vx, wz in [(0.1, -0.15), (-0.2, 0.2), (-0.05, 0.0)]:
        assert float(rw.energy(tau, qd, vx, wz)) == pytest.approx(expected, rel=1e-6)
    # above the clamp the measured speed counts: 1000·1.5 + 500·0.2 = 1600
    assert float(rw.energy(tau, qd, -1.5, 0.0)) == pytest.approx(math.exp(-40.0 / 1600.0), rel=1e-6)
    # custom clamps: 1000·0.5 + 500·1.0 = 1000
    assert float(rw.energy(tau, qd, 0.0, 0.0, clip_lin=0.5, clip_ang=1.0)) == pytest.approx(math.exp(-0.04),
                                                                                          rel=1e-6)
    # no power: 1 exactly; the reward lies in (0, 1]
    assert float(rw.energy(jnp.zeros(3), qd, 0.0, 0.0)) == 1.0
    big = rw.energy(jnp.full(3, 1e3), jnp.full(3, 1e3), 0.0, 0.0)
    assert 0.0 <= float(big) < 1e-30


def test_energy_gradients_finite_at_zero_velocity():
    rng = np.random.default_rng(3)
    tau = jnp.asarray(rng.normal(0, 5, 12), jnp.float32)
    qd = jnp.asarray(rng.normal(0, 3, 12), jnp.float32)
    g = jax.grad(lambda t, q, v, w: rw.energy(t, q, v, w), argnums=(0, 1, 2, 3))
    for t, q in [(tau, qd), (jnp.zeros(12), jnp.zeros(12)), (tau, jnp.zeros(12))]:
        grads = g(t, q, 0.0, 0.0)
        for gi in grads:
            assert bool(jnp.all(jnp.isfinite(gi)))
        # below the clamps the velocities do not enter the divider
        assert float(grads[2]) == 0.0 and float(grads[3]) == 0.0
    # analytic gradients away from the clamps: R = exp(−P/D),
    # ∂R/∂τ_i = −R·|q̇_i|·sign(τ_i)/D, ∂R/∂v_x = R·P·σ_lin·sign(v_x)/D²
    vx, wz = 0.7, -0.9
    d_tau, d_qd, d_vx, d_wz = g(tau, qd, vx, wz)
    t_np, q_np = np.asarray(tau, np.float64), np.asarray(qd, np.float64)
    power = np.sum(np.abs(t_np * q_np))
    div = 1000.0 * 0.7 + 500.0 * 0.9
    r = math.exp(-power / div)
    np.testing.assert_allclose(np.asarray(d_tau), -r * np.abs(q_np) * np.sign(t_np) / div, rtol=1e-4)
    np.testing.assert_allclose(np.asarray(d_qd), -r * np.abs(t_np) * np.sign(q_np) / div, rtol=1e-4)
    assert float(d_vx) == pytest.approx(r * power * 1000.0 / div**2, rel=1e-4)
    assert float(d_wz) == pytest.approx(-r * power * 500.0 / div**2, rel=1e-4)


@pytest.mark.parametrize("name", ["sigma_lin", "sigma_ang", "clip_lin", "clip_ang"])
@pytest.mark.parametrize("bad", [0.0, -1.0, 0])
def test_energy_rejects_non_positive_parameters(name, bad):
    with pytest.raises(ValueError, match=name):
        rw.energy(jnp.ones(12), jnp.ones(12), 0.5, 0.5, **{name: bad})


def test_energy_term_uses_config_sigmas_and_clamps():
    cfg = RewardConfig(energy_sigma_lin=100.0, energy_sigma_ang=50.0, energy_clip_lin=0.9, energy_clip_ang=0.6)
    # divider = 100·max(0.8, 0.9) + 50·max(0.5, 0.6) = 90 + 30 = 120; P = 10
    assert float(rw.energy_term(hand_inputs(), cfg)) == pytest.approx(math.exp(-10.0 / 120.0), rel=1e-6)


# ---------------------------------------------------------------------------------------------
# legged_gym's flat ANYmal-C reward and the paper's reward on ANYmal-C (REWARD_PRESETS)

LEGGED_GYM = get_reward_preset("legged_gym_anymal_flat")
PAPER_ANYMAL = get_reward_preset("paper_anymal")
# legged_gym's scales (LeggedRobotCfg with AnymalCFlatCfg's overrides) times each hand value above:
# lin_vel_z −2·0.04, ang_vel_xy −0.05·0.05, orientation −5·0.05, torques −2.5e-5·25,
# dof_acc −2.5e-7·12500, collision −1·2, action_rate −0.01·0.45
LEGGED_GYM_AUX_BY_HAND = {"lin_vel_z": -0.08, "ang_vel_xy": -0.0025, "orientation": -0.25, "torques": -0.000625,
                          "dof_acc": -0.003125, "collision": -2.0, "action_rate": -0.0045}


def test_reward_presets_by_name():
    assert get_reward_preset("paper") == RewardConfig()
    assert set(REWARD_PRESETS) == {"paper", "legged_gym_anymal_flat", "paper_anymal"}
    with pytest.raises(ValueError, match=r"^reward preset must be one of \['legged_gym_anymal_flat', 'paper', "
                                         r"'paper_anymal'\], got 'anymal'$"):
        get_reward_preset("anymal")
    with pytest.raises(ValueError, match=r"RewardConfig.composition must be one of \['multiplicative', 'additive'\]"):
        RewardConfig(composition="sum")
    with pytest.raises(ValueError, match="RewardConfig.feet_air_time must be in"):
        RewardConfig(feet_air_time=-1.0)
    # the paper's reward on ANYmal-C: legged_gym's penalties, no gait prior, the paper's σ and α
    assert PAPER_ANYMAL.aux == LEGGED_GYM.aux and PAPER_ANYMAL.feet_air_time == 0.0
    assert (PAPER_ANYMAL.alpha, PAPER_ANYMAL.energy_sigma_lin, PAPER_ANYMAL.energy_sigma_ang) == (1.0, 1000.0, 500.0)
    assert PAPER_ANYMAL.composition == "multiplicative" and LEGGED_GYM.composition == "additive"


def test_legged_gym_reward_by_hand():
    # positive: 1·e^−0.8 + 0.5·e^−0.16 + 2·0.14 (feet_air_time); no energy term (α_en 0)
    pos = math.exp(-0.8) + 0.5 * math.exp(-0.16) + 2.0 * 0.14
    aux = sum(LEGGED_GYM_AUX_BY_HAND.values())
    assert aux == pytest.approx(-2.34075)
    # the sum, 1.1554 − 2.3408 < 0, is clipped to 0 (only_positive_rewards)
    reward, terms = rw.compute_reward(hand_inputs(), LEGGED_GYM, jnp.asarray(0.0))
    assert float(reward) == 0.0
    assert tuple(terms) == rw.term_names(LEGGED_GYM)
    assert set(terms) == {"tracking_lin_vel", "tracking_ang_vel", "feet_air_time", "aux", *LEGGED_GYM_AUX_BY_HAND}
    # every term as it enters the sum: dt · s_k · f_k
    assert float(terms["feet_air_time"]) == pytest.approx(DT * 2.0 * 0.14, rel=1e-5)
    for name, value in LEGGED_GYM_AUX_BY_HAND.items():
        assert float(terms[name]) == pytest.approx(DT * value, rel=1e-5), name
    assert float(terms["aux"]) == pytest.approx(DT * aux, rel=1e-5)
    # without the two colliding bodies the sum is positive: dt · (pos + aux + 2)
    reward, _ = rw.compute_reward(hand_inputs(collisions=jnp.array(0)), LEGGED_GYM, jnp.asarray(0.0))
    assert float(reward) == pytest.approx(DT * (pos + aux + 2.0), rel=1e-5)
    assert DT * (pos + aux + 2.0) == pytest.approx(DT * 0.814651, rel=1e-5)


def test_additive_energy_only_with_a_nonzero_scale():
    # α_en enters the additive sum as the energy term's scale, when the config's α_en is not 0
    cfg = LEGGED_GYM.replace(alpha=0.5)
    x = hand_inputs(collisions=jnp.array(0))
    base, _ = rw.compute_reward(x, LEGGED_GYM, jnp.asarray(0.8))
    reward, terms = rw.compute_reward(x, cfg, jnp.asarray(0.8))
    assert "energy" in terms and "energy" not in rw.term_names(LEGGED_GYM)
    assert float(reward) - float(base) == pytest.approx(DT * 0.8 * HAND["energy"], rel=1e-4)
    # and policies of one additive program cannot disagree on whether it is there
    from egait.config import TrainConfig
    from egait.policy_axis import check_same_program

    base_cfg = TrainConfig().replace(env=TrainConfig().env.replace(reward=LEGGED_GYM))
    with pytest.raises(ValueError, match="env.reward.alpha must be 0 in every policy or in none"):
        check_same_program(base_cfg, base_cfg.replace(env=base_cfg.env.replace(reward=cfg)))


def test_paper_anymal_reward_by_hand():
    pos = math.exp(-0.8) + 0.5 * math.exp(-0.16) + 1.0 * math.exp(-10.0 / 1050.0)
    aux = sum(LEGGED_GYM_AUX_BY_HAND.values())
    reward, terms = rw.compute_reward(hand_inputs(), PAPER_ANYMAL, jnp.asarray(1.0))
    assert float(reward) == pytest.approx(DT * pos * math.exp(aux), rel=1e-5)
    assert set(terms) == {"tracking_lin_vel", "tracking_ang_vel", "energy", "aux", *LEGGED_GYM_AUX_BY_HAND}
    for name, value in LEGGED_GYM_AUX_BY_HAND.items():  # the exponent's entries, without dt
        assert float(terms[name]) == pytest.approx(value, rel=1e-5), name


def test_feet_air_time_zero_command_and_first_contact():
    # ‖(0.05, 0.05)‖ < 0.1: no reward however long the steps
    x = hand_inputs(command=jnp.array([0.05, 0.05, 1.0]))
    assert float(rw.feet_air_time(x, CFG)) == 0.0
    # a foot that never left the ground (air time 0) makes no first contact
    x = hand_inputs(feet_air_time=jnp.zeros(4))
    assert float(rw.feet_air_time(x, CFG)) == 0.0


def _legged_gym_air_time_loop(contacts, commands, dt):
    """legged_gym's `_reward_feet_air_time`, statement by statement, in plain Python: the
    reward of every step of a contact sequence [T][4] under commands [T][2]."""
    n = len(contacts[0])
    air, last, out = [0.0] * n, [False] * n, []
    for contact, cmd in zip(contacts, commands):
        filt = [c or lc for c, lc in zip(contact, last)]
        last = list(contact)
        first = [a > 0.0 and f for a, f in zip(air, filt)]
        air = [a + dt for a in air]
        r = sum((a - 0.5) for a, f in zip(air, first) if f)
        r *= (cmd[0] ** 2 + cmd[1] ** 2) ** 0.5 > 0.1
        air = [0.0 if f else a for a, f in zip(air, filt)]
        out.append(r)
    return out


def test_feet_air_time_over_a_contact_sequence():
    dt = 0.02
    rng = np.random.default_rng(0)
    # foot 0: on the ground, then 30 steps in the air, then down; the others at random, and a
    # stretch of zero command in the middle
    T = 80
    contacts = rng.random((T, 4)) < 0.4
    contacts[:, 0] = True
    contacts[1:31, 0] = False
    commands = np.tile([0.5, 0.0], (T, 1))
    commands[50:60] = 0.0
    want = _legged_gym_air_time_loop(contacts.tolist(), commands.tolist(), dt)

    air, last, got = jnp.zeros(4), jnp.zeros(4, bool), []
    for t in range(T):
        c = jnp.asarray(contacts[t])
        x = hand_inputs(command=jnp.array([commands[t, 0], commands[t, 1], 0.0]), foot_contact=c,
                        last_foot_contact=last, feet_air_time=air, dt=dt)
        got.append(float(rw.feet_air_time(x, CFG)))
        air, last = rw.next_feet_air_time(air, c, last, dt), c
    np.testing.assert_allclose(got, want, atol=1e-6)
    # by hand: foot 0 is airborne on steps 1..30 (the filter holds its step-0 contact through step
    # 1), so it gathers 29 · 0.02 s, plus the landing step's 0.02: 0.6 s, 0.1 s over the target
    solo = contacts.copy()
    solo[:, 1:] = True  # the other feet never leave the ground
    r = _legged_gym_air_time_loop(solo.tolist(), commands.tolist(), dt)
    assert r[31] == pytest.approx(0.1) and sum(abs(v) for i, v in enumerate(r) if i != 31) == 0.0
