"""The one definition of the observation layouts: the policy's, and the critic's (`critic_spec`).

Imported by the MJX environment (with `jax.numpy`) and by the hardware runner (with
`numpy`): every function takes the array module `xp` as its first argument, so the two
sides cannot drift apart. This module imports numpy only.

The policy's observation set is chosen by name (`OBSERVATIONS`, `EnvConfig.observation`);
`ObsSpec.name` records it, so that a reader of an exported policy knows which set it holds.

"go1_released", the authors' Go1 layout (54 values per step, in this order):

  ============  ====  ======================================  =========
  name          size  signal                                  scale
  ============  ====  ======================================  =========
  gravity       3     gravity direction in the trunk frame    1
  command       3     (v_x, v_y, ω_z) command                 (2, 2, 0.25)
  joint_pos     12    q − q₀ (rad)                            1
  joint_vel     12    q̇ (rad/s)                               0.05
  action        12    last action a_{t−1}                     1
  last_action   12    the action before, a_{t−2}              1
  ============  ====  ======================================  =========

"legged_gym", legged_gym's flat-terrain observation (48 values per step, used with a history
of 1; noise half-widths in signal units):

  ============  ====  ======================================  ==============  =====
  name          size  signal                                  scale           noise
  ============  ====  ======================================  ==============  =====
  base_lin_vel  3     trunk-frame linear velocity (m/s)       2               0.1
  base_ang_vel  3     trunk-frame angular velocity (rad/s)    0.25            0.2
  gravity       3     gravity direction in the trunk frame    1               0.05
  command       3     (v_x, v_y, ω_z) command                 (2, 2, 0.25)    0
  joint_pos     12    q − q₀ (rad)                            1               0.01
  joint_vel     12    q̇ (rad/s)                               0.05            1.5
  action        12    last action a_{t−1}                     1               0
  ============  ====  ======================================  ==============  =====

Every per-step value is clipped to ±`clip` (100, as legged_gym's `clip_observations`): far
outside anything a physical robot produces, it keeps a diverging simulation from writing
1e12-sized values into the running normalizer's statistics.

The critic's privileged observation has its own spec (`critic_spec`): the policy's step,
clean, then base velocities, trunk height, randomization sample and foot contacts.

History: the policy input is the last `history_len` (30) per-step observations, stacked
**oldest first, newest last**, flattened row-major to `history_len * 54 = 1620` values.
The buffer is a shift register (drop the oldest row, append the newest): its memory order
is already time order, so the policy reads it without a roll. At an episode start every
row holds the first observation.
"""

from __future__ import annotations

import dataclasses
import json
from typing import Any, Sequence


@dataclasses.dataclass(frozen=True)
class ObsTerm:
    """One named block of the per-step observation."""

    name: str
    size: int
    scale: tuple[float, ...]  # one per element
    noise: float  # uniform noise half-width, in signal units (multiplied by scale)

    def __post_init__(self):
        if self.size <= 0:
            raise ValueError(f"ObsTerm.size must be > 0, got {self.size} for {self.name!r}")
        if len(self.scale) != self.size:
            raise ValueError(f"ObsTerm.scale of {self.name!r} must have {self.size} entries, got {len(self.scale)}")
        if self.noise < 0:
            raise ValueError(f"ObsTerm.noise must be >= 0, got {self.noise} for {self.name!r}")


@dataclasses.dataclass(frozen=True)
class ObservationTerm(ObsTerm):
    """An observation term of research code's own (`egait.extensions`): an ObsTerm and the
    function that computes its signal in the MJX env.

    fn: f(env, data) → [size] the raw signal, in signal units, of one env: `env` the
      `egait.env.Env` (its layout, ground, robot), `data` the step's `mjx.Data` (at a reset:
      the new qpos/qvel, but positions of the default pose until the first step). `scale`
      multiplies it, `noise` is its uniform noise half-width in signal units, as for the
      built-in terms.
    """

    fn: Any = None

    def __post_init__(self):
        super().__post_init__()
        if not (isinstance(self.name, str) and self.name.isidentifier()):
            raise ValueError(f"ObservationTerm.name must be an identifier, got {self.name!r}")
        if not callable(self.fn):
            raise ValueError(f"ObservationTerm {self.name!r}: fn must be a function f(env, data), got {self.fn!r}")

    @property
    def layout(self) -> ObsTerm:
        """The term as an observation layout records it (no function)."""
        return ObsTerm(self.name, self.size, tuple(self.scale), self.noise)


