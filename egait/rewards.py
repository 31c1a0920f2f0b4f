"""The paper's reward: (R_motion + α_en · R_en) · exp(−R_aux), one small pure function per term.

Every term is a function `f(inputs: RewardInputs, cfg: RewardConfig) -> [...]` returning the
*unscaled* value f_k. The composition of the authors' released code (walk-these-ways'
``only_positive_rewards_ji22_style`` with σ_neg = dt) is

    R = dt · (Σ_{s_k > 0} s_k f_k) · exp(Σ_{s_k < 0} s_k f_k)

which is the paper's (R_motion + α_en R_en) · exp(−R_aux) with R_aux = −Σ_{s_k<0} s_k f_k.
No gait terms, no clock inputs: gaits must emerge from tracking + energy.

`RewardConfig.composition = "additive"` is legged_gym's instead (the baseline the paper compares
ANYmal-C with): R = max(0, dt · Σ_k s_k f_k) over every term, positive and negative
(`only_positive_rewards`). legged_gym's `feet_air_time` term, a gait prior the paper's reward
does not have, needs each foot's air time, which the env carries from step to step
(`next_feet_air_time`).

`TERMS` is the registry of the built-in terms, one `RewardTerm` each (name, function,
positive or auxiliary, default scale): a term's name is its scale's key (a RewardConfig field
for a built-in positive term, an `aux_scales` key for a built-in penalty) and its key in the
logged terms. Research code adds its own terms the same way, in a module that a config names
(`EnvConfig.extensions`, `egait.extensions`): `registry(extensions)` is the built-in terms and
that config's own, so a term is only ever computed by a run whose config names its module.

All functions are shape-polymorphic over leading batch dimensions and jittable.
"""

from __future__ import annotations

import types
from typing import Callable, Mapping

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from egait import actuator as act
from egait import extensions as ext
from egait.config import RELEASED_AUX_SCALES, RewardConfig
from egait.extensions import RewardTerm  # noqa: F401 (the registration's class, importable from here)


@struct.dataclass
class RewardInputs:
    """What a reward term reads of one control step (SI units), after the step's physics.

    legged_gym's terms read the same quantities: base position and height (`base_pos`,
    `base_height`), velocities, orientation, joint state, torques, actions, feet positions and
    contacts. Contact *forces* are not among them: egait detects contact geometrically (a
    foot within `EnvConfig.contact_margin` of the ground; `foot_height`), without solver
    forces. Shapes are given for one env; any leading batch dims are allowed.
    """

    command: jax.Array  # [3] v_x, v_y (m/s), ω_z (rad/s)
    base_pos: jax.Array  # [3] m, trunk position in the world frame
    base_quat: jax.Array  # [4] trunk orientation (w, x, y, z), world frame
    base_height: jax.Array  # [] m, trunk height above the ground below it (its z on flat ground)
    base_lin_vel: jax.Array  # [3] m/s, trunk frame
    base_ang_vel: jax.Array  # [3] rad/s, trunk frame
    projected_gravity: jax.Array  # [3] unit gravity in the trunk frame
    joint_pos: jax.Array  # [J] rad
    joint_vel: jax.Array  # [J] rad/s
    last_joint_vel: jax.Array  # [J] rad/s, previous control step
    torques: jax.Array  # [J] N·m, applied (clipped) on the last substep
    action: jax.Array  # [J] a_t (clipped)
    last_action: jax.Array  # [J] a_{t−1}
    last_last_action: jax.Array  # [J] a_{t−2}
    joint_action_scale: jax.Array  # [J] rad per unit action
    joint_lower: jax.Array  # [J] rad, hard range
    joint_upper: jax.Array  # [J] rad
    step: jax.Array  # [] int, control steps since the episode start (0 on the first step)
    collisions: jax.Array  # [] number of thigh/calf bodies touching the ground
    foot_contact: jax.Array  # [4] bool
    last_foot_contact: jax.Array  # [4] bool
    foot_vel_xy: jax.Array  # [4, 2] m/s, world frame
    foot_pos: jax.Array  # [4, 3] m, foot sphere centres, world frame
    foot_height: jax.Array  # [4] m, each foot's clearance above the ground (0: touching)
    feet_air_time: jax.Array  # [4] s, each foot's time in the air before this step (`next_feet_air_time`)
    dt: float = struct.field(pytree_node=False, default=0.02)


# ---------------------------------------------------------------------------------------------
# The energy term (public API for research code)


