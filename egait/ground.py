"""The ground a robot stands on: the floor plane z = 0 or a terrain map's height field, as one value.

`Ground` holds the surface (no heights: the plane); the functions read it with the array
module they are given (`jax.numpy` in the MJX env, `numpy` in the C MuJoCo sim-to-sim loop),
so both judge the same ground the same way:

  height / height_above: the ground under a point, a point's height above it;
  primitive_clearance: how far a collision primitive's lowest point is above the ground;
  foot_clearance: a foot sphere's distance from the ground, along the surface normal;
  spawn_shift: where a configuration standing on the plane goes on a tile's spawn point.

On the plane every function keeps the plane's own arithmetic (world z, no surface lookup),
so a flat env runs exactly the code it ran before terrain maps existed. `egait.terrain`
builds the height fields; this module only reads them. No jax or mujoco import here: the
sim-to-sim loop imports it before MuJoCo is configured.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from egait import terrain as terr

# MuJoCo's mjtGeom codes of the collision primitives read here (mujoco is not imported:
# see the module docstring); any other code is read as a cylinder
GEOM_SPHERE, GEOM_CAPSULE, GEOM_CYLINDER, GEOM_BOX = 2, 3, 5, 6


@dataclasses.dataclass(frozen=True, eq=False)
class Ground:
    """The ground surface.

    heights: [H, W] m, the height field's samples (an array of the module that reads it);
      None for the floor plane z = 0.
    horizontal_scale: m per height sample; origin: world (x, y) m of heights[0, 0].
    spawn_points: [num_rows, num_cols, 3] m, each tile's spawn point (None on the plane).
    """

    heights: Any = None
    horizontal_scale: float = 1.0
    origin: tuple[float, float] = (0.0, 0.0)
    spawn_points: Any = None

    @property
    def is_plane(self) -> bool:
        """True for the floor plane z = 0."""
        return self.heights is None


PLANE = Ground()


def from_terrain_map(xp: Any, terrain_map: terr.TerrainMap | None) -> Ground:
    """The Ground of a `terrain.TerrainMap` (None: the plane), its arrays converted once by
    `xp.asarray` (on the device for jnp: one copy shared by every env of a batch)."""
    if terrain_map is None:
        return PLANE
    return Ground(heights=xp.asarray(terrain_map.heights), horizontal_scale=terrain_map.horizontal_scale,
                  origin=terrain_map.origin, spawn_points=xp.asarray(terrain_map.spawn_points))


def height(xp: Any, ground: Ground, xy):
    """Ground height [...] m under world points xy [..., 2] m: 0 on the plane, else the
    height field's surface as MuJoCo simulates it (`terrain.surface_at`)."""
    if ground.is_plane:
        return xp.zeros(xy.shape[:-1])
    return terr.surface_at(xp, ground.heights, ground.horizontal_scale, ground.origin, xy)[0]


def height_above(xp: Any, ground: Ground, point):
    """[...] m, the height of world points [..., 3] m above the ground under them (their
    world z on the plane)."""
    if ground.is_plane:
        return point[..., 2]
    return point[..., 2] - height(xp, ground, point[..., :2])


def lowest_z(xp: Any, geom_type, size, xpos, xmat):
    """Lowest world z [n] m of sphere / capsule / box / cylinder primitives.

    geom_type: [n] int, MuJoCo geom types; size: [n, 3] m, MuJoCo geom sizes; xpos: [n, 3] m,
    world positions; xmat: [n, 3, 3], world orientations."""
    axes_z = xmat[:, 2, :]  # z components of each local axis, [n, 3]
    r, h = size[:, 0], size[:, 1]
    az = xp.abs(axes_z[:, 2])
    sphere = xpos[:, 2] - r
    capsule = xpos[:, 2] - h * az - r
    box = xpos[:, 2] - xp.sum(xp.abs(axes_z) * size, axis=-1)
    cylinder = xpos[:, 2] - h * az - r * xp.sqrt(xp.clip(1.0 - az * az, 0.0, 1.0))
    t = geom_type
    return xp.where(t == GEOM_SPHERE, sphere,
                    xp.where(t == GEOM_CAPSULE, capsule, xp.where(t == GEOM_BOX, box, cylinder)))


