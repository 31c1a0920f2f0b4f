"""Joint actuator models: the torque a motor applies for a joint target, on one physics substep.

Three models, chosen by `EnvConfig.actuator`; all then multiply by the per-episode motor
strength s and clip to the torque limits τ_max, as the released code does:

  "pd"             τ = clip(s · (Kp·f_p (q* − q + δ) − Kd·f_d q̇), ±τ_max)
  "go1_net"        τ = clip(s · net(e_k, e_{k−1}, e_{k−2}, q̇_k, q̇_{k−1}, q̇_{k−2}), ±τ_max),
                   e = q − q* + δ   (measured minus target: a positive error gives a negative torque)
  "anydrive_lstm"  τ = clip(s · lstm(q* − q + δ, q̇; (h, c)), ±τ_max)   (ANYmal-C only;
                   target minus measured, the opposite sign of "go1_net")

(q*: joint target, δ: per-episode motor offset, f_p, f_d: per-episode gain factors, k: the
physics substep). The network is walk-these-ways' learned model of the Go1's motor driver
running its own PD loop at Kp 20, Kd 0.5 (the gains a policy trained on it is sent to the
robot with); the same two-layer softsign MLP is applied to every joint, its history is kept
per physics substep and starts at zero after a reset. Weights: `assets/go1_actuator_net.npz`,
license notice beside them (`assets/GO1_ACTUATOR_NET_LICENSE.txt`). The LSTM is legged_gym's
learned model of ANYmal's ANYdrive series-elastic actuators, one recurrent state per joint,
stepped once per physics substep and zeroed at a reset. Weights: `assets/anydrive_v3_lstm.npz`,
license notice beside them (`assets/ANYDRIVE_V3_LSTM_LICENSE.txt`).

An actuator's history (the env's `actuator_history`) has the shape `history_shape(name, J)`:
[4, J] for "pd" (unused, zeros) and "go1_net", [2, 2, J, 8] for "anydrive_lstm".

Every function takes the array module `xp` (numpy or jax.numpy) first, so the MJX env, the
C-MuJoCo sim-to-sim loop and the hardware runner's checks run the same law: with
the action law (`joint_targets`: action → joint target) this module is the control law's one home,
the mechanical power Σ|τ||q̇| included. This module imports numpy only.
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np

ACTUATORS = ("pd", "go1_net", "anydrive_lstm")
# the learned models fit one robot's motors: actuator → (robot name, robot as written in messages)
ACTUATOR_ROBOT = {"go1_net": ("go1", "Go1"), "anydrive_lstm": ("anymal_c", "ANYmal-C")}
_ASSETS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "assets")
GO1_NET_FILE = os.path.join(_ASSETS, "go1_actuator_net.npz")
ANYDRIVE_LSTM_FILE = os.path.join(_ASSETS, "anydrive_v3_lstm.npz")
HISTORY_ROWS = 4  # (e_{k−1}, e_{k−2}, q̇_{k−1}, q̇_{k−2})
LSTM_LAYERS = 2
LSTM_HIDDEN = 8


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


def torque_limits(robot_limits, clip: float | None) -> np.ndarray:
    """τ_max [J] N·m, float32: the robot's own limits `robot_limits` [J], or `clip` on every
    joint where given (`EnvConfig.torque_clip`: the authors trained with walk-these-ways' URDF
    effort, 33.5 N·m, where Menagerie's Go1 has 23.7 / 23.7 / 35.55)."""
    limits = np.asarray(robot_limits, np.float32)
    return limits if clip is None else np.full_like(limits, clip)


def ctrl_range(xp, torque_limits):
    """[J, 2] N·m, the motor actuators' control range (−τ_max, τ_max) of `torque_limits` [J]:
    written into the model so that MuJoCo applies the torque clipped here, not its MJCF's range."""
    return xp.stack([-torque_limits, torque_limits], axis=-1)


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


def history_shape(name: str, num_joints: int) -> tuple[int, ...]:
    """The shape of actuator `name`'s history: [4, J] ("pd": unused; "go1_net"), or the LSTM
    state [2, 2, J, 8] ("anydrive_lstm", see `lstm_step`)."""
    check_actuator(name)
    if name == "anydrive_lstm":
        return (LSTM_LAYERS, 2, num_joints, LSTM_HIDDEN)
    return (HISTORY_ROWS, num_joints)


def init_history(xp, num_joints: int, dtype=np.float32, actuator: str = "go1_net"):
    """The history of `actuator` after a reset: zeros, `history_shape(actuator, J)`
    ([HISTORY_ROWS, J] for "pd" and "go1_net")."""
    return xp.zeros(history_shape(actuator, num_joints), dtype=dtype)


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


@dataclasses.dataclass(frozen=True)
class LSTMActuatorNet:
    """The weights of a per-joint actuator LSTM: 2 layers of 8 units, then a linear head.

    w_ih0 [32, 2], w_hh0 [32, 8], b_ih0 [32], b_hh0 [32] (layer 0), w_ih1 [32, 8],
    w_hh1 [32, 8], b_ih1 [32], b_hh1 [32] (layer 1), w_out [1, 8], b_out [1] (float32,
    out × in; gate rows in PyTorch's order i, f, g, o); in_scale [2] on the inputs
    (position error rad, velocity rad/s) and out_scale (N·m per unit output).
    """

    w_ih0: np.ndarray
    w_hh0: np.ndarray
    b_ih0: np.ndarray
    b_hh0: np.ndarray
    w_ih1: np.ndarray
    w_hh1: np.ndarray
    b_ih1: np.ndarray
    b_hh1: np.ndarray
    w_out: np.ndarray
    b_out: np.ndarray
    in_scale: np.ndarray
    out_scale: float

    @classmethod
    def load(cls, path: str = ANYDRIVE_LSTM_FILE) -> "LSTMActuatorNet":
        """Reads the arrays of an .npz file (default: legged_gym's ANYdrive network)."""
        names = [f.name for f in dataclasses.fields(cls) if f.name != "out_scale"]
        with np.load(path) as f:
            arrays = {k: np.asarray(f[k], np.float32) for k in names}
            out_scale = float(np.asarray(f["out_scale"]).reshape(()))
        net = cls(**arrays, out_scale=out_scale)
        gates = 4 * LSTM_HIDDEN
        expected = {"w_ih0": (gates, 2), "w_hh0": (gates, LSTM_HIDDEN), "w_ih1": (gates, LSTM_HIDDEN),
                    "w_hh1": (gates, LSTM_HIDDEN), "w_out": (1, LSTM_HIDDEN), "in_scale": (2,)}
        for k, shape in expected.items():
            if getattr(net, k).shape != shape:
                raise ValueError(f"{path}: {k} must be {shape}, got {getattr(net, k).shape}")
        return net


def _sigmoid(xp, u):
    # the tanh form does not overflow exp() for large |u| in float32
    return 0.5 * (xp.tanh(0.5 * u) + 1.0)


def _lstm_cell(xp, x, h, c, w_ih, w_hh, b_ih, b_hh):
    """One PyTorch LSTMCell on a batch of joints: x [J, n_in], h, c [J, 8] → (h', c') [J, 8]."""
    g = x @ xp.asarray(w_ih).T + xp.asarray(b_ih) + h @ xp.asarray(w_hh).T + xp.asarray(b_hh)
    n = LSTM_HIDDEN
    i, f, cand, o = g[:, :n], g[:, n:2 * n], g[:, 2 * n:3 * n], g[:, 3 * n:]
    c = _sigmoid(xp, f) * c + _sigmoid(xp, i) * xp.tanh(cand)
    return _sigmoid(xp, o) * xp.tanh(c), c


def init_lstm_state(xp, num_joints: int, dtype=np.float32):
    """The LSTM state after a reset: zeros, [2, 2, J, 8] (see `lstm_step`)."""
    return init_history(xp, num_joints, dtype, "anydrive_lstm")


def lstm_step(xp, net: LSTMActuatorNet, state, q_target, q, qd, offset=0.0):
    """One substep of the LSTM actuator (legged_gym's ANYdrive network), every joint through
    the same weights with its own recurrent state.

    x = [q* − q + δ, q̇] · in_scale → layer 0 → layer 1 → τ = (w_out h¹ + b_out) · out_scale.
    legged_gym applies τ unclipped; egait clips it to the robot's torque limits like the other
    models (`applied_torque`).

    Args:
      state: [2, 2, J, 8] = [layer, (h, c), joint, unit], zeros after a reset.
      q_target, q: [J] rad; qd: [J] rad/s; offset: δ [J] rad or 0.
    Returns:
      (τ before strength and clip [J] N·m, the state for the next substep [2, 2, J, 8]).
    """
    x = xp.stack([q_target - q + offset, qd], axis=-1) * xp.asarray(net.in_scale)
    h0, c0 = _lstm_cell(xp, x, state[0, 0], state[0, 1], net.w_ih0, net.w_hh0, net.b_ih0, net.b_hh0)
    h1, c1 = _lstm_cell(xp, h0, state[1, 0], state[1, 1], net.w_ih1, net.w_hh1, net.b_ih1, net.b_hh1)
    tau = (h1 @ xp.asarray(net.w_out).T + xp.asarray(net.b_out))[..., 0] * net.out_scale
    return tau, xp.stack([xp.stack([h0, c0]), xp.stack([h1, c1])])


def load_network(name: str) -> ActuatorNet | LSTMActuatorNet | None:
    """The weights of actuator `name`'s learned model; None for "pd"."""
    check_actuator(name)
    return {"go1_net": ActuatorNet.load, "anydrive_lstm": LSTMActuatorNet.load}.get(name, lambda: None)()


def network_step(xp, net: ActuatorNet | LSTMActuatorNet, history, q_target, q, qd, offset=0.0):
    """One substep of a learned actuator model: `net_step` or `lstm_step` by the weights' type.
    Returns (τ before strength and clip [J] N·m, the next history, `history_shape`)."""
    step = lstm_step if isinstance(net, LSTMActuatorNet) else net_step
    return step(xp, net, history, q_target, q, qd, offset)


def check_actuator(name: str, field: str = "actuator") -> str:
    """Returns `name` if it is one of ACTUATORS, else raises a one-line ValueError naming `field`."""
    if name not in ACTUATORS:
        raise ValueError(f"{field} must be one of {list(ACTUATORS)}, got {name!r}")
    return name


def check_actuator_robot(name: str, robot: str, field: str = "actuator") -> str:
    """Returns `name` if actuator `name` may drive `robot` (a learned model fits one robot's
    motors, ACTUATOR_ROBOT), else raises a one-line ValueError naming `field`."""
    check_actuator(name, field)
    fits, label = ACTUATOR_ROBOT.get(name, (robot, ""))
    if fits != robot:
        allowed = ["pd"] + [a for a, (r, _) in ACTUATOR_ROBOT.items() if r == robot]
        raise ValueError(f"{field} {name!r} models the {label}'s motors; robot {robot!r} needs one of {allowed}")
    return name


def joint_targets(xp, action, default_pose, joint_action_scale, clip: float = 10.0):
    """PD joint targets from a policy action: q* = q₀ + scale · clip(a, ±clip). [..., 12]."""
    a = xp.clip(xp.asarray(action, dtype=xp.float32), -clip, clip)
    return xp.asarray(default_pose, dtype=xp.float32) + xp.asarray(joint_action_scale, dtype=xp.float32) * a
