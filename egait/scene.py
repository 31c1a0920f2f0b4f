"""The simulated scene of an env: the robot's MJCF on its terrain, one builder for MJX and C MuJoCo.

"flat" (`egait.terrain.TERRAINS`) is the robot's scene file as it is, with its floor plane. Any
other terrain replaces that plane by a height-field geom built from `egait.terrain.make_terrain`:
the same geom (name, contype / conaffinity, friction, solref, solimp, condim, priority,
material), only its type changed, so the feet collide with the height field exactly as with
the plane. The MJX env (`egait.env.Env`), the C MuJoCo sim-to-sim loop (`egait.sim2sim`) and
`examples/play.py` all load through `load_model` / `build_model`, so they see one height field.

MuJoCo's height field is row-major with rows along y: sample (row r, column c) of an
`nrow × ncol` field of half-extents (sx, sy) lies at local (−sx + c · 2sx/(ncol − 1),
−sy + r · 2sy/(nrow − 1)) and has height `data[r · ncol + c] · size_z` (data in [0, 1]) above
the geom. A TerrainMap's `heights[i, j]` lies at `origin + (i, j) · horizontal_scale`, i along
x. So column c = i, row r = j, `data = heights.T` flattened; the geom sits at the map's centre
with z at the lowest height, and `size_z` is the height range. World heights at the samples
are then `heights` (to float rounding), and between samples MuJoCo interpolates linearly on
the two triangles of each cell (split along the diagonal from (i, j) to (i + 1, j + 1)).
"""

from __future__ import annotations

import dataclasses
import functools
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from egait.robots import Robot, get_robot
from egait.terrain import TerrainMap, get_terrain, make_terrain

FLOOR_GEOM = "floor"  # the floor plane's name in every robot's scene file

if TYPE_CHECKING:  # egait.config imports JAX; the C MuJoCo side (egait.sim2sim) runs without it
    from egait.config import EnvConfig

HFIELD_NAME = "terrain"
# depth of the height field's solid base below its lowest sample [m]: MuJoCo's prisms reach
# down this far, so a foot can never pass under the surface
HFIELD_BASE = 1.0
# the height range given to a field with no relief (MuJoCo needs size_z > 0) [m]
_MIN_RANGE = 1e-3


@dataclasses.dataclass(frozen=True)
class HFieldLayout:
    """A TerrainMap as MuJoCo's height field: nrow (y) × ncol (x) samples, `data` [nrow · ncol]
    in [0, 1] row-major, `size` (sx, sy, size_z, base) m, geom `pos` (x, y, z) m."""

    nrow: int
    ncol: int
    data: np.ndarray
    size: tuple[float, float, float, float]
    pos: tuple[float, float, float]


def hfield_layout(terrain: TerrainMap) -> HFieldLayout:
    """Where and how MuJoCo must hold `terrain` for its world heights to equal `terrain.heights`."""
    heights = np.asarray(terrain.heights, np.float64)
    num_x, num_y = heights.shape
    lo, hi = float(heights.min()), float(heights.max())
    span = max(hi - lo, _MIN_RANGE)
    sx = (num_x - 1) * terrain.horizontal_scale / 2
    sy = (num_y - 1) * terrain.horizontal_scale / 2
    return HFieldLayout(nrow=num_y, ncol=num_x, data=((heights.T - lo) / span).astype(np.float32).ravel(),
                        size=(sx, sy, span, HFIELD_BASE),
                        pos=(terrain.origin[0] + sx, terrain.origin[1] + sy, lo))


@functools.lru_cache(maxsize=4)
def terrain_map(name: str, seed: int = 0) -> TerrainMap | None:
    """The TerrainMap of the registered terrain `name` drawn from `seed`, or None for a plane
    ("flat"). Cached (the arrays are read-only): the env, its tests and play share one map."""
    cfg = get_terrain(name)
    if cfg.mesh_type == "plane":
        return None
    tm = make_terrain(cfg, np.random.default_rng(seed))
    for a in (tm.heights, tm.spawn_points):
        a.setflags(write=False)
    return tm