def _check_positive(name: str, value) -> None:
    # concrete numbers only (Python or numpy scalars); traced values cannot be checked here
    if isinstance(value, (int, float, np.number)) and not value > 0:
        raise ValueError(f"energy: {name} must be > 0, got {value}")


def energy(torques, joint_vel, lin_vel_x, ang_vel_z, *, sigma_lin=1000.0, sigma_ang=500.0, clip_lin=0.2,
           clip_ang=0.2):
    """The paper's distance-averaged energy reward, as in the authors' released code.

        R_en = exp(−Σ_i |τ_i||q̇_i| / (σ_lin · max(|v_x|, c_lin) + σ_ang · max(|ω_z|, c_ang)))

    Args:
      torques: [..., n_joints] applied joint torques (N·m).
      joint_vel: [..., n_joints] joint velocities (rad/s).
      lin_vel_x: [...] measured forward base velocity (m/s).
      ang_vel_z: [...] measured yaw rate (rad/s).
      sigma_lin, sigma_ang: the paper's σ_x = 1000, σ_z = 500 (W per m/s, W per rad/s).
      clip_lin, clip_ang: velocity clamps (0.2) that keep the divider away from zero at
        standstill (released code; not in the paper's formula).
    Returns:
      [...] in (0, 1]; differentiable everywhere (the clamps keep the divider ≥ 0.2·σ).
    Raises:
      ValueError: a sigma or clip that is not > 0 (checked when given as a Python number).
    """
    for name, value in (("sigma_lin", sigma_lin), ("sigma_ang", sigma_ang), ("clip_lin", clip_lin),
                        ("clip_ang", clip_ang)):
        _check_positive(name, value)
    power = act.mechanical_power(jnp, torques, joint_vel)
    divider = sigma_lin * jnp.maximum(jnp.abs(lin_vel_x), clip_lin) + sigma_ang * jnp.maximum(
        jnp.abs(ang_vel_z), clip_ang)
    return jnp.exp(-power / divider)


# ---------------------------------------------------------------------------------------------
# Positive terms (R_motion and R_en)


def tracking_lin_vel(x: RewardInputs, cfg: RewardConfig):
    """exp(−‖cmd_xy − v_xy‖² / σ): planar velocity tracking (includes v_y)."""
    err = jnp.sum(jnp.square(x.command[..., :2] - x.base_lin_vel[..., :2]), axis=-1)
    return jnp.exp(-err / cfg.tracking_sigma)


def tracking_ang_vel(x: RewardInputs, cfg: RewardConfig):
    """exp(−(cmd_ωz − ω_z)² / σ): yaw-rate tracking."""
    err = jnp.square(x.command[..., 2] - x.base_ang_vel[..., 2])
    return jnp.exp(-err / cfg.tracking_sigma)


def energy_term(x: RewardInputs, cfg: RewardConfig):
    """`energy` on the measured base velocity, with the configured σ and clamps."""
    return energy(x.torques, x.joint_vel, x.base_lin_vel[..., 0], x.base_ang_vel[..., 2],
                  sigma_lin=cfg.energy_sigma_lin, sigma_ang=cfg.energy_sigma_ang,
                  clip_lin=cfg.energy_clip_lin, clip_ang=cfg.energy_clip_ang)


# legged_gym's `_reward_feet_air_time`: a step is rewarded by how much its air time exceeds
# this (s), and not at all while the planar command is below FEET_AIR_TIME_MIN_COMMAND (m/s)
FEET_AIR_TIME_TARGET = 0.5
FEET_AIR_TIME_MIN_COMMAND = 0.1


def _filtered_contact(x: RewardInputs) -> jax.Array:
    """[..., 4] bool: in contact now or on the last step (legged_gym's `contact_filt`)."""
    return jnp.logical_or(x.foot_contact, x.last_foot_contact)


def feet_air_time(x: RewardInputs, cfg: RewardConfig):
    """legged_gym's air-time term: Σ_feet (t_air + dt − 0.5) · first_contact (s), zeroed when
    ‖cmd_xy‖ ≤ 0.1 m/s. A foot makes first contact when it was in the air (t_air > 0) and is in
    contact now or was on the last step; t_air is its air time before this step. Negative for
    steps shorter than 0.5 s."""
    contact = _filtered_contact(x)
    first_contact = (x.feet_air_time > 0.0) & contact
    air = x.feet_air_time + x.dt
    reward = jnp.sum((air - FEET_AIR_TIME_TARGET) * first_contact, axis=-1)
    moving = jnp.linalg.norm(x.command[..., :2], axis=-1) > FEET_AIR_TIME_MIN_COMMAND
    return reward * moving


