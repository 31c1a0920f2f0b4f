"""Domain randomization: the terms sampled per episode, the model they make, what the critic reads of them.

`RandomizationConfig` (egait.config) says which terms vary and over which ranges. Here:

  nominal: the model's own values of every term (the sample of a config that randomizes nothing);
  sample: one episode's `Randomization`, drawn at each reset from an explicit PRNG key;
  randomized_model: the MJX model with the episode's friction, trunk mass, contact softness,
    joint damping / friction loss / armature and gravity written in (the actuator terms —
    motor strength, gains, offset, lag — are read by the control law, not the model);
  scaled / critic_signals: the terms as the critic and the estimator see them, each scaled
    to [−1, 1] over its range.

Adding a randomized term: its range in `RandomizationConfig` (and PRIVILEGED_TERMS if the
critic reads it), its field in `Randomization`, its draw in `sample` and, for a model
parameter, its write in `randomized_model`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct
from mujoco import mjx

from egait.config import FRICTION_COMBINE, PRIVILEGED_TERMS, EnvConfig, RandomizationConfig
from egait.layout import EnvLayout

# randomized joint and contact terms the critic also reads, scaled to [−1, 1], where the
# config randomizes them (`critic_terms`)
CRITIC_RANDOMIZED = PRIVILEGED_TERMS[PRIVILEGED_TERMS.index("kp_factor"):]
# the model's joint and foot-contact parameters a config may randomize, in the order `sample`
# draws them (the order fixes which key each one gets)
MODEL_TERMS = ("joint_damping", "joint_friction", "joint_armature", "foot_solref_timeconst", "foot_solref_dampratio",
               "foot_solimp_dmin", "foot_solimp_dmax", "foot_solimp_width")
# friction loss is given to MJX as a constraint only where the model has it: a model without
# it gets this much (N·m) on every joint when it is randomized, so the solver rows exist
FRICTIONLOSS_FLOOR = 1e-6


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


def randomized_terms(rc: RandomizationConfig) -> tuple[str, ...]:
    """The PRIVILEGED_TERMS that `rc` randomizes (a range with low < high), in that order."""
    return tuple(t for t in PRIVILEGED_TERMS if rc.randomizes(t))


def critic_terms(config: EnvConfig) -> tuple[str, ...]:
    """The randomized joint / contact terms appended to the critic observation."""
    return tuple(t for t in randomized_terms(config.randomization) if t in CRITIC_RANDOMIZED)


def add_frictionloss_floor(m: mujoco.MjModel, dofs: np.ndarray, rc: RandomizationConfig) -> None:
    """Gives the joints `dofs` [J] of the C model `m` (in place, before `mjx.put_model`) at least
    FRICTIONLOSS_FLOOR N·m of friction loss where `rc` randomizes it, so that MJX builds the
    friction-loss solver rows the episode's value is written into."""
    if rc.enabled and rc.joint_friction is not None:
        m.dof_frictionloss[dofs] = np.maximum(m.dof_frictionloss[dofs], FRICTIONLOSS_FLOOR)


def nominal(m: mujoco.MjModel, layout: EnvLayout) -> Randomization:
    """The model's own values of every term, as numpy float32 (lag int32): no added mass,
    unit motor strength and gains, no offset, lag or restitution; the first foot's friction
    and contact parameters and the first joint's damping / friction loss / armature (`layout`
    says which geoms are feet, which dofs joints)."""
    f32 = lambda v: np.asarray(v, np.float32)
    foot, dof, dofs = layout.feet[0], layout.qvel_idx[0], layout.qvel_idx
    return Randomization(
        friction=f32(m.geom_friction[foot, 0]), added_mass=f32(0.0), motor_strength=f32(1.0),
        gravity=f32(m.opt.gravity), restitution=f32(0.0), lag=np.asarray(0, np.int32),
        motor_offset=np.zeros(len(dofs), np.float32), kp_factor=f32(1.0), kd_factor=f32(1.0),
        joint_damping=f32(m.dof_damping[dof]), joint_friction=f32(m.dof_frictionloss[dof]),
        joint_armature=f32(m.dof_armature[dof]), foot_solref_timeconst=f32(m.geom_solref[foot, 0]),
        foot_solref_dampratio=f32(m.geom_solref[foot, 1]), foot_solimp_dmin=f32(m.geom_solimp[foot, 0]),
        foot_solimp_dmax=f32(m.geom_solimp[foot, 1]), foot_solimp_width=f32(m.geom_solimp[foot, 2]))


