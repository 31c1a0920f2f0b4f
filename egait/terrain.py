"""legged_gym's terrains as NumPy height fields, and its terrain curriculum as pure functions.

A height field is an array `heights[i, j]` in metres: sample (i, j) lies at world
`origin + (i, j) * horizontal_scale`, `i` along x and `j` along y. Tiles are generated in
integer units of `vertical_scale` (0.005 m) as legged_gym does, then converted to metres.

The map follows legged_gym's curriculum layout: `num_rows` tiles along x, one difficulty level
each (row `r` has difficulty `r / num_rows`, so 0, 0.1, …, 0.9 for 10 rows), by `num_cols`
tiles along y whose type follows `terrain_proportions`, surrounded by a flat border. Tile
(r, c) covers world x ∈ [r·L, (r+1)·L), y ∈ [c·W, (c+1)·W): the border lies at negative
coordinates and beyond the last tile, and the height field's origin is (−border, −border).

The five types, in legged_gym's order of `terrain_proportions`:
  smooth_slope        pyramid slope (difficulty × 0.4); the first half of its columns has the
                      sign flipped, so the platform is the bottom of a pit
  rough_slope         pyramid slope plus uniform noise of ±0.05 m
  stairs_up           pyramid stairs with negative step height: the platform is the bottom
                      of a pit and a robot leaving it climbs
  stairs_down         pyramid stairs with positive step height: a robot leaving it descends
  discrete_obstacles  random rectangles, raised and sunk

The curriculum (`update_levels`, `spawn_origins`) takes arrays and returns arrays over an
`xp` namespace (numpy or jax.numpy), so it runs inside a jitted reset.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

TERRAIN_TYPES = ("smooth_slope", "rough_slope", "stairs_up", "stairs_down", "discrete_obstacles")
MESH_TYPES = ("plane", "heightfield")

# float division such as 0.23 / 0.005 lands a hair below the integer it means; legged_gym
# truncates (int()) and would drop a unit there, we truncate after this guard
_QUANT_EPS = 1e-6


def _units(value: float, scale: float) -> int:
    """`value / scale` truncated toward zero, as legged_gym's int(), robust to representation error."""
    q = value / scale
    return int(math.trunc(q + math.copysign(_QUANT_EPS, q))) if q != 0 else 0


# ---------------------------------------------------------------------------------------------
# tile generators: each returns int32 heights [num_x, num_y] in units of vertical_scale

def pyramid_sloped_tile(num_x: int, num_y: int, slope: float, platform_size: float,
                        horizontal_scale: float, vertical_scale: float) -> np.ndarray:
    """legged_gym's `pyramid_sloped_terrain`: a pyramid rising (slope > 0) or sinking (< 0) to a flat top.

    The height is `peak · wx · wy` with `wx = 1 − |i − cx| / cx` (cx = num_x // 2, likewise
    y) and `peak = slope · (num_x / 2) · horizontal_scale`, truncated to whole units, then
    clipped to the height at the corner of the central `platform_size` square, which makes
    that square (and the level set through its corner) flat. Along a tile's mid-lines the
    gradient is `slope` (m/m).

    Returns: int32 [num_x, num_y], units of vertical_scale.
    """
    cx, cy = num_x // 2, num_y // 2
    wx = (cx - np.abs(cx - np.arange(num_x))) / cx
    wy = (cy - np.abs(cy - np.arange(num_y))) / cy
    peak = _units(slope * horizontal_scale * (num_x / 2), vertical_scale)
    tile = np.trunc(peak * wx[:, None] * wy[None, :]).astype(np.int32)
    half = _units(platform_size / 2, horizontal_scale)
    corner = tile[cx - half, cy - half]
    return np.clip(tile, min(corner, 0), max(corner, 0))


def _linear_resample_matrix(num_coarse: int, num_fine: int) -> np.ndarray:
    """[num_fine, num_coarse] weights that linearly interpolate a coarse grid spanning the same
    interval onto a fine one (both grids include both ends, as legged_gym's linspace)."""
    coarse = np.linspace(0.0, 1.0, num_coarse)
    fine = np.linspace(0.0, 1.0, num_fine)
    eye = np.eye(num_coarse)
    return np.stack([np.interp(fine, coarse, eye[k]) for k in range(num_coarse)], axis=1)