def next_feet_air_time(air_time, foot_contact, last_foot_contact, dt):
    """Each foot's air time after a step, as legged_gym updates it: t_air + dt, reset to 0 for a
    foot in contact now or on the last step.

    Args:
      air_time: [..., 4] s before the step; foot_contact, last_foot_contact: [..., 4] bool.
      dt: control period (s).
    Returns:
      [..., 4] s.
    """
    return (air_time + dt) * ~jnp.logical_or(foot_contact, last_foot_contact)


# ---------------------------------------------------------------------------------------------
# Auxiliary terms (R_aux); each returns a non-negative penalty f_k, scaled by s_k < 0


def lin_vel_z(x: RewardInputs, cfg: RewardConfig):
    """v_z² (m²/s²)."""
    return jnp.square(x.base_lin_vel[..., 2])


def ang_vel_xy(x: RewardInputs, cfg: RewardConfig):
    """ω_x² + ω_y² (rad²/s²)."""
    return jnp.sum(jnp.square(x.base_ang_vel[..., :2]), axis=-1)


def orientation(x: RewardInputs, cfg: RewardConfig):
    """g_x² + g_y² of the projected gravity: 0 when the trunk is level."""
    return jnp.sum(jnp.square(x.projected_gravity[..., :2]), axis=-1)


def torques(x: RewardInputs, cfg: RewardConfig):
    """Σ τ² (N²·m²)."""
    return jnp.sum(jnp.square(x.torques), axis=-1)


def dof_vel(x: RewardInputs, cfg: RewardConfig):
    """Σ q̇² (rad²/s²)."""
    return jnp.sum(jnp.square(x.joint_vel), axis=-1)


def dof_acc(x: RewardInputs, cfg: RewardConfig):
    """Σ ((q̇_{t−1} − q̇_t) / dt)² (rad²/s⁴)."""
    return jnp.sum(jnp.square((x.last_joint_vel - x.joint_vel) / x.dt), axis=-1)


def action_rate(x: RewardInputs, cfg: RewardConfig):
    """Σ (a_{t−1} − a_t)²."""
    return jnp.sum(jnp.square(x.last_action - x.action), axis=-1)


def action_smoothness_1(x: RewardInputs, cfg: RewardConfig):
    """Σ (q*_t − q*_{t−1})² of the joint targets; 0 on an episode's first step."""
    d = x.joint_action_scale * (x.action - x.last_action)
    return jnp.sum(jnp.square(d), axis=-1) * (x.step >= 1)


def action_smoothness_2(x: RewardInputs, cfg: RewardConfig):
    """Σ (q*_t − 2 q*_{t−1} + q*_{t−2})²; 0 on an episode's first two steps."""
    d = x.joint_action_scale * (x.action - 2.0 * x.last_action + x.last_last_action)
    return jnp.sum(jnp.square(d), axis=-1) * (x.step >= 2)


def collision(x: RewardInputs, cfg: RewardConfig):
    """Number of thigh and calf bodies touching the ground."""
    return jnp.asarray(x.collisions, jnp.float32)


def dof_pos_limits(x: RewardInputs, cfg: RewardConfig):
    """Σ excursion (rad) beyond the soft joint range: the middle `soft_dof_pos_limit` of the range."""
    mid = 0.5 * (x.joint_lower + x.joint_upper)
    half = 0.5 * (x.joint_upper - x.joint_lower) * cfg.soft_dof_pos_limit
    below = jnp.clip((mid - half) - x.joint_pos, 0.0, None)
    above = jnp.clip(x.joint_pos - (mid + half), 0.0, None)
    return jnp.sum(below + above, axis=-1)


def feet_slip(x: RewardInputs, cfg: RewardConfig):
    """Σ over feet in contact (now or on the last step) of ‖v_foot_xy‖² (m²/s²)."""
    contact = _filtered_contact(x)
    return jnp.sum(contact * jnp.sum(jnp.square(x.foot_vel_xy), axis=-1), axis=-1)


# ---------------------------------------------------------------------------------------------
# The registry: every term, by the name that is also its scale's key


