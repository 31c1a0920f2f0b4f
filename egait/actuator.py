"""Joint actuator models: the torque a motor applies for a joint target, on one physics substep.

Two models, chosen by `EnvConfig.actuator`; both then multiply by the per-episode motor
strength s and clip to the torque limits τ_max, as the released code does:

  "pd"       τ = clip(s · (Kp·f_p (q* − q + δ) − Kd·f_d q̇), ±τ_max)
  "go1_net"  τ = clip(s · net(e_k, e_{k−1}, e_{k−2}, q̇_k, q̇_{k−1}, q̇_{k−2}), ±τ_max),
             e = q − q* + δ   (measured minus target: a positive error gives a negative torque)

(q*: joint target, δ: per-episode motor offset, f_p, f_d: per-episode gain factors, k: the
physics substep). The network is walk-these-ways' learned model of the Go1's motor driver
running its own PD loop at Kp 20, Kd 0.5 (the gains a policy trained on it is sent to the
robot with); the same two-layer softsign MLP is applied to every joint, its history is kept
per physics substep and starts at zero after a reset. Weights: `assets/go1_actuator_net.npz`,
license notice beside them (`assets/GO1_ACTUATOR_NET_LICENSE.txt`).

Every function takes the array module `xp` (numpy or jax.numpy) first, so the MJX env, the
C-MuJoCo sim-to-sim loop and the hardware runner's checks run the same law: with
`egait.obs.joint_targets` (action → joint target) this module is the control law's one home,
the mechanical power Σ|τ||q̇| included. This module imports numpy only.
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np

ACTUATORS = ("pd", "go1_net")
GO1_NET_FILE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "assets", "go1_actuator_net.npz")
HISTORY_ROWS = 4  # (e_{k−1}, e_{k−2}, q̇_{k−1}, q̇_{k−2})


def pd_torque(xp, q_target, q, qd, kp, kd, offset=0.0):
    """The explicit PD law before strength and clip: Kp (q* − q + δ) − Kd q̇. [..., J] N·m.

    Args:
      q_target, q: [..., J] rad; qd: [..., J] rad/s; kp (N·m/rad), kd (N·m·s/rad): scalars or
      [..., J] (gain factors already applied); offset: δ, [..., J] rad or 0.
    """
    return kp * (q_target - q + offset) - kd * qd


def applied_torque(xp, raw, strength, torque_limit):
    """The torque a motor applies: the model's raw torque times the motor strength, clipped,
    clip(s · τ_raw, ±τ_max). [..., J] N·m.

    Args:
      raw: [..., J] N·m, `pd_torque` or `net_step`'s torque; strength: s, a scalar (1 where
      not randomized); torque_limit: τ_max, [J] N·m.
    """
    return xp.clip(strength * raw, -torque_limit, torque_limit)


def mechanical_power(xp, torques, joint_vel):
    """Positive mechanical power of the motors, P = Σ_i |τ_i| |q̇_i| (W): the numerator of the
    paper's energy reward (Eq. 4). A motor is not charged back when its torque opposes its
    motion, so negative work counts as positive.

    Args:
      torques: [..., J] applied joint torques (N·m); joint_vel: [..., J] joint velocities (rad/s).
    Returns:
      [...] W, ≥ 0.
    """
    return xp.sum(xp.abs(torques) * xp.abs(joint_vel), axis=-1)


@dataclasses.dataclass(frozen=True)
class ActuatorNet:
    """The weights of a per-joint actuator MLP: 6 → 32 → 32 → 1, softsign hidden units.

    w0 [32, 6], b0 [32], w1 [32, 32], b1 [32], w2 [1, 32], b2 [1] (float32, out × in).
    """

    w0: np.ndarray
    b0: np.ndarray
    w1: np.ndarray
    b1: np.ndarray
    w2: np.ndarray
    b2: np.ndarray

    @classmethod
    def load(cls, path: str = GO1_NET_FILE) -> "ActuatorNet":
        """Reads the arrays W0, b0, W1, b1, W2, b2 of an .npz file (default: the Go1 network)."""
        with np.load(path) as f:
            net = cls(**{k.lower(): np.asarray(f[k], np.float32) for k in ("W0", "b0", "W1", "b1", "W2", "b2")})
        if net.w0.shape[1] != 6 or net.w2.shape[0] != 1:
            raise ValueError(f"{path}: an actuator net maps 6 inputs to 1 torque, got W0 {net.w0.shape}, "
                             f"W2 {net.w2.shape}")
        return net


def _softsign(xp, u):
    return u / (1.0 + xp.abs(u))


def net_torque(xp, net: ActuatorNet, x):
    """The network's torque before strength and clip. x [..., 6] → [...] N·m.

    x = (e_k, e_{k−1}, e_{k−2}, q̇_k, q̇_{k−1}, q̇_{k−2}) of one joint, in rad and rad/s.
    """
    h = _softsign(xp, x @ xp.asarray(net.w0).T + xp.asarray(net.b0))
    h = _softsign(xp, h @ xp.asarray(net.w1).T + xp.asarray(net.b1))
    return (h @ xp.asarray(net.w2).T + xp.asarray(net.b2))[..., 0]


def init_history(xp, num_joints: int, dtype=np.float32):
    """The history after a reset: zeros, [HISTORY_ROWS, J]."""
    return xp.zeros((HISTORY_ROWS, num_joints), dtype=dtype)


def net_step(xp, net: ActuatorNet, history, q_target, q, qd, offset=0.0):
    """One substep of the network actuator.

    Args:
      history: [4, J] (e_{k−1}, e_{k−2}, q̇_{k−1}, q̇_{k−2}) from the previous substeps.
      q_target, q: [J] rad; qd: [J] rad/s; offset: δ [J] rad or 0.
    Returns:
      (τ before strength and clip [J] N·m, the history for the next substep [4, J]).
    """
    err = q - q_target + offset
    x = xp.stack([err, history[0], history[1], qd, history[2], history[3]], axis=-1)
    return net_torque(xp, net, x), xp.stack([err, history[0], qd, history[2]])


def check_actuator(name: str, field: str = "actuator") -> str:
    """Returns `name` if it is one of ACTUATORS, else raises a one-line ValueError naming `field`."""
    if name not in ACTUATORS:
        raise ValueError(f"{field} must be one of {list(ACTUATORS)}, got {name!r}")
    return name
