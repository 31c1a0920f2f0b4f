"""The env on legged_gym's terrains: the scene builder's height field, contacts, termination,
resets and the terrain curriculum. The go1-rough step is compiled once for the module."""

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from egait import ground as gnd
from egait import presets, scene
from egait import terrain as terr
from egait.config import EnvConfig, NoiseConfig, RandomizationConfig
from egait.env import Env

B = 4
ROUGH = presets.get_preset("go1-rough").env
# a small stairs map (one column of stairs_down tiles, 2 levels) for the geometric checks: its
# treads and platforms are flat, so the ground under any point is known exactly. Adding a
# terrain is one registry entry
STAIRS = "test_stairs"


@pytest.fixture(scope="module")
def stairs_env():
    terr.TERRAINS[STAIRS] = terr.TerrainConfig(terrain_proportions=(0.0, 0.0, 0.0, 1.0, 0.0), num_rows=2,
                                               num_cols=1, border_size=1.0)
    try:
        yield Env(EnvConfig(terrain=STAIRS, min_trunk_height=0.35, randomization=RandomizationConfig(enabled=False),
                            noise=NoiseConfig(enabled=False)))
    finally:
        del terr.TERRAINS[STAIRS]
        scene.terrain_map.cache_clear()


@pytest.fixture(scope="module")
def env():
    return Env(ROUGH)


@pytest.fixture(scope="module")
def params(env):
    return env.default_params()


@pytest.fixture(scope="module")
def reset_on(env):
    """Batched reset onto given tiles: (params, keys [N], levels [N], cols [N]) → EnvState."""
    return jax.jit(jax.vmap(lambda p, k, lv, c: env._reset(p, k, env._tile(lv, c)), in_axes=(None, 0, 0, 0)))


@pytest.fixture(scope="module")
def step(env):
    return jax.jit(jax.vmap(env.step, in_axes=(None, 0, 0)))


def ray_height(m, d, x, y):
    """Ground height under (x, y) by C MuJoCo's own ray cast at the world's static geoms."""
    geom = np.zeros(1, np.int32)
    dist = mujoco.mj_ray(m, d, np.array([x, y, 10.0]), np.array([0.0, 0.0, -1.0]), None, 1, -1, geom)
    assert geom[0] == mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, scene.FLOOR_GEOM)
    return 10.0 - dist


# ---------------------------------------------------------------------------------------------
# the registry and the scene

def test_registry_and_config():
    assert {"flat", "rough_slope", "mixed"} <= set(terr.TERRAINS)
    rs = terr.get_terrain("rough_slope")
    assert rs.terrain_proportions == (0.0, 1.0, 0.0, 0.0, 0.0) and rs.mesh_type == "heightfield"
    assert (rs.num_rows, rs.num_cols, rs.terrain_length, rs.terrain_width) == (10, 20, 8.0, 8.0)
    assert (rs.max_slope, rs.platform_size, rs.noise_range, rs.noise_step, rs.noise_downsampled_scale) == (
        0.4, 3.0, (-0.05, 0.05), 0.005, 0.2)
    assert terr.get_terrain("mixed") == terr.TerrainConfig() and terr.get_terrain("flat").mesh_type == "plane"
    with pytest.raises(ValueError, match=r"^terrain must be one of \['flat', 'mixed', 'rough_slope'.*got 'moon'$"):
        terr.get_terrain("moon")
    with pytest.raises(ValueError, match=r"^EnvConfig\.terrain must be one of .*got 'moon'"):
        EnvConfig(terrain="moon")
    with pytest.raises(ValueError, match=r"^EnvConfig\.terrain_seed must be in \[0, inf\]"):
        EnvConfig(terrain_seed=-1)
    assert EnvConfig().terrain == "flat"


