"""The batched, jittable legged-robot environment on MuJoCo MJX.

`Env(config)` holds constants only, read from one `egait.scene.Scene` that `scene.build(config)`
makes below it (the robot's MJX model, its `egait.layout.EnvLayout`, the `egait.ground.Ground`,
the nominal randomization, the reset template), plus what the config reads of them (observation
layouts, reward terms);
`reset(params, key)` and `step(params, state, action)` are pure functions of one env — `vmap`
them over a batch. `step` auto-resets: when an episode ends, the returned state is already
the first state of the next episode, with `terminated` / `truncated` describing the episode
that just ended and `final_critic_obs` its last privileged observation (for bootstrapping
at time-outs).

Physics (the paper's setup): control at 1 / (sim_dt · decimation) = 50 Hz. The action is
clipped to ±action_clip, targets are q* = q₀ + scale · a, and on every substep the actuator
model (`egait.actuator`: the explicit PD law τ = clip(s · (Kp (q* − q) − Kd q̇), ±τ_max), the
learned Go1 actuator network or ANYmal-C's ANYdrive LSTM, each with its per-substep history)
computes the torque (s:
per-episode motor strength), which the model's motor actuators apply: the energy term sees
the torques that were really applied. Joint damping, friction loss and armature are the
model's passive joint dynamics (randomized per episode where configured, `egait.randomization`);
friction loss is MuJoCo's Coulomb constraint, whose solver rows are only built when it is
randomized.

State and step, by concern: `EnvState` holds the physics (MJX data, the episode's
randomization, the actuator history), the observations (policy history, critic observation:
`policy_obs_spec` / `critic_obs_spec`), the command and its `CommandPeriod` (curriculum
bookkeeping, `egait.curriculum.next_command`), the `EpisodeStats`, what the next step reads
of this one (last actions, joint velocities, feet), and the step's outcome (OUTCOME_FIELDS:
reward, termination, returns, `PeriodEnd`, power, logged reward terms). `step` reads in the same order: control law
(`joint_targets`, `motor_torque`), physics, contacts and reward, termination (`terminal`, the
training definition of a fall), command period, observations, then `auto_reset`.

Research code's own reward terms, observation terms and env class (an `Env` subclass) come
from the modules that `EnvConfig.extensions` names (`egait.extensions`): `Env` reads its terms
from `rewards.registry` and `policy_obs_spec` of its own config, `make_env` builds the
subclass a module names. An observation term's function reads the step's `mjx.Data`; at a reset
that holds the new qpos/qvel, with positions (xpos, geom_xpos) of the default pose until the
first step.

Ground contact: only the feet collide physically (4 sphere–plane pairs, cheap in MJX). Trunk,
hip, thigh and calf contact with the flat floor are detected geometrically from each collision
primitive's lowest point (exact for spheres, capsules, boxes and cylinders on a plane, no
extra solver rows; `egait.ground`): trunk or hip contact terminates the episode, thigh/calf
contacts are counted for the collision penalty.

Terrain (`EnvConfig.terrain`, `egait.terrain.TERRAINS`): "flat" is the floor plane above, with
exactly these code paths. On a height-field map (`egait.scene` builds it into the model, one
copy shared by all envs) the feet collide with MJX's height-field–sphere collider (up to 4
contacts per foot instead of 1; the scene's solver settings hold there as on the plane, see
tests/test_terrain_env.py), and every geometric check reads the ground under the point
instead of z = 0: foot contact from the foot's distance to the surface along its normal,
trunk / hip / thigh / calf contact from each primitive's lowest point against the ground
under that point, `min_trunk_height` and the critic's trunk height as height above the ground
under the trunk. Each env keeps a tile (`TerrainState`: level, column, spawn point): resets
spawn on the tile's spawn point ± 1 m, and legged_gym's terrain curriculum moves the level
when an episode ends (`Env._next_tile`), inside the jitted step.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from mujoco import mjx

from egait import actuator as act
from egait import curriculum as cur
from egait import extensions as ext
from egait import ground as gnd
from egait import randomization as rand
from egait import rewards, scene
from egait import terrain as terr
from egait.config import EnvConfig
from egait.curriculum import CommandPeriod, PeriodEnd  # noqa: F401 (re-exported: EnvState's fields)
from egait.layout import EnvLayout, model_layout  # noqa: F401 (EnvLayout: the type of Env.layout)
from egait.obs import projected_gravity

# the observation layouts, re-exported (one builder of each, importable without MJX)
from egait.policy_io import critic_obs_spec, policy_obs_spec  # noqa: F401
from egait.randomization import Randomization, critic_terms, randomized_terms  # noqa: F401 (re-exported)
from egait.robots import Robot


@struct.dataclass
class EnvParams:
    """Traced parameters of the environment: vary them inside one program (vmap over α).

    alpha: [] the energy weight α_en.
    curriculum: the command curriculum shared by all envs of one policy.
    reset_joint_scale: [2] reset joint angles are q₀ · U(scale[0], scale[1]) ...
    reset_joint_noise: [] ... + U(±noise) rad (EnvConfig's fields of the same names).
    friction_rule: [2] the foot contact's friction of a sampled coefficient
      (`egait.randomization.friction_rule`, RandomizationConfig.friction_combine).
    torque_limits: [J] N·m, the torque clip (`egait.actuator.torque_limits`, EnvConfig.torque_clip).
    full_period_steps: [] int, the divisor of a command period's tracking, 0 for its own
      length (`egait.curriculum.full_period_steps`, CommandConfig.period_mean).
    The last three were added after runs were first saved: a saved state without them is
    restored with the values of its config (`egait.run_dirs`).
    """

    alpha: jax.Array
    curriculum: cur.CurriculumState
    reset_joint_scale: jax.Array
    reset_joint_noise: jax.Array
    friction_rule: jax.Array | None = None
    torque_limits: jax.Array | None = None
    full_period_steps: jax.Array | None = None


@struct.dataclass
class EpisodeStats:
    """The running episode."""

    step: jax.Array  # [] int, control steps into the episode (its length so far)
    return_sum: jax.Array  # [] Σ rewards so far


@struct.dataclass
class TerrainState:
    """Where an env is on the terrain map (legged_gym's terrain curriculum)."""

    level: jax.Array  # [] int, the tile's row (difficulty level)
    col: jax.Array  # [] int, the tile's column (terrain type), drawn at the first reset and kept
    origin: jax.Array  # [3] m, the tile's spawn point (legged_gym's env origin)


@struct.dataclass
class EnvState:
    """The state of one env after a step (or a reset), by concern."""

    # physics: the simulator state and this episode's model and actuator
    data: mjx.Data
    randomization: Randomization
    # the actuator's history, egait.actuator.history_shape: [4, J] (zeros for "pd"; "go1_net"),
    # the LSTM state [2, 2, J, 8] ("anydrive_lstm")
    actuator_history: jax.Array
    # observations
    obs_history: jax.Array  # [H, step_obs] policy input = flatten(obs_history)
    critic_obs: jax.Array  # [critic_obs_size] (`critic_obs_spec`)
    # the command and its period
    command: jax.Array  # [3]
    period: CommandPeriod
    # the episode
    episode: EpisodeStats
    # what the next step reads of this one
    action: jax.Array  # [J] a_t, the last action applied (clipped)
    last_action: jax.Array  # [J] a_{t−1}
    joint_vel: jax.Array  # [J] q̇ at the last step (for dof_acc)
    foot_pos: jax.Array  # [4, 3] world foot positions at the last step (for foot velocities)
    foot_contact: jax.Array  # [4] bool
    # [4] s, each foot's air time (legged_gym's feet_air_time term; stays 0 while that term is off)
    feet_air_time: jax.Array
    # the outcome of the step (OUTCOME_FIELDS): after an auto-reset they still describe the
    # step that ended the episode
    reward: jax.Array  # []
    terminated: jax.Array  # [] bool, the episode that just ended hit a terminal state
    truncated: jax.Array  # [] bool, ... was cut by the time limit
    final_critic_obs: jax.Array  # [critic_obs_size] last privileged obs of the ended episode
    done_return: jax.Array  # [] return of the episode that ended on this step (else 0)
    done_length: jax.Array  # [] its length
    diverged: jax.Array  # [] bool, the physics diverged (non-finite or beyond `divergence_qvel`); reset
    period_end: PeriodEnd
    power: jax.Array  # [] W, mean mechanical power Σ|τ||q̇| over the last control step
    torques: jax.Array  # [J] N·m applied on the last substep
    # name → [] each active reward term on this step, as it enters the reward
    # (`rewards.compute_reward`): a positive term as dt · s_k f_k (its share of the reward);
    # an auxiliary term as s_k f_k, the exponent's summand, *not* times dt, under the paper's
    # multiplicative composition, and as dt · s_k f_k under the additive one; "aux" their sum.
    # The keys are fixed by the config: reset and step give the same ones
    reward_terms: dict
    key: jax.Array
    # the terrain tile of the episode; None on "flat" (no leaves: the flat state is unchanged)
    terrain: TerrainState | None = None

    @property
    def step(self) -> jax.Array:
        """[] int, control steps into the current episode (`episode.step`)."""
        return self.episode.step


# The EnvState fields that describe a step rather than the env's state: an auto-reset keeps
# them from the step that ended the episode (`auto_reset`).
OUTCOME_FIELDS = ("reward", "terminated", "truncated", "final_critic_obs", "done_return", "done_length",
                  "diverged", "period_end", "power", "torques", "reward_terms")


def auto_reset(done: jax.Array, running: EnvState, fresh: EnvState) -> EnvState:
    """The state after a step: `running` (the step's result) if the episode goes on, else
    `fresh` (the first state of the next episode) carrying `running`'s OUTCOME_FIELDS.

    Args:
      done: [] bool, the episode ended on this step (terminated or truncated).
    """
    fresh = fresh.replace(**{f: getattr(running, f) for f in OUTCOME_FIELDS})
    return jax.tree.map(lambda a, b: jnp.where(done, a, b), fresh, running)


class Env:
    """A legged robot on flat ground or a terrain map with the paper's reward. Holds constants only.

    Attributes:
      config: the EnvConfig.
      scene: the `egait.scene.Scene` it is built from (robot, models, layout, template, ground).
      robot: the Robot description.
      obs_spec: the policy observation layout (egait.obs).
      mj_model: the C MuJoCo model (`egait.scene.load_model`); mjx_model: its MJX copy.
      layout: the `egait.layout.EnvLayout` (joint, body and geom indices, joint constants).
      nominal: the model's own values of the randomized terms (`egait.randomization.nominal`).
      terrain_map: the `egait.terrain.TerrainMap` of the terrain (None on "flat");
        terrain_config: its TerrainConfig; ground: the `egait.ground.Ground` (the plane on "flat").
      obs_size, critic_obs_size, action_size.
    """

    def __init__(self, config: EnvConfig = EnvConfig()):
        self.config = config
        # the constants come from one value made below the env, `scene.build`: the config's
        # robot, model, layout, template and ground; the env adds what the config reads of them
        self.scene = s = scene.build(config)
        self.robot: Robot = s.robot
        self.mj_model, self.mjx_model, self.layout, self.nominal = s.mj_model, s.mjx_model, s.layout, s.nominal
        self.terrain_map, self.terrain_config, self.ground = s.terrain_map, s.terrain_config, s.ground
        self._template, self._upright_feet, self._actuator_net = s.template, s.upright_feet, s.actuator_net
        # what the config reads of the scene: observation layouts, randomized terms, reward terms
        # (the config's own extension modules' among them)
        self.obs_spec = policy_obs_spec(config)
        self.critic_spec = critic_obs_spec(config)
        self._randomized = randomized_terms(config.randomization)
        self._critic_terms = critic_terms(config)
        self.reward_registry = rewards.registry(config.extensions)
        self.observation_extensions = tuple(ext.load(config.extensions).observation_terms.values())

        self.obs_size = self.obs_spec.size
        self.critic_obs_size = self.critic_spec.step_size
        self.action_size = self.robot.num_joints
        self._check_term_shapes()

    def _check_term_shapes(self) -> None:
        """Refuses an observation or reward term of the wrong shape here, at construction, with
        one line naming the term: the observations and the reward are traced once on abstract
        values of one env (nothing runs; `ObsSpec.step`, `rewards.check_shapes`)."""
        nj = self.robot.num_joints
        key = jax.ShapeDtypeStruct((2,), jnp.uint32)
        dr = jax.eval_shape(lambda k: rand.sample(self.config.randomization, self.nominal, k), key)
        zeros = jax.ShapeDtypeStruct((nj,), jnp.float32)
        jax.eval_shape(self._observe, self._template, jax.ShapeDtypeStruct((3,), jnp.float32), zeros, zeros, dr,
                       jax.ShapeDtypeStruct((len(self.layout.feet),), bool), key)
        rewards.check_shapes(self.config.reward, nj, len(self.layout.feet), self.config.control_dt,
                             self.reward_registry)

    # -----------------------------------------------------------------------------------------
    # parameters

    def default_params(self, alpha: float | None = None, config: EnvConfig | None = None) -> EnvParams:
        """EnvParams from the per-policy fields of `config` (default: the env's own), α_en
        replaced by `alpha` if given, and a fresh curriculum."""
        c = self.config if config is None else config
        a = c.reward.alpha if alpha is None else alpha
        return EnvParams(alpha=jnp.asarray(a, jnp.float32), curriculum=cur.init(self.config.command),
                         reset_joint_scale=jnp.asarray(c.reset_joint_scale, jnp.float32),
                         reset_joint_noise=jnp.asarray(c.reset_joint_noise, jnp.float32),
                         friction_rule=jnp.asarray(rand.friction_rule(c.randomization)),
                         torque_limits=jnp.asarray(act.torque_limits(self.robot.torque_limits, c.torque_clip)),
                         full_period_steps=jnp.asarray(cur.full_period_steps(c.command, c.episode_steps,
                                                                             c.resample_steps), jnp.int32))

    # -----------------------------------------------------------------------------------------
    # reset

    def privileged(self, state: EnvState, terms: tuple[str, ...]) -> jax.Array:
        """The episode's randomized `terms` (names of PRIVILEGED_TERMS), each scaled to [−1, 1]
        over its randomization range: what the estimator learns to recover. [len(terms)]."""
        missing = [t for t in terms if t not in self._randomized]
        if missing:
            raise ValueError(f"Env.privileged: {missing} are not randomized by this env's config "
                             f"(randomized: {list(self._randomized)})")
        return rand.scaled(state.randomization, self.config.randomization, terms)

    def reset_pose(self, params: EnvParams, key: jax.Array) -> tuple[jax.Array, jax.Array]:
        """A random initial configuration: joints at q₀ · U(reset_joint_scale) +
        U(±reset_joint_noise), clipped to the joint range; the trunk upright at the init
        height, lifted by however much the sampled legs reach lower than the default legs,
        so that every foot starts at least as clear of the floor as in the default pose.

        Returns:
          (qpos [nq], world foot positions [4, 3] in that configuration).
        """
        k_scale, k_noise = jax.random.split(key)
        nj = self.robot.num_joints
        lo, hi = params.reset_joint_scale[0], params.reset_joint_scale[1]
        scale = lo + (hi - lo) * jax.random.uniform(k_scale, (nj,))
        noise = params.reset_joint_noise * jax.random.uniform(k_noise, (nj,), minval=-1.0, maxval=1.0)
        lay = self.layout
        q = jnp.clip(jnp.asarray(lay.default_pose) * scale + noise, lay.joint_lower, lay.joint_upper)
        qpos = jnp.asarray(lay.qpos0).at[lay.qpos_idx].set(q)
        feet = self._upright_feet(qpos)
        lift = jnp.maximum(0.0, jnp.min(jnp.asarray(lay.default_foot_pos[:, 2])) - jnp.min(feet[:, 2]))
        return qpos.at[2].add(lift), feet.at[:, 2].add(lift)

    def reset(self, params: EnvParams, key: jax.Array) -> EnvState:
        """First state of an episode: a random pose (`reset_pose`), a small random planar
        trunk velocity, a fresh randomization sample and command. On a terrain map, the env's
        first tile too: its level from `terrain.initial_levels` (0 … max_init_terrain_level),
        its column uniform over the columns (kept for all later episodes, `_next_tile`).

        Args:
          params: EnvParams (the curriculum is read for the command, the reset ranges for
            the pose).
          key: PRNG key.
        """
        return self._reset(params, key, None if self.ground.is_plane else self._first_tile(key))

    def reset_on_tile(self, params: EnvParams, key: jax.Array, level: int, col: int) -> EnvState:
        """`reset` on a chosen tile of the terrain map (row `level`, column `col`), as an
        evaluation starts every policy: the tile's spawn point ± 1 m, as in training. The
        terrain curriculum moves the env on from there when its episode ends."""
        if self.ground.is_plane:
            raise ValueError(f"Env.reset_on_tile: terrain {self.config.terrain!r} has no tiles")
        tc = self.terrain_config
        if not (0 <= level < tc.num_rows and 0 <= col < tc.num_cols):
            raise ValueError(f"Env.reset_on_tile: (level, col) must lie in [0, {tc.num_rows}) × [0, {tc.num_cols}), "
                             f"got ({level}, {col})")
        return self._reset(params, key, self._tile(jnp.asarray(level), jnp.asarray(col)))

    def _reset(self, params: EnvParams, key: jax.Array, tile: TerrainState | None = None) -> EnvState:
        """`reset` on terrain tile `tile` (None on "flat")."""
        k_q, k_v, k_dr, k_cmd, k_noise, k_next = jax.random.split(key, 6)
        nj = self.robot.num_joints
        qpos, foot_pos = self.reset_pose(params, k_q)
        if tile is not None:
            qpos, foot_pos = self._place_on_tile(qpos, foot_pos, tile, jax.random.fold_in(key, 1))
        qvel = jnp.zeros(self.mj_model.nv).at[:2].set(jax.random.uniform(k_v, (2,), minval=-0.5, maxval=0.5))
        data = self._template.replace(qpos=qpos, qvel=qvel, ctrl=jnp.zeros(self.mj_model.nu))
        dr = rand.sample(self.config.randomization, self.nominal, k_dr)
        command, cbin = cur.sample(params.curriculum, k_cmd, self.config.command)
        zeros = jnp.zeros(nj)
        foot_contact = jnp.zeros(4, bool)
        noisy, critic = self._observe(data, command, zeros, zeros, dr, foot_contact, k_noise)
        zero = jnp.zeros(())
        period, no_period_end = cur.first_period(cbin)
        return EnvState(
            data=data, randomization=dr, actuator_history=act.init_history(jnp, nj, actuator=self.config.actuator),
            obs_history=self.obs_spec.init_history(jnp, noisy), critic_obs=critic,
            command=command, period=period,
            episode=EpisodeStats(step=jnp.zeros((), jnp.int32), return_sum=zero),
            action=zeros, last_action=zeros, joint_vel=zeros, foot_pos=foot_pos, foot_contact=foot_contact,
            feet_air_time=jnp.zeros(4),
            reward=zero, terminated=jnp.zeros((), bool), truncated=jnp.zeros((), bool), final_critic_obs=critic,
            done_return=zero, done_length=jnp.zeros((), jnp.int32), diverged=jnp.zeros((), bool),
            period_end=no_period_end, power=zero, torques=zeros,
            reward_terms={n: jnp.zeros(()) for n in rewards.term_names(self.config.reward, self.reward_registry)},
            key=k_next,
            terrain=tile)

    # -----------------------------------------------------------------------------------------
    # observations

    def _joint_state(self, data) -> tuple[jax.Array, jax.Array]:
        return data.qpos[self.layout.qpos_idx], data.qvel[self.layout.qvel_idx]

    def _base(self, data) -> tuple[jax.Array, jax.Array, jax.Array]:
        """(trunk-frame linear velocity, trunk-frame angular velocity, projected gravity)."""
        rot = data.xmat[self.layout.trunk]
        lin = rot.T @ data.qvel[:3]
        ang = data.qvel[3:6]  # free-joint angular velocity is already in the body frame
        return lin, ang, -rot[2, :]

    def _observe(self, data, command, action, last_action, dr: Randomization, foot_contact,
                 key) -> tuple[jax.Array, jax.Array]:
        """(policy step observation with noise [step_obs], critic observation [critic_obs_size])."""
        q, qd = self._joint_state(data)
        lin, ang, _ = self._base(data)
        # every signal an observation set or the critic may read; each spec takes its own terms
        signals = dict(gravity=projected_gravity(jnp, data.qpos[3:7]), command=command,
                       joint_pos=q - self.layout.default_pose, joint_vel=qd, action=action, last_action=last_action,
                       base_lin_vel=lin, base_ang_vel=ang, trunk_height=self._trunk_height(data),
                       foot_contact=foot_contact,
                       **rand.critic_signals(dr, self.config.randomization, self._critic_terms))
        for t in self.observation_extensions:
            if t.name in signals:
                raise ValueError(f"observation term {t.name!r} of EnvConfig.extensions ({self.config.extensions}) is "
                                 "the name of a built-in signal; give it another")
            signals[t.name] = t.fn(self, data)
        clean = self.obs_spec.step(jnp, **{n: signals[n] for n in self.obs_spec.names})
        critic = self.critic_spec.step(jnp, **{n: signals[n] for n in self.critic_spec.names})
        if not self.config.noise.enabled:
            return clean, critic
        spec = self.obs_spec.with_noise(self.config.noise.by_term())
        half = spec.noise_vector(jnp)
        noisy = spec.clip_values(jnp, clean + jax.random.uniform(key, clean.shape, minval=-1.0, maxval=1.0) * half)
        return noisy, critic

    # -----------------------------------------------------------------------------------------
    # physics

    def joint_targets(self, actions: jax.Array) -> jax.Array:
        """PD joint targets of raw actions [..., J]: q* = q₀ + scale · clip(a, ±action_clip),
        rad (`egait.actuator.joint_targets`)."""
        lay = self.layout
        return act.joint_targets(jnp, actions, lay.default_pose, lay.action_scale, self.config.action_clip)

    def motor_torque(self, target, q, qd, dr: Randomization, history, torque_limits=None
                     ) -> tuple[jax.Array, jax.Array]:
        """The torque the actuator model applies on one physics substep (`egait.actuator`).

        Args:
          target: q* [J] rad; q [J] rad, qd [J] rad/s: the joint state; dr: the episode's
          randomization (gain factors, motor offset and strength); history: the actuator's
          history, `egait.actuator.history_shape` (unused by "pd"); torque_limits: τ_max [J]
          N·m (EnvParams.torque_limits; default the config's, `EnvConfig.torque_clip`).
        Returns:
          (τ [J] N·m, clipped to the torque limits; the history for the next substep).
        """
        if self._actuator_net is None:
            kp, kd = self.robot.kp * dr.kp_factor, self.robot.kd * dr.kd_factor
            raw = act.pd_torque(jnp, target, q, qd, kp, kd, dr.motor_offset)
        else:
            raw, history = act.network_step(jnp, self._actuator_net, history, target, q, qd, dr.motor_offset)
        if torque_limits is None:
            torque_limits = act.torque_limits(self.robot.torque_limits, self.config.torque_clip)
        return act.applied_torque(jnp, raw, dr.motor_strength, jnp.asarray(torque_limits)), history

    def _physics(self, model, data, targets: jax.Array, dr: Randomization, history: jax.Array, torque_limits):
        """Runs `decimation` substeps. `targets` [3, J] = (q*_t, q*_{t−1}, q*_{t−2});
        `history` the actuator's history, `egait.actuator.history_shape` (unused by "pd");
        `torque_limits` τ_max [J] N·m.

        With a lag of L substeps, substep k applies the target from ⌈(L − k)/decimation⌉
        control steps ago (L ≤ 6 reaches back at most two steps for decimation 4).

        Returns:
          (data, τ of the last substep [J], mean Σ|τ q̇| over the substeps [], history).
        """
        dec = self.config.decimation

        def substep(carry, k):
            d, hist = carry
            back = jnp.clip((dr.lag - k + dec - 1) // dec, 0, 2)
            q, qd = self._joint_state(d)
            tau, hist = self.motor_torque(targets[back], q, qd, dr, hist, torque_limits)
            d = mjx.step(model, d.replace(ctrl=tau))
            return (d, hist), (tau, act.mechanical_power(jnp, tau, qd))

        (data, history), (taus, powers) = jax.lax.scan(substep, (data, history), jnp.arange(dec))
        return data, taus[-1], jnp.mean(powers), history

    def _contacts(self, data, last_foot_pos) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
        """(foot contact [4] bool, world foot velocities [4, 3] m/s since the last step,
        number of thigh / calf bodies touching the ground [] int, each foot's clearance above
        the ground [4] m)."""
        cfg = self.config
        foot_pos = data.geom_xpos[self.layout.feet]
        clearance = gnd.foot_clearance(jnp, self.ground, foot_pos, self.layout.foot_radius)
        foot_contact = clearance < cfg.contact_margin
        foot_vel = (foot_pos - last_foot_pos) / cfg.control_dt
        low = self._lowest_clearance(self.layout.coll_geoms, data)
        touching = jax.ops.segment_max((low < cfg.contact_margin).astype(jnp.int32), self.layout.coll_owner,
                                       num_segments=self.layout.num_coll_bodies)
        return foot_contact, foot_vel, jnp.sum(touching), clearance

    def terminal(self, data) -> jax.Array:
        """Training's definition of a fall, which ends the episode: the trunk or a hip touches
        the ground, or the trunk is lower than `min_trunk_height`. [] bool.

        The earliest sign of a fall, read from the collision geometry, so that a policy is
        never trained on the states after one. (Evaluation in C MuJoCo judges a fall from the
        trunk pose: `egait.metrics.fell_by_pose`.)
        """
        cfg = self.config
        low = self._lowest_clearance(self.layout.term_geoms, data)
        return jnp.any(low < cfg.contact_margin) | (self._trunk_height(data)[0] < cfg.min_trunk_height)

    def _healthy(self, data, reward) -> jax.Array:
        """[] bool, the physics has not diverged.

        A diverging simulation stays finite for a step or two before it turns NaN, with
        velocities of 1e6 and more: catch it there, or its observations poison the running
        normalizer (one such sample sets a std of 1e9 that never comes down).
        """
        return (jnp.all(jnp.isfinite(data.qpos)) & jnp.all(jnp.abs(data.qvel) < self.config.divergence_qvel)
                & jnp.isfinite(reward))

    # -----------------------------------------------------------------------------------------
    # the ground: the floor plane z = 0 on "flat", else the terrain map's surface

    def ground_height(self, xy: jax.Array) -> jax.Array:
        """Ground height [...] m under world points xy [..., 2] m (`egait.ground.height`)."""
        return gnd.height(jnp, self.ground, xy)

    def _trunk_height(self, data) -> jax.Array:
        """[1] m, the trunk's height above the ground below it (its world z on "flat")."""
        return gnd.height_above(jnp, self.ground, data.qpos[:3])[None]

    def _lowest_clearance(self, g: np.ndarray, data) -> jax.Array:
        """[n] m, how far the lowest point of each collision primitive `g` is above the ground."""
        return gnd.primitive_clearance(jnp, self.ground, self.mj_model.geom_type[g], self.mj_model.geom_size[g],
                                       data.geom_xpos[g], data.geom_xmat[g])

    def _tile(self, level: jax.Array, col: jax.Array) -> TerrainState:
        level, col = level.astype(jnp.int32), col.astype(jnp.int32)
        return TerrainState(level=level, col=col, origin=self.ground.spawn_points[level, col])

    def _first_tile(self, key: jax.Array) -> TerrainState:
        """An env's first tile: level from `terrain.initial_levels`, column uniform."""
        tc = self.terrain_config
        k_level, k_col = jax.random.split(jax.random.fold_in(key, 2))
        level = terr.initial_levels(jnp, jax.random.uniform(k_level), min(tc.max_init_terrain_level, tc.num_rows - 1))
        return self._tile(level, jax.random.randint(k_col, (), 0, tc.num_cols))

    def _next_tile(self, tile: TerrainState, data, command: jax.Array, key: jax.Array) -> TerrainState:
        """The tile of the next episode, by legged_gym's terrain curriculum
        (`terrain.update_levels`): up a level when the ended episode took the base farther
        than half a tile from the tile's spawn point, down when less than half of
        |command (v_x, v_y)| · episode length; past the last row, a random level. Same column."""
        cfg, tc = self.config, self.terrain_config
        distance = jnp.linalg.norm(data.qpos[:2] - tile.origin[:2])
        random_level = jax.random.randint(jax.random.fold_in(key, 3), (), 0, tc.num_rows)
        level = terr.update_levels(jnp, tile.level, distance, command[:2], cfg.episode_steps * cfg.control_dt,
                                   tc.terrain_length, tc.num_rows, random_level)
        return self._tile(level, tile.col)

    def _place_on_tile(self, qpos: jax.Array, foot_pos: jax.Array, tile: TerrainState,
                       key: jax.Array) -> tuple[jax.Array, jax.Array]:
        """A `reset_pose` configuration (qpos [nq], feet [4, 3], on the plane z = 0) moved to
        the tile's spawn point plus legged_gym's random ±1 m in x and y, and up just so far
        that no foot is closer to the ground below it than the lowest foot was to the plane:
        `reset_pose`'s lift, relative to the terrain."""
        xy = tile.origin[:2] + jax.random.uniform(key, (2,), minval=-1.0, maxval=1.0)
        shift = gnd.spawn_shift(jnp, self.ground, foot_pos, xy)
        return qpos.at[:3].add(shift), foot_pos + shift

    # -----------------------------------------------------------------------------------------
    # step

    def step(self, params: EnvParams, state: EnvState, action: jax.Array) -> EnvState:
        """One control step (50 Hz) of one env, with auto-reset.

        Args:
          params: EnvParams (α_en, curriculum).
          state: the current EnvState.
          action: [J] raw policy action (clipped here to ±action_clip).
        Returns:
          the next EnvState; if the episode ended, the first state of the next one, with
          its OUTCOME_FIELDS (terminated / truncated / final_critic_obs / done_return ...)
          describing the ended one.
        """
        cfg = self.config
        _, k_noise, k_cmd, k_reset, k_next = jax.random.split(state.key, 5)

        # physics: q*_t, q*_{t−1}, q*_{t−2} for the actuator's lag
        action = jnp.clip(action, -cfg.action_clip, cfg.action_clip)
        targets = self.joint_targets(jnp.stack([action, state.action, state.last_action]))
        dr = state.randomization
        lay = self.layout
        model = rand.randomized_model(self.mjx_model, dr, cfg.randomization, lay, params.friction_rule)
        model = model.tree_replace({"actuator_ctrlrange": act.ctrl_range(jnp, params.torque_limits)})
        data, tau, power, act_hist = self._physics(model, state.data, targets, dr, state.actuator_history,
                                                   params.torque_limits)

        # reward
        q, qd = self._joint_state(data)
        lin, ang, gravity = self._base(data)
        foot_contact, foot_vel, collisions, clearance = self._contacts(data, state.foot_pos)
        foot_pos = data.geom_xpos[lay.feet]
        # legged_gym's per-foot air time, carried only while its reward term is on
        air_time = (rewards.next_feet_air_time(state.feet_air_time, foot_contact, state.foot_contact, cfg.control_dt)
                    if cfg.reward.feet_air_time != 0.0 else state.feet_air_time)
        inputs = rewards.RewardInputs(
            command=state.command, base_pos=data.qpos[:3], base_quat=data.qpos[3:7],
            base_height=self._trunk_height(data)[0], base_lin_vel=lin, base_ang_vel=ang, projected_gravity=gravity,
            joint_pos=q, joint_vel=qd, last_joint_vel=state.joint_vel, torques=tau, action=action,
            last_action=state.action, last_last_action=state.last_action,
            joint_action_scale=jnp.asarray(lay.action_scale),
            joint_lower=jnp.asarray(lay.joint_lower), joint_upper=jnp.asarray(lay.joint_upper), step=state.episode.step,
            collisions=collisions, foot_contact=foot_contact, last_foot_contact=state.foot_contact,
            foot_vel_xy=foot_vel[:, :2], foot_pos=foot_pos, foot_height=clearance, feet_air_time=state.feet_air_time,
            dt=cfg.control_dt)
        reward, terms = rewards.compute_reward(inputs, cfg.reward, params.alpha, self.reward_registry)
        f_lin = rewards.tracking_lin_vel(inputs, cfg.reward)
        f_ang = rewards.tracking_ang_vel(inputs, cfg.reward)

        # termination; a diverged step reports zeros and resets
        healthy = self._healthy(data, reward)
        terminated = self.terminal(data) | ~healthy
        step = state.episode.step + 1
        truncated = (step >= cfg.episode_steps) & ~terminated
        done = terminated | truncated
        reward = jnp.where(healthy, reward, 0.0)
        terms = jax.tree.map(lambda v: jnp.where(healthy, v, 0.0), terms)
        tau, power, f_lin, f_ang = (jnp.where(healthy, v, 0.0) for v in (tau, power, f_lin, f_ang))

        # the command period (curriculum) and the next command
        command, period, period_end = cur.next_command(params.curriculum, state.command, state.period, f_lin, f_ang,
                                                       step, done, cfg.resample_steps, k_cmd, cfg.command,
                                                       params.full_period_steps)

        # observations and the episode
        noisy, critic = self._observe(data, command, action, state.action, dr, foot_contact, k_noise)
        ep_return = state.episode.return_sum + reward
        running = EnvState(
            data=data, randomization=dr, actuator_history=jnp.where(healthy, act_hist, 0.0),
            obs_history=self.obs_spec.push(jnp, state.obs_history, noisy), critic_obs=critic,
            command=command, period=period, episode=EpisodeStats(step=step, return_sum=ep_return),
            action=action, last_action=state.action, joint_vel=qd, foot_pos=foot_pos,
            foot_contact=foot_contact, feet_air_time=air_time,
            reward=reward, terminated=terminated, truncated=truncated,
            final_critic_obs=jnp.where(healthy, critic, 0.0), done_return=jnp.where(done, ep_return, 0.0),
            done_length=jnp.where(done, step, 0), diverged=~healthy, period_end=period_end, power=power,
            torques=tau, reward_terms=terms, key=k_next, terrain=state.terrain)
        if self.ground.is_plane:
            return auto_reset(done, running, self.reset(params, k_reset))
        # legged_gym's terrain curriculum moves the env's level as its episode ends
        return auto_reset(done, running, self._reset(params, k_reset,
                                                     self._next_tile(state.terrain, data, state.command, k_reset)))

    # -----------------------------------------------------------------------------------------
    # the interface the PPO loop uses (see egait.ppo.rollout)

    def observation(self, state: EnvState) -> jax.Array:
        """Policy input of one env: the flattened history, [obs_size]."""
        return self.obs_spec.flatten(state.obs_history)

    def update_params(self, params: EnvParams, states: EnvState) -> EnvParams:
        """After a batched step: grow the curriculum from envs that ended a command period."""
        e = states.period_end
        c = cur.update(params.curriculum, e.bin, e.ended, e.mean_lin, e.mean_ang, self.config.command)
        return params.replace(curriculum=c)

    def metrics(self, states: EnvState) -> dict:
        """Per-step scalars of a batched state, for logging."""
        m = {f"reward/{k}": jnp.mean(v) for k, v in states.reward_terms.items()}
        m["env/diverged_resets"] = jnp.sum(states.diverged)
        m["env/power_W"] = jnp.mean(states.power)
        m["env/cmd_vx_abs"] = jnp.mean(jnp.abs(states.command[:, 0]))
        if states.terrain is not None:
            m["terrain/level"] = jnp.mean(states.terrain.level.astype(jnp.float32))
        return m

    def base_velocity(self, state: EnvState) -> tuple[jax.Array, jax.Array, jax.Array]:
        """(trunk-frame linear velocity m/s [3], angular velocity rad/s [3], projected gravity [3])."""
        return self._base(state.data)

    def params_metrics(self, params: EnvParams) -> dict:
        """Scalars describing the params (the curriculum's reach)."""
        return cur.extent(params.curriculum, self.config.command)


def make_env(config: EnvConfig | None = None, **overrides: Any) -> Env:
    """Builds the env of a config (or of EnvConfig(**overrides)): the env class its extension
    modules name (`egait.extensions`, a module's ENV), else `Env`."""
    if config is None:
        config = EnvConfig(**overrides)
    return (ext.load(config.extensions).env or Env)(config)
