"""Runs an exported ONNX policy in C MuJoCo (no JAX): the sim-to-sim check before hardware.

The loop is the training environment's, rebuilt from the policy's own ONNX metadata:

  control at 1 / control_dt (50 Hz); per control step `substeps` physics steps of the
  model's timestep (4 × 0.005 s). In every physics step the policy's actuator model
  (`egait.actuator`, from the metadata's `actuator`: the PD law
      τ = clip(Kp (q* − q) − Kd q̇, ±torque_limits),
  the Go1 actuator network or ANYmal-C's ANYdrive LSTM, each with its per-substep history)
  → data.ctrl (the 12 torque motors), with
  q* = joint_targets(action, default_pose, joint_action_scale, action_clip).
  A `Perturbation` changes what the policy did not train on: the actuator, the model's joint
  damping / friction loss / armature, the foot contact, a lag, the start.

  observation: egait.obs (gravity in the trunk frame from the trunk quaternion, command,
  q − q₀, q̇, a_{t−1}, a_{t−2}), history of `history_len` steps, oldest first, every row
  holding the first observation at the start. No observation noise.

  reset: keyframe "home" (trunk at init height, default pose, at rest); on a terrain tile,
  moved to its spawn point as high above the ground as the keyframe is above the floor.

  terrain: `Sim2Sim(terrain=NAME)` builds the model with the env's scene builder
  (`egait.scene`), the height field the MJX env trains on.

A run stops at a fall (`egait.metrics.fell_by_pose`: trunk height above the ground below it
< 0.15 m or projected
gravity z > −0.5, i.e. tilted more than 60°; or a non-finite state) unless
`stop_on_fall=False`. Everything logged is numpy, one row per control
step, so `egait.gait` and `egait.metrics` read it directly.

Video needs an OpenGL context: set MUJOCO_GL=egl (GPU or Mesa EGL) or MUJOCO_GL=osmesa
(CPU, package libosmesa6) before Python imports mujoco.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable
from typing import ClassVar

import numpy as np

from egait import actuator as act
from egait import ground as gnd
from egait.actuator import joint_targets
from egait.hw.policy_file import PolicyMetadata
from egait.metrics import fell_by_pose
from egait.obs import ObsSpec, projected_gravity, split_name
from egait.robots import GO1, ROBOTS, Robot

CONTACT_FORCE = 1.0  # N, normal force above which a foot is in contact (as walk-these-ways)

Command = np.ndarray | Callable[[float], np.ndarray]


@dataclasses.dataclass(frozen=True)
class Perturbation:
    """What a sim-to-sim run changes from the nominal model (None: leave it as it is).

    actuator: run this actuator model instead of the policy's own (egait.actuator.ACTUATORS).
    joint_damping (N·m·s/rad), joint_friction (N·m, friction loss), joint_armature (kg·m²):
      written into all actuated joints of the model.
    foot_solref: (time constant s, damping ratio); foot_solimp: (d_min, d_max, width m) of the
      foot geoms (the model's contact parameters for foot–floor contacts).
    lag_substeps: the target applied on each physics step is the one of this many physics
      steps ago (0–`substeps`·2).
    start_joint_noise: rad, uniform joint offsets from the default pose at reset;
      start_velocity: m/s, uniform planar trunk velocity at reset (both need a `seed`).
    """

    actuator: str | None = None
    joint_damping: float | None = None
    joint_friction: float | None = None
    joint_armature: float | None = None
    foot_solref: tuple[float, float] | None = None
    foot_solimp: tuple[float, float, float] | None = None
    lag_substeps: int = 0
    start_joint_noise: float = 0.0
    start_velocity: float = 0.0

    def __post_init__(self):
        if self.actuator is not None:
            act.check_actuator(self.actuator, "Perturbation.actuator")
        for f in ("joint_damping", "joint_friction", "joint_armature"):
            v = getattr(self, f)
            if v is not None and not (np.isfinite(v) and v >= 0):
                raise ValueError(f"Perturbation.{f} must be a finite value >= 0, got {v}")
        if not 0 <= self.lag_substeps <= 20:
            raise ValueError(f"Perturbation.lag_substeps must be in [0, 20], got {self.lag_substeps}")
        for f in ("start_joint_noise", "start_velocity"):
            if not getattr(self, f) >= 0:
                raise ValueError(f"Perturbation.{f} must be >= 0, got {getattr(self, f)}")

    def apply(self, model, dof_adr: np.ndarray, foot_ids: np.ndarray) -> None:
        """Writes the model changes into a C MuJoCo `model` (in place)."""
        for field, value in (("dof_damping", self.joint_damping), ("dof_frictionloss", self.joint_friction),
                             ("dof_armature", self.joint_armature)):
            if value is not None:
                getattr(model, field)[dof_adr] = value
        if self.foot_solref is not None:
            model.geom_solref[foot_ids] = self.foot_solref
        if self.foot_solimp is not None:
            model.geom_solimp[foot_ids, :3] = self.foot_solimp


def as_torque_motors(model, torque_limits: np.ndarray, act_ids: np.ndarray) -> None:
    """Turns the given actuators of a C MuJoCo `model` into plain torque motors (gain 1, no
    bias, ctrl range ±torque_limits), in place: for models that ship position servos
    (Menagerie / Playground), so that egait's own torque law drives them."""
    import mujoco

    model.actuator_gaintype[act_ids] = mujoco.mjtGain.mjGAIN_FIXED
    model.actuator_biastype[act_ids] = mujoco.mjtBias.mjBIAS_NONE
    model.actuator_gainprm[act_ids] = 0.0
    model.actuator_gainprm[act_ids, 0] = 1.0
    model.actuator_biasprm[act_ids] = 0.0
    model.actuator_gear[act_ids] = 0.0
    model.actuator_gear[act_ids, 0] = 1.0
    model.actuator_ctrllimited[act_ids] = 1
    model.actuator_ctrlrange[act_ids, 0] = -np.asarray(torque_limits)
    model.actuator_ctrlrange[act_ids, 1] = np.asarray(torque_limits)
    model.actuator_forcelimited[act_ids] = 0


MENAGERIE_GO1_SCENE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "assets", "menagerie_go1",
                                   "scene_mjx_feetonly_flat_terrain.xml")