# an observation set extended by extension terms is named "SET+TERM+TERM" (`extended_spec`)
EXTENSION_SEPARATOR = "+"


def split_name(name: str) -> tuple[str, tuple[str, ...]]:
    """(the observation set, the extension terms appended to it) of an ObsSpec name."""
    base, *extra = name.split(EXTENSION_SEPARATOR)
    return base, tuple(extra)


def _terms(num_joints: int) -> tuple[ObsTerm, ...]:
    return (
        ObsTerm("gravity", 3, (1.0,) * 3, 0.05),
        ObsTerm("command", 3, (2.0, 2.0, 0.25), 0.0),
        ObsTerm("joint_pos", num_joints, (1.0,) * num_joints, 0.01),
        ObsTerm("joint_vel", num_joints, (0.05,) * num_joints, 1.5),
        ObsTerm("action", num_joints, (1.0,) * num_joints, 0.0),
        ObsTerm("last_action", num_joints, (1.0,) * num_joints, 0.0),
    )


def _legged_gym_terms(num_joints: int) -> tuple[ObsTerm, ...]:
    # legged_gym's compute_observations without height measurements, with its obs_scales
    # (lin_vel 2, ang_vel 0.25, dof_pos 1, dof_vel 0.05) and noise_scales
    return (
        ObsTerm("base_lin_vel", 3, (2.0,) * 3, 0.1),
        ObsTerm("base_ang_vel", 3, (0.25,) * 3, 0.2),
        ObsTerm("gravity", 3, (1.0,) * 3, 0.05),
        ObsTerm("command", 3, (2.0, 2.0, 0.25), 0.0),
        ObsTerm("joint_pos", num_joints, (1.0,) * num_joints, 0.01),
        ObsTerm("joint_vel", num_joints, (0.05,) * num_joints, 1.5),
        ObsTerm("action", num_joints, (1.0,) * num_joints, 0.0),
    )


# The policy's observation sets, by name: num_joints → the terms of one step.
OBSERVATIONS = {"go1_released": _terms, "legged_gym": _legged_gym_terms}
# the set egait's Go1 policies (and the hardware runner) use
GO1_OBSERVATION = "go1_released"


def observation_terms(name: str, num_joints: int) -> tuple[ObsTerm, ...]:
    """The terms of one step of the observation set `name` (OBSERVATIONS) for `num_joints` joints."""
    try:
        make = OBSERVATIONS[name]
    except KeyError:
        raise ValueError(f"observation set must be one of {sorted(OBSERVATIONS)}, got {name!r}") from None
    return make(num_joints)