@pytest.mark.parametrize("robot, name", [("go1", "rough_slope"), ("anymal_c", "mixed")])
def test_hfield_heights_equal_the_terrain_map(robot, name):
    m = scene.build_model(robot, name, seed=3)
    tm = scene.terrain_map(name, 3)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    rng = np.random.default_rng(0)
    h, w = tm.heights.shape
    # at the samples, MuJoCo's surface is the map's heights (rows of the field along y)
    for i, j in zip(rng.integers(0, h, 150), rng.integers(0, w, 150)):
        x, y = tm.origin[0] + i * tm.horizontal_scale, tm.origin[1] + j * tm.horizontal_scale
        assert ray_height(m, d, x, y) == pytest.approx(float(tm.heights[i, j]), abs=1e-5)
    # between them, the surface is terrain.surface_at's two triangles per cell
    xy = np.stack([rng.uniform(tm.origin[0], tm.origin[0] + (h - 1) * tm.horizontal_scale, 150),
                   rng.uniform(tm.origin[1], tm.origin[1] + (w - 1) * tm.horizontal_scale, 150)], -1)
    expected = terr.surface_at(np, tm.heights, tm.horizontal_scale, tm.origin, xy)[0]
    got = np.array([ray_height(m, d, x, y) for x, y in xy])
    np.testing.assert_allclose(got, expected, atol=1e-5)
    # the height field is the floor plane's geom: the feet collide with it as with the plane
    flat = mujoco.MjModel.from_xml_path(scene.get_robot(robot).mjcf_path)
    g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, scene.FLOOR_GEOM)
    assert m.geom_type[g] == mujoco.mjtGeom.mjGEOM_HFIELD and flat.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE
    # (geom_solmix is MuJoCo 3's; MuJoCo 4 has none)
    for field in [f for f in ("geom_contype", "geom_conaffinity", "geom_friction", "geom_solref", "geom_solimp",
                              "geom_condim", "geom_priority", "geom_solmix") if hasattr(flat, f)]:
        np.testing.assert_array_equal(getattr(m, field)[g], getattr(flat, field)[g], err_msg=field)
    assert m.ngeom == flat.ngeom and m.nbody == flat.nbody


def test_flat_loads_the_scene_file_unchanged():
    m = scene.load_model(EnvConfig())
    assert m.nhfield == 0 and scene.load_terrain(EnvConfig()) is None
    flat = mujoco.MjModel.from_xml_path(scene.get_robot("go1").mjcf_path)
    np.testing.assert_array_equal(m.geom_margin, flat.geom_margin)
    assert m.opt.timestep == EnvConfig().sim_dt


# ---------------------------------------------------------------------------------------------
# contacts and termination against the terrain

class View(NamedTuple):
    """The fields of MJX data that the env's geometric checks read (a pytree, for jit)."""

    qpos: jax.Array
    geom_xpos: jax.Array
    geom_xmat: jax.Array


def _kinematics(env, xy, z, joints=None):
    """C MuJoCo's kinematics of the robot upright at world (x, y, z), joints at `joints`
    (default pose): (MjData, the geom poses as the env reads them from MJX data)."""
    m = env.mj_model
    d = mujoco.MjData(m)
    d.qpos[:] = env.layout.qpos0
    d.qpos[:3] = (xy[0], xy[1], z)
    if joints is not None:
        d.qpos[env.layout.qpos_idx] = joints
    mujoco.mj_kinematics(m, d)
    view = View(qpos=jnp.asarray(d.qpos, jnp.float32), geom_xpos=jnp.asarray(d.geom_xpos, jnp.float32),
                geom_xmat=jnp.asarray(d.geom_xmat.reshape(-1, 3, 3), jnp.float32))
    return d, view


def test_foot_on_a_slope_touches_it_in_mjx(env):
    # a level-9 tile: slope 0.36 along x on its mid-line, 2.5 m from the centre
    tm = env.terrain_map
    xy = tm.spawn_points[9, 3, :2] + np.array([2.5, 0.0])
    fr = env.layout.feet[0]
    feet = jax.jit(lambda v: (gnd.foot_clearance(jnp, env.ground, v.geom_xpos[env.layout.feet], env.layout.foot_radius),
                              env._contacts(v, v.geom_xpos[env.layout.feet])[0]))
    _, view = _kinematics(env, xy, 0.0)
    clearance = float(feet(view)[0][0])  # trunk at z = 0: under the ground
    # the clearance is along the surface normal: raising the trunk by dz adds dz · cos
    _, grad = terr.surface_at(np, tm.heights, tm.horizontal_scale, tm.origin, np.asarray(view.geom_xpos[fr, :2]))
    assert abs(grad[0]) > 0.2  # on the slope
    cos = 1 / np.sqrt(1 + grad @ grad)
    collide = jax.jit(mjx.collision)
    for target in (-0.0005, 0.002):  # FR 0.5 mm into the slope, then 2 mm clear of it
        d, view = _kinematics(env, xy, (target - clearance) / cos)
        gap, contact = feet(view)
        assert float(gap[0]) == pytest.approx(target, abs=1e-5)
        c = collide(env.mjx_model, mjx.put_data(env.mj_model, d))._impl.contact
        mine = (np.asarray(c.geom2) == fr) | (np.asarray(c.geom1) == fr)
        dist = np.asarray(c.dist)[mine]
        if target < 0:  # MJX's own height-field contact: the same penetration depth
            assert dist.min() == pytest.approx(target, abs=2e-4)
        else:
            assert not np.any(dist < 0)
        # the env's foot contact agrees (margin 0)
        assert bool(contact[0]) == (target < 0)