def menagerie_go1_model():
    """MuJoCo Menagerie's Go1 as MuJoCo Playground ships it (feet-only flat scene, joint
    damping 0.5, armature 0.005, friction loss 0.3 / 1.0, stiff foot contact, 4 ms steps), from
    the copy inside egait (`egait/assets/menagerie_go1`, its license and source beside it),
    compiled in C MuJoCo with its visual meshes left out (they carry no mass), its position
    servos turned into torque motors. An independent model of the same robot.

    Returns:
      mujoco.MjModel.
    """
    import mujoco

    spec = mujoco.MjSpec.from_file(MENAGERIE_GO1_SCENE)
    for g in [g for g in spec.geoms if g.type == mujoco.mjtGeom.mjGEOM_MESH]:
        spec.delete(g)
    for m in list(spec.meshes):
        spec.delete(m)
    model = spec.compile()
    as_torque_motors(model, np.asarray(GO1.torque_limits), np.arange(model.nu))
    return model


@dataclasses.dataclass
class SimLog:
    """One run, one row per control step (N steps, J joints).

    Attributes:
      dt: control step (s).
      time: [N] time at the start of each control step (s).
      command: [N, 3] (v_x m/s, v_y m/s, ω_z rad/s).
      base_pos: [N, 3] trunk position in the world (m).
      base_quat: [N, 4] trunk orientation (w, x, y, z).
      base_lin_vel_world, base_lin_vel_body: [N, 3] trunk linear velocity (m/s).
      base_ang_vel_world, base_ang_vel_body: [N, 3] trunk angular velocity (rad/s).
      projected_gravity: [N, 3] gravity direction in the trunk frame.
      q, qd: [N, J] joint positions (rad) and velocities (rad/s).
      tau: [N, J] torques applied in the last physics step of the control step (N·m).
      actions: [N, J] policy actions (the one computed at this step).
      contacts: [N, 4] bool, foot (LEGS order) touching the floor with a normal force > 1 N,
        from the contact list of the latest physics step.
      power: [N] Σ|τ||q̇| averaged over the physics steps of the control step (W).
      fell: whether the run ended in a fall.
      fall_time: time of the fall (s), nan if none.
    All quantities but `actions`, `tau` and `power` are sampled at the start of the step,
    i.e. what the policy observed.
    """

    dt: float
    time: np.ndarray
    command: np.ndarray
    base_pos: np.ndarray
    base_quat: np.ndarray
    base_lin_vel_world: np.ndarray
    base_lin_vel_body: np.ndarray
    base_ang_vel_world: np.ndarray
    base_ang_vel_body: np.ndarray
    projected_gravity: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    actions: np.ndarray
    contacts: np.ndarray
    power: np.ndarray
    fell: bool = False
    fall_time: float = float("nan")

    ARRAYS: ClassVar[tuple[str, ...]] = (
        "time",
        "command",
        "base_pos",
        "base_quat",
        "base_lin_vel_world",
        "base_lin_vel_body",
        "base_ang_vel_world",
        "base_ang_vel_body",
        "projected_gravity",
        "q",
        "qd",
        "tau",
        "actions",
        "contacts",
        "power",
    )

    def __len__(self) -> int:
        return len(self.time)

    def save(self, path: str) -> str:
        """Writes every field to a compressed .npz file."""
        np.savez_compressed(
            path, dt=self.dt, fell=self.fell, fall_time=self.fall_time, **{k: getattr(self, k) for k in self.ARRAYS}
        )
        return path

    @classmethod
    def load(cls, path: str) -> SimLog:
        with np.load(path) as f:
            return cls(
                dt=float(f["dt"]),
                fell=bool(f["fell"]),
                fall_time=float(f["fall_time"]),
                **{k: f[k] for k in cls.ARRAYS},
            )