@dataclasses.dataclass(frozen=True)
class ObsSpec:
    """Layout of the per-step observation and of its history.

    Attributes:
      terms: the blocks of one step, in order.
      history_len: number of steps the policy sees (≥ 1).
      order: "oldest_first" (the only layout egait writes; stored for readers).
      clip: every scaled (and noised) per-step value is clipped to ±clip.
      name: the observation set (a key of OBSERVATIONS) the terms are, or "critic" for a
        critic's layout.
    """

    terms: tuple[ObsTerm, ...] = dataclasses.field(default_factory=lambda: _terms(12))
    history_len: int = 30
    order: str = "oldest_first"
    clip: float = 100.0
    name: str = GO1_OBSERVATION

    def __post_init__(self):
        if self.history_len < 1:
            raise ValueError(f"ObsSpec.history_len must be >= 1, got {self.history_len}")
        if self.order != "oldest_first":
            raise ValueError(f"ObsSpec.order must be 'oldest_first', got {self.order!r}")
        if not self.clip > 0:
            raise ValueError(f"ObsSpec.clip must be > 0, got {self.clip}")
        names = [t.name for t in self.terms]
        if len(set(names)) != len(names):
            raise ValueError(f"ObsSpec.terms has duplicate names: {names}")

    @classmethod
    def for_joints(cls, num_joints: int, history_len: int = 30, observation: str = GO1_OBSERVATION) -> "ObsSpec":
        """The layout of the observation set `observation` (OBSERVATIONS) over `num_joints` joints."""
        return cls(terms=observation_terms(observation, num_joints), history_len=history_len, name=observation)

    @property
    def step_size(self) -> int:
        """Values in one step's observation (54 for 12 joints)."""
        return sum(t.size for t in self.terms)

    @property
    def size(self) -> int:
        """Values in the flattened policy input (history_len * step_size)."""
        return self.history_len * self.step_size

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(t.name for t in self.terms)

    def slices(self) -> dict[str, slice]:
        """Where each term sits inside one step's observation."""
        out, start = {}, 0
        for t in self.terms:
            out[t.name] = slice(start, start + t.size)
            start += t.size
        return out

    def scale_vector(self, xp) -> Any:
        """Per-element scale of one step, shape [step_size]."""
        return xp.asarray([s for t in self.terms for s in t.scale], dtype=xp.float32)

    def noise_vector(self, xp) -> Any:
        """Per-element uniform-noise half-width of one step in observation units
        (noise × scale, as legged_gym), shape [step_size]."""
        return xp.asarray([t.noise * s for t in self.terms for s in t.scale], dtype=xp.float32)

    def step(self, xp, **signals) -> Any:
        """Builds one step's scaled observation from named raw signals.

        Args:
          xp: `numpy` or `jax.numpy`.
          **signals: one array per term name, shape [..., term.size], in signal units
            (gravity unit vector, command in m/s and rad/s, q − q₀ in rad, q̇ in rad/s, actions).
        Returns:
          [..., step_size] float32, scaled and clipped to ±clip.
        Raises:
          ValueError: a signal missing, unexpected, or not [..., term.size] (the term named).
        """
        missing = set(self.names) - set(signals)
        extra = set(signals) - set(self.names)
        if missing or extra:
            raise ValueError(f"ObsSpec.step needs exactly {self.names}; missing {sorted(missing)}, unexpected {sorted(extra)}")
        for t in self.terms:
            shape = tuple(xp.shape(signals[t.name]))
            if shape[-1:] != (t.size,):
                raise ValueError(f"observation term {t.name!r} must have shape [..., {t.size}], got {shape}")
        parts = [xp.asarray(signals[t.name], dtype=xp.float32) for t in self.terms]
        return self.clip_values(xp, xp.concatenate(parts, axis=-1) * self.scale_vector(xp))

    def clip_values(self, xp, x) -> Any:
        """x clipped to ±clip (for values built outside `step`, e.g. after adding noise)."""
        return xp.clip(x, -self.clip, self.clip)

    def init_history(self, xp, first_step) -> Any:
        """History at an episode start: every row holds `first_step`. [..., H, step_size]."""
        first_step = xp.asarray(first_step, dtype=xp.float32)
        return xp.repeat(first_step[..., None, :], self.history_len, axis=-2)

    def push(self, xp, history, new_step) -> Any:
        """Drops the oldest row and appends `new_step` as the newest. [..., H, step_size]."""
        return xp.concatenate([history[..., 1:, :], xp.asarray(new_step, dtype=history.dtype)[..., None, :]], axis=-2)

    def flatten(self, history) -> Any:
        """Policy input from a history [..., H, step_size] → [..., H * step_size]."""
        return history.reshape(history.shape[:-2] + (self.size,))

    def extended(self, extra: Sequence[ObservationTerm]) -> "ObsSpec":
        """This layout with the extension terms `extra` appended to each step, named
        "SET+TERM+…" (`split_name`). Raises ValueError for a term whose name the step has."""
        if not extra:
            return self
        clash = [t.name for t in extra if t.name in self.names]
        if clash:
            raise ValueError(f"observation term {clash[0]!r} of EnvConfig.extensions: the observation set {self.name!r} "
                             "has a term of that name already; give it another")
        name = EXTENSION_SEPARATOR.join((self.name, *(t.name for t in extra)))
        return dataclasses.replace(self, terms=self.terms + tuple(t.layout for t in extra), name=name)

    def with_noise(self, by_term: dict[str, float] | None) -> "ObsSpec":
        """This layout with the noise half-widths a config trains with: `by_term[name]` for
        each term of the observation set (0 where absent; `NoiseConfig.by_term`), the
        extension terms' own (`ObservationTerm.noise`); every one 0 for `by_term` None (noise
        off)."""
        own = set(split_name(self.name)[1])
        return dataclasses.replace(self, terms=tuple(dataclasses.replace(
            t, noise=0.0 if by_term is None else (t.noise if t.name in own else by_term.get(t.name, 0.0)))
            for t in self.terms))

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self))

    @classmethod
    def from_json(cls, text: str) -> "ObsSpec":
        d = json.loads(text)
        terms = tuple(ObsTerm(t["name"], t["size"], tuple(t["scale"]), t["noise"]) for t in d["terms"])
        # files written before `clip` existed carry no clip: they were trained without one,
        # and physical signals never reach the default; files written before `name` existed
        # hold the Go1 set, the only one there was
        return cls(terms=terms, history_len=d["history_len"], order=d["order"], clip=d.get("clip", cls.clip),
                   name=d.get("name", GO1_OBSERVATION))


