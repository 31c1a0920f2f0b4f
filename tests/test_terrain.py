"""legged_gym's terrain generator and terrain curriculum against hand-computed values."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from egait import terrain as T

HS, VS = 0.1, 0.005


def small_config(**kw):
    base = dict(num_rows=2, num_cols=5, border_size=1.0, terrain_proportions=(0.2, 0.2, 0.2, 0.2, 0.2))
    base.update(kw)
    return T.TerrainConfig(**base)


# --- tiles -----------------------------------------------------------------------------------

def test_pyramid_slope_heights_by_hand():
    # slope 0.2 on an 8 m tile: peak = 0.2 · 4 m = 0.8 m = 160 units; the height at sample i of
    # the mid-line j = 40 is 160 · i / 40 = 4 i units; the platform corner (25, 25) holds
    # trunc(160 · (25/40)²) = trunc(62.5) = 62 units, the clip level
    tile = T.pyramid_sloped_tile(80, 80, 0.2, 3.0, HS, VS)
    assert tile[0, 40] == 0 and tile[40, 0] == 0
    assert tile[10, 40] == 40  # 1 m in from the edge: 0.2 m, the slope times the distance
    assert tile[5, 40] == 20
    assert tile[20, 40] == 62 and tile[40, 40] == 62  # clipped
    assert np.all(tile[25:56, 25:56] == 62)  # the 3 m platform is flat
    assert tile.max() == 62 and tile.min() == 0
    pit = T.pyramid_sloped_tile(80, 80, -0.2, 3.0, HS, VS)
    assert pit[10, 40] == -40 and pit[40, 40] == -62 and pit.max() == 0


def test_pyramid_stairs_heights_by_hand():
    # 0.31 m steps are 3 samples; 8 m tile, 3 m platform: 9 steps, the sample k in from the
    # nearer edge is at min(k // 3, 9) steps; 0.14 m steps are 28 units
    tile = T.pyramid_stairs_tile(80, 80, 0.31, 0.14, 3.0, HS, VS)
    expect = {0: 0, 2: 0, 3: 1, 5: 1, 6: 2, 26: 8, 27: 9, 40: 9, 52: 9, 53: 8, 76: 1, 77: 0, 79: 0}
    for i, steps in expect.items():
        assert tile[i, 40] == 28 * steps, i
        assert tile[40, i] == 28 * steps, i
    assert tile[3, 77] == 0 and tile[6, 6] == 56
    down = T.pyramid_stairs_tile(80, 80, 0.31, -0.14, 3.0, HS, VS)
    np.testing.assert_array_equal(down, -tile)


def test_step_height_follows_difficulty():
    cfg = T.TerrainConfig()
    rng = np.random.default_rng(0)
    for d, units in ((0.0, 10), (0.5, 28), (1.0, 46)):  # (0.05 + 0.18 d) / 0.005
        down = T.make_tile(cfg, "stairs_down", d, rng)
        up = T.make_tile(cfg, "stairs_up", d, rng)
        assert down[3, 40] == units and down[40, 40] == 9 * units
        assert up[3, 40] == -units


def test_uniform_noise_bounds_and_quantization():
    rng = np.random.default_rng(1)
    noise = T.random_uniform_tile(80, 80, -0.05, 0.05, 0.005, 0.2, HS, VS, rng)
    assert noise.dtype == np.int32 and noise.shape == (80, 80)
    assert noise.min() >= -10 and noise.max() <= 10  # ±0.05 m in 0.005 m units
    assert noise.min() <= -8 and noise.max() >= 8  # the whole range is drawn
    metres = noise * VS
    np.testing.assert_allclose(metres / 0.005, np.round(metres / 0.005), atol=1e-9)
    # interpolated from 0.2 m samples: neighbours differ by at most half the full range
    assert np.abs(np.diff(noise, axis=0)).max() <= 11


def test_linear_resample_is_linear_interpolation():
    w = T._linear_resample_matrix(40, 80)
    np.testing.assert_allclose(w.sum(axis=1), 1.0)
    coarse = np.linspace(0, 1, 40) * 3.0 + 1.0
    np.testing.assert_allclose(w @ coarse, np.linspace(0, 1, 80) * 3.0 + 1.0, atol=1e-12)
    assert w[0, 0] == 1.0 and w[-1, -1] == 1.0  # the ends coincide


def test_rough_slope_is_slope_plus_bounded_noise():
    cfg = T.TerrainConfig()
    rough = T.make_tile(cfg, "rough_slope", 0.5, np.random.default_rng(2))
    slope = T.pyramid_sloped_tile(80, 80, 0.2, 3.0, HS, VS)
    diff = rough - slope
    assert diff.min() >= -10 and diff.max() <= 10 and np.any(diff != 0)


def test_discrete_obstacles_heights_and_platform():
    cfg = T.TerrainConfig()
    tile = T.make_tile(cfg, "discrete_obstacles", 0.5, np.random.default_rng(3))
    # max height 0.05 + 0.2 · 0.5 = 0.15 m = 30 units: {−30, −15, 15, 30}, the rest flat
    assert set(np.unique(tile)) <= {-30, -15, 0, 15, 30}
    assert len(set(np.unique(tile)) - {0}) >= 3
    assert np.all(tile[25:55, 25:55] == 0)


# --- the map ---------------------------------------------------------------------------------

def test_proportions_to_column_types():
    # legged_gym: column j takes j / 20 + 0.001 against the cumulative (0.1, 0.2, 0.55, 0.8, 1)
    cfg = T.TerrainConfig()
    expect = (("smooth_slope",) * 2 + ("rough_slope",) * 2 + ("stairs_up",) * 7 + ("stairs_down",) * 5
              + ("discrete_obstacles",) * 4)
    assert cfg.column_types() == expect
    assert cfg.column_choice(0) == ("smooth_slope", True) and cfg.column_choice(1) == ("smooth_slope", False)
    only_rough = T.TerrainConfig(terrain_proportions=(0, 1, 0, 0, 0), num_cols=3)
    assert only_rough.column_types() == ("rough_slope",) * 3


def test_map_layout_and_heights_at_known_points():
    cfg = small_config(terrain_proportions=(1, 0, 0, 0, 0), num_cols=2)
    m = T.make_terrain(cfg, np.random.default_rng(0))
    assert m.heights.shape == (2 * 80 + 20, 2 * 80 + 20) and m.origin == (-1.0, -1.0)
    assert np.all(m.heights[:10] == 0) and np.all(m.heights[:, -10:] == 0)  # flat border
    # row 0 has difficulty 0: flat; row 1 has difficulty 0.5, slope 0.2. Column 0 is flipped.
    pts = np.array([[4.0, 4.0], [8.0 + 1.0, 12.0], [8.0 + 1.0, 4.0], [12.0, 12.0], [12.0, 4.0]])
    got = T.height_at(np, m.heights, m.horizontal_scale, m.origin, pts)
    np.testing.assert_allclose(got, [0.0, 0.2, -0.2, 0.31, -0.31], atol=1e-6)


def test_spawn_points_on_the_ground():
    cfg = small_config()
    m = T.make_terrain(cfg, np.random.default_rng(4))
    assert m.spawn_points.shape == (2, 5, 3)
    centres = m.spawn_points[..., :2]
    np.testing.assert_allclose(centres[1, 3], [12.0, 28.0])
    ground = T.height_at(np, m.heights, m.horizontal_scale, m.origin, centres)
    z = m.spawn_points[..., 2]
    assert np.all(z >= ground - 1e-6) and np.all(z - ground <= 0.1 + 1e-6)  # above, by at most the noise
    flat_centres = [i for i, t in enumerate(m.column_types) if t != "rough_slope"]
    np.testing.assert_allclose(z[:, flat_centres], ground[:, flat_centres], atol=1e-6)
    assert m.spawn_points[1, m.column_types.index("stairs_down"), 2] == pytest.approx(9 * 0.14)


def test_plane_and_determinism():
    flat = T.make_terrain(small_config(mesh_type="plane"), np.random.default_rng(0))
    assert np.all(flat.heights == 0) and np.all(flat.spawn_points[..., 2] == 0)
    a = T.make_terrain(small_config(), np.random.default_rng(7))
    b = T.make_terrain(small_config(), np.random.default_rng(7))
    np.testing.assert_array_equal(a.heights, b.heights)
    units = a.heights / VS  # every height is a whole number of 0.005 m units
    np.testing.assert_allclose(units, np.round(units), atol=1e-3)


@pytest.mark.parametrize("field, value", [
    ("terrain_proportions", (0.5, 0.5, 0.5, 0, 0)),
    ("terrain_proportions", (1.0,)),
    ("num_rows", 0),
    ("mesh_type", "trimesh"),
    ("horizontal_scale", -0.1),
    ("terrain_length", 8.05),
    ("noise_downsampled_scale", 0.05),
    ("platform_size", 9.0),
])
def test_config_errors_name_the_field(field, value):
    with pytest.raises(ValueError, match=rf"^TerrainConfig\.{field} "):
        T.TerrainConfig(**{field: value})


# --- height lookup ---------------------------------------------------------------------------

def test_height_at_bilinear_by_hand_and_numpy_equals_jax():
    heights = np.array([[0.0, 1.0, 2.0], [4.0, 5.0, 6.0], [8.0, 9.0, 10.0]], np.float32)
    origin, scale = (-1.0, -1.0), 0.5
    # (−0.75, −0.6): 0.5 and 0.8 samples in; 0.5 · (0.2 · 0 + 0.8 · 1) + 0.5 · (0.2 · 4 + 0.8 · 5) = 2.8
    xy = np.array([[-0.75, -0.6], [-1.0, -1.0], [0.0, 0.0], [5.0, -3.0], [-0.5, 0.0]], np.float32)
    got = T.height_at(np, heights, scale, origin, xy)
    np.testing.assert_allclose(got, [2.8, 0.0, 10.0, 8.0, 6.0], atol=1e-6)
    pts = np.random.default_rng(0).uniform(-2.0, 2.0, (64, 2)).astype(np.float32)
    for method in ("bilinear", "legged_gym"):
        ref = T.height_at(np, heights, scale, origin, pts, method)
        jx = jax.jit(lambda p, m=method: T.height_at(jnp, jnp.asarray(heights), scale, origin, p, m))(pts)
        np.testing.assert_allclose(np.asarray(jx), ref, atol=1e-6)


def test_height_at_legged_gym_lowest_of_three():
    heights = np.array([[0.0, 1.0, 2.0], [4.0, 5.0, 6.0], [8.0, 9.0, 10.0]], np.float32)
    xy = np.array([[0.3, 0.3], [-0.75, -0.6], [9.0, 9.0]])
    # cell (1, 1): min(5, 9, 6) = 5; cell (0, 0): 0; off the map clips to cell (1, 1)
    got = T.height_at(np, heights, 0.5, (-1.0, -1.0), xy, "legged_gym")
    np.testing.assert_allclose(got, [5.0, 0.0, 5.0])


# --- curriculum ------------------------------------------------------------------------------

def test_update_levels_up_down_clipped_and_wrapped():
    levels = np.array([0, 3, 9, 9, 0, 5])
    distance = np.array([5.0, 1.0, 5.0, 1.0, 0.5, 3.0])
    command = np.array([[1.0, 0.0], [0.3, 0.4], [1.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.12, 0.16]])
    random_levels = np.array([7, 7, 4, 7, 7, 7])
    # tile 8 m: up beyond 4 m; 20 s episodes: down below |c| · 10 m (5 m, 0 m, 10 m, 2 m)
    expect = [1, 2, 4, 9, 0, 5]
    args = (20.0, 8.0, 10)
    got = T.update_levels(np, levels, distance, command, *args, random_levels)
    np.testing.assert_array_equal(got, expect)
    jx = jax.jit(lambda *a: T.update_levels(jnp, a[0], a[1], a[2], *args, a[3]))(
        jnp.asarray(levels), jnp.asarray(distance), jnp.asarray(command), jnp.asarray(random_levels))
    np.testing.assert_array_equal(np.asarray(jx), expect)


def test_initial_levels_types_and_origins():
    np.testing.assert_array_equal(T.env_terrain_types(np, 8, 4), [0, 0, 1, 1, 2, 2, 3, 3])
    np.testing.assert_array_equal(T.initial_levels(np, np.array([0.0, 0.5, 0.999]), 5), [0, 3, 5])
    spawn = np.arange(2 * 3 * 3, dtype=np.float32).reshape(2, 3, 3)
    got = T.spawn_origins(spawn, np.array([1, 0]), np.array([2, 1]))
    np.testing.assert_array_equal(got, [spawn[1, 2], spawn[0, 1]])