class OpenGLUnavailable(RuntimeError):
    """Rendering was asked for, but MuJoCo could not create an OpenGL context."""


def _gl_error(err: Exception, what: str = "MuJoCo could not create an OpenGL context") -> OpenGLUnavailable:
    backend = os.environ.get("MUJOCO_GL", "<unset: glfw, needs a display>")
    return OpenGLUnavailable(
        f"{what} (MUJOCO_GL={backend}): {err!r}. Set MUJOCO_GL=egl "
        "(needs libEGL, e.g. a GPU driver or Mesa's libegl1) or MUJOCO_GL=osmesa (CPU; apt install libosmesa6) "
        "in the environment before Python imports mujoco."
    )


def _import_mujoco():
    """Imports mujoco; a MUJOCO_GL backend whose library is missing already fails here."""
    try:
        import mujoco
    except (ImportError, AttributeError, OSError) as err:
        backend = os.environ.get("MUJOCO_GL")
        if backend:
            raise _gl_error(err, "importing mujoco failed: the GL backend's library did not load") from err
        raise
    return mujoco


class Sim2Sim:
    """A C MuJoCo model of the robot, ready to run ONNX policies.

    Args:
      policy: an `egait.hw.onnx_policy.OnnxPolicy` (or any callable obs [1, obs_dim] → [1, J],
        then pass `metadata`).
      robot: names of joints, feet and trunk (default: the robot the metadata names, else
        Go1); gains and limits come from the policy metadata where present.
      mjcf_path: scene file (default robot.mjcf_path).
      metadata: overrides / replaces `policy.metadata`. The result is checked and read as the
        hardware runner reads it (`egait.hw.policy_file.PolicyMetadata`; a missing or bad
        field raises its PolicyFileError); without any metadata, the robot's own constants.
      keyframe: reset keyframe name.
      model: a compiled C MuJoCo model to use instead of `mjcf_path` (e.g.
        `menagerie_go1_model()`); it is changed in place by a perturbation.
      perturbation: a `Perturbation` (default: none).
      seed: seeds the perturbed start (`Perturbation.start_*`).
      terrain: a terrain of `egait.terrain.TERRAINS`: the model is then the training scene
        builder's (`egait.scene.build_model`, map drawn from `terrain_seed`), the very height
        field the MJX env trains on; "flat" (default) is the scene file. Ignored with `model`.
      tile: (level, column) of the terrain tile to start on: the robot is placed at its spawn
        point (the tile centre), as high above the ground as the keyframe stands above the
        floor plane (`egait.terrain.spawn_lift`). None starts at the keyframe's own place.
    """

    def __init__(
        self,
        policy,
        robot: Robot | None = None,
        mjcf_path: str | None = None,
        metadata: dict | None = None,
        keyframe: str = "home",
        model=None,
        perturbation: Perturbation | None = None,
        seed: int = 0,
        terrain: str = "flat",
        terrain_seed: int = 0,
        tile: tuple[int, int] | None = None,
    ):
        mujoco = _import_mujoco()
        from egait import scene

        self._mj = mujoco
        self.policy = policy
        meta = dict(getattr(policy, "metadata", {}) or {})
        meta.update(metadata or {})
        self.metadata = meta
        self.robot = robot = robot or metadata_robot(meta)
        path = mjcf_path or robot.mjcf_path
        self.terrain_map = None
        if model is None and terrain != "flat":
            if mjcf_path is not None:
                raise ValueError(f"terrain {terrain!r} builds the robot's own scene; it takes no mjcf_path")
            model = scene.build_model(robot, terrain, terrain_seed)
            self.terrain_map = scene.terrain_map(terrain, terrain_seed)
            path = f"{robot.name} on terrain {terrain!r}"
        elif model is None:
            if not os.path.exists(path):
                raise FileNotFoundError(f"MJCF model not found: {path}")
            model = mujoco.MjModel.from_xml_path(path)
        else:
            path = "the given model"
        self._spawn_xy = None
        if tile is not None:
            if self.terrain_map is None:
                raise ValueError("tile needs a terrain other than 'flat'")
            rows, cols = self.terrain_map.spawn_points.shape[:2]
            if not (0 <= tile[0] < rows and 0 <= tile[1] < cols):
                raise ValueError(f"tile must be (level, column) in [0, {rows}) x [0, {cols}), got {tile}")
            self._spawn_xy = np.asarray(self.terrain_map.spawn_points[tile[0], tile[1], :2], np.float64)
        self.ground = gnd.from_terrain_map(np, self.terrain_map)
        self.model = model
        self.data = mujoco.MjData(self.model)
        self.perturbation = perturbation or Perturbation()
        self._rng = np.random.default_rng(seed)
        m = self.model

        if meta:  # checked and typed as the hardware runner reads it (PolicyFileError names a bad field)
            typed = PolicyMetadata.from_dict(meta)
            self.obs_spec, joint_names = typed.obs_spec, typed.joint_names
            extra = split_name(self.obs_spec.name)[1]
            if extra:  # computed by their modules' functions over MJX data: the MJX env alone has them
                raise UnplayablePolicy(f"the policy observes {list(extra)}, observation terms of an extension module "
                                 "that only the MJX env computes; C MuJoCo cannot play it (evaluate it with "
                                 "egait.eval or examples/reproduce.py)")
            # float64 as written: PolicyMetadata rounds these to the float32 the runner sends
            default_pose, joint_action_scale = meta["default_pose"], meta["joint_action_scale"]
            kp, kd, torque_limits = typed.kp, typed.kd, typed.torque_limits
            self.action_clip, control_dt, trained_actuator = typed.action_clip, typed.control_dt, typed.actuator
        else:  # a plain callable without metadata: the robot's own constants
            self.obs_spec, joint_names = ObsSpec.for_joints(robot.num_joints), robot.joint_names
            default_pose, joint_action_scale = robot.default_pose, robot.joint_action_scale
            kp, kd, torque_limits = robot.kp, robot.kd, robot.torque_limits
            self.action_clip, control_dt, trained_actuator = 10.0, 0.02, "pd"
        joint_names = tuple(joint_names)
        self.num_joints = len(joint_names)
        self.default_pose = np.asarray(default_pose, np.float64)
        self.joint_action_scale = np.asarray(joint_action_scale, np.float64)
        self.kp = np.broadcast_to(np.asarray(kp, np.float64), (self.num_joints,))
        self.kd = np.broadcast_to(np.asarray(kd, np.float64), (self.num_joints,))
        self.torque_limits = np.asarray(torque_limits, np.float64)
        self.actuator = act.check_actuator(self.perturbation.actuator or trained_actuator, "actuator")
        self._net = act.load_network(self.actuator)
        self._act_hist = act.init_history(np, len(joint_names), np.float64, self.actuator)
        self._targets: list[np.ndarray] = []
        self.control_dt = float(control_dt)
        substeps = self.control_dt / m.opt.timestep
        if abs(substeps - round(substeps)) > 1e-6:
            raise ValueError(f"control_dt {self.control_dt} is not a multiple of the model timestep {m.opt.timestep}")
        self.substeps = round(substeps)

        def ids(kind, names):
            out = []
            for n in names:
                i = mujoco.mj_name2id(m, kind, n)
                if i < 0:
                    raise ValueError(f"{path} has no {kind.name.lower().replace('mjobj_', '')} named {n!r}")
                out.append(i)
            return np.asarray(out)

        jids = ids(mujoco.mjtObj.mjOBJ_JOINT, joint_names)
        self.qpos_adr = m.jnt_qposadr[jids]
        self.dof_adr = m.jnt_dofadr[jids]
        # the actuator driving each joint, in joint order
        actuators = []
        for j in jids:
            match = np.flatnonzero((m.actuator_trntype == mujoco.mjtTrn.mjTRN_JOINT) & (m.actuator_trnid[:, 0] == j))
            if len(match) != 1:
                raise ValueError(
                    f"joint {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j)} needs exactly one actuator"
                )
            actuators.append(match[0])
        self.act_ids = np.asarray(actuators)
        self.gear = m.actuator_gear[self.act_ids, 0].copy()
        self.trunk_id = int(ids(mujoco.mjtObj.mjOBJ_BODY, [robot.trunk_body])[0])
        free = np.flatnonzero((m.jnt_type == mujoco.mjtJoint.mjJNT_FREE) & (m.jnt_bodyid == self.trunk_id))
        if len(free) != 1:
            raise ValueError(f"body {robot.trunk_body!r} needs a free joint")
        self.base_qpos = m.jnt_qposadr[free[0]]
        self.base_dof = m.jnt_dofadr[free[0]]
        self.foot_ids = ids(mujoco.mjtObj.mjOBJ_GEOM, robot.foot_geoms)
        self.key_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, keyframe)
        if self.key_id < 0:
            raise ValueError(f"{path} has no keyframe named {keyframe!r}")
        self._force = np.zeros(6)
        self.perturbation.apply(m, self.dof_adr, self.foot_ids)

    # --- state readout -------------------------------------------------------------------

    def reset(self) -> None:
        """Keyframe reset (plus the perturbation's random start), then forward kinematics;
        the actuator history and the lag buffer start empty."""
        self._mj.mj_resetDataKeyframe(self.model, self.data, self.key_id)
        p = self.perturbation
        if p.start_joint_noise > 0:
            self.data.qpos[self.qpos_adr] += self._rng.uniform(-p.start_joint_noise, p.start_joint_noise,
                                                              len(self.qpos_adr))
        if p.start_velocity > 0:
            self.data.qvel[self.base_dof : self.base_dof + 2] = self._rng.uniform(-p.start_velocity,
                                                                                  p.start_velocity, 2)
        if self._spawn_xy is not None:
            self._place_on_tile()
        self._mj.mj_forward(self.model, self.data)
        self._act_hist = act.init_history(np, self.num_joints, np.float64, self.actuator)
        self._targets = []

    def _place_on_tile(self) -> None:
        """Moves the reset pose (standing on the plane z = 0) to the tile's spawn point, raised
        as the env's reset raises it (`egait.ground.spawn_shift`)."""
        d, base = self.data, self.base_qpos
        self._mj.mj_kinematics(self.model, d)
        feet = d.geom_xpos[self.foot_ids].copy()
        shift = gnd.spawn_shift(np, self.ground, feet, self._spawn_xy - d.qpos[base : base + 2])
        d.qpos[base : base + 2] = self._spawn_xy
        d.qpos[base + 2] += float(shift[2])

    def ground_height(self, xy) -> np.ndarray:
        """Ground height [...] m under world points xy [..., 2] m (`egait.ground.height`; 0
        without a terrain map)."""
        return gnd.height(np, self.ground, np.asarray(xy, np.float64))

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        return self.data.qpos[self.qpos_adr].copy(), self.data.qvel[self.dof_adr].copy()

    def base_quat(self) -> np.ndarray:
        return self.data.qpos[self.base_qpos + 3 : self.base_qpos + 7].copy()

    def foot_contacts(self) -> np.ndarray:
        """bool [4]: foot geom touching a geom of the world body with normal force > 1 N."""
        d, m = self.data, self.model
        out = np.zeros(len(self.foot_ids), bool)
        for i in range(d.ncon):
            con = d.contact[i]
            g1, g2 = con.geom1, con.geom2
            for k, foot in enumerate(self.foot_ids):
                other = g2 if g1 == foot else g1 if g2 == foot else -1
                if other >= 0 and m.geom_bodyid[other] == 0:
                    self._mj.mj_contactForce(m, d, i, self._force)
                    if self._force[0] > CONTACT_FORCE:
                        out[k] = True
        return out

    def joint_targets(self, action) -> np.ndarray:
        """PD joint targets of a raw action [J]: q* = q₀ + scale · clip(a, ±action_clip), rad."""
        return joint_targets(np, action, self.default_pose, self.joint_action_scale, self.action_clip)

    def torques(self, q_target: np.ndarray) -> np.ndarray:
        """The actuator's torque for one physics step at the current state, clipped to
        ±torque_limits; the perturbation's lag delays `q_target` by its substeps. Advances the
        actuator network's history (call once per physics step)."""
        self._targets.append(np.asarray(q_target, np.float64))
        lag = self.perturbation.lag_substeps
        del self._targets[: max(0, len(self._targets) - lag - 1)]
        target = self._targets[0]
        q, qd = self.joint_state()
        if self._net is None:
            raw = act.pd_torque(np, target, q, qd, self.kp, self.kd)
        else:
            raw, self._act_hist = act.network_step(np, self._net, self._act_hist, target, q, qd)
        return act.applied_torque(np, raw, 1.0, self.torque_limits)

    def hold(self, seconds: float) -> None:
        """Holds the default pose with the PD law (e.g. to settle after reset)."""
        for _ in range(round(seconds / self.model.opt.timestep)):
            self.data.ctrl[self.act_ids] = self.torques(self.default_pose) / self.gear
            self._mj.mj_step(self.model, self.data)

    # --- the loop --------------------------------------------------------------------------

    def run(
        self,
        command: Command,
        seconds: float,
        settle_s: float = 0.0,
        stop_on_fall: bool = True,
        video: str | None = None,
        video_fps: int = 25,
        video_size: tuple[int, int] = (480, 640),
        camera: str = "track",
        restart_on_fall: bool = False,
        on_step: Callable[[int, Sim2Sim], bool] | None = None,
    ) -> SimLog:
        """Runs the policy from reset.

        Args:
          command: (v_x, v_y, ω_z) constant, or [N, 3] one row per control step (the last row
            is held), or a function of time (s) → (3,), called when its step comes.
          seconds: duration (s).
          settle_s: hold the default pose this long after reset before the policy starts
            (not logged); 0 starts as training does.
          stop_on_fall: end the run at a fall.
          restart_on_fall: instead, reset the robot at a fall and go on (`fell` and
            `fall_time` record the first fall).
          on_step: called after every control step with (step index, this Sim2Sim); the run
            ends when it returns False (a viewer's window closed).
          video: optional .mp4 path (needs imageio[ffmpeg] and OpenGL, see module docstring).
          video_fps: frames per second; a divisor of the control rate (software GL renders
            about 3 frames/s at 640×480, so the default is 25).
          video_size: (height, width) in pixels.
          camera: camera name ("track" follows the trunk).
        Returns:
          SimLog.
        """
        mj, m, d = self._mj, self.model, self.data
        n_steps = round(seconds / self.control_dt)
        command_at = _command_source(command, n_steps, self.control_dt)
        J = self.num_joints
        log = {k: [] for k in SimLog.ARRAYS}

        renderer = writer = None
        if video:
            renderer, writer, scene_option, every = self._open_video(video, video_fps, video_size)
        try:
            self.reset()
            if settle_s > 0:
                self.hold(settle_s)
            last_action = np.zeros(J, np.float32)
            prev_action = np.zeros(J, np.float32)
            history = None
            fell, fall_time = False, float("nan")
            for k in range(n_steps):
                cmd = command_at(k)
                quat = self.base_quat()
                q, qd = self.joint_state()
                grav = projected_gravity(np, quat)
                rot = np.empty(9)
                mj.mju_quat2Mat(rot, quat)
                rot = rot.reshape(3, 3)
                v_world = d.qvel[self.base_dof : self.base_dof + 3].copy()
                w_body = d.qvel[self.base_dof + 3 : self.base_dof + 6].copy()  # free joint: local frame
                # every signal an observation set may read (egait.obs.OBSERVATIONS); the spec takes its own
                signals = dict(gravity=grav, command=cmd, joint_pos=q - self.default_pose, joint_vel=qd,
                               action=last_action, last_action=prev_action, base_lin_vel=rot.T @ v_world,
                               base_ang_vel=w_body)
                step_obs = self.obs_spec.step(np, **{n: signals[n] for n in self.obs_spec.names})
                history = (
                    self.obs_spec.init_history(np, step_obs)
                    if history is None
                    else self.obs_spec.push(np, history, step_obs)
                )
                obs = self.obs_spec.flatten(history)[None]
                action = np.asarray(self.policy(obs), np.float32).reshape(-1)[:J]
                q_target = self.joint_targets(action)

                log["time"].append(k * self.control_dt)
                log["command"].append(cmd)
                log["base_pos"].append(d.qpos[self.base_qpos : self.base_qpos + 3].copy())
                log["base_quat"].append(quat)
                log["base_lin_vel_world"].append(v_world)
                log["base_lin_vel_body"].append(rot.T @ v_world)
                log["base_ang_vel_world"].append(rot @ w_body)
                log["base_ang_vel_body"].append(w_body)
                log["projected_gravity"].append(grav)
                log["q"].append(q)
                log["qd"].append(qd)
                log["contacts"].append(self.foot_contacts())
                log["actions"].append(action)

                energy = 0.0
                for _ in range(self.substeps):
                    tau = self.torques(q_target)
                    energy += float(act.mechanical_power(np, tau, d.qvel[self.dof_adr]))
                    d.ctrl[self.act_ids] = tau / self.gear
                    mj.mj_step(m, d)
                log["tau"].append(tau)
                log["power"].append(energy / self.substeps)
                prev_action, last_action = last_action, action

                if writer is not None and k % every == 0:
                    renderer.update_scene(d, camera=camera, scene_option=scene_option)
                    writer.append_data(renderer.render())

                height = gnd.height_above(np, self.ground, d.xpos[self.trunk_id])
                gz = projected_gravity(np, self.base_quat())[2]
                if not np.all(np.isfinite(d.qpos)) or fell_by_pose(np, height, gz):
                    fell, fall_time = True, fall_time if fell else (k + 1) * self.control_dt
                    if restart_on_fall:  # a new episode: the robot, its actuator and its history
                        self.reset()
                        history, last_action, prev_action = None, np.zeros(J, np.float32), np.zeros(J, np.float32)
                    elif stop_on_fall:
                        break
                if on_step is not None and on_step(k, self) is False:
                    break
        finally:
            if writer is not None:
                writer.close()
            if renderer is not None:
                renderer.close()

        widths = {
            "time": (),
            "power": (),
            "command": (3,),
            "base_quat": (4,),
            "contacts": (4,),
            "q": (J,),
            "qd": (J,),
            "tau": (J,),
            "actions": (J,),
        }
        arrays = {
            key: np.asarray(rows, dtype=bool if key == "contacts" else np.float64).reshape(
                (len(rows),) + widths.get(key, (3,))
            )
            for key, rows in log.items()
        }
        return SimLog(dt=self.control_dt, fell=fell, fall_time=fall_time, **arrays)

    def _open_video(self, path, fps, size):
        control_hz = round(1.0 / self.control_dt)
        if fps <= 0 or control_hz % fps:
            raise ValueError(f"video_fps must divide the control rate {control_hz} Hz, got {fps}")
        try:
            import imageio.v2 as imageio
        except ImportError as err:
            raise ImportError(
                "video writing needs imageio and imageio-ffmpeg: pip install imageio imageio-ffmpeg"
            ) from err
        height, width = size
        m = self.model
        # the offscreen framebuffer must hold the frame
        m.vis.global_.offwidth = max(m.vis.global_.offwidth, width)
        m.vis.global_.offheight = max(m.vis.global_.offheight, height)
        try:
            renderer = self._mj.Renderer(m, height=height, width=width)
        except Exception as err:  # the GL backends raise various types
            raise _gl_error(err) from err
        option = self._mj.MjvOption()
        option.geomgroup[3] = 1  # the collision geoms carry the robot's look
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        try:
            writer = imageio.get_writer(path, fps=fps, codec="libx264", quality=7, macro_block_size=16)
        except Exception:
            renderer.close()
            raise
        return renderer, writer, option, control_hz // fps


