"""Forward kinematics of the legs alone, for the env's reset (`UprightLegs`)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np


class UprightLegs:
    """World positions of the feet [F, 3] from a configuration qpos [nq] whose trunk is upright
    (identity orientation, as `Env.reset_pose` places it): MuJoCo's forward kinematics
    (`mj_kinematics`) along each leg's chain of bodies and hinge joints alone, the legs side by
    side, in elementwise products and sums (no matrix products, which XLA's CPU backend
    compiles one kernel each). A reset runs it on every step (the auto-reset's fresh state):
    `mjx.kinematics` there computed every body, geom and site of the model and made the train
    step's compile 15–20 % longer."""

    def __init__(self, m: mujoco.MjModel, feet: np.ndarray, trunk: int):
        chains = []
        for g in feet:
            bodies, b = [], int(m.geom_bodyid[g])
            while b != trunk:
                if b == 0:
                    name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g)
                    raise ValueError(f"foot geom {name!r} does not hang from the trunk")
                bodies.append(b)
                b = int(m.body_parentid[b])
            # (body offset, body rotation, the hinge's axis as a cross-product matrix, its anchor,
            # its qpos address, its reference angle), one link per joint
            links = []
            for b in reversed(bodies):
                rot = np.zeros(9)
                mujoco.mju_quat2Mat(rot, m.body_quat[b])
                offset, rot = m.body_pos[b], rot.reshape(3, 3)
                joints = range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b])
                for j in joints:
                    if m.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
                        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j)
                        raise ValueError(f"joint {name!r} of a leg is not a hinge")
                    (x, y, z), adr = m.jnt_axis[j], int(m.jnt_qposadr[j])
                    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
                    links.append((offset, rot, k, m.jnt_pos[j], adr, m.qpos0[adr]))
                    offset, rot = np.zeros(3), np.eye(3)  # a second joint of the body turns about the first's frame
                if not len(joints):
                    links.append((offset, rot, np.zeros((3, 3)), np.zeros(3), 0, 0.0))
            chains.append((links, m.geom_pos[g]))
        depth = max(len(links) for links, _ in chains)
        still = (np.zeros(3), np.eye(3), np.zeros((3, 3)), np.zeros(3), 0, 0.0)  # pads a shorter leg
        stack = lambda i, dtype=np.float32: np.array([[(links + [still] * (depth - len(links)))[d][i]
                                                       for d in range(depth)] for links, _ in chains], dtype)
        self._offset, self._rot, self._k, self._anchor = (stack(i) for i in range(4))  # [F, depth, ...]
        self._adr, self._ref = stack(4, np.int32), stack(5)
        self._kk = np.einsum("fdij,fdjk->fdik", self._k, self._k)
        self._foot = np.array([geom_pos for _, geom_pos in chains], np.float32)

    def __call__(self, qpos: jax.Array) -> jax.Array:
        """World foot positions [F, 3] m of the configuration qpos [nq] (trunk upright)."""
        mat_vec = lambda r, v: jnp.sum(r * v[:, None, :], axis=-1)
        mat_mat = lambda a, b: jnp.sum(a[:, :, :, None] * b[:, None, :, :], axis=-2)
        pos = jnp.broadcast_to(qpos[:3], self._foot.shape)
        rot = jnp.broadcast_to(jnp.eye(3, dtype=jnp.float32), self._foot.shape + (3,))
        for d in range(self._adr.shape[1]):
            pos, rot = pos + mat_vec(rot, self._offset[:, d]), mat_mat(rot, self._rot[:, d])
            angle = (qpos[self._adr[:, d]] - self._ref[:, d])[:, None, None]
            pivot = pos + mat_vec(rot, self._anchor[:, d])  # the hinge turns about its axis through the anchor
            rot = mat_mat(rot, np.eye(3, dtype=np.float32) + jnp.sin(angle) * self._k[:, d]
                          + (1.0 - jnp.cos(angle)) * self._kk[:, d])
            pos = pivot - mat_vec(rot, self._anchor[:, d])
        return pos + mat_vec(rot, self._foot)