def lowest_point(xp: Any, geom_type, size, xpos, xmat):
    """World position [n, 3] m of the lowest point of sphere / capsule / box / cylinder
    primitives (its z is `lowest_z`); where a face or an edge is level, a point of it.
    Arguments as `lowest_z`."""
    r, h = size[:, 0], size[:, 1]
    axis = xmat[:, :, 2]  # the local z axis (capsule, cylinder) in world coordinates, [n, 3]
    az = axis[:, 2]
    up = xp.asarray([0.0, 0.0, 1.0])
    # the end cap (capsule, cylinder) that points down
    end = xpos - (h * xp.where(az >= 0, 1.0, -1.0))[:, None] * axis
    sphere = xpos - r[:, None] * up
    capsule = end - r[:, None] * up
    # a cylinder's lowest rim point: down the projection of z onto its disc
    radial = up - az[:, None] * axis
    norm = xp.linalg.norm(radial, axis=-1, keepdims=True)
    cylinder = end - r[:, None] * xp.where(norm > 1e-9, radial / xp.maximum(norm, 1e-9), 0.0)
    # a box's lowest corner: along each local axis, the half-extent that points down
    signs = xp.where(xmat[:, 2, :] >= 0, 1.0, -1.0)  # [n, 3], sign of each local axis' z
    box = xpos - xp.einsum("nik,nk->ni", xmat, signs * size)
    t = geom_type[:, None]
    return xp.where(t == GEOM_SPHERE, sphere,
                    xp.where(t == GEOM_CAPSULE, capsule, xp.where(t == GEOM_BOX, box, cylinder)))


def primitive_clearance(xp: Any, ground: Ground, geom_type, size, xpos, xmat):
    """[n] m, how far the lowest point of each collision primitive is above the ground under
    that point (on the plane: its world z, exact for spheres, capsules, boxes and cylinders).
    Arguments as `lowest_z`."""
    if ground.is_plane:
        return lowest_z(xp, geom_type, size, xpos, xmat)
    return height_above(xp, ground, lowest_point(xp, geom_type, size, xpos, xmat))


def foot_clearance(xp: Any, ground: Ground, foot_pos, radius):
    """[F] m, the foot spheres' distance from the ground (on the plane: their lowest points'
    world z).

    foot_pos: [F, 3] m, the spheres' world centres; radius: [F] m. On a height field, from the
    ground below each centre along the surface normal, less the radius: a sphere resting on a
    slope of gradient g has its centre r·√(1 + |g|²) above the ground below it, so the
    vertical gap alone would read a touching foot on a 0.36 slope as 1.4 mm clear.
    """
    if ground.is_plane:
        return foot_pos[:, 2] - radius
    h, grad = terr.surface_at(xp, ground.heights, ground.horizontal_scale, ground.origin, foot_pos[:, :2])
    cos = 1.0 / xp.sqrt(1.0 + xp.sum(grad * grad, axis=-1))
    return (foot_pos[:, 2] - h) * cos - radius


def spawn_shift(xp: Any, ground: Ground, foot_pos, move_xy):
    """[3] m, how far to move a configuration standing on the plane z = 0 (world feet
    foot_pos [F, 3] m) that goes `move_xy` [2] m across: that, and up just so far that no foot
    is closer to the ground below it than the lowest foot was to the plane
    (`terrain.spawn_lift`)."""
    up = terr.spawn_lift(xp, foot_pos[:, 2], height(xp, ground, foot_pos[:, :2] + move_xy))
    return xp.concatenate([move_xy, up[None]])
