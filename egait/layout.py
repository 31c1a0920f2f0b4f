"""Where a robot's parts sit in its MuJoCo model: the env's index tables and joint constants, as one value.

`model_layout(m, robot)` reads them once from the C model (checking that its actuators drive
the robot's joints in the robot's order); the env, its tests and benchmarks read the frozen
`EnvLayout` it returns (`Env.layout`) instead of re-deriving ids from names.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from egait.robots import Robot


@dataclasses.dataclass(frozen=True, eq=False)
class EnvLayout:
    """A robot's index tables in its model, and its joint constants in joint order (J joints,
    F feet). Every array is numpy: constants of a jitted step.

    qpos_idx, qvel_idx: [J] int, each joint's qpos / dof address.
    trunk: the trunk body id.
    feet: [F] int, the foot geom ids (spheres); foot_radius: [F] m, float32.
    term_geoms: [n] int, the trunk and hip geoms: touching the ground ends an episode.
    coll_geoms: [k] int, the thigh and calf geoms (the collision penalty); coll_owner: [k] int,
      which of the num_coll_bodies thigh / calf bodies each belongs to.
    default_pose, action_scale: [J] rad, q₀ and the action scale; torque_limits: [J] N·m;
      joint_lower, joint_upper: [J] rad, the joint range (all float32).
    qpos0: [nq] float32, the standing configuration: default pose, trunk upright at the init
      height; default_foot_pos: [F, 3] m float32, the world foot positions in it.
    """

    qpos_idx: np.ndarray
    qvel_idx: np.ndarray
    trunk: int
    feet: np.ndarray
    foot_radius: np.ndarray
    term_geoms: np.ndarray
    coll_geoms: np.ndarray
    coll_owner: np.ndarray
    num_coll_bodies: int
    default_pose: np.ndarray
    action_scale: np.ndarray
    torque_limits: np.ndarray
    joint_lower: np.ndarray
    joint_upper: np.ndarray
    qpos0: np.ndarray
    default_foot_pos: np.ndarray


def model_layout(m: mujoco.MjModel, robot: Robot) -> EnvLayout:
    """The EnvLayout of `robot` in its model `m` (not modified).

    Raises ValueError (one line) where the model's actuators are not the robot's joints in
    the robot's joint order."""
    r, nj = robot, robot.num_joints
    if m.nu != nj:
        raise ValueError(f"{r.mjcf} has {m.nu} actuators, robot {r.name} describes {nj} joints")
    act_joints = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, m.actuator_trnid[i, 0]) for i in range(m.nu)]
    if tuple(act_joints) != r.joint_names:
        raise ValueError(f"actuator order {act_joints} differs from the robot's joint order {r.joint_names}")
    jids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in r.joint_names]
    qpos_idx = np.array([m.jnt_qposadr[j] for j in jids])
    feet = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in r.foot_geoms])

    def geoms_of(bodies):
        # the collision geoms of these bodies other than the feet, and the bodies' ids
        ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in bodies]
        return np.array([g for g in range(m.ngeom) if m.geom_bodyid[g] in ids and g not in feet]), ids

    term_geoms, _ = geoms_of((r.trunk_body,) + r.hip_bodies)
    coll_geoms, coll_bodies = geoms_of(r.thigh_bodies + r.calf_bodies)
    default_pose = np.asarray(r.default_pose, np.float32)
    qpos0 = np.array(m.qpos0)
    qpos0[2] = r.init_height
    qpos0[3:7] = (1.0, 0.0, 0.0, 0.0)
    qpos0[qpos_idx] = default_pose
    d = mujoco.MjData(m)
    d.qpos[:] = qpos0
    mujoco.mj_kinematics(m, d)
    return EnvLayout(
        qpos_idx=qpos_idx, qvel_idx=np.array([m.jnt_dofadr[j] for j in jids]),
        trunk=mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, r.trunk_body), feet=feet,
        foot_radius=np.asarray(m.geom_size[feet, 0], np.float32), term_geoms=term_geoms, coll_geoms=coll_geoms,
        coll_owner=np.array([coll_bodies.index(m.geom_bodyid[g]) for g in coll_geoms]),
        num_coll_bodies=len(coll_bodies), default_pose=default_pose,
        action_scale=np.asarray(r.joint_action_scale, np.float32),
        torque_limits=np.asarray(r.torque_limits, np.float32), joint_lower=np.asarray(r.joint_lower, np.float32),
        joint_upper=np.asarray(r.joint_upper, np.float32), qpos0=qpos0.astype(np.float32),
        default_foot_pos=np.asarray(d.geom_xpos[feet], np.float32))