# The privileged terms of the critic observation after the policy's step: (name, size, scale).
# Values in signal units: trunk-frame velocities (m/s, rad/s), trunk height (m), the episode's
# foot friction, added trunk mass (kg) and motor strength, foot contacts (0/1).
_CRITIC_TERMS = (
    ("base_lin_vel", 3, 2.0),
    ("base_ang_vel", 3, 0.25),
    ("trunk_height", 1, 1.0),
    ("friction", 1, 1.0),
    ("added_mass", 1, 1.0),
    ("motor_strength", 1, 1.0),
)


def critic_spec(policy: ObsSpec, randomized: Sequence[str] = (), num_feet: int = 4) -> ObsSpec:
    """Layout of the critic's (privileged) observation: one step, no history, no noise.

    The policy's step terms first (same names and scales, clean), then base_lin_vel [3]
    (× 2), base_ang_vel [3] (× 0.25), trunk_height [1], friction, added_mass,
    motor_strength [1 each], foot_contact [num_feet] (0/1), then one value per `randomized`
    term: the episode's sample mapped from its randomization range to [−1, 1] (given
    already mapped, scale 1). A privileged term the policy's step already has (the base
    velocities of "legged_gym") is not repeated. Every value is clipped to ±policy.clip.

    Args:
      policy: the policy observation's spec.
      randomized: names of the randomized joint / contact terms the critic reads, in order.
      num_feet: feet with a contact flag.
    Returns:
      an ObsSpec with history_len 1; its `step_size` is the critic observation's size.
    """
    terms = tuple(dataclasses.replace(t, noise=0.0) for t in policy.terms)
    terms += tuple(ObsTerm(n, size, (scale,) * size, 0.0) for n, size, scale in _CRITIC_TERMS
                   if n not in policy.names)
    terms += (ObsTerm("foot_contact", num_feet, (1.0,) * num_feet, 0.0),)
    terms += tuple(ObsTerm(n, 1, (1.0,), 0.0) for n in randomized)
    return ObsSpec(terms=terms, history_len=1, clip=policy.clip, name="critic")


def projected_gravity(xp, quat_wxyz) -> Any:
    """Unit gravity direction expressed in the body frame: R(q)ᵀ · (0, 0, −1).

    Args:
      quat_wxyz: [..., 4] body orientation (w, x, y, z), unit norm.
    Returns:
      [..., 3].
    """
    w, x, y, z = (quat_wxyz[..., i] for i in range(4))
    # third row of R, negated: Rᵀ(0,0,-1) = -(R[2,0], R[2,1], R[2,2])
    gx = -2.0 * (x * z - w * y)
    gy = -2.0 * (y * z + w * x)
    gz = -(1.0 - 2.0 * (x * x + y * y))
    return xp.stack([gx, gy, gz], axis=-1)


def rpy_to_quat(xp, rpy) -> Any:
    """Roll-pitch-yaw (rad, ZYX intrinsic, as the Unitree IMU) → quaternion (w, x, y, z)."""
    r, p, y = rpy[..., 0] / 2, rpy[..., 1] / 2, rpy[..., 2] / 2
    cr, sr, cp, sp, cy, sy = xp.cos(r), xp.sin(r), xp.cos(p), xp.sin(p), xp.cos(y), xp.sin(y)
    return xp.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        axis=-1,
    )


def quat_to_rpy(xp, quat_wxyz) -> Any:
    """Quaternion (w, x, y, z) → roll, pitch, yaw (rad), [..., 3]."""
    w, x, y, z = (quat_wxyz[..., i] for i in range(4))
    roll = xp.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = xp.arcsin(xp.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = xp.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return xp.stack([roll, pitch, yaw], axis=-1)