def random_uniform_tile(num_x: int, num_y: int, min_height: float, max_height: float, step: float,
                        downsampled_scale: float, horizontal_scale: float, vertical_scale: float,
                        rng: np.random.Generator) -> np.ndarray:
    """legged_gym's `random_uniform_terrain`: uniform noise drawn on a coarse grid, interpolated.

    Heights are drawn uniformly from {min, min + step, …, max} (in whole units) on a grid of
    `int(extent / downsampled_scale)` points per axis spanning the tile, bilinearly
    interpolated onto the tile's samples and rounded to whole units. Hence every value lies
    in [min_height, max_height] and is a multiple of vertical_scale.

    Returns: int32 [num_x, num_y], units of vertical_scale.
    """
    lo, hi = _units(min_height, vertical_scale), _units(max_height, vertical_scale)
    du = max(1, _units(step, vertical_scale))
    choices = np.arange(lo, hi + du, du)
    coarse_x = _units(num_x * horizontal_scale, downsampled_scale)
    coarse_y = _units(num_y * horizontal_scale, downsampled_scale)
    coarse = rng.choice(choices, size=(coarse_x, coarse_y)).astype(np.float64)
    fine = _linear_resample_matrix(coarse_x, num_x) @ coarse @ _linear_resample_matrix(coarse_y, num_y).T
    return np.rint(fine).astype(np.int32)


def pyramid_stairs_tile(num_x: int, num_y: int, step_width: float, step_height: float, platform_size: float,
                        horizontal_scale: float, vertical_scale: float) -> np.ndarray:
    """legged_gym's `pyramid_stairs_terrain`: concentric square steps toward a central platform.

    Each step insets the previous square by `step_width` (whole samples) on every side and
    sets it to one more `step_height`, while the square is wider than `platform_size`. With
    8 m tiles, 0.1 m samples, 0.31 m steps (3 samples) and a 3 m platform: 9 steps and a
    2.6 m top; the sample `k` steps in from the nearer edge has height min(k // 3, 9) steps.
    Negative `step_height` digs the same shape as a pit.

    Returns: int32 [num_x, num_y], units of vertical_scale.
    """
    width = _units(step_width, horizontal_scale)
    rise = _units(step_height, vertical_scale)
    platform = _units(platform_size, horizontal_scale)
    tile = np.zeros((num_x, num_y), np.int32)
    x0, x1, y0, y1, level = 0, num_x, 0, num_y, 0
    while (x1 - x0) > platform and (y1 - y0) > platform:
        x0, x1, y0, y1 = x0 + width, x1 - width, y0 + width, y1 - width
        level += rise
        tile[x0:x1, y0:y1] = level
    return tile