class UnplayablePolicy(ValueError):
    """A policy file that C MuJoCo cannot play (one line)."""


def metadata_robot(metadata: dict) -> Robot:
    """The robot a policy's metadata names (`robot`), Go1 for metadata without one; an
    unknown name is the metadata's PolicyFileError."""
    name = metadata.get("robot")
    if name is None:
        return GO1
    if isinstance(name, str) and name in ROBOTS:
        return ROBOTS[name]
    return PolicyMetadata.from_dict(metadata).robot  # raises the checker's error naming the field


def _command_source(command: Command, n_steps: int, dt: float) -> Callable[[int], np.ndarray]:
    """The command (3,) of each control step k: rows precomputed from a constant or [N, 3],
    a function of time read when its step comes (so that it may follow live input)."""
    if callable(command):
        return lambda k: np.asarray(command(k * dt), np.float64).reshape(3)
    rows = _command_rows(command, n_steps, dt)
    return lambda k: rows[k]


def _command_rows(command: Command, n_steps: int, dt: float) -> np.ndarray:
    """[n_steps, 3] commands from a constant, per-step rows or a function of time."""
    if callable(command):
        rows = np.asarray([np.asarray(command(k * dt), np.float64).reshape(3) for k in range(n_steps)])
        return rows.reshape(n_steps, 3)
    c = np.asarray(command, np.float64)
    if c.shape == (3,):
        return np.tile(c, (n_steps, 1))
    if c.ndim == 2 and c.shape[1] == 3 and len(c) > 0:
        if len(c) >= n_steps:
            return c[:n_steps].copy()
        return np.concatenate([c, np.tile(c[-1], (n_steps - len(c), 1))])
    raise ValueError(f"command must be (3,), [N, 3] or a function of time, got shape {c.shape}")