_DEFAULT = RewardConfig()
# the built-in terms; a penalty's default scale is the released one (`egait.config.RELEASED_AUX_SCALES`,
# kept there so that a config is built and checked without JAX)
TERMS: Mapping[str, RewardTerm] = types.MappingProxyType({t.name: t for t in (
    *(RewardTerm(n, f, positive=True, scale=float(_DEFAULT.alpha if n == "energy" else getattr(_DEFAULT, n)))
      for n, f in (("tracking_lin_vel", tracking_lin_vel), ("tracking_ang_vel", tracking_ang_vel),
                   ("energy", energy_term), ("feet_air_time", feet_air_time))),
    *(RewardTerm(n, f, scale=RELEASED_AUX_SCALES[n]) for n, f in (
        ("lin_vel_z", lin_vel_z), ("ang_vel_xy", ang_vel_xy), ("orientation", orientation), ("torques", torques),
        ("dof_vel", dof_vel), ("dof_acc", dof_acc), ("action_rate", action_rate),
        ("action_smoothness_1", action_smoothness_1), ("action_smoothness_2", action_smoothness_2),
        ("collision", collision), ("dof_pos_limits", dof_pos_limits), ("feet_slip", feet_slip))),
)})
POSITIVE_TERMS: dict[str, Callable] = {k: t.fn for k, t in TERMS.items() if t.positive}
AUX_TERMS: dict[str, Callable] = {k: t.fn for k, t in TERMS.items() if not t.positive}
if list(AUX_TERMS) != list(RELEASED_AUX_SCALES):
    raise ImportError(f"egait.rewards: the penalty terms {list(AUX_TERMS)} and egait.config.RELEASED_AUX_SCALES "
                      f"{list(RELEASED_AUX_SCALES)} must name the same terms in the same order")


def registry(extensions: tuple[str, ...] = ()) -> Mapping[str, RewardTerm]:
    """Every term a config with `EnvConfig.extensions` = `extensions` can use: the built-in
    `TERMS`, then the terms its extension modules declare (`egait.extensions.load`). Built
    afresh from the config's own modules: a module imported for another run adds nothing here.

    Raises:
      ValueError: an extension that cannot be loaded, or one of its terms named as a built-in.
    """
    extra = ext.load(tuple(extensions)).reward_terms
    clash = sorted(set(extra) & set(TERMS))
    if clash:
        raise ext.ExtensionError(f"EnvConfig.extensions: reward term {clash[0]!r} is a built-in term; give it "
                                 "another name")
    return types.MappingProxyType({**TERMS, **extra})


def _is_extension(name: str) -> bool:
    return name not in TERMS


def scale(cfg: RewardConfig, name: str, terms: Mapping[str, RewardTerm] = TERMS) -> float:
    """A term's configured scale (see `RewardTerm.scale`): a built-in positive term's
    RewardConfig field (α_en, `cfg.alpha`, the default of the traced α, for the energy term);
    a built-in penalty's `cfg.aux_scales` entry (0 where absent); an extension term's
    `cfg.term_scales` entry, else its registered scale."""
    if _is_extension(name):
        return dict(cfg.term_scales).get(name, terms[name].scale)
    if not TERMS[name].positive:
        return cfg.aux.get(name, 0.0)
    return cfg.alpha if name == "energy" else getattr(cfg, name)


def positive_terms(cfg: RewardConfig, terms: Mapping[str, RewardTerm] = TERMS) -> tuple[str, ...]:
    """The positive terms that enter the reward under `cfg`: each of non-zero scale; the energy
    term, whose scale is the traced α_en, always under the multiplicative composition (so that
    policies of one program may differ in α_en) and under the additive one when `cfg.alpha`
    (the default α_en) is non-zero."""
    def active(name):
        if name == "energy" and cfg.composition == "multiplicative":
            return True
        return scale(cfg, name, terms) != 0.0

    return tuple(n for n, t in terms.items() if t.positive and active(n))


def aux_terms(cfg: RewardConfig, terms: Mapping[str, RewardTerm] = TERMS) -> tuple[str, ...]:
    """The auxiliary terms that enter under `cfg`: the built-in ones of non-zero scale in
    `cfg.aux_scales` order, then the extension penalties of non-zero scale."""
    return (tuple(n for n, s in cfg.aux_scales if s != 0.0)
            + tuple(n for n, t in terms.items() if _is_extension(n) and not t.positive and scale(cfg, n, terms) != 0.0))


def term_names(cfg: RewardConfig, terms: Mapping[str, RewardTerm] = TERMS) -> tuple[str, ...]:
    """The keys of `compute_reward`'s terms under `cfg`, in its order: the positive terms that
    enter (`positive_terms`), the auxiliary terms that enter (`aux_terms`), then "aux" (their sum)."""
    return positive_terms(cfg, terms) + aux_terms(cfg, terms) + ("aux",)