def build_model(robot: Robot | str, terrain: str = "flat", seed: int = 0) -> mujoco.MjModel:
    """The C MuJoCo model of `robot`'s scene on terrain `terrain` (map drawn from `seed`).

    "flat" (any plane terrain) compiles the scene file unchanged; otherwise its floor plane
    becomes a height-field geom of `terrain_map(terrain, seed)` (`hfield_layout`).
    """
    robot = get_robot(robot) if isinstance(robot, str) else robot
    tm = terrain_map(terrain, seed)
    if tm is None:
        return mujoco.MjModel.from_xml_path(robot.mjcf_path)
    spec = mujoco.MjSpec.from_file(robot.mjcf_path)
    floor = spec.geom(FLOOR_GEOM)
    if floor is None:
        raise ValueError(f"{robot.mjcf} has no geom named {FLOOR_GEOM!r} to replace by the terrain")
    layout = hfield_layout(tm)
    spec.add_hfield(name=HFIELD_NAME, nrow=layout.nrow, ncol=layout.ncol, size=list(layout.size),
                    userdata=layout.data.tolist())
    floor.type = mujoco.mjtGeom.mjGEOM_HFIELD
    floor.hfieldname = HFIELD_NAME
    floor.pos = list(layout.pos)
    model = spec.compile()
    # MuJoCo rescales user elevation data to [0, 1]; ours already spans it, write it exactly
    adr = model.hfield_adr[0]
    model.hfield_data[adr:adr + layout.data.size] = layout.data
    # MJX's height-field colliders have no contact margin or gap: the geoms that touch the
    # terrain (the feet) get none, so their contacts start at zero distance, not 1 mm before
    g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, FLOOR_GEOM)
    touching = ((model.geom_contype & model.geom_conaffinity[g])
                | (model.geom_conaffinity & model.geom_contype[g])) != 0
    model.geom_margin[touching] = 0.0
    model.geom_gap[touching] = 0.0
    return model


def load_model(config: EnvConfig) -> mujoco.MjModel:
    """The C MuJoCo model an env with this `EnvConfig` simulates (timestep `config.sim_dt`)."""
    model = build_model(config.robot, config.terrain, config.terrain_seed)
    model.opt.timestep = config.sim_dt
    return model


def load_terrain(config: EnvConfig) -> TerrainMap | None:
    """The TerrainMap of an `EnvConfig`'s terrain (spawn points, height queries); None on "flat"."""
    return terrain_map(config.terrain, config.terrain_seed)


# ---------------------------------------------------------------------------------------------
# the scene an MJX env of one config is built from


@dataclasses.dataclass(frozen=True, eq=False)
class Scene:
    """Everything an MJX env of one config simulates on, made once from the config (`build`),
    below the env: `egait.env.Env` reads its constants from this one value, so a reader
    follows the config down (robot → model → layout → template, terrain → ground) instead of
    the env gathering its parts from every module.

    Attributes:
      robot: the Robot entry.
      mj_model: the C MuJoCo model (`load_model`: timestep `sim_dt`; friction-loss solver rows
        where the config randomizes them); mjx_model: its MJX copy.
      layout: the model's index tables and joint constants (`egait.layout.EnvLayout`).
      nominal: the model's own values of the randomized terms (`egait.randomization.nominal`).
      template: mjx.Data forward-computed at the default pose; a reset copies it and writes
        qpos/qvel, so no mjx.forward runs at reset time (the next mjx.step recomputes kinematics).
      upright_feet: world foot positions of a configuration with the trunk upright (`egait.kinematics`).
      terrain_map: the TerrainMap (None on "flat"); terrain_config: its TerrainConfig;
        ground: the `egait.ground.Ground` (the plane on "flat").
      actuator_net: the learned actuator's weights (`egait.actuator.load_network`; None: PD).
    """

    robot: Robot
    mj_model: mujoco.MjModel
    mjx_model: object
    layout: object
    nominal: object
    template: object
    upright_feet: object
    terrain_map: TerrainMap | None
    terrain_config: object
    ground: object
    actuator_net: object


def build(config: EnvConfig) -> Scene:
    """The Scene of an MJX env with this EnvConfig (imports MJX and JAX here, not at import)."""
    import jax.numpy as jnp
    from mujoco import mjx

    from egait import actuator, ground, kinematics, layout, randomization

    robot = get_robot(config.robot)
    m = load_model(config)  # at timestep config.sim_dt
    lay = layout.model_layout(m, robot)
    randomization.add_frictionloss_floor(m, lay.qvel_idx, config.randomization)
    d = mujoco.MjData(m)
    d.qpos[:] = lay.qpos0
    mujoco.mj_forward(m, d)
    tm = load_terrain(config)
    return Scene(robot=robot, mj_model=m, mjx_model=mjx.put_model(m), layout=lay, nominal=randomization.nominal(m, lay),
                 template=mjx.put_data(m, d), upright_feet=kinematics.UprightLegs(m, lay.feet, lay.trunk),
                 terrain_map=tm, terrain_config=get_terrain(config.terrain), ground=ground.from_terrain_map(jnp, tm),
                 actuator_net=actuator.load_network(config.actuator))