def test_robot_stands_on_an_inclined_tile(env, params, reset_on, step):
    # zero actions on the slopes of level-3 tiles (0.12, ±0.05 m noise) facing down and across
    # the slope, and on a level-0 tile: the PD stance holds on the height field, no foot sinks
    # through it and no episode ends. (Facing uphill, the weak kp = 20 stance tips over
    # backwards on the noise within 1.5 s, in C MuJoCo as in MJX.)
    # from the default pose, on the nominal model (go1-rough randomizes gravity, motors, lag)
    nominal = params.replace(reset_joint_scale=jnp.ones_like(params.reset_joint_scale),
                             reset_joint_noise=jnp.zeros_like(params.reset_joint_noise))
    s = reset_on(nominal, jax.random.split(jax.random.PRNGKey(5), B), jnp.array([3, 3, 3, 0]), jnp.array([0, 5, 10, 2]))
    off = jnp.array([[2.5, 0.0], [0.0, 2.5], [0.0, -2.5], [0.0, 0.0]])
    shift = off - (s.data.qpos[:, :2] - s.terrain.origin[:, :2])
    feet = s.foot_pos.at[..., :2].add(shift[:, None])
    clear = jax.vmap(lambda f: gnd.foot_clearance(jnp, env.ground, f, env.layout.foot_radius))
    lift = 0.01 - clear(feet).min(axis=1)  # the lowest foot 1 cm clear of the slope
    qpos = s.data.qpos.at[:, :2].add(shift).at[:, 2].add(lift)
    r = s.randomization
    dr = r.replace(friction=jnp.full_like(r.friction, env.nominal.friction), added_mass=jnp.zeros_like(r.added_mass),
                   motor_strength=jnp.ones_like(r.motor_strength), kp_factor=jnp.ones_like(r.kp_factor),
                   kd_factor=jnp.ones_like(r.kd_factor), gravity=jnp.zeros_like(r.gravity).at[:, 2].set(-9.81),
                   lag=jnp.zeros_like(r.lag), motor_offset=jnp.zeros_like(r.motor_offset),
                   restitution=jnp.zeros_like(r.restitution))
    s = s.replace(data=s.data.replace(qpos=qpos, qvel=jnp.zeros_like(s.data.qvel)), randomization=dr)
    start = np.asarray(qpos[:, :2])
    first = np.asarray(qpos)
    clearance = jax.jit(jax.vmap(lambda f: gnd.foot_clearance(jnp, env.ground, f, env.layout.foot_radius)))
    for _ in range(50):
        s = step(params, s, jnp.zeros((B, 12)))
        assert not np.any(np.asarray(s.terminated))
        # the soft foot (solimp width 31 mm) sinks about 1 cm under the robot's weight, as on the plane
        assert np.all(np.asarray(clearance(s.foot_pos)) > -0.02)
    height = np.asarray(s.critic_obs[:, env.critic_spec.slices()["trunk_height"]])[:, 0]
    ground = terr.surface_at(np, env.terrain_map.heights, 0.1, env.terrain_map.origin, np.asarray(s.data.qpos[:, :2]))
    # the critic reads the height above the ground, not the world z
    np.testing.assert_allclose(height, np.asarray(s.data.qpos[:, 2]) - ground[0], atol=1e-5)
    assert np.all(height > 0.2), height
    assert np.all(np.asarray(s.foot_contact).sum(axis=1) >= 3)
    assert np.all(np.linalg.norm(np.asarray(s.data.qpos[:, :2]) - start, axis=1) < 0.3)  # no sliding away
    # C MuJoCo on the same height field, holding the default pose with the same PD law
    # (`Sim2Sim.hold`) from the same start, ends where MJX does: at the height MJX gives, and
    # within a few centimetres and degrees (float64 and float32, and XLA builds of other
    # optimization levels, part by 1–3 cm and up to 4° in a second of feet settling on the noise;
    # a robot that sank, slid off or tipped would part by tens of centimetres and degrees)
    from egait.sim2sim import Sim2Sim

    sim = Sim2Sim(lambda obs: np.zeros((1, 12), np.float32), terrain="rough_slope")
    for i in range(B):
        sim.reset()
        sim.data.qpos[:] = first[i]
        mujoco.mj_forward(sim.model, sim.data)
        sim.hold(50 * env.config.control_dt)
        np.testing.assert_allclose(sim.data.qpos[:2], np.asarray(s.data.qpos[i, :2]), atol=0.05)
        np.testing.assert_allclose(sim.data.qpos[2], np.asarray(s.data.qpos[i, 2]), atol=0.02)
        np.testing.assert_allclose(sim.data.qpos[3:7], np.asarray(s.data.qpos[i, 3:7]), atol=0.05)  # ≈ 5°


