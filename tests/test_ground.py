"""egait.ground: the plane and a height field read alike by numpy (sim-to-sim) and jax.numpy (the env)."""

import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from egait import ground as gnd
from egait import terrain as terr

# a 1 m × 1 m map, 0.1 m cells, sloping up along x at gradient 0.3
SLOPE = 0.3
HEIGHTS = SLOPE * 0.1 * np.arange(11, dtype=np.float64)[:, None] * np.ones((1, 11))
MAP = terr.TerrainMap(heights=HEIGHTS, horizontal_scale=0.1, origin=(0.0, 0.0),
                      spawn_points=np.array([[[0.5, 0.5, 0.15]]]), column_types=("smooth_slope",))


def test_geom_codes_are_mujocos():
    g = mujoco.mjtGeom
    assert (gnd.GEOM_SPHERE, gnd.GEOM_CAPSULE, gnd.GEOM_CYLINDER, gnd.GEOM_BOX) == (
        int(g.mjGEOM_SPHERE), int(g.mjGEOM_CAPSULE), int(g.mjGEOM_CYLINDER), int(g.mjGEOM_BOX))


def test_plane_reads_world_z():
    assert gnd.from_terrain_map(np, None) is gnd.PLANE and gnd.PLANE.is_plane
    pts = np.array([[0.3, -2.0, 0.4], [5.0, 1.0, -0.1]])
    np.testing.assert_array_equal(gnd.height(np, gnd.PLANE, pts[:, :2]), 0.0)
    np.testing.assert_array_equal(gnd.height_above(np, gnd.PLANE, pts), pts[:, 2])
    np.testing.assert_array_equal(gnd.foot_clearance(np, gnd.PLANE, pts, np.full(2, 0.02)), pts[:, 2] - 0.02)
    np.testing.assert_array_equal(gnd.spawn_shift(np, gnd.PLANE, pts, np.array([1.0, 2.0])), [1.0, 2.0, 0.0])


def test_numpy_and_jax_read_the_same_slope():
    grounds = {xp: gnd.from_terrain_map(xp, MAP) for xp in (np, jnp)}
    feet = np.array([[0.42, 0.5, 0.2], [0.61, 0.3, 0.25], [0.2, 0.7, 0.1], [0.8, 0.8, 0.3]])
    geoms = dict(geom_type=np.array([gnd.GEOM_SPHERE, gnd.GEOM_CAPSULE, gnd.GEOM_BOX, gnd.GEOM_CYLINDER]),
                 size=np.array([[0.02, 0.0, 0.0], [0.02, 0.05, 0.0], [0.03, 0.02, 0.01], [0.02, 0.04, 0.0]]),
                 xpos=feet, xmat=np.broadcast_to(np.eye(3), (4, 3, 3)))
    out = {}
    for xp, g in grounds.items():
        a = lambda v, xp=xp: xp.asarray(v, xp.float32) if xp is jnp else v  # noqa: E731
        out[xp] = [gnd.height(xp, g, a(feet[:, :2])), gnd.height_above(xp, g, a(feet)),
                   gnd.foot_clearance(xp, g, a(feet), a(np.full(4, 0.02))),
                   gnd.primitive_clearance(xp, g, geoms["geom_type"], a(geoms["size"]), a(feet), a(geoms["xmat"])),
                   gnd.spawn_shift(xp, g, a(feet), a(np.array([0.1, -0.1])))]
    for n, j in zip(out[np], out[jnp]):
        np.testing.assert_allclose(np.asarray(j), n, atol=1e-5)
    np.testing.assert_allclose(out[np][0], SLOPE * feet[:, 0], atol=1e-12)


def test_a_sphere_resting_on_the_slope_is_clear_by_zero():
    # its centre r·√(1 + g²) above the ground below it: touching along the normal
    r, x = 0.02, 0.55
    centre = np.array([[x, 0.5, SLOPE * x + r * np.sqrt(1 + SLOPE ** 2)]])
    g = gnd.from_terrain_map(np, MAP)
    assert float(gnd.foot_clearance(np, g, centre, np.array([r]))[0]) == pytest.approx(0.0, abs=1e-12)
