"""The (v_x, ω_z) grid curriculum: initial region, sampling, growth on success, extent."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from egait import curriculum as cur
from egait.config import CommandConfig

CFG = CommandConfig()
N = CFG.num_bins_vx * CFG.num_bins_wz  # 441


def idx(i_vx, i_wz, cfg=CFG):
    """Row-major bin index (v_x outer)."""
    return i_vx * cfg.num_bins_wz + i_wz


@pytest.fixture(scope="module")
def sample_many():
    """Jitted batch sampler: (state, keys) → (commands [K, 3], bins [K])."""
    return jax.jit(jax.vmap(lambda s, k: cur.sample(s, k, CFG), in_axes=(None, 0)))


@pytest.fixture(scope="module")
def update_fn():
    return jax.jit(lambda s, b, e, lin, ang: cur.update(s, b, e, lin, ang, CFG))


def test_grid_geometry():
    c = cur.bin_centres(CFG)
    assert c.shape == (N, 2)
    # 21 centres over [−5, 5]: spacing 0.5, row-major with v_x outer
    np.testing.assert_allclose(cur.bin_width(CFG), [0.5, 0.5])
    np.testing.assert_allclose(c[idx(0, 0)], [-5.0, -5.0])
    np.testing.assert_allclose(c[idx(0, 1)], [-5.0, -4.5])
    np.testing.assert_allclose(c[idx(1, 0)], [-4.5, -5.0])
    np.testing.assert_allclose(c[idx(20, 20)], [5.0, 5.0])
    np.testing.assert_allclose(c[idx(10, 10)], [0.0, 0.0], atol=1e-6)


def test_init_activates_exactly_the_centres_in_the_initial_square():
    w = np.asarray(cur.init(CFG).weights)
    c = cur.bin_centres(CFG)
    inside = (np.abs(c[:, 0]) <= 1.0 + 1e-6) & (np.abs(c[:, 1]) <= 1.0 + 1e-6)
    # centres −1, −0.5, 0, 0.5, 1 in each coordinate: 5 × 5
    assert inside.sum() == 25
    assert int((w > 0).sum()) == 25
    np.testing.assert_array_equal(w > 0, inside)
    np.testing.assert_array_equal(w[inside], 1.0)
    active = {(i, j) for i in range(21) for j in range(21) if w[idx(i, j)] > 0}
    assert active == {(i, j) for i in range(8, 13) for j in range(8, 13)}


def test_init_other_ranges():
    # an asymmetric initial box: v_x in [0, 2] (centres 0..2: 5), ω_z in [−0.5, 0.5] (3)
    cfg = CommandConfig(init_vx=(0.0, 2.0), init_wz=(-0.5, 0.5))
    w = np.asarray(cur.init(cfg).weights)
    assert int((w > 0).sum()) == 15


def test_samples_stay_in_active_bins(sample_many):
    state = cur.init(CFG)
    cmds, bins = sample_many(state, jax.random.split(jax.random.PRNGKey(0), 4000))
    cmds, bins = np.asarray(cmds), np.asarray(bins)
    w = np.asarray(state.weights)
    assert np.all(w[bins] > 0)
    centres = cur.bin_centres(CFG)
    half = cur.bin_width(CFG) / 2
    vx, vy, wz = cmds[:, 0], cmds[:, 1], cmds[:, 2]
    # ω_z is never zeroed: inside its bin's ± half width
    assert np.all(np.abs(wz - centres[bins, 1]) <= half[1] + 1e-6)
    # v_x inside its bin unless zeroed
    moving = np.hypot(vx, vy) > 0
    assert np.all(np.abs(vx[moving] - centres[bins[moving], 0]) <= half[0] + 1e-6)
    # so the whole sample lies in the active region ± half a bin: [−1.25, 1.25]²
    assert np.all(np.abs(vx) <= 1.25 + 1e-6) and np.all(np.abs(wz) <= 1.25 + 1e-6)
    # v_y uniform in [−0.6, 0.6], not zero (one bin, walk-these-ways)
    assert np.all(np.abs(vy) <= 0.6 + 1e-6)
    assert vy[moving].std() > 0.3
    # every one of the 25 active bins gets drawn, with ≈ equal probability (weights all 1)
    counts = np.bincount(bins, minlength=N)[w > 0]
    assert counts.min() > 100 and counts.max() < 220


def test_small_commands_are_zeroed(sample_many):
    cmds, _ = sample_many(cur.init(CFG), jax.random.split(jax.random.PRNGKey(1), 4000))
    cmds = np.asarray(cmds)
    speed = np.hypot(cmds[:, 0], cmds[:, 1])
    # (v_x, v_y) is either exactly zero or at least zero_below
    zeroed = speed == 0.0
    assert zeroed.any()
    assert np.all(speed[~zeroed] >= CFG.zero_below - 1e-6)
    assert np.all(cmds[zeroed, 0] == 0.0) and np.all(cmds[zeroed, 1] == 0.0)
    # ω_z survives the zeroing
    assert np.any(cmds[zeroed, 2] != 0.0)
    # a larger threshold zeroes more
    cfg = CommandConfig(zero_below=0.5)
    c2, _ = jax.vmap(lambda k: cur.sample(cur.init(cfg), k, cfg))(jax.random.split(jax.random.PRNGKey(1), 4000))
    s2 = np.hypot(np.asarray(c2)[:, 0], np.asarray(c2)[:, 1])
    assert np.all((s2 == 0.0) | (s2 >= 0.5 - 1e-6))
    assert (s2 == 0.0).sum() > zeroed.sum()


def test_sampling_follows_the_weights(sample_many):
    # only two bins active, weights 0.2 and 0.8 → draws in ratio 1:4
    w = np.zeros(N, np.float32)
    a, b = idx(3, 4), idx(15, 2)
    w[a], w[b] = 0.2, 0.8
    _, bins = sample_many(cur.CurriculumState(jnp.asarray(w)), jax.random.split(jax.random.PRNGKey(2), 5000))
    bins = np.asarray(bins)
    assert set(np.unique(bins)) == {a, b}
    assert np.mean(bins == b) == pytest.approx(0.8, abs=0.03)


def neighbours_of(i, j):
    return {(i + di, j + dj) for di in (-1, 0, 1) for dj in (-1, 0, 1)
            if (di, dj) != (0, 0) and 0 <= i + di < 21 and 0 <= j + dj < 21}


def test_success_grows_the_bin_and_its_eight_neighbours(update_fn):
    empty = cur.CurriculumState(jnp.zeros(N))
    b = idx(5, 7)
    bins = jnp.array([b, idx(0, 0)])
    ended = jnp.array([True, True])
    new = np.asarray(update_fn(empty, bins, ended, jnp.array([0.9, 0.1]), jnp.array([0.9, 0.1])).weights)
    nb = {idx(i, j) for i, j in neighbours_of(5, 7)}
    assert len(nb) == 8
    # the bin itself gains weight_step twice (as the successful bin and as a bin within
    # local_range of it, as walk-these-ways' get_local_bins includes the bin itself)
    assert new[b] == pytest.approx(0.4)
    for k in nb:
        assert new[k] == pytest.approx(0.2)
    others = [k for k in range(N) if k != b and k not in nb]
    np.testing.assert_array_equal(new[others], 0.0)


def test_growth_at_the_edge_of_the_active_region(update_fn):
    state = cur.init(CFG)
    # the corner bin (1, 1) of the initial square is (12, 12); its outside neighbours
    # (13, 11), (13, 12), (13, 13), (12, 13), (11, 13) become active with weight 0.2
    b = idx(12, 12)
    new = np.asarray(update_fn(state, jnp.array([b]), jnp.array([True]), jnp.array([0.95]),
                               jnp.array([0.95])).weights)
    old = np.asarray(state.weights)
    grown = {int(k) for k in np.nonzero(new != old)[0]}
    assert grown == {idx(13, 11), idx(13, 12), idx(13, 13), idx(12, 13), idx(11, 13)}
    for k in grown:
        assert new[k] == pytest.approx(0.2)
    # active weights stay clipped at 1
    assert new.max() == 1.0
    # a second success adds another step
    new2 = np.asarray(update_fn(cur.CurriculumState(jnp.asarray(new)), jnp.array([b]), jnp.array([True]),
                                jnp.array([0.95]), jnp.array([0.95])).weights)
    assert new2[idx(13, 13)] == pytest.approx(0.4)
    assert cur.extent(cur.CurriculumState(jnp.asarray(new2)), CFG)["curriculum/max_vx"] == pytest.approx(1.5)


@pytest.mark.parametrize("lin, ang, ended", [
    (0.79, 0.9, True),   # v_x tracking below 0.8
    (0.8, 0.9, True),    # exactly at the threshold is not a success (strictly above)
    (0.9, 0.69, True),   # yaw tracking below 0.7
    (0.9, 0.7, True),
    (1.0, 1.0, False),   # perfect tracking, but the period did not end
])
def test_no_growth_without_success(update_fn, lin, ang, ended):
    state = cur.init(CFG)
    new = update_fn(state, jnp.array([idx(12, 12)]), jnp.array([ended]), jnp.array([lin]), jnp.array([ang]))
    np.testing.assert_array_equal(np.asarray(new.weights), np.asarray(state.weights))


def test_thresholds_just_above_are_a_success(update_fn):
    state = cur.init(CFG)
    new = update_fn(state, jnp.array([idx(12, 12)]), jnp.array([True]), jnp.array([0.81]), jnp.array([0.71]))
    assert float(jnp.sum(new.weights)) == pytest.approx(25 + 5 * 0.2)


def test_update_matches_a_python_loop(update_fn):
    """Random batches of envs against a loop over the rule: every successful bin gains a step,
    then every bin gains a step per distinct successful bin within ±local_range (incl. itself)."""
    rng = np.random.default_rng(0)
    centres = cur.bin_centres(CFG)
    w = rng.choice([0.0, 0.2, 0.6, 1.0], N).astype(np.float32)
    for _ in range(5):
        B = 64
        bins = rng.integers(0, N, B)
        ended = rng.random(B) < 0.5
        lin, ang = rng.random(B), rng.random(B)
        got = np.asarray(update_fn(cur.CurriculumState(jnp.asarray(w)), jnp.asarray(bins), jnp.asarray(ended),
                                   jnp.asarray(lin, jnp.float32), jnp.asarray(ang, jnp.float32)).weights)
        succ = sorted({int(b) for b, e, v, a in zip(bins, ended, lin, ang) if e and v > 0.8 and a > 0.7})
        expect = w.astype(np.float64).copy()
        for s in succ:
            expect[s] = min(1.0, expect[s] + 0.2)
        for k in range(N):
            n_near = sum(1 for s in succ if np.all(np.abs(centres[k] - centres[s]) < 0.55))
            expect[k] = min(1.0, expect[k] + 0.2 * n_near)
        np.testing.assert_allclose(got, expect, atol=1e-6)
        w = got


def test_extent():
    ext = cur.extent(cur.init(CFG), CFG)
    assert float(ext["curriculum/max_vx"]) == pytest.approx(1.0)
    assert float(ext["curriculum/min_vx"]) == pytest.approx(-1.0)
    assert float(ext["curriculum/max_wz"]) == pytest.approx(1.0)
    assert float(ext["curriculum/active_fraction"]) == pytest.approx(25 / 441)
    # a single active bin at (v_x, ω_z) = (3.5, −4.5)
    w = jnp.zeros(N).at[idx(17, 1)].set(0.2)
    ext = cur.extent(cur.CurriculumState(w), CFG)
    assert float(ext["curriculum/max_vx"]) == pytest.approx(3.5)
    assert float(ext["curriculum/min_vx"]) == pytest.approx(3.5)
    assert float(ext["curriculum/max_wz"]) == pytest.approx(4.5)
    assert float(ext["curriculum/active_fraction"]) == pytest.approx(1 / 441)


def test_fixed_range_mode():
    cfg = CommandConfig(curriculum=False, fixed_vx=(0.5, 1.5), fixed_wz=(-0.3, 0.2), vy=(0.0, 0.0))
    state = cur.init(cfg)
    cmds, bins = jax.vmap(lambda k: cur.sample(state, k, cfg))(jax.random.split(jax.random.PRNGKey(3), 2000))
    cmds, bins = np.asarray(cmds), np.asarray(bins)
    assert np.all((cmds[:, 0] >= 0.5) & (cmds[:, 0] <= 1.5))
    assert np.all((cmds[:, 2] >= -0.3) & (cmds[:, 2] <= 0.2))
    np.testing.assert_array_equal(cmds[:, 1], 0.0)
    # uniform over the box: mean ≈ centre
    assert cmds[:, 0].mean() == pytest.approx(1.0, abs=0.03)
    assert cmds[:, 2].mean() == pytest.approx(-0.05, abs=0.02)
    # the reported bin is the nearest centre
    centres = cur.bin_centres(cfg)
    nearest = np.argmin(((centres[None] - cmds[:, [0, 2]][:, None]) ** 2).sum(-1), axis=1)
    np.testing.assert_array_equal(bins, nearest)
    # a fixed-range run ignores successes
    new = cur.update(state, jnp.asarray(bins[:4]), jnp.ones(4, bool), jnp.ones(4), jnp.ones(4), cfg)
    np.testing.assert_array_equal(np.asarray(new.weights), np.asarray(state.weights))


def test_nearest_bin():
    assert int(cur.nearest_bin(jnp.array([0.1, -0.1]), CFG)) == idx(10, 10)
    assert int(cur.nearest_bin(jnp.array([4.9, -4.9]), CFG)) == idx(20, 0)
    assert int(cur.nearest_bin(jnp.array([1.3, 0.7]), CFG)) == idx(13, 11)