def discrete_obstacles_tile(num_x: int, num_y: int, max_height: float, min_size: float, max_size: float,
                            num_rects: int, platform_size: float, horizontal_scale: float,
                            vertical_scale: float, rng: np.random.Generator) -> np.ndarray:
    """legged_gym's `discrete_obstacles_terrain`: `num_rects` rectangles at ±h or ±h/2, a flat centre.

    Sides are drawn from range(min_size, max_size, 4) samples, corners from a 4-sample lattice
    that keeps the rectangle inside the tile, heights from {−h, −h//2, h//2, h} (whole units,
    floor division as legged_gym); later rectangles overwrite earlier ones. The central
    `platform_size` square is then reset to 0.

    Returns: int32 [num_x, num_y], units of vertical_scale.
    """
    h = _units(max_height, vertical_scale)
    sizes = np.arange(_units(min_size, horizontal_scale), _units(max_size, horizontal_scale), 4)
    heights = np.array([-h, -h // 2, h // 2, h])
    platform = _units(platform_size, horizontal_scale)
    tile = np.zeros((num_x, num_y), np.int32)
    for _ in range(num_rects):
        sx, sy = rng.choice(sizes), rng.choice(sizes)
        ix = rng.choice(np.arange(0, num_x - sx, 4))
        iy = rng.choice(np.arange(0, num_y - sy, 4))
        tile[ix:ix + sx, iy:iy + sy] = rng.choice(heights)
    x0, y0 = (num_x - platform) // 2, (num_y - platform) // 2
    tile[x0:(num_x + platform) // 2, y0:(num_y + platform) // 2] = 0
    return tile


# ---------------------------------------------------------------------------------------------
# configuration

@dataclasses.dataclass(frozen=True)
class TerrainConfig:
    """A terrain map: legged_gym's `LeggedRobotCfg.terrain` defaults and `make_terrain` parameters.

    `mesh_type` "plane" is the flat floor (no height field needed by the simulator);
    "heightfield" builds the curriculum map. Lengths in metres, slopes in m/m.
    """

    mesh_type: str = "heightfield"
    terrain_proportions: tuple[float, ...] = (0.1, 0.1, 0.35, 0.25, 0.2)  # one per TERRAIN_TYPES
    num_rows: int = 10  # difficulty levels, along x
    num_cols: int = 20  # type columns, along y
    terrain_length: float = 8.0  # tile extent along x [m]
    terrain_width: float = 8.0  # tile extent along y [m]
    border_size: float = 25.0  # flat margin around the tiles [m]
    horizontal_scale: float = 0.1  # [m per sample]
    vertical_scale: float = 0.005  # [m per unit]
    platform_size: float = 3.0  # flat central square of slopes, stairs, obstacles [m]
    max_slope: float = 0.4  # slope at difficulty 1
    noise_range: tuple[float, float] = (-0.05, 0.05)  # rough-slope noise bounds [m]
    noise_step: float = 0.005  # [m]
    noise_downsampled_scale: float = 0.2  # spacing of the drawn noise samples [m]
    step_width: float = 0.31  # [m]
    step_height: tuple[float, float] = (0.05, 0.18)  # step height = a + b · difficulty [m]
    obstacle_height: tuple[float, float] = (0.05, 0.2)  # max obstacle height = a + b · difficulty [m]
    obstacle_size: tuple[float, float] = (1.0, 2.0)  # rectangle side range [m]
    num_obstacles: int = 20
    max_init_terrain_level: int = 5  # initial levels are drawn from 0 … this

    def __post_init__(self):
        name = type(self).__name__

        def fail(field: str, why: str):
            raise ValueError(f"{name}.{field} {why}, got {getattr(self, field)!r}")

        if self.mesh_type not in MESH_TYPES:
            fail("mesh_type", f"must be one of {MESH_TYPES}")
        props = self.terrain_proportions
        if len(props) != len(TERRAIN_TYPES) or any(not (p >= 0) for p in props) or abs(sum(props) - 1) > 1e-6:
            fail("terrain_proportions", f"must be {len(TERRAIN_TYPES)} non-negative numbers summing to 1")
        for field in ("num_rows", "num_cols", "num_obstacles"):
            v = getattr(self, field)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                fail(field, "must be an integer >= 1")
        for field in ("terrain_length", "terrain_width", "horizontal_scale", "vertical_scale", "platform_size",
                      "noise_step", "noise_downsampled_scale", "step_width"):
            if not (getattr(self, field) > 0 and math.isfinite(getattr(self, field))):
                fail(field, "must be a finite number > 0")
        if not (self.border_size >= 0 and math.isfinite(self.border_size)):
            fail("border_size", "must be a finite number >= 0")
        for field in ("terrain_length", "terrain_width", "border_size"):
            cells = getattr(self, field) / self.horizontal_scale
            if abs(cells - round(cells)) > 1e-6:
                fail(field, f"must be a whole number of horizontal_scale ({self.horizontal_scale} m)")
        if self.noise_downsampled_scale < self.horizontal_scale:
            fail("noise_downsampled_scale", "must be >= horizontal_scale")
        if not self.platform_size < min(self.terrain_length, self.terrain_width):
            fail("platform_size", "must be smaller than the tile")
        if not self.noise_range[0] <= self.noise_range[1]:
            fail("noise_range", "must be a (low, high) pair with low <= high")
        lo, hi = self.obstacle_size
        if not (0 < lo and hi - lo >= self.horizontal_scale and hi < min(self.terrain_length, self.terrain_width)):
            fail("obstacle_size", "must be (low, high) with 0 < low, high - low >= horizontal_scale, high < tile")
        if not 0 <= self.max_init_terrain_level:
            fail("max_init_terrain_level", "must be >= 0")

    @property
    def tile_shape(self) -> tuple[int, int]:
        """Samples per tile along (x, y)."""
        return (_units(self.terrain_length, self.horizontal_scale), _units(self.terrain_width, self.horizontal_scale))

    @property
    def border_cells(self) -> int:
        return _units(self.border_size, self.horizontal_scale)

    @property
    def origin(self) -> tuple[float, float]:
        """World (x, y) of height sample (0, 0) [m]."""
        return (-self.border_size, -self.border_size)

    def column_types(self) -> tuple[str, ...]:
        """The type of each column: legged_gym draws `j / num_cols + 0.001` against the cumulative proportions."""
        return tuple(self.column_choice(j)[0] for j in range(self.num_cols))

    def column_choice(self, col: int) -> tuple[str, bool]:
        """(type, whether its slope or step sign is flipped) of column `col`."""
        choice = col / self.num_cols + 0.001
        bounds = np.cumsum(self.terrain_proportions)
        k = int(min(np.searchsorted(bounds, choice, side="right"), len(TERRAIN_TYPES) - 1))
        kind = TERRAIN_TYPES[k]
        # legged_gym flips the smooth slope for the first half of its share of the choices
        flipped = kind == "smooth_slope" and choice < bounds[0] / 2
        return kind, flipped


# ---------------------------------------------------------------------------------------------
# the map

@dataclasses.dataclass(frozen=True)
class TerrainMap:
    """heights [H, W] m; spawn_points [num_rows, num_cols, 3] m (tile centre x, y, ground z);
    column_types [num_cols]; horizontal_scale m; origin: world (x, y) of heights[0, 0]."""

    heights: np.ndarray
    horizontal_scale: float
    origin: tuple[float, float]
    spawn_points: np.ndarray
    column_types: tuple[str, ...]


def make_tile(config: TerrainConfig, kind: str, difficulty: float, rng: np.random.Generator,
              flipped: bool = False) -> np.ndarray:
    """One tile of type `kind` at `difficulty` ∈ [0, 1], as legged_gym's `Terrain.make_terrain`.

    `flipped` negates the smooth slope (legged_gym's first half of the smooth-slope columns).
    Returns: int32 [num_x, num_y], units of config.vertical_scale.
    """
    nx, ny = config.tile_shape
    hs, vs = config.horizontal_scale, config.vertical_scale
    slope = config.max_slope * difficulty
    if kind == "smooth_slope":
        return pyramid_sloped_tile(nx, ny, -slope if flipped else slope, config.platform_size, hs, vs)
    if kind == "rough_slope":
        return pyramid_sloped_tile(nx, ny, slope, config.platform_size, hs, vs) + random_uniform_tile(
            nx, ny, *config.noise_range, config.noise_step, config.noise_downsampled_scale, hs, vs, rng)
    if kind in ("stairs_up", "stairs_down"):
        rise = config.step_height[0] + config.step_height[1] * difficulty
        return pyramid_stairs_tile(nx, ny, config.step_width, -rise if kind == "stairs_up" else rise,
                                   config.platform_size, hs, vs)
    if kind == "discrete_obstacles":
        height = config.obstacle_height[0] + config.obstacle_height[1] * difficulty
        return discrete_obstacles_tile(nx, ny, height, *config.obstacle_size, config.num_obstacles,
                                       config.platform_size, hs, vs, rng)
    raise ValueError(f"terrain type must be one of {TERRAIN_TYPES}, got {kind!r}")


def make_terrain(config: TerrainConfig, rng: np.random.Generator) -> TerrainMap:
    """The whole map: rows of difficulty `r / num_rows` × columns of types, inside a flat border.

    The spawn point of tile (r, c) is its centre ((r + ½)·L, (c + ½)·W) and, as legged_gym,
    the highest ground within ±1 m of it, so a robot dropped there is never inside the ground.
    A "plane" config gives the same layout with all heights 0.
    Returns: TerrainMap with heights float32 [num_rows·nx + 2b, num_cols·ny + 2b] in metres.
    """
    nx, ny = config.tile_shape
    b = config.border_cells
    units = np.zeros((config.num_rows * nx + 2 * b, config.num_cols * ny + 2 * b), np.int32)
    spawn = np.zeros((config.num_rows, config.num_cols, 3))
    reach_x, reach_y = _units(1.0, config.horizontal_scale), _units(1.0, config.horizontal_scale)
    # columns outer, rows inner: legged_gym's order of random draws
    for c in range(config.num_cols):
        kind, flipped = config.column_choice(c)
        for r in range(config.num_rows):
            if config.mesh_type == "plane":
                tile = np.zeros((nx, ny), np.int32)
            else:
                tile = make_tile(config, kind, r / config.num_rows, rng, flipped)
            units[b + r * nx: b + (r + 1) * nx, b + c * ny: b + (c + 1) * ny] = tile
            centre = tile[nx // 2 - reach_x: nx // 2 + reach_x, ny // 2 - reach_y: ny // 2 + reach_y]
            spawn[r, c] = ((r + 0.5) * config.terrain_length, (c + 0.5) * config.terrain_width,
                           centre.max() * config.vertical_scale)
    return TerrainMap(heights=(units * config.vertical_scale).astype(np.float32),
                      horizontal_scale=config.horizontal_scale, origin=config.origin,
                      spawn_points=spawn.astype(np.float32), column_types=config.column_types())


# ---------------------------------------------------------------------------------------------
# queries, generic over numpy / jax.numpy

def height_at(xp: Any, terrain_heights, scale: float, origin, xy, method: str = "bilinear"):
    """Ground height under world points.

    terrain_heights: [H, W] m; scale: m per sample; origin: world (x, y) of sample (0, 0);
    xy: [..., 2] m. method "bilinear" interpolates the four surrounding samples (points off
    the map take the edge value); "triangles" is the surface MuJoCo simulates (`surface_at`);
    "legged_gym" is legged_gym's `_get_heights`: the sample
    cell by truncation, clipped to [0, H − 2] × [0, W − 2], and the lowest of the samples at
    (i, j), (i + 1, j), (i, j + 1).
    Returns: [...] m.
    """
    h, w = terrain_heights.shape
    gx = (xy[..., 0] - origin[0]) / scale
    gy = (xy[..., 1] - origin[1]) / scale
    if method == "legged_gym":
        i = xp.clip(gx.astype(xp.int32), 0, h - 2)
        j = xp.clip(gy.astype(xp.int32), 0, w - 2)
        return xp.minimum(xp.minimum(terrain_heights[i, j], terrain_heights[i + 1, j]), terrain_heights[i, j + 1])
    if method == "triangles":
        return surface_at(xp, terrain_heights, scale, origin, xy)[0]
    if method != "bilinear":
        raise ValueError(f"height_at method must be 'bilinear', 'triangles' or 'legged_gym', got {method!r}")
    gx = xp.clip(gx, 0.0, h - 1.0)
    gy = xp.clip(gy, 0.0, w - 1.0)
    i = xp.clip(xp.floor(gx).astype(xp.int32), 0, h - 2)
    j = xp.clip(xp.floor(gy).astype(xp.int32), 0, w - 2)
    fx, fy = gx - i, gy - j
    h00, h10 = terrain_heights[i, j], terrain_heights[i + 1, j]
    h01, h11 = terrain_heights[i, j + 1], terrain_heights[i + 1, j + 1]
    return (1 - fx) * ((1 - fy) * h00 + fy * h01) + fx * ((1 - fy) * h10 + fy * h11)


def surface_at(xp: Any, terrain_heights, scale: float, origin, xy):
    """Height and slope of the surface MuJoCo simulates for a height field (`egait.scene`).

    MuJoCo splits each cell into two triangles along its diagonal from sample (i, j) to
    (i + 1, j + 1) and interpolates linearly on each, so between samples its surface differs
    from a bilinear one (by up to a quarter of the cell's twist). With fractional cell
    coordinates (fx, fy): where fx >= fy the triangle (i, j), (i + 1, j), (i + 1, j + 1), else
    (i, j), (i, j + 1), (i + 1, j + 1). Points off the map take the nearest edge cell.

    terrain_heights: [H, W] m; scale: m per sample; origin: world (x, y) of sample (0, 0);
    xy: [..., 2] m. Returns: (height [...] m, gradient [..., 2] (dh/dx, dh/dy) m/m).
    """
    h, w = terrain_heights.shape
    gx = xp.clip((xy[..., 0] - origin[0]) / scale, 0.0, h - 1.0)
    gy = xp.clip((xy[..., 1] - origin[1]) / scale, 0.0, w - 1.0)
    i = xp.clip(xp.floor(gx).astype(xp.int32), 0, h - 2)
    j = xp.clip(xp.floor(gy).astype(xp.int32), 0, w - 2)
    fx, fy = gx - i, gy - j
    h00, h10 = terrain_heights[i, j], terrain_heights[i + 1, j]
    h01, h11 = terrain_heights[i, j + 1], terrain_heights[i + 1, j + 1]
    lower = fx >= fy
    dx = xp.where(lower, h10 - h00, h11 - h01)
    dy = xp.where(lower, h11 - h10, h01 - h00)
    height = h00 + fx * dx + fy * dy
    return height, xp.stack([dx, dy], axis=-1) / scale


# ---------------------------------------------------------------------------------------------
# terrain curriculum (legged_gym's `_update_terrain_curriculum`), arrays in, arrays out

def initial_levels(xp: Any, uniform, max_init_level: int):
    """Starting level per env, uniform over 0 … max_init_level as legged_gym.

    uniform: [N] draws in [0, 1) (the caller's RNG). Returns: int32 [N].
    """
    return xp.minimum((uniform * (max_init_level + 1)).astype(xp.int32), max_init_level)


def env_terrain_types(xp: Any, num_envs: int, num_cols: int):
    """Column of each env: legged_gym spreads envs evenly and in order over the columns. Returns int32 [num_envs]."""
    return xp.floor(xp.arange(num_envs) / (num_envs / num_cols)).astype(xp.int32)


def update_levels(xp: Any, levels, distance, command_xy, episode_length_s: float, tile_length: float,
                  num_rows: int, random_levels):
    """New levels of envs being reset, as legged_gym's `_update_terrain_curriculum`.

    levels: int [N]; distance: [N] m, how far the base ended from its spawn point in xy;
    command_xy: [N, 2] m/s, the (v_x, v_y) command at reset; random_levels: int [N] in
    [0, num_rows), where an env that passes the last row goes (drawn by the caller).
    An env moves up when it walked farther than half a tile, down (when not up) when it
    walked less than half of |command| · episode_length_s; levels stay >= 0.
    Returns: int32 [N].
    """
    move_up = distance > tile_length / 2
    asked = xp.sqrt(xp.sum(command_xy ** 2, axis=-1)) * episode_length_s * 0.5
    move_down = (distance < asked) & ~move_up
    new = levels + move_up.astype(xp.int32) - move_down.astype(xp.int32)
    return xp.where(new >= num_rows, random_levels, xp.maximum(new, 0)).astype(xp.int32)


def spawn_lift(xp: Any, foot_z, ground):
    """How far to raise a configuration placed on the terrain so that no foot is closer to the
    ground below it than the lowest foot was to the plane z = 0: `reset_pose`'s lift, relative
    to the terrain (the env's reset and the C MuJoCo sim-to-sim start both use it).

    foot_z: [..., F] m, the feet's heights above the plane; ground: [..., F] m, the ground
    heights under them at the new place. Returns: [...] m, the height to add.
    """
    return xp.max(ground - foot_z, axis=-1) + xp.min(foot_z, axis=-1)


def spawn_origins(spawn_points, levels, types):
    """Spawn point [N, 3] m of each env's tile: spawn_points [num_rows, num_cols, 3], levels/types int [N]."""
    return spawn_points[levels, types]


# ---------------------------------------------------------------------------------------------
# the registry: one entry per terrain an env can train on (`EnvConfig.terrain`)

TERRAINS: dict[str, TerrainConfig] = {
    # the flat floor plane of the robot's scene: no height field, the env's flat fast path
    "flat": TerrainConfig(mesh_type="plane"),
    # the paper's rough-slope experiment: legged_gym's curriculum map with only rough slopes
    # (pyramid slope difficulty × 0.4 to a 3 m platform, plus ±0.05 m noise), 10 levels × 20
    # columns of 8 m tiles inside legged_gym's 25 m border. The border is kept: a robot at the
    # map's edge can walk 1.5 m/s × 20 s = 30 m in an episode, so a narrower border would let
    # it walk off the height field; the whole map is 1300 × 2100 samples (11 MB of float32),
    # held once on the device and shared by all envs
    "rough_slope": TerrainConfig(terrain_proportions=(0.0, 1.0, 0.0, 0.0, 0.0)),
    # legged_gym's default mix of slopes, stairs and obstacles
    "mixed": TerrainConfig(),
}


def get_terrain(name: str) -> TerrainConfig:
    """The registered terrain called `name` (see TERRAINS)."""
    try:
        return TERRAINS[name]
    except KeyError:
        raise ValueError(f"terrain must be one of {sorted(TERRAINS)}, got {name!r}") from None