def test_thigh_calf_contact_on_a_step_not_on_flat_ground(stairs_env):
    env = stairs_env
    tm = env.terrain_map
    top = float(tm.spawn_points[1, 0, 2])  # the level-1 tile's platform (flat, 2.6 m wide)
    assert top > 0.5 and np.all(tm.heights[:10, :10] == 0)  # the border is at 0
    crouch = np.tile([0.0, 1.4, -2.6], 4)  # legs folded: the calves lie low, under the trunk
    border, centre = (-0.5, -0.5), tm.spawn_points[1, 0, :2]

    count = jax.jit(lambda v: env._contacts(v, v.geom_xpos[env.layout.feet])[2])

    def touching(xy, z):
        return int(count(_kinematics(env, xy, z, crouch)[1]))

    # the folded pose's lowest calf and thigh points over flat ground at z = 0, by C MuJoCo
    d, _ = _kinematics(env, border, 0.2, crouch)

    def lowest(geoms):
        return min(d.geom_xpos[g, 2] - env.mj_model.geom_size[g, 1] * abs(d.geom_xmat[g, 8])
                   - env.mj_model.geom_size[g, 0] for g in geoms)  # capsules

    geoms = env.layout.coll_geoms
    assert np.all(env.mj_model.geom_type[geoms] == mujoco.mjtGeom.mjGEOM_CAPSULE)
    calf_low, thigh_low = lowest(geoms[env.layout.coll_owner >= 4]), lowest(geoms[env.layout.coll_owner < 4])
    assert calf_low < thigh_low - 0.03
    z = 0.2 - calf_low + 0.01  # calves 1 cm above the ground below them
    assert touching(border, z) == 0  # flat ground
    assert touching(centre, z + top) == 0  # the same, on the platform
    # 2 cm lower: the four calves touch, the thighs do not, on flat ground and on the step
    assert touching(border, z - 0.02) == 4
    assert touching(centre, z + top - 0.02) == 4
    # that crouch is far above z = 0: on the step the contacts read the terrain, not a floor plane
    assert z + top - 0.02 - 0.2 > 0.3


def test_termination_reads_the_height_above_the_ground(stairs_env):
    env = stairs_env
    tm = env.terrain_map
    top = float(tm.spawn_points[1, 0, 2])
    border, centre = (-0.5, -0.5), tm.spawn_points[1, 0, :2]
    tucked = np.tile([0.0, 2.5, -2.7], 4)  # legs folded up, clear of the ground

    check = jax.jit(env.terminal)

    def terminal(xy, z):
        return bool(check(_kinematics(env, xy, z, tucked)[1]))

    # min_trunk_height 0.35: 0.4 m above the platform stands, 0.3 m above it is too low, though
    # its world z is not
    assert env.config.min_trunk_height == 0.35 and top + 0.3 > 0.35
    assert not terminal(centre, top + 0.4)
    assert terminal(centre, top + 0.3)
    # the trunk touching the platform ends the episode; over the flat border the heights are world z
    assert terminal(centre, top + 0.05)
    assert not terminal(border, 0.4)
    assert terminal(border, 0.3)
    assert terminal(border, 0.05)


