"""Robot descriptions: everything the rest of egait needs to know about a legged robot.

A `Robot` is plain data (no JAX, no MuJoCo import), so the hardware runner and the ONNX
metadata use the very same numbers as training. A second robot is one more `Robot` value
in `ROBOTS`, not a fork of the environment.

Joint order everywhere in egait is the model's actuator order. For Go1 this is the Unitree
SDK motor order: FR, FL, RR, RL legs, each (hip/abduction, thigh, calf). Every robot keeps the
same leg order (right-front, left-front, right-hind, left-hind), so the hips (abduction joints)
are at indices 0, 3, 6, 9 and per-leg arrays line up across robots: ANYmal-C is RF, LF, RH, LH,
each (HAA, HFE, KFE).
"""

from __future__ import annotations

import dataclasses
import os
from typing import Mapping

ASSETS_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "assets")

LEGS = ("FR", "FL", "RR", "RL")
# ANYbotics' names for the same four legs, same order: right-front, left-front, right-hind, left-hind.
ANYMAL_LEGS = ("RF", "LF", "RH", "LH")


@dataclasses.dataclass(frozen=True)
class Robot:
    """A legged robot as egait sees it.

    Attributes:
      name: registry key, e.g. "go1".
      mjcf: file name of the scene MJCF inside `egait/assets` (robot + floor).
      joint_names: the 12 actuated joints, in actuator (= policy) order.
      default_pose: joint angles (rad) the actions are offsets from, same order.
      kp, kd: PD gains of the explicit torque law (N·m/rad, N·m·s/rad).
      action_scale: rad per unit action.
      hip_scale: extra factor on the action scale of the hip (abduction) joints.
      torque_limits: symmetric motor torque limits (N·m), same order.
      joint_lower, joint_upper: hard joint range of the model (rad).
      velocity_limits: joint speed limits (rad/s), informative (MuJoCo has none).
      trunk_body: name of the floating base body.
      hip_bodies, thigh_bodies, calf_bodies: per leg, in leg order (right-front, left-front,
        right-hind, left-hind: `LEGS` for Go1, `ANYMAL_LEGS` for ANYmal-C).
      foot_geoms: the foot collision spheres (the only geoms that collide), same leg order.
      nominal_mass: total mass of the model without randomization (kg).
      init_height: trunk height (m) at reset, feet just clear of the floor in default pose.
      hip_joint_ids: indices of the hip (abduction) joints in joint order.
      sdk_joint_lower, sdk_joint_upper: joint range the vendor's low-level safety layer
        enforces (rad); the hardware runner clamps to the intersection with the model's.
    """

    name: str
    mjcf: str
    joint_names: tuple[str, ...]
    default_pose: tuple[float, ...]
    kp: float
    kd: float
    action_scale: float
    hip_scale: float
    torque_limits: tuple[float, ...]
    joint_lower: tuple[float, ...]
    joint_upper: tuple[float, ...]
    velocity_limits: tuple[float, ...]
    trunk_body: str
    hip_bodies: tuple[str, ...]
    thigh_bodies: tuple[str, ...]
    calf_bodies: tuple[str, ...]
    foot_geoms: tuple[str, ...]
    nominal_mass: float
    init_height: float
    hip_joint_ids: tuple[int, ...] = (0, 3, 6, 9)
    sdk_joint_lower: tuple[float, ...] | None = None
    sdk_joint_upper: tuple[float, ...] | None = None

    def __post_init__(self):
        n = len(self.joint_names)
        for field in ("default_pose", "torque_limits", "joint_lower", "joint_upper", "velocity_limits"):
            if len(getattr(self, field)) != n:
                raise ValueError(f"Robot.{field} must have {n} entries (one per joint), "
                                 f"got {len(getattr(self, field))}")
        if self.kp <= 0 or self.kd < 0:
            raise ValueError(f"Robot.kp must be > 0 and Robot.kd >= 0, got kp={self.kp}, kd={self.kd}")
        if any(t <= 0 for t in self.torque_limits):
            raise ValueError("Robot.torque_limits must all be > 0")
        for i, (lo, hi, q0) in enumerate(zip(self.joint_lower, self.joint_upper, self.default_pose)):
            if not lo < q0 < hi:
                raise ValueError(f"Robot.default_pose[{i}]={q0} must lie inside the joint range ({lo}, {hi})")

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    @property
    def mjcf_path(self) -> str:
        return os.path.join(ASSETS_DIR, self.mjcf)

    @property
    def joint_action_scale(self) -> tuple[float, ...]:
        """Per-joint rad per unit action: action_scale, times hip_scale on the hips."""
        return tuple(
            self.action_scale * (self.hip_scale if i in self.hip_joint_ids else 1.0) for i in range(self.num_joints)
        )

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _per_leg(hip: float, thigh: float, calf: float) -> tuple[float, ...]:
    return (hip, thigh, calf) * 4


