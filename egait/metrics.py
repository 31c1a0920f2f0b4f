"""Evaluation metrics of the paper's experiments: power, cost of transport, tracking errors.

Pure numpy functions on logged arrays; no JAX. Equation numbers refer to the paper
(Liang, Sun, Zhu et al., "Adaptive Energy Regularization for Autonomous Gait Transition and
Energy-Efficient Quadruped Locomotion"):

  (4)  R_en = exp(−Σ_i |τ_i||q̇_i| / (σ_en,x |v_x| + σ_en,z |ω_z|)),  σ_en,x = 1000, σ_en,z = 500

The numerator is the mechanical power that a motor cannot recover (a motor is not charged
back when its torque opposes its motion), the denominator a *generalized distance rate*: with
σ_en,z = 0 the ratio is the conventional cost of transport (Sec. III, "Energy Rewards").
Sec. IV-C's circle tracking error is e(t) = |d(t) − R|, accumulated as Σ_{i=1}^{T} e(t).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from egait import actuator as act

GRAVITY = 9.81  # m/s²
SIGMA_EN_X = 1000.0  # σ_en,x of Eq. (4), per m/s
SIGMA_EN_Z = 500.0  # σ_en,z of Eq. (4), per rad/s
MIN_SPEED = 1e-3  # m/s (or generalized m/s): slower than this, a run did not move
# An evaluation run has fallen (`fell_by_pose`) below this trunk height ...
FALL_HEIGHT = 0.15  # m
# ... or with the projected gravity's z above this: tilted more than 60°
FALL_GRAVITY_Z = -0.5


def _finite(name: str, x) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite (got NaN or inf)")
    return a


def _positive(name: str, x) -> float:
    x = float(x)
    if not (np.isfinite(x) and x > 0):
        raise ValueError(f"{name} must be > 0, got {x}")
    return x


def mechanical_power(torques, joint_vel) -> np.ndarray:
    """Positive mechanical power of the motors, P = Σ_i |τ_i| |q̇_i| (W), as in Eq. (4).

    Args:
      torques: [..., J] applied joint torques (N·m).
      joint_vel: [..., J] joint velocities (rad/s), same shape.
    Returns:
      [...] power (W), ≥ 0.
    """
    tau = _finite("torques", torques)
    qd = _finite("joint_vel", joint_vel)
    if tau.shape != qd.shape:
        raise ValueError(f"torques {tau.shape} and joint_vel {qd.shape} must have the same shape")
    if tau.ndim < 1:
        raise ValueError("torques and joint_vel need a joint axis (shape [..., J])")
    return act.mechanical_power(np, tau, qd)


def fell_by_pose(xp, trunk_height, gravity_z):
    """Whether a robot has fallen, judged from its trunk pose alone: trunk height <
    FALL_HEIGHT or projected gravity z > FALL_GRAVITY_Z (tilted more than 60°).

    This is the evaluation's definition (the C-MuJoCo sim-to-sim loop): it needs no contact
    geometry, so it reads the same on any model. Training terminates differently and on
    purpose (`egait.env.Env.terminal`): when the trunk or a hip touches the ground, or the
    trunk drops below `EnvConfig.min_trunk_height`, the earliest sign of a fall, so that a
    policy is never trained on the states after one. The MJX evaluation (`egait.eval`) reads
    that training termination, as its rollouts run the training env.

    Args:
      trunk_height: [...] m, world z of the trunk; gravity_z: [...] z of the unit gravity
      direction in the trunk frame (−1 upright).
    Returns:
      [...] bool.
    """
    return (trunk_height < FALL_HEIGHT) | (gravity_z > FALL_GRAVITY_Z)


def _ratio(energy_rate: np.ndarray, distance_rate: np.ndarray, min_speed: float) -> float:
    p, v = float(np.mean(energy_rate)), float(np.mean(distance_rate))
    return p / v if v >= min_speed else float("nan")


def cost_of_transport(power, speed, min_speed: float = MIN_SPEED) -> float:
    """Energy per distance travelled (J/m): mean(P) / mean(|v|), the unit of the paper's Fig. 4a.

    Computed as a ratio of time averages (total energy over total distance), not as the
    average of instantaneous P / v, which diverges whenever the trunk momentarily stops.

    Args:
      power: [T] (or scalar) mechanical power (W), ≥ 0, e.g. from `mechanical_power`.
      speed: [T] (or scalar) speed over ground (m/s), ≥ 0 — pass |v_xy| or |v_x|.
      min_speed: below this mean speed (m/s) the robot did not move and CoT is undefined.
    Returns:
      CoT (J/m); nan if the mean speed is below min_speed (the paper leaves such points out
      of Fig. 4a).
    """
    p = _finite("power", power)
    v = _finite("speed", speed)
    if np.any(p < 0):
        raise ValueError("power must be >= 0 (W)")
    if np.any(v < 0):
        raise ValueError("speed must be >= 0 (m/s); pass a magnitude")
    return _ratio(p, v, min_speed)


def dimensionless_cot(power, speed, mass: float, g: float = GRAVITY, min_speed: float = MIN_SPEED) -> float:
    """Dimensionless cost of transport mean(P) / (m g mean(|v|)).

    Args:
      power: [T] or scalar (W). speed: [T] or scalar (m/s), ≥ 0.
      mass: total robot mass (kg), > 0. g: gravity (m/s²), > 0.
    Returns:
      CoT (1); nan if the mean speed is below min_speed.
    """
    mass = _positive("mass", mass)
    g = _positive("g", g)
    return cost_of_transport(power, speed, min_speed) / (mass * g)


def generalized_speed(lin_vel_x, yaw_rate, sigma_x: float = SIGMA_EN_X, sigma_z: float = SIGMA_EN_Z) -> np.ndarray:
    """Rate of the paper's generalized distance, in metres per second.

    Eq. (4) divides the power by σ_en,x |v_x| + σ_en,z |ω_z|. Dividing by σ_en,x turns this
    into a speed, v_g = |v_x| + (σ_en,z / σ_en,x) |ω_z|: one radian of yaw counts as
    σ_en,z / σ_en,x = 0.5 m of travel with the paper's constants (Sec. IV-A).

    Args:
      lin_vel_x: [T] or scalar forward base velocity (m/s).
      yaw_rate: [T] or scalar base yaw rate (rad/s), broadcastable.
      sigma_x, sigma_z: σ_en,x (per m/s) and σ_en,z (per rad/s), > 0 and ≥ 0.
    Returns:
      [T] or scalar (m/s).
    """
    sigma_x = _positive("sigma_x", sigma_x)
    if not sigma_z >= 0:
        raise ValueError(f"sigma_z must be >= 0, got {sigma_z}")
    vx = _finite("lin_vel_x", lin_vel_x)
    wz = _finite("yaw_rate", yaw_rate)
    return np.abs(vx) + (sigma_z / sigma_x) * np.abs(wz)


def generalized_cot(
    power,
    lin_vel_x,
    yaw_rate,
    sigma_x: float = SIGMA_EN_X,
    sigma_z: float = SIGMA_EN_Z,
    min_speed: float = MIN_SPEED,
) -> float:
    """Cost of transport over the generalized distance of Eq. (4) (J per generalized metre).

    CoT_g = mean(P) / mean(|v_x| + (σ_en,z/σ_en,x) |ω_z|), see `generalized_speed`. For
    spinning on the spot (v_x ≈ 0) this is the energy per 0.5 m-equivalent of yaw, i.e.
    CoT_g = 2 · (J per radian) with the paper's constants; for straight walking (ω_z ≈ 0) it
    equals `cost_of_transport`. The paper's Fig. 4b plots the spinning CoT against the
    commanded yaw rate. Velocities are the measured base velocities, as in the reward of the
    authors' code; unlike that reward there is no 0.2 lower clamp on them here, since a
    metric should not invent motion.

    Args:
      power: [T] or scalar (W), ≥ 0.
      lin_vel_x: [T] or scalar (m/s). yaw_rate: [T] or scalar (rad/s).
    Returns:
      CoT_g (J/m); nan if the mean generalized speed is below min_speed.
    """
    p = _finite("power", power)
    if np.any(p < 0):
        raise ValueError("power must be >= 0 (W)")
    return _ratio(p, generalized_speed(lin_vel_x, yaw_rate, sigma_x, sigma_z), min_speed)


def circle_radius(lin_vel_x: float, yaw_rate: float) -> float:
    """Radius (m) of the circle that a constant (v_x, ω_z) command traces: |v_x / ω_z|.

    Sec. IV-C: v_x = 1.0 m/s and ω_z = 0.5 rad/s ask for a circle of radius 2 m.
    """
    if yaw_rate == 0:
        raise ValueError("yaw_rate must be non-zero for a circle")
    return abs(float(lin_vel_x) / float(yaw_rate))


def _offsets_xy(positions, centre) -> np.ndarray:
    """[T, 2] planar offsets p_xy(t) − c_xy, after checking both shapes."""
    p = _finite("positions", positions)
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise ValueError(f"positions must have shape [T, 2] or [T, 3], got {p.shape}")
    c = _finite("centre", centre).reshape(-1)
    if c.shape[0] not in (2, 3):
        raise ValueError(f"centre must have 2 or 3 entries, got {c.shape[0]}")
    return p[:, :2] - c[:2]


def circle_error(positions, centre, radius: float) -> np.ndarray:
    """Distance from the circle, e(t) = |d(t) − R| with d(t) = ‖p_xy(t) − c‖ (m), Sec. IV-C.

    Args:
      positions: [T, 2] or [T, 3] base positions in the world (m); only x, y are used.
      centre: [2] (or [3]) circle centre (m).
      radius: R (m), > 0.
    Returns:
      [T] e(t) (m).
    """
    d = np.linalg.norm(_offsets_xy(positions, centre), axis=-1)
    return np.abs(d - _positive("radius", radius))


def swept_angle(positions, centre) -> float:
    """Signed angle (rad) the trajectory sweeps around `centre`, counter-clockwise positive.

    A circle-tracking run that stands still has a small circle error too; the swept angle
    (π for the paper's semicircle) says how much of the turn was actually made.

    Args:
      positions: [T, 2] or [T, 3] base positions (m); only x, y are used.
      centre: [2] (or [3]) circle centre (m).
    """
    d = _offsets_xy(positions, centre)
    if d.shape[0] < 1:
        raise ValueError("positions must hold at least one sample")
    theta = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    return float(theta[-1] - theta[0])


def accumulated_error(error) -> np.ndarray:
    """The paper's accumulated error Σ_{i=1}^{t} e(i), a running sum over control steps
    (Sec. IV-C, Fig. 7b); each step adds its distance e(i) in m, so the unit is m·step.

    Args:
      error: [T] e.g. from `circle_error` (m).
    Returns:
      [T] running sum (m·step); its last entry is the total.
    """
    e = _finite("error", error)
    if e.ndim != 1:
        raise ValueError(f"error must have shape [T], got {e.shape}")
    return np.cumsum(e)


def fit_circle(positions) -> tuple[np.ndarray, float]:
    """The circle that a trajectory traced: least-squares centre and radius (Kåsa's algebraic
    fit, x² + y² = 2ax + 2by + c, R² = c + a² + b²).

    This describes the path a policy took (how wide it turned); it is not the circle the error
    is measured from, which the experiment predefines.

    Args:
      positions: [T, 2] or [T, 3] base positions (m), T >= 3; only x, y are used.
    Returns:
      (centre [2] m, radius m); (nan, nan) and inf for points on one line (a straight walk)
      or all in one place.
    """
    p = _offsets_xy(positions, np.zeros(2))
    if p.shape[0] < 3:
        raise ValueError(f"positions must hold at least 3 samples for a circle, got {p.shape[0]}")
    # centred on the mean for conditioning; the fit is invariant to the shift
    mean = p.mean(axis=0)
    q = p - mean
    a = np.column_stack([2 * q, np.ones(len(q))])
    sol, _, rank, sv = np.linalg.lstsq(a, np.sum(q**2, axis=1), rcond=None)
    scale = max(float(np.max(np.abs(q))), 1e-12)
    # a line (or a point) leaves the 3-column system singular up to rounding
    if rank < 3 or sv[-1] < 1e-9 * scale * np.sqrt(len(q)):
        return np.full(2, np.nan), float("inf")
    centre = sol[:2]
    return centre + mean, float(np.sqrt(sol[2] + centre @ centre))


@dataclasses.dataclass(frozen=True)
class TrackingError:
    """Velocity tracking of one run, per command component (e.g. v_x, v_y, ω_z).

    Attributes (each float [K], in the command's units):
      mean_command, mean_achieved: time means.
      mean_abs: mean |achieved − command|.
      rms: sqrt(mean (achieved − command)²).
      bias: mean (achieved − command); negative when the robot lags its command.
    """

    mean_command: np.ndarray
    mean_achieved: np.ndarray
    mean_abs: np.ndarray
    rms: np.ndarray
    bias: np.ndarray


def tracking_error(command, achieved) -> TrackingError:
    """Compares commanded with achieved velocities over a run.

    Args:
      command: [T] or [T, K] commanded velocities (m/s or rad/s).
      achieved: same shape, measured base velocities in the frame the command is given in
        (body frame for (v_x, v_y), world z for ω_z).
    Returns:
      TrackingError with [K] entries ([1] for [T] inputs).
    """
    cmd = _finite("command", command)
    ach = _finite("achieved", achieved)
    if cmd.shape != ach.shape:
        raise ValueError(f"command {cmd.shape} and achieved {ach.shape} must have the same shape")
    if cmd.ndim == 1:
        cmd, ach = cmd[:, None], ach[:, None]
    if cmd.ndim != 2 or cmd.shape[0] == 0:
        raise ValueError(f"command must have shape [T] or [T, K] with T > 0, got {np.shape(command)}")
    err = ach - cmd
    return TrackingError(
        mean_command=cmd.mean(axis=0),
        mean_achieved=ach.mean(axis=0),
        mean_abs=np.abs(err).mean(axis=0),
        rms=np.sqrt((err**2).mean(axis=0)),
        bias=err.mean(axis=0),
    )