# ---------------------------------------------------------------------------------------------
# resets and the terrain curriculum

def test_reset_spawns_above_the_ground_on_every_tile(env, params, reset_on):
    tm = env.terrain_map
    rows, cols = tm.spawn_points.shape[:2]
    lv, col = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    keys = jax.random.split(jax.random.PRNGKey(1), rows * cols)
    lv, col = lv.ravel(), col.ravel()
    # in batches of B, the compiled size
    nominal = params.replace(reset_joint_scale=jnp.ones_like(params.reset_joint_scale),
                             reset_joint_noise=jnp.zeros_like(params.reset_joint_noise))
    parts = [reset_on(nominal, keys[i:i + B], jnp.asarray(lv[i:i + B]), jnp.asarray(col[i:i + B]))
             for i in range(0, rows * cols, B)]
    s = tuple((np.concatenate([np.asarray(f(p)) for p in parts]) for f in (
        lambda p: p.terrain.level, lambda p: p.terrain.origin, lambda p: p.data.qpos, lambda p: p.foot_pos)))
    level, origin, qpos, feet = s
    np.testing.assert_array_equal(level, lv)
    np.testing.assert_array_equal(origin, tm.spawn_points.reshape(-1, 3))
    offset = qpos[:, :2] - origin[:, :2]
    assert np.all(np.abs(offset) <= 1.0) and offset.std() > 0.4  # legged_gym's ±1 m
    ground = terr.surface_at(np, tm.heights, tm.horizontal_scale, tm.origin, feet[..., :2])
    clear = feet[..., 2] - env.layout.foot_radius - ground[0]
    # from the default pose: the foot nearest the ground as clear of it as on the floor plane
    # (1.5 cm), the others more
    flat_clear = env.layout.default_foot_pos[:, 2].min() - env.layout.foot_radius[0]
    np.testing.assert_allclose(clear.min(axis=1), flat_clear, atol=1e-5)


def test_first_tiles_follow_legged_gym(env):
    tiles = jax.jit(jax.vmap(env._first_tile))(jax.random.split(jax.random.PRNGKey(2), 4000))
    lv, col = np.asarray(tiles.level), np.asarray(tiles.col)
    assert set(lv) == set(range(terr.get_terrain("rough_slope").max_init_terrain_level + 1))
    assert set(col) == set(range(20)) and np.bincount(col).min() > 120
    np.testing.assert_array_equal(np.asarray(tiles.origin), env.terrain_map.spawn_points[lv, col])


def test_the_first_reset_promotes_no_env(env, params, step):
    # the bug class of mjlab#1094 (the curriculum ran before the robots were placed, so every
    # env's first reset read as a walk of many metres and promoted it): the first reset draws
    # each env's level from 0 … max_init_terrain_level and moves none, and a first episode that
    # ends where it spawned goes up no level
    tc = env.terrain_config
    s = jax.jit(jax.vmap(env.reset, in_axes=(None, 0)))(params, jax.random.split(jax.random.PRNGKey(8), 256))
    level = np.asarray(s.terrain.level)
    np.testing.assert_array_equal(np.unique(level), np.arange(tc.max_init_terrain_level + 1))
    col = np.asarray(s.terrain.col)
    np.testing.assert_array_equal(np.asarray(s.terrain.origin), env.terrain_map.spawn_points[level, col])
    assert np.all(np.abs(np.asarray(s.data.qpos[:, :2] - s.terrain.origin[:, :2])) <= 1.0)
    first = jax.tree.map(lambda x: x[:B], s)
    first = first.replace(episode=first.episode.replace(step=jnp.full((B,), env.config.episode_steps - 1, jnp.int32)))
    out = step(params, first, jnp.zeros((B, 12)))
    assert np.all(np.asarray(out.truncated | out.terminated))
    assert np.all(np.asarray(out.terrain.level) <= level[:B]), (np.asarray(out.terrain.level), level[:B])