def sample(rc: RandomizationConfig, nominal_values: Randomization, key: jax.Array) -> Randomization:
    """One episode's sample: each term uniform over its range in `rc` (the lag an integer in
    its closed range, the gravity offset added to the model's gravity), a term without a range
    at its `nominal_values`; all nominal where `rc` is disabled (`key` unused)."""
    nom = jax.tree.map(jnp.asarray, nominal_values)
    if not rc.enabled:
        return nom
    # the first six keys as before the joint and contact terms existed (same samples for
    # the same seed); the new terms draw from a key of their own
    ks = iter(list(jax.random.split(key, 6)) + list(jax.random.split(jax.random.fold_in(key, 1), 12)))

    def u(lo_hi, shape=()):
        return jax.random.uniform(next(ks), shape, minval=lo_hi[0], maxval=lo_hi[1])

    # keyword arguments are evaluated in order: each term takes the next key
    return Randomization(
        friction=u(rc.friction),
        added_mass=u(rc.added_mass),
        motor_strength=u(rc.motor_strength),
        gravity=nom.gravity + u(rc.gravity_offset, (3,)),
        restitution=u(rc.restitution),
        lag=jax.random.randint(next(ks), (), rc.action_lag[0], rc.action_lag[1] + 1),
        motor_offset=u(rc.motor_offset, nom.motor_offset.shape),
        kp_factor=u(rc.kp_factor),
        kd_factor=u(rc.kd_factor),
        **{t: (getattr(nom, t) if getattr(rc, t) is None else u(getattr(rc, t))) for t in MODEL_TERMS},
    )


def friction_rule(rc: RandomizationConfig) -> np.ndarray:
    """[2] float32 (w, c): the contact's friction coefficient is w · μ + c for a sampled foot
    coefficient μ under `rc.friction_combine` (`egait.config.FRICTION_COMBINE`, c including the
    ground's `ground_friction`): (1, 0) for "contact", (0.5, 0.5 μ_g) for "average_with_ground"."""
    w, c = FRICTION_COMBINE[rc.friction_combine]
    return np.asarray((w, c * rc.ground_friction), np.float32)


def contact_friction(mu, rule):
    """The foot–ground contact's sliding friction coefficient of a sampled foot coefficient
    `mu` ([...]) under `rule` ([2], `friction_rule`): rule[0] · mu + rule[1]. [...]."""
    return rule[0] * mu + rule[1]


def randomized_model(model: mjx.Model, dr: Randomization, rc: RandomizationConfig, layout: EnvLayout,
                     rule=None) -> mjx.Model:
    """The MJX `model` with the episode's sample `dr` written in (`model` itself where `rc` is
    disabled): on the foot geoms, the trunk body and the joints' dofs of `layout`.

    The feet get the contact's friction of the sampled coefficient under `rule` ([2],
    `friction_rule`; default `rc`'s own): their contact priority makes it the coefficient MJX
    uses for every foot contact. Joint damping, friction loss, armature and the foot solimp
    are written only where `rc` randomizes them (a model parameter left alone compiles no update)."""
    if not rc.enabled:
        return model
    m, feet, dofs = model, layout.feet, layout.qvel_idx
    rule = friction_rule(rc) if rule is None else rule
    friction = m.geom_friction.at[feet, 0].set(contact_friction(dr.friction, rule))
    mass = m.body_mass.at[layout.trunk].add(dr.added_mass)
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


def scaled(dr: Randomization, rc: RandomizationConfig, terms: tuple[str, ...]) -> jax.Array:
    """Randomized scalars `terms` of `dr`, each mapped from its range in `rc` to [−1, 1]. [len(terms)]."""
    out = []
    for t in terms:
        lo, hi = getattr(rc, t)
        out.append((getattr(dr, t) - 0.5 * (lo + hi)) / (0.5 * (hi - lo)))
    return jnp.stack(out) if out else jnp.zeros((0,))


def critic_signals(dr: Randomization, rc: RandomizationConfig, terms: tuple[str, ...]) -> dict[str, jax.Array]:
    """What the critic may observe of the episode's sample, by observation signal name, each
    [1]: friction, added mass (kg) and motor strength as sampled, and each of `terms`
    (`critic_terms`) scaled to [−1, 1] (`scaled`)."""
    s = scaled(dr, rc, terms)
    return dict(friction=dr.friction[None], added_mass=dr.added_mass[None], motor_strength=dr.motor_strength[None],
                **{t: s[i:i + 1] for i, t in enumerate(terms)})