def compute_reward(x: RewardInputs, cfg: RewardConfig, alpha,
                   terms: Mapping[str, RewardTerm] = TERMS) -> tuple[jax.Array, dict[str, jax.Array]]:
    """The composed reward and each term's scaled value.

    Multiplicative (the paper's): R = dt · (Σ_pos s_k f_k) · exp(Σ_aux s_k f_k). Additive
    (legged_gym's): R = max(0, dt · (Σ_pos s_k f_k + Σ_aux s_k f_k)).

    Args:
      x: the step's inputs.
      cfg: term scales and composition (static).
      alpha: α_en, a traced scalar (so one program can train several α): the energy
        term's scale.
      terms: the terms `cfg` may name (`registry` of the config's extensions).
    Returns:
      (reward [...], terms) where terms[name] is each active term as it enters the reward:
      positive terms dt · s_k f_k; auxiliary terms s_k f_k (multiplicative: the exponent, not
      multiplied by dt) or dt · s_k f_k (additive: the sum); plus "aux", the sum of the
      auxiliary entries (≤ 0).
    Raises:
      ValueError: a term that does not give one value per env (shape [...]), named.
    """
    batch = jnp.shape(x.command)[:-1]

    def value(name):
        f = terms[name].fn(x, cfg)
        if jnp.shape(f) != batch:  # static under jit: refused while tracing, before any broadcast
            raise ValueError(f"reward term {name!r} gives shape {jnp.shape(f)} for inputs of batch shape {batch}: "
                             "it must give one value per env")
        return f

    pos = {name: (alpha if name == "energy" else scale(cfg, name, terms)) * value(name)
           for name in positive_terms(cfg, terms)}
    neg = {name: scale(cfg, name, terms) * value(name) for name in aux_terms(cfg, terms)}
    zero = jnp.zeros(batch)
    r_pos = sum(pos.values(), zero)
    r_neg = sum(neg.values(), zero)
    logged = {k: x.dt * v for k, v in pos.items()}
    if cfg.composition == "additive":
        # legged_gym's only_positive_rewards: a negative total is clipped to 0, so that early
        # termination is never the better return
        reward = jnp.maximum(x.dt * (r_pos + r_neg), 0.0)
        logged.update({k: x.dt * v for k, v in neg.items()})
        logged["aux"] = x.dt * r_neg
    else:
        reward = x.dt * r_pos * jnp.exp(r_neg)
        logged.update(neg)
        logged["aux"] = r_neg
    return reward, logged


def abstract_inputs(num_joints: int, num_feet: int = 4, batch: tuple[int, ...] = (), dt: float = 0.02) -> RewardInputs:
    """RewardInputs of `jax.ShapeDtypeStruct`s: one env's (batch ()) or a batch's, for checking
    shapes without running anything. The robot's constants (joint scale and range) stay [J]."""
    def f(*shape, dtype=jnp.float32):
        return jax.ShapeDtypeStruct(batch + shape, dtype)

    J, F = num_joints, num_feet
    const = jax.ShapeDtypeStruct((J,), jnp.float32)
    return RewardInputs(
        command=f(3), base_pos=f(3), base_quat=f(4), base_height=f(), base_lin_vel=f(3), base_ang_vel=f(3),
        projected_gravity=f(3), joint_pos=f(J), joint_vel=f(J),
        last_joint_vel=f(J), torques=f(J), action=f(J), last_action=f(J), last_last_action=f(J),
        joint_action_scale=const, joint_lower=const, joint_upper=const, step=f(dtype=jnp.int32),
        collisions=f(dtype=jnp.int32), foot_contact=f(F, dtype=bool), last_foot_contact=f(F, dtype=bool),
        foot_vel_xy=f(F, 2), foot_pos=f(F, 3), foot_height=f(F), feet_air_time=f(F), dt=dt)


def check_shapes(cfg: RewardConfig, num_joints: int, num_feet: int = 4, dt: float = 0.02,
                 terms: Mapping[str, RewardTerm] = TERMS) -> None:
    """Refuses a reward term of the wrong shape before training: `compute_reward` is traced
    (`jax.eval_shape`, nothing runs) on the inputs of one env and of a batch of 3, and every
    active term must give one value per env.

    Raises:
      ValueError: naming the first term that does not.
    """
    for batch in ((), (3,)):
        jax.eval_shape(lambda x: compute_reward(x, cfg, jnp.float32(1.0), terms),
                       abstract_inputs(num_joints, num_feet, batch, dt))
