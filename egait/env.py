"""The batched, jittable legged-robot environment on MuJoCo MJX.

`Env(config)` loads the robot's MJCF once and holds constants (the MJX model, indices);
`reset(params, key)` and `step(params, state, action)` are pure functions of one env — `vmap`
them over a batch. `step` auto-resets: when an episode ends, the returned state is already
the first state of the next episode, with `terminated` / `truncated` describing the episode
that just ended and `final_critic_obs` its last privileged observation (for bootstrapping
at time-outs).

Physics (the paper's setup): control at 1 / (sim_dt · decimation) = 50 Hz. The action is
clipped to ±action_clip, targets are q* = q₀ + scale · a, and on every substep the actuator
model (`egait.actuator`: the explicit PD law τ = clip(s · (Kp (q* − q) − Kd q̇), ±τ_max), or
the learned Go1 actuator network with its per-substep history) computes the torque (s:
per-episode motor strength), which the model's motor actuators apply: the energy term sees
the torques that were really applied. Joint damping, friction loss and armature are the
model's passive joint dynamics (randomized per episode where configured); friction loss is
MuJoCo's Coulomb constraint, whose solver rows are only built when it is randomized.

Ground contact: only the feet collide physically (4 sphere–plane pairs, cheap in MJX). Trunk,
hip, thigh and calf contact with the flat floor are detected geometrically from each collision
primitive's lowest point (exact for spheres, capsules, boxes and cylinders on a plane, no
extra solver rows): trunk or hip contact terminates the episode, thigh/calf contacts are
counted for the collision penalty.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct
from mujoco import mjx

from egait import actuator as act
from egait import curriculum as cur
from egait import rewards
from egait.config import PRIVILEGED_TERMS, EnvConfig, RandomizationConfig
from egait.obs import ObsSpec
from egait.robots import Robot, get_robot

CRITIC_OBS_EXTRA = 3 + 3 + 1 + 1 + 1 + 1 + 4  # lin vel, ang vel, height, friction, mass, strength, contacts
# randomized joint and contact terms the critic also reads, scaled to [−1, 1], where the
# config randomizes them (`critic_terms`)
_CRITIC_RANDOMIZED = PRIVILEGED_TERMS[PRIVILEGED_TERMS.index("kp_factor"):]
# friction loss is given to MJX as a constraint only where the model has it: a model without
# it gets this much (N·m) on every joint when it is randomized, so the solver rows exist
_FRICTIONLOSS_FLOOR = 1e-6


def randomized_terms(rc: RandomizationConfig) -> tuple[str, ...]:
    """The PRIVILEGED_TERMS that `rc` randomizes (a range with low < high), in that order."""
    def varies(t):
        r = getattr(rc, t)
        return rc.enabled and r is not None and r[0] < r[1]

    return tuple(t for t in PRIVILEGED_TERMS if varies(t))


def critic_terms(config: EnvConfig) -> tuple[str, ...]:
    """The randomized joint / contact terms appended to the critic observation."""
    return tuple(t for t in randomized_terms(config.randomization) if t in _CRITIC_RANDOMIZED)


def critic_obs_size(config: EnvConfig, step_obs_size: int) -> int:
    """Size of the privileged (critic) observation of an env with this config."""
    return step_obs_size + CRITIC_OBS_EXTRA + len(critic_terms(config))


@struct.dataclass
class EnvParams:
    """Traced parameters of the environment: vary them inside one program (vmap over α).

    alpha_energy: [] the energy weight α_en.
    curriculum: the command curriculum shared by all envs of one policy.
    reset_joint_scale: [2] reset joint angles are q₀ · U(scale[0], scale[1]) ...
    reset_joint_noise: [] ... + U(±noise) rad (EnvConfig's fields of the same names).
    """

    alpha_energy: jax.Array
    curriculum: cur.CurriculumState
    reset_joint_scale: jax.Array
    reset_joint_noise: jax.Array


@struct.dataclass
class Randomization:
    """One episode's domain randomization sample."""

    friction: jax.Array  # [] foot–ground sliding friction
    added_mass: jax.Array  # [] kg on the trunk
    motor_strength: jax.Array  # [] multiplies the actuator torque
    gravity: jax.Array  # [3] m/s²
    restitution: jax.Array  # []
    lag: jax.Array  # [] int, substeps
    motor_offset: jax.Array  # [J] rad, added to each joint's position error
    kp_factor: jax.Array  # [] on Kp ("pd" actuator)
    kd_factor: jax.Array  # [] on Kd ("pd" actuator)
    # the model's joint and foot-contact parameters for this episode (each [], the model's own
    # value where the config does not randomize it: then it is not written into the model)
    joint_damping: jax.Array  # N·m·s/rad
    joint_friction: jax.Array  # N·m
    joint_armature: jax.Array  # kg·m²
    foot_solref_timeconst: jax.Array  # s
    foot_solref_dampratio: jax.Array
    foot_solimp_dmin: jax.Array
    foot_solimp_dmax: jax.Array
    foot_solimp_width: jax.Array  # m


@struct.dataclass
class EnvState:
    """The state of one env after a step (or a reset)."""

    data: mjx.Data
    obs_history: jax.Array  # [H, step_obs] policy input = flatten(obs_history)
    critic_obs: jax.Array  # [critic_obs_size]
    reward: jax.Array  # []
    terminated: jax.Array  # [] bool, the episode that just ended hit a terminal state
    truncated: jax.Array  # [] bool, ... was cut by the time limit
    final_critic_obs: jax.Array  # [critic_obs_size] last privileged obs of the ended episode
    step: jax.Array  # [] int, control steps into the current episode
    command: jax.Array  # [3]
    command_bin: jax.Array  # [] int
    action: jax.Array  # [J] a_t, the last action applied (clipped)
    last_action: jax.Array  # [J] a_{t−1}
    joint_vel: jax.Array  # [J] q̇ at the last step (for dof_acc)
    foot_pos: jax.Array  # [4, 3] world foot positions at the last step (for foot velocities)
    foot_contact: jax.Array  # [4] bool
    power: jax.Array  # [] W, mean mechanical power Σ|τ||q̇| over the last control step
    torques: jax.Array  # [J] N·m applied on the last substep
    actuator_history: jax.Array  # [4, J] the actuator network's history (egait.actuator); zeros for "pd"
    randomization: Randomization
    period_lin: jax.Array  # [] Σ f_lin over the current command period
    period_ang: jax.Array  # [] Σ f_ang
    period_len: jax.Array  # [] steps in the current command period
    period_ended: jax.Array  # [] bool, a command period ended on this step (for the curriculum)
    period_mean_lin: jax.Array  # [] its mean f_lin
    period_mean_ang: jax.Array  # [] its mean f_ang
    period_bin: jax.Array  # [] its command bin
    episode_return: jax.Array  # [] running sum of rewards of the current episode
    episode_length: jax.Array  # [] int
    done_return: jax.Array  # [] return of the episode that ended on this step (else 0)
    done_length: jax.Array  # [] its length
    diverged: jax.Array  # [] bool, the physics diverged (non-finite or beyond `divergence_qvel`); reset
    reward_terms: dict  # name → [] scaled value of each reward term on this step
    key: jax.Array


def _geom_lowest_z(geom_type: np.ndarray, size: np.ndarray, xpos: jax.Array, xmat: jax.Array) -> jax.Array:
    """Lowest world z of sphere / capsule / box / cylinder primitives. [n]."""
    axes_z = xmat[:, 2, :]  # z components of each local axis, [n, 3]
    r, h = size[:, 0], size[:, 1]
    az = jnp.abs(axes_z[:, 2])
    sphere = xpos[:, 2] - r
    capsule = xpos[:, 2] - h * az - r
    box = xpos[:, 2] - jnp.sum(jnp.abs(axes_z) * size, axis=-1)
    cylinder = xpos[:, 2] - h * az - r * jnp.sqrt(jnp.clip(1.0 - az * az, 0.0, 1.0))
    t = geom_type
    return jnp.where(t == mujoco.mjtGeom.mjGEOM_SPHERE, sphere,
                     jnp.where(t == mujoco.mjtGeom.mjGEOM_CAPSULE, capsule,
                               jnp.where(t == mujoco.mjtGeom.mjGEOM_BOX, box, cylinder)))


class Env:
    """A legged robot on flat ground with the paper's reward. Holds constants only.

    Attributes:
      config: the EnvConfig.
      robot: the Robot description.
      obs_spec: the policy observation layout (egait.obs).
      mj_model: the C MuJoCo model; mjx_model: its MJX copy.
      obs_size, critic_obs_size, action_size.
    """

    def __init__(self, config: EnvConfig = EnvConfig()):
        self.config = config
        self.robot: Robot = get_robot(config.robot)
        self.obs_spec = ObsSpec.for_joints(self.robot.num_joints, config.history_len)
        m = mujoco.MjModel.from_xml_path(self.robot.mjcf_path)
        m.opt.timestep = config.sim_dt
        r = self.robot
        nj = r.num_joints
        if m.nu != nj:
            raise ValueError(f"{r.mjcf} has {m.nu} actuators, robot {r.name} describes {nj} joints")
        act_joints = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, m.actuator_trnid[i, 0]) for i in range(m.nu)]
        if tuple(act_joints) != r.joint_names:
            raise ValueError(f"actuator order {act_joints} differs from the robot's joint order {r.joint_names}")
        jids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in r.joint_names]
        self._qpos_idx = np.array([m.jnt_qposadr[j] for j in jids])
        self._qvel_idx = np.array([m.jnt_dofadr[j] for j in jids])
        if config.randomization.enabled and config.randomization.joint_friction is not None:
            m.dof_frictionloss[self._qvel_idx] = np.maximum(m.dof_frictionloss[self._qvel_idx], _FRICTIONLOSS_FLOOR)
        self.mj_model = m
        self.mjx_model = mjx.put_model(m)
        self._actuator_net = act.ActuatorNet.load() if config.actuator == "go1_net" else None
        self._randomized = randomized_terms(config.randomization)
        self._critic_terms = critic_terms(config)
        self._trunk = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, r.trunk_body)
        self._feet = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in r.foot_geoms])
        self._foot_radius = np.asarray(m.geom_size[self._feet, 0], np.float32)

        def geoms_of(bodies):
            ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in bodies]
            return np.array([g for g in range(m.ngeom) if m.geom_bodyid[g] in ids and g not in self._feet]), ids

        self._term_geoms, _ = geoms_of((r.trunk_body,) + r.hip_bodies)
        coll_geoms, coll_bodies = geoms_of(r.thigh_bodies + r.calf_bodies)
        self._coll_geoms = coll_geoms
        # which of the 8 thigh/calf bodies each checked geom belongs to
        self._coll_owner = np.array([coll_bodies.index(m.geom_bodyid[g]) for g in coll_geoms])
        self._num_coll_bodies = len(coll_bodies)
        self._default_pose = np.asarray(r.default_pose, np.float32)
        self._action_scale = np.asarray(r.joint_action_scale, np.float32)
        self._torque_limits = np.asarray(r.torque_limits, np.float32)
        self._lower = np.asarray(r.joint_lower, np.float32)
        self._upper = np.asarray(r.joint_upper, np.float32)
        self._nominal_friction = float(m.geom_friction[self._feet[0], 0])
        # the model's own values of the randomizable joint and contact parameters
        self._nominal = {
            "joint_damping": float(m.dof_damping[self._qvel_idx[0]]),
            "joint_friction": float(m.dof_frictionloss[self._qvel_idx[0]]),
            "joint_armature": float(m.dof_armature[self._qvel_idx[0]]),
            "foot_solref_timeconst": float(m.geom_solref[self._feet[0], 0]),
            "foot_solref_dampratio": float(m.geom_solref[self._feet[0], 1]),
            "foot_solimp_dmin": float(m.geom_solimp[self._feet[0], 0]),
            "foot_solimp_dmax": float(m.geom_solimp[self._feet[0], 1]),
            "foot_solimp_width": float(m.geom_solimp[self._feet[0], 2]),
        }

        qpos0 = np.array(m.qpos0)
        qpos0[2] = r.init_height
        qpos0[3:7] = (1.0, 0.0, 0.0, 0.0)
        qpos0[self._qpos_idx] = self._default_pose
        self._qpos0 = qpos0.astype(np.float32)
        # a forward-computed template: reset copies it and overwrites qpos/qvel, so no
        # mjx.forward runs at reset time (the next mjx.step recomputes kinematics anyway)
        d = mujoco.MjData(m)
        d.qpos[:] = qpos0
        mujoco.mj_forward(m, d)
        self._template = mjx.put_data(m, d)
        self._template_foot_pos = np.asarray(d.geom_xpos[self._feet], np.float32)

        self.obs_size = self.obs_spec.size
        self.critic_obs_size = critic_obs_size(config, self.obs_spec.step_size)
        self.action_size = nj

    # -----------------------------------------------------------------------------------------
    # parameters

    def default_params(self, alpha_energy: float | None = None, config: EnvConfig | None = None) -> EnvParams:
        """EnvParams from the per-policy fields of `config` (default: the env's own), α_en
        replaced by `alpha_energy` if given, and a fresh curriculum."""
        c = self.config if config is None else config
        a = c.reward.energy if alpha_energy is None else alpha_energy
        return EnvParams(alpha_energy=jnp.asarray(a, jnp.float32), curriculum=cur.init(self.config.command),
                         reset_joint_scale=jnp.asarray(c.reset_joint_scale, jnp.float32),
                         reset_joint_noise=jnp.asarray(c.reset_joint_noise, jnp.float32))

    # -----------------------------------------------------------------------------------------
    # reset

    def _sample_randomization(self, key: jax.Array) -> Randomization:
        rc = self.config.randomization
        nj = self.robot.num_joints
        nominal = {k: jnp.asarray(v, jnp.float32) for k, v in self._nominal.items()}
        if not rc.enabled:
            return Randomization(
                friction=jnp.asarray(self._nominal_friction, jnp.float32), added_mass=jnp.zeros(()),
                motor_strength=jnp.ones(()), gravity=jnp.asarray(self.mj_model.opt.gravity, jnp.float32),
                restitution=jnp.zeros(()), lag=jnp.zeros((), jnp.int32), motor_offset=jnp.zeros(nj),
                kp_factor=jnp.ones(()), kd_factor=jnp.ones(()), **nominal)
        # the first six keys as before the joint and contact terms existed (same samples for
        # the same seed); the new terms draw from a key of their own
        ks = iter(list(jax.random.split(key, 6)) + list(jax.random.split(jax.random.fold_in(key, 1), 12)))

        def u(lo_hi, shape=()):
            return jax.random.uniform(next(ks), shape, minval=lo_hi[0], maxval=lo_hi[1])

        return Randomization(
            friction=u(rc.friction),
            added_mass=u(rc.added_mass),
            motor_strength=u(rc.motor_strength),
            gravity=jnp.asarray(self.mj_model.opt.gravity, jnp.float32) + u(rc.gravity_offset, (3,)),
            restitution=u(rc.restitution),
            lag=jax.random.randint(next(ks), (), rc.action_lag[0], rc.action_lag[1] + 1),
            motor_offset=u(rc.motor_offset, (nj,)),
            kp_factor=u(rc.kp_factor),
            kd_factor=u(rc.kd_factor),
            **{k: (v if getattr(rc, k) is None else u(getattr(rc, k))) for k, v in nominal.items()},
        )

    def privileged(self, state: EnvState, terms: tuple[str, ...]) -> jax.Array:
        """The episode's randomized `terms` (names of PRIVILEGED_TERMS), each scaled to [−1, 1]
        over its randomization range: what the estimator learns to recover. [len(terms)]."""
        missing = [t for t in terms if t not in self._randomized]
        if missing:
            raise ValueError(f"Env.privileged: {missing} are not randomized by this env's config "
                             f"(randomized: {list(self._randomized)})")
        return _scaled_terms(state.randomization, self.config.randomization, terms)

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
        q = jnp.clip(jnp.asarray(self._default_pose) * scale + noise, self._lower, self._upper)
        qpos = jnp.asarray(self._qpos0).at[self._qpos_idx].set(q)
        feet = mjx.kinematics(self.mjx_model, self._template.replace(qpos=qpos)).geom_xpos[self._feet]
        lift = jnp.maximum(0.0, jnp.min(jnp.asarray(self._template_foot_pos[:, 2])) - jnp.min(feet[:, 2]))
        return qpos.at[2].add(lift), feet.at[:, 2].add(lift)

    def reset(self, params: EnvParams, key: jax.Array) -> EnvState:
        """First state of an episode: a random pose (`reset_pose`), a small random planar
        trunk velocity, a fresh randomization sample and command.

        Args:
          params: EnvParams (the curriculum is read for the command, the reset ranges for
            the pose).
          key: PRNG key.
        """
        k_q, k_v, k_dr, k_cmd, k_noise, k_next = jax.random.split(key, 6)
        nj = self.robot.num_joints
        qpos, foot_pos = self.reset_pose(params, k_q)
        qvel = jnp.zeros(self.mj_model.nv).at[:2].set(jax.random.uniform(k_v, (2,), minval=-0.5, maxval=0.5))
        data = self._template.replace(qpos=qpos, qvel=qvel, ctrl=jnp.zeros(self.mj_model.nu))
        dr = self._sample_randomization(k_dr)
        command, cbin = cur.sample(params.curriculum, k_cmd, self.config.command)
        zeros = jnp.zeros(nj)
        foot_contact = jnp.zeros(4, bool)
        clean, noisy = self._step_obs(data, command, zeros, zeros, k_noise)
        zero = jnp.zeros(())
        critic = self._critic_obs(data, clean, dr, foot_contact)
        return EnvState(
            data=data, obs_history=self.obs_spec.init_history(jnp, noisy), critic_obs=critic, reward=zero,
            terminated=jnp.zeros((), bool), truncated=jnp.zeros((), bool), final_critic_obs=critic,
            step=jnp.zeros((), jnp.int32), command=command, command_bin=cbin, action=zeros, last_action=zeros,
            joint_vel=zeros, foot_pos=foot_pos, foot_contact=foot_contact, power=zero,
            torques=zeros, actuator_history=act.init_history(jnp, nj), randomization=dr, period_lin=zero, period_ang=zero, period_len=zero,
            period_ended=jnp.zeros((), bool), period_mean_lin=zero, period_mean_ang=zero,
            period_bin=jnp.zeros((), jnp.int32), episode_return=zero, episode_length=jnp.zeros((), jnp.int32),
            done_return=zero, done_length=jnp.zeros((), jnp.int32), diverged=jnp.zeros((), bool),
            reward_terms=self._zero_terms(), key=k_next)

    def _zero_terms(self) -> dict:
        names = ["tracking_lin_vel", "tracking_ang_vel", "energy"]
        names += [n for n, s in self.config.reward.aux_scales if s != 0.0] + ["aux"]
        return {n: jnp.zeros(()) for n in names}

    # -----------------------------------------------------------------------------------------
    # observation pieces

    def _joint_state(self, data) -> tuple[jax.Array, jax.Array]:
        return data.qpos[self._qpos_idx], data.qvel[self._qvel_idx]

    def _base(self, data) -> tuple[jax.Array, jax.Array, jax.Array]:
        """(trunk-frame linear velocity, trunk-frame angular velocity, projected gravity)."""
        rot = data.xmat[self._trunk]
        lin = rot.T @ data.qvel[:3]
        ang = data.qvel[3:6]  # free-joint angular velocity is already in the body frame
        return lin, ang, -rot[2, :]

    def _step_obs(self, data, command, action, last_action, key) -> tuple[jax.Array, jax.Array]:
        """(clean, noisy) per-step observation, each [step_obs]."""
        q, qd = self._joint_state(data)
        gravity = _projected_gravity_from_quat(data.qpos[3:7])
        clean = self.obs_spec.step(jnp, gravity=gravity, command=command, joint_pos=q - self._default_pose,
                                   joint_vel=qd, action=action, last_action=last_action)
        if not self.config.noise.enabled:
            return clean, clean
        nc = self.config.noise
        spec = dataclasses.replace(self.obs_spec, terms=tuple(
            dataclasses.replace(t, noise={"gravity": nc.gravity, "joint_pos": nc.joint_pos,
                                          "joint_vel": nc.joint_vel}.get(t.name, 0.0))
            for t in self.obs_spec.terms))
        half = spec.noise_vector(jnp)
        noisy = spec.clip_values(jnp, clean + jax.random.uniform(key, clean.shape, minval=-1.0, maxval=1.0) * half)
        return clean, noisy

    def _critic_obs(self, data, clean_step, dr: Randomization, foot_contact) -> jax.Array:
        lin, ang, _ = self._base(data)
        extra = jnp.concatenate([
            lin * 2.0, ang * 0.25, data.qpos[2:3], dr.friction[None], dr.added_mass[None],
            dr.motor_strength[None], foot_contact.astype(jnp.float32),
            _scaled_terms(dr, self.config.randomization, self._critic_terms)])
        return self.obs_spec.clip_values(jnp, jnp.concatenate([clean_step, extra]))

    # -----------------------------------------------------------------------------------------
    # physics

    def _randomized_model(self, dr: Randomization) -> mjx.Model:
        m = self.mjx_model
        if not self.config.randomization.enabled:
            return m
        rc = self.config.randomization
        feet, dofs = self._feet, self._qvel_idx
        friction = m.geom_friction.at[feet, 0].set(dr.friction)
        mass = m.body_mass.at[self._trunk].add(dr.added_mass)
        # restitution as a lower contact damping ratio of the feet (MuJoCo's soft contacts
        # have no restitution coefficient; dampratio 1 − e bounces more as e grows). The feet
        # have contact priority, so their solref / solimp are the contact's
        solref = m.geom_solref.at[feet, 1].set(dr.foot_solref_dampratio * (1.0 - dr.restitution))
        solref = solref.at[feet, 0].set(dr.foot_solref_timeconst)
        changes = {"geom_friction": friction, "body_mass": mass, "geom_solref": solref, "opt.gravity": dr.gravity}
        if any(getattr(rc, f) is not None for f in ("foot_solimp_dmin", "foot_solimp_dmax", "foot_solimp_width")):
            solimp = m.geom_solimp.at[feet, 0].set(dr.foot_solimp_dmin).at[feet, 1].set(dr.foot_solimp_dmax)
            changes["geom_solimp"] = solimp.at[feet, 2].set(dr.foot_solimp_width)
        for field, name in (("dof_damping", "joint_damping"), ("dof_frictionloss", "joint_friction"),
                            ("dof_armature", "joint_armature")):
            if getattr(rc, name) is not None:
                changes[field] = getattr(m, field).at[dofs].set(getattr(dr, name))
        return m.tree_replace(changes)

    def _physics(self, model, data, targets: jax.Array, dr: Randomization, history: jax.Array):
        """Runs `decimation` substeps. `targets` [3, J] = (q*_t, q*_{t−1}, q*_{t−2});
        `history` [4, J] the actuator network's history (unused by "pd").

        With a lag of L substeps, substep k applies the target from ⌈(L − k)/decimation⌉
        control steps ago (L ≤ 6 reaches back at most two steps for decimation 4).

        Returns:
          (data, τ of the last substep [J], mean Σ|τ q̇| over the substeps [], history [4, J]).
        """
        dec = self.config.decimation
        kp, kd = self.robot.kp * dr.kp_factor, self.robot.kd * dr.kd_factor
        lim = jnp.asarray(self._torque_limits)
        net = self._actuator_net

        def substep(carry, k):
            d, hist = carry
            back = jnp.clip((dr.lag - k + dec - 1) // dec, 0, 2)
            target = targets[back]
            q, qd = self._joint_state(d)
            if net is None:
                raw = act.pd_torque(jnp, target, q, qd, kp, kd, dr.motor_offset)
            else:
                raw, hist = act.net_step(jnp, net, hist, target, q, qd, dr.motor_offset)
            tau = jnp.clip(dr.motor_strength * raw, -lim, lim)
            d = mjx.step(model, d.replace(ctrl=tau))
            return (d, hist), (tau, jnp.sum(jnp.abs(tau * qd)))

        (data, history), (taus, powers) = jax.lax.scan(substep, (data, history), jnp.arange(dec))
        return data, taus[-1], jnp.mean(powers), history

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
          terminated / truncated / final_critic_obs / done_return describing the ended one.
        """
        cfg = self.config
        k_step, k_noise, k_cmd, k_reset, k_next = jax.random.split(state.key, 5)
        action = jnp.clip(action, -cfg.action_clip, cfg.action_clip)
        q0, scale = jnp.asarray(self._default_pose), jnp.asarray(self._action_scale)
        targets = q0 + scale * jnp.stack([action, state.action, state.last_action])
        dr = state.randomization
        data, tau, power, act_hist = self._physics(self._randomized_model(dr), state.data, targets, dr,
                                                   state.actuator_history)

        q, qd = self._joint_state(data)
        lin, ang, gravity = self._base(data)
        foot_pos = data.geom_xpos[self._feet]
        foot_contact = foot_pos[:, 2] - self._foot_radius < cfg.contact_margin
        foot_vel = (foot_pos - state.foot_pos) / cfg.control_dt
        low_term = _geom_lowest_z(self.mj_model.geom_type[self._term_geoms], self.mj_model.geom_size[self._term_geoms],
                                  data.geom_xpos[self._term_geoms], data.geom_xmat[self._term_geoms])
        low_coll = _geom_lowest_z(self.mj_model.geom_type[self._coll_geoms], self.mj_model.geom_size[self._coll_geoms],
                                  data.geom_xpos[self._coll_geoms], data.geom_xmat[self._coll_geoms])
        touching = jax.ops.segment_max((low_coll < cfg.contact_margin).astype(jnp.int32), self._coll_owner,
                                       num_segments=self._num_coll_bodies)
        inputs = rewards.RewardInputs(
            command=state.command, base_lin_vel=lin, base_ang_vel=ang, projected_gravity=gravity, joint_pos=q,
            joint_vel=qd, last_joint_vel=state.joint_vel, torques=tau, action=action, last_action=state.action,
            last_last_action=state.last_action, joint_action_scale=scale, joint_lower=jnp.asarray(self._lower),
            joint_upper=jnp.asarray(self._upper), step=state.step, collisions=jnp.sum(touching),
            foot_contact=foot_contact, last_foot_contact=state.foot_contact, foot_vel_xy=foot_vel[:, :2],
            dt=cfg.control_dt)
        reward, terms = rewards.compute_reward(inputs, cfg.reward, params.alpha_energy)
        f_lin = rewards.tracking_lin_vel(inputs, cfg.reward)
        f_ang = rewards.tracking_ang_vel(inputs, cfg.reward)

        # A diverging simulation stays finite for a step or two before it turns NaN, with
        # velocities of 1e6 and more: catch it there, or its observations poison the running
        # normalizer (one such sample sets a std of 1e9 that never comes down).
        healthy = (jnp.all(jnp.isfinite(data.qpos)) & jnp.all(jnp.abs(data.qvel) < cfg.divergence_qvel)
                  & jnp.isfinite(reward))
        fell = jnp.any(low_term < cfg.contact_margin) | (data.qpos[2] < cfg.min_trunk_height)
        terminated = fell | ~healthy
        step = state.step + 1
        truncated = (step >= cfg.episode_steps) & ~terminated
        done = terminated | truncated
        reward = jnp.where(healthy, reward, 0.0)
        terms = jax.tree.map(lambda v: jnp.where(healthy, v, 0.0), terms)
        tau, power, f_lin, f_ang = (jnp.where(healthy, v, 0.0) for v in (tau, power, f_lin, f_ang))

        # command period bookkeeping (curriculum)
        p_lin, p_ang, p_len = state.period_lin + f_lin, state.period_ang + f_ang, state.period_len + 1
        period_ended = done | (step % cfg.resample_steps == 0)
        mean_lin, mean_ang = p_lin / p_len, p_ang / p_len
        new_cmd, new_bin = cur.sample(params.curriculum, k_cmd, cfg.command)
        command = jnp.where(period_ended, new_cmd, state.command)
        cbin = jnp.where(period_ended, new_bin, state.command_bin)
        zero = jnp.zeros(())

        clean, noisy = self._step_obs(data, command, action, state.action, k_noise)
        critic = self._critic_obs(data, clean, dr, foot_contact)
        ep_return = state.episode_return + reward
        running = EnvState(
            data=data, obs_history=self.obs_spec.push(jnp, state.obs_history, noisy), critic_obs=critic,
            reward=reward, terminated=terminated, truncated=truncated, final_critic_obs=critic, step=step,
            command=command, command_bin=cbin, action=action, last_action=state.action, joint_vel=qd,
            foot_pos=foot_pos, foot_contact=foot_contact, power=power, torques=tau,
            actuator_history=jnp.where(healthy, act_hist, 0.0), randomization=dr, period_lin=jnp.where(period_ended, zero, p_lin), period_ang=jnp.where(period_ended, zero, p_ang),
            period_len=jnp.where(period_ended, zero, p_len), period_ended=period_ended, period_mean_lin=mean_lin,
            period_mean_ang=mean_ang, period_bin=state.command_bin, episode_return=ep_return,
            episode_length=state.episode_length + 1, done_return=jnp.where(done, ep_return, 0.0),
            done_length=jnp.where(done, state.episode_length + 1, 0), diverged=~healthy, reward_terms=terms,
            key=k_next)

        # auto-reset: the next episode starts now; keep what describes the ended one
        fresh = self.reset(params, k_reset)
        fresh = fresh.replace(
            reward=reward, terminated=terminated, truncated=truncated,
            final_critic_obs=jnp.where(healthy, critic, 0.0),
            period_ended=period_ended, period_mean_lin=mean_lin, period_mean_ang=mean_ang,
            period_bin=state.command_bin, done_return=running.done_return, done_length=running.done_length,
            diverged=~healthy, reward_terms=terms, power=power, torques=tau)
        return jax.tree.map(lambda a, b: jnp.where(done, a, b), fresh, running)


    # -----------------------------------------------------------------------------------------
    # the interface the PPO loop uses (see egait.ppo.rollout)

    def observation(self, state: EnvState) -> jax.Array:
        """Policy input of one env: the flattened history, [obs_size]."""
        return self.obs_spec.flatten(state.obs_history)

    def update_params(self, params: EnvParams, states: EnvState) -> EnvParams:
        """After a batched step: grow the curriculum from envs that ended a command period."""
        c = cur.update(params.curriculum, states.period_bin, states.period_ended, states.period_mean_lin,
                       states.period_mean_ang, self.config.command)
        return params.replace(curriculum=c)

    def metrics(self, states: EnvState) -> dict:
        """Per-step scalars of a batched state, for logging."""
        m = {f"reward/{k}": jnp.mean(v) for k, v in states.reward_terms.items()}
        m["env/diverged_resets"] = jnp.sum(states.diverged)
        m["env/power_W"] = jnp.mean(states.power)
        m["env/cmd_vx_abs"] = jnp.mean(jnp.abs(states.command[:, 0]))
        return m

    def base_velocity(self, state: EnvState) -> tuple[jax.Array, jax.Array, jax.Array]:
        """(trunk-frame linear velocity m/s [3], angular velocity rad/s [3], projected gravity [3])."""
        return self._base(state.data)

    def params_metrics(self, params: EnvParams) -> dict:
        """Scalars describing the params (the curriculum's reach)."""
        return cur.extent(params.curriculum, self.config.command)


def _scaled_terms(dr: Randomization, rc: RandomizationConfig, terms: tuple[str, ...]) -> jax.Array:
    """Randomized scalars of `dr`, each mapped from its range in `rc` to [−1, 1]. [len(terms)]."""
    out = []
    for t in terms:
        lo, hi = getattr(rc, t)
        out.append((getattr(dr, t) - 0.5 * (lo + hi)) / (0.5 * (hi - lo)))
    return jnp.stack(out) if out else jnp.zeros((0,))


def _projected_gravity_from_quat(quat):
    from egait.obs import projected_gravity

    return projected_gravity(jnp, quat)


def make_env(config: EnvConfig | None = None, **overrides: Any) -> Env:
    """Builds an Env from a config (or EnvConfig(**overrides))."""
    if config is None:
        config = EnvConfig(**overrides)
    return Env(config)