def ramp(
    start: float, stop: float, seconds: float, yaw_rate: float = 0.0, vy: float = 0.0, hold_s: float = 0.0
) -> Callable[[float], np.ndarray]:
    """A v_x command ramp: hold `start` for hold_s, then linear to `stop` over `seconds`.

    The paper's Fig. 2 run accelerates at 0.5 m/s² from 0 to 2.5 m/s: ramp(0, 2.5, 5).
    """
    if not seconds > 0:
        raise ValueError(f"seconds must be > 0, got {seconds}")

    def command(t: float) -> np.ndarray:
        s = np.clip((t - hold_s) / seconds, 0.0, 1.0)
        return np.array([start + (stop - start) * s, vy, yaw_rate])

    return command


AGENTS = ("zero", "random")


@dataclasses.dataclass
class Agent:
    """A policy without a file, for a first look at a robot, its terrain and its actuator:
    "zero" holds the default pose (every action 0), "random" draws every action of every
    control step uniformly from [−1, 1] (seeded). `metadata` is what an export for the robot
    carries (`egait.export.robot_metadata`), so the loop runs it as it runs an ONNX policy.

    Call it with obs [batch, obs_dim] to get actions [batch, J]."""

    name: str
    metadata: dict
    rng: np.random.Generator

    def __call__(self, obs) -> np.ndarray:
        shape = (np.asarray(obs).shape[0], len(self.metadata["joint_names"]))
        if self.name == "zero":
            return np.zeros(shape, np.float32)
        return self.rng.uniform(-1.0, 1.0, shape).astype(np.float32)