def test_terrain_curriculum_moves_levels_in_the_step(env, params, reset_on, step):
    s = reset_on(params, jax.random.split(jax.random.PRNGKey(3), B), jnp.array([4, 4, 9, 4]), jnp.array([1, 2, 3, 4]))
    # the base's distance from its tile's spawn point as the episode ends, and the command
    walked = jnp.array([[5.0, 0.0], [0.0, 0.0], [0.0, 4.5], [3.0, 0.0]])
    command = jnp.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.15, 0.1, 0.0]], s.command.dtype)
    qpos = s.data.qpos.at[:, :2].set(s.terrain.origin[:, :2] + walked)
    s = s.replace(data=s.data.replace(qpos=qpos, qvel=jnp.zeros_like(s.data.qvel)), command=command,
                  episode=s.episode.replace(step=jnp.full_like(s.episode.step, env.config.episode_steps - 1)))
    out = step(params, s, jnp.zeros((B, 12)))
    assert np.all(np.asarray(out.terminated | out.truncated))
    level = np.asarray(out.terrain.level)
    # > 4 m (half a tile): up; 0 m of |v|·20 s / 2 = 10 m asked: down; up from the last row:
    # a random level; 3 m, between the 1.8 m asked and the 4 m to go up: stays
    assert level[0] == 5 and level[1] == 3 and level[3] == 4
    assert 0 <= level[2] < 10
    np.testing.assert_array_equal(np.asarray(out.terrain.col), [1, 2, 3, 4])
    # the next episode starts on its new tile
    np.testing.assert_array_equal(np.asarray(out.terrain.origin), env.terrain_map.spawn_points[level, [1, 2, 3, 4]])
    assert np.all(np.abs(np.asarray(out.data.qpos[:, :2] - out.terrain.origin[:, :2])) <= 1.0)
    assert float(env.metrics(out)["terrain/level"]) == pytest.approx(level.mean())


def test_go1_rough_preset_steps_finite(env, params, reset_on, step):
    rough, flat = presets.get_preset("go1-rough"), presets.get_preset("go1-flat")
    assert rough.env.terrain == "rough_slope" and rough.env.command.limit_vx == (-1.5, 1.5)
    assert rough.env.reward.aux["orientation"] == 0.0 and flat.env.reward.aux["orientation"] < 0
    others = {k: v for k, v in rough.env.reward.aux_scales if k != "orientation"}
    assert others == {k: v for k, v in flat.env.reward.aux_scales if k != "orientation"}
    same = dataclasses.replace(rough.env, terrain="flat", command=flat.env.command, reward=flat.env.reward)
    assert same == flat.env and dataclasses.replace(rough, env=flat.env) == flat
    s = reset_on(params, jax.random.split(jax.random.PRNGKey(4), B), jnp.array([0, 3, 6, 9]), jnp.array([0, 7, 13, 19]))
    for k in jax.random.split(jax.random.PRNGKey(6), 10):
        s = step(params, s, 0.5 * jax.random.normal(k, (B, 12)))
        assert not np.any(np.asarray(s.diverged))
        for leaf in jax.tree.leaves(s):
            a = np.asarray(leaf)
            if np.issubdtype(a.dtype, np.floating):
                assert np.all(np.isfinite(a))
    assert "terrain/level" in env.metrics(s)


def test_c_mujoco_plays_on_the_same_height_field(env):
    from egait.sim2sim import Sim2Sim

    sim = Sim2Sim(lambda obs: np.zeros((1, 12), np.float32), terrain="rough_slope", tile=(5, 3))
    np.testing.assert_array_equal(sim.model.hfield_data, env.mj_model.hfield_data)
    np.testing.assert_array_equal(sim.model.geom_pos, env.mj_model.geom_pos)
    sim.reset()
    feet = sim.data.geom_xpos[sim.foot_ids]
    tm = env.terrain_map
    np.testing.assert_allclose(sim.data.qpos[:2], tm.spawn_points[5, 3, :2])
    clear = feet[:, 2] - sim.ground_height(feet[:, :2])
    flat = Sim2Sim(lambda obs: np.zeros((1, 12), np.float32))
    flat.reset()
    # the lowest foot as high above the ground as the keyframe's above the floor plane
    assert clear.min() == pytest.approx(flat.data.geom_xpos[flat.foot_ids, 2].min(), abs=1e-6)
    log = sim.run(np.zeros(3), 0.5)
    assert not log.fell and np.all(np.isfinite(log.base_pos))
    with pytest.raises(ValueError, match=r"tile must be \(level, column\) in \[0, 10\) x \[0, 20\), got \(10, 0\)"):
        Sim2Sim(lambda obs: np.zeros((1, 12), np.float32), terrain="rough_slope", tile=(10, 0))