GO1 = Robot(
    name="go1",
    mjcf="go1_scene.xml",
    joint_names=tuple(f"{leg}_{part}_joint" for leg in LEGS for part in ("hip", "thigh", "calf")),
    # walk-these-ways default angles, in SDK order: right hips -0.1, left hips +0.1,
    # front thighs 0.8, rear thighs 1.0, calves -1.5.
    default_pose=(-0.1, 0.8, -1.5, 0.1, 0.8, -1.5, -0.1, 1.0, -1.5, 0.1, 1.0, -1.5),
    kp=20.0,
    kd=0.5,
    action_scale=0.25,
    hip_scale=0.5,
    torque_limits=_per_leg(23.7, 23.7, 35.55),
    joint_lower=_per_leg(-0.863, -0.686, -2.818),
    joint_upper=_per_leg(0.863, 4.501, -0.888),
    velocity_limits=_per_leg(30.1, 30.1, 20.06),
    trunk_body="trunk",
    hip_bodies=tuple(f"{leg}_hip" for leg in LEGS),
    thigh_bodies=tuple(f"{leg}_thigh" for leg in LEGS),
    calf_bodies=tuple(f"{leg}_calf" for leg in LEGS),
    foot_geoms=LEGS,
    nominal_mass=12.743448,
    # feet touch the floor at 0.3248 m in the default pose (data sheet); start 1.5 cm above
    init_height=0.34,
    # Unitree legged_sdk Safety::PositionLimit range for Go1 (go1_const.h)
    sdk_joint_lower=_per_leg(-1.047, -0.663, -2.721),
    sdk_joint_upper=_per_leg(1.047, 2.966, -0.837),
)

ANYMAL_C = Robot(
    name="anymal_c",
    mjcf="anymal_c_scene.xml",
    joint_names=tuple(f"{leg}_{part}" for leg in ANYMAL_LEGS for part in ("HAA", "HFE", "KFE")),
    # legged_gym anymal_c default_joint_angles. In the model's base-frame convention (every HAA
    # axis +x, every HFE/KFE axis +y) the signs are the same left and right, opposite front/hind.
    default_pose=(0.0, 0.4, -0.8, 0.0, 0.4, -0.8, 0.0, -0.4, 0.8, 0.0, -0.4, 0.8),
    # legged_gym AnymalCRoughCfg gains (inherited by AnymalCFlatCfg), used here with the plain PD
    # law (legged_gym's torque law when its actuator network is off)
    kp=80.0,
    kd=2.0,
    action_scale=0.5,
    hip_scale=1.0,
    # URDF effort / Menagerie forcerange
    torque_limits=(80.0,) * 12,
    # Menagerie ranges: HAA swings 0.72 rad inwards and 0.49 rad outwards on either side;
    # HFE and KFE are only limited to +-3 pi
    joint_lower=(-0.49, -9.42478, -9.42478, -0.72, -9.42478, -9.42478) * 2,
    joint_upper=(0.72, 9.42478, 9.42478, 0.49, 9.42478, 9.42478) * 2,
    # URDF velocity limit
    velocity_limits=(20.0,) * 12,
    trunk_body="base",
    hip_bodies=tuple(f"{leg}_HIP" for leg in ANYMAL_LEGS),
    thigh_bodies=tuple(f"{leg}_THIGH" for leg in ANYMAL_LEGS),
    calf_bodies=tuple(f"{leg}_SHANK" for leg in ANYMAL_LEGS),
    foot_geoms=tuple(f"{leg}_FOOT" for leg in ANYMAL_LEGS),
    nominal_mass=44.96518,
    # feet touch the floor at 0.54882 m in the default pose (data sheet); start 1.6 cm above
    init_height=0.565,
)

ROBOTS: Mapping[str, Robot] = {"go1": GO1, "anymal_c": ANYMAL_C}


def get_robot(name: str) -> Robot:
    """Returns the registered robot called `name` (see `ROBOTS`)."""
    try:
        return ROBOTS[name]
    except KeyError:
        raise ValueError(f"robot must be one of {sorted(ROBOTS)}, got {name!r}") from None