def make_agent(name: str, robot: Robot = GO1, actuator: str = "pd", seed: int = 0) -> Agent:
    """The sanity agent `name` (AGENTS) for `robot` driven by `actuator` (egait.actuator), at
    the training env's control rate (50 Hz) and action clip (10)."""
    from egait.export import robot_metadata

    if name not in AGENTS:
        raise ValueError(f"agent must be one of {list(AGENTS)}, got {name!r}")
    act.check_actuator_robot(actuator, robot.name)
    meta = robot_metadata(robot, ObsSpec.for_joints(robot.num_joints), control_dt=0.02, action_clip=10.0,
                          cfg_hash=f"agent-{name}", actuator=actuator)
    return Agent(name=name, metadata=meta, rng=np.random.default_rng(seed))


def run_policy(
    policy_or_path,
    command: Command,
    seconds: float,
    robot: Robot | None = None,
    mjcf_path: str | None = None,
    terrain: str = "flat",
    terrain_seed: int = 0,
    tile: tuple[int, int] | None = None,
    **run_kwargs,
) -> SimLog:
    """Loads a policy (an OnnxPolicy or a .onnx path) and runs it once on `terrain` (starting
    on `tile`, see `Sim2Sim`), on the robot its metadata names unless `robot` is given; see
    `Sim2Sim.run`."""
    policy = policy_or_path
    if isinstance(policy_or_path, (str, os.PathLike)):
        from egait.hw.onnx_policy import open_policy

        policy = open_policy(os.fspath(policy_or_path))
    sim = Sim2Sim(policy, robot=robot, mjcf_path=mjcf_path, terrain=terrain, terrain_seed=terrain_seed, tile=tile)
    return sim.run(command, seconds, **run_kwargs)
