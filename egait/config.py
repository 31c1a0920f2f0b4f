"""Configuration: frozen dataclasses, one per concern, validated on construction.

Every value is a plain Python number/tuple/string, so configs are hashable (they are static
arguments of jitted functions) and serialize to JSON (`to_dict`) next to checkpoints.
Values that must vary inside one program (the energy weight α_en, vmapped over in the
ablation) have their default here (`RewardConfig.alpha`) and are carried as traced values in
`EnvParams` (see `egait.env`).

Defaults follow the authors' released configuration (Oscar-B-Liang/wtw_new,
go1_config_adaptive.py). Where the paper text and the released code differ, both are
selectable: see `RandomizationConfig.paper()` / `.released()` and `RewardConfig.paper_aux()`.

The reward terms are named by the reward registry (`egait.rewards.TERMS`); the released scales
of the auxiliary ones are here (`RELEASED_AUX_SCALES`), which the registry checks it matches, so
that a config is built and validated without importing JAX.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import json
import math
import numbers
import typing
from typing import Any


def _check_range(cls_name: str, field: str, value: float, lo: float | None = None, hi: float | None = None,
                 lo_open: bool = False, hi_open: bool = False):
    ok = True
    if lo is not None:
        ok &= value > lo if lo_open else value >= lo
    if hi is not None:
        ok &= value < hi if hi_open else value <= hi
    if not ok:
        lb = "(" if lo_open else "["
        rb = ")" if hi_open else "]"
        raise ValueError(f"{cls_name}.{field} must be in {lb}{lo if lo is not None else '-inf'}, "
                         f"{hi if hi is not None else 'inf'}{rb}, got {value}")


def _check_interval(cls_name: str, field: str, interval: tuple[float, float]):
    if len(interval) != 2 or not interval[0] <= interval[1]:
        raise ValueError(f"{cls_name}.{field} must be a (low, high) pair with low <= high, got {interval}")


# what each plain annotation allows, in words (for the messages of `_check_types`)
_WORDS = {bool: "bool", int: "int", float: "finite number", str: "string"}


def _fits(value, hint) -> bool:
    """Whether `value` is of the annotated type: an int field takes integers (not floats, not
    bools), a float field finite real numbers (not bools), a tuple field tuples whose elements
    fit. The length of a fixed-length tuple is left to the class's own checks."""
    if hint is bool:
        return isinstance(value, bool)
    if hint is int:
        return isinstance(value, numbers.Integral) and not isinstance(value, bool)
    if hint is float:
        return isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)
    if hint is str:
        return isinstance(value, str)
    if typing.get_origin(hint) is tuple:
        args = typing.get_args(hint)
        if not isinstance(value, tuple):
            return False
        if len(args) == 2 and args[1] is Ellipsis:
            return all(_fits(v, args[0]) for v in value)
        return all(_fits(v, a) for v, a in zip(value, args))
    if isinstance(hint, type):
        return isinstance(value, hint)
    args = typing.get_args(hint)
    if type(None) in args:  # X | None
        return value is None or any(_fits(value, a) for a in args if a is not type(None))
    return True  # other unions and Any: the class checks these itself


def _what(hint, plural: bool = False) -> str:
    """The values `hint` allows, in words: 'int', 'pair of finite numbers', ..."""
    s = "s" if plural else ""
    if hint in _WORDS:
        return _WORDS[hint] + s
    args = typing.get_args(hint)
    if typing.get_origin(hint) is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"tuple{s} of {_what(args[0], True)}"
        kind = "pair" if len(args) == 2 else f"{len(args)}-tuple"
        if len(set(args)) == 1:
            return f"{kind}{s} of {_what(args[0], True)}"
        return f"({', '.join(_what(a) for a in args)}) {kind}{s}"
    if type(None) in args:
        return " or ".join(_what(a, plural) for a in args if a is not type(None)) + " or None"
    return getattr(hint, "__name__", str(hint)) + s


@functools.lru_cache(maxsize=None)
def _field_types(cls) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _check_types(cfg) -> None:
    """Raises ValueError naming the first field whose value is not of its annotated type: an
    int field given a float (it would fail later inside JAX, without the field's name), a
    float given inf or NaN (alpha=inf gives one-step episodes), a tuple given a list."""
    hints = _field_types(type(cfg))
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        if not _fits(value, hints[f.name]):
            what = _what(hints[f.name])
            article = "an" if what[0] in "aeiou" else "a"
            raise ValueError(f"{type(cfg).__name__}.{f.name} must be {article} {what}, got {value!r}")


class _Config:
    """Base of the config dataclasses. Every subclass's `__post_init__` first checks each
    field's type against its annotation (`_check_types`), then runs the class's own range
    checks; a subclass without one gets the type checks alone."""

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        own = cls.__dict__.get("__post_init__")
        if own is None and any(hasattr(base, "__post_init__") for base in cls.__mro__[1:]):
            return  # inherits a checked one

        def __post_init__(self):
            _check_types(self)
            if own is not None:
                own(self)

        cls.__post_init__ = __post_init__

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def replace(self, **changes):
        return dataclasses.replace(self, **changes)


@dataclasses.dataclass(frozen=True)
class NoiseConfig(_Config):
    """Uniform observation noise (half-widths in signal units; scaled like the signal)."""

    enabled: bool = True
    joint_pos: float = 0.01
    joint_vel: float = 1.5
    gravity: float = 0.05
    # legged_gym's, for observation sets that include the base velocities (m/s, rad/s)
    base_lin_vel: float = 0.1
    base_ang_vel: float = 0.2

    def __post_init__(self):
        for f in ("joint_pos", "joint_vel", "gravity", "base_lin_vel", "base_ang_vel"):
            _check_range("NoiseConfig", f, getattr(self, f), 0.0)

    def by_term(self) -> dict[str, float]:
        """Half-width of each noised observation term, by term name (signal units); {} when
        disabled. A term of the observation set not named here gets no noise."""
        if not self.enabled:
            return {}
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "enabled"}


# The rules of `RandomizationConfig.friction_combine`: the contact's friction coefficient of a
# foot whose sampled coefficient is μ, on a ground of μ_g, as μ_contact = w · μ + c · μ_g, (w, c).
# MuJoCo takes the coefficient of the geom with the higher priority (egait's feet have
# priority 1), so egait writes μ_contact into the foot.
FRICTION_COMBINE = {"contact": (1.0, 0.0), "average_with_ground": (0.5, 0.5)}


@dataclasses.dataclass(frozen=True)
class RandomizationConfig(_Config):
    """Per-episode domain randomization, resampled at every reset of an env.

    Defaults are the paper's ranges (friction [0.05, 1.5], added trunk mass [−0.1, 3.0] kg);
    `released()` gives the authors' released code's ranges and extras, `hardware()` egait's
    ranges for a policy meant for a real Go1 (what the real robot varies and the ideal
    simulation does not: joint dynamics, foot contact, motor offsets and lag).

    The joint and contact ranges (`kp_factor` and below) are absolute values written into the
    model (or gain factors); None keeps the model's own value and does not randomize it.
    """

    enabled: bool = True
    friction: tuple[float, float] = (0.05, 1.5)
    added_mass: tuple[float, float] = (-0.1, 3.0)  # kg, on the trunk
    motor_strength: tuple[float, float] = (0.9, 1.1)  # multiplies the actuator torque
    gravity_offset: tuple[float, float] = (0.0, 0.0)  # m/s², per axis, per episode
    restitution: tuple[float, float] = (0.0, 0.0)
    action_lag: tuple[int, int] = (0, 0)  # substeps of 0.005 s, sampled per episode, ≤ 6
    # rad, per joint, added to the position error of the actuator (released: ±0.02)
    motor_offset: tuple[float, float] = (0.0, 0.0)
    # factors on the PD gains Kp, Kd ("pd" actuator only; the network models the driver's own
    # gains). The released code has the switch, off; its ranges are KP_FACTOR_RELEASED and
    # KD_FACTOR_RELEASED
    kp_factor: tuple[float, float] = (1.0, 1.0)
    kd_factor: tuple[float, float] = (1.0, 1.0)
    # N·m·s/rad, all joints: egait's model and the released URDF have 0, Playground's Go1 0.5,
    # Menagerie's 2 (abduction 1)
    joint_damping: tuple[float, float] | None = None
    # N·m, all joints, Coulomb friction loss: egait 0, Menagerie 0.2, Playground 0.3 (knee 1.0)
    joint_friction: tuple[float, float] | None = None
    # kg·m², reflected rotor inertia: egait and Menagerie 0.01, Playground 0.005
    joint_armature: tuple[float, float] | None = None
    # foot contact solref (time constant s, damping ratio): both models use MuJoCo's (0.02, 1)
    foot_solref_timeconst: tuple[float, float] | None = None
    foot_solref_dampratio: tuple[float, float] | None = None
    # foot contact solimp (d_min, d_max, width m): egait (0.015, 1, 0.031), the soft rubber foot
    # of the data sheet; Playground / Menagerie (0.9, 0.95, 0.023), far stiffer at first touch
    foot_solimp_dmin: tuple[float, float] | None = None
    foot_solimp_dmax: tuple[float, float] | None = None
    foot_solimp_width: tuple[float, float] | None = None
    # how the sampled `friction` becomes the foot–ground contact's coefficient (FRICTION_COMBINE):
    # "contact", egait's: it is the contact's own; "average_with_ground", the authors' simulator's:
    # Isaac Gym (PhysX) averages the foot's coefficient with the ground's `ground_friction`, so
    # the released range [0.1, 3.0] on a ground of 1.0 acts as [0.55, 2.0] (anchors §1d, §3).
    # Per policy (traced): two rules train side by side in one program
    friction_combine: str = "contact"
    ground_friction: float = 1.0

    def __post_init__(self):
        if self.friction_combine not in FRICTION_COMBINE:
            raise ValueError(f"RandomizationConfig.friction_combine must be one of {list(FRICTION_COMBINE)}, "
                             f"got {self.friction_combine!r}")
        _check_range("RandomizationConfig", "ground_friction", self.ground_friction, 0.0, lo_open=True)
        for f in ("friction", "added_mass", "motor_strength", "gravity_offset", "restitution", "action_lag",
                  "motor_offset", "kp_factor", "kd_factor"):
            _check_interval("RandomizationConfig", f, getattr(self, f))
        _check_range("RandomizationConfig", "friction[0]", self.friction[0], 0.0, lo_open=True)
        _check_range("RandomizationConfig", "motor_strength[0]", self.motor_strength[0], 0.0, lo_open=True)
        _check_range("RandomizationConfig", "restitution[0]", self.restitution[0], 0.0)
        _check_range("RandomizationConfig", "restitution[1]", self.restitution[1], 0.0, 0.99)
        _check_range("RandomizationConfig", "action_lag[0]", self.action_lag[0], 0)
        _check_range("RandomizationConfig", "action_lag[1]", self.action_lag[1], 0, 6)
        for f in ("kp_factor", "kd_factor"):
            _check_range("RandomizationConfig", f"{f}[0]", getattr(self, f)[0], 0.0, lo_open=True)
        for f, lo, hi in (("joint_damping", 0.0, 20.0), ("joint_friction", 0.0, 10.0), ("joint_armature", 0.0, 1.0),
                          ("foot_solref_timeconst", 0.01, 0.2), ("foot_solref_dampratio", 0.1, 10.0),
                          ("foot_solimp_dmin", 0.0001, 0.9999), ("foot_solimp_dmax", 0.0001, 0.9999),
                          ("foot_solimp_width", 0.0001, 1.0)):
            r = getattr(self, f)
            if r is not None:
                _check_interval("RandomizationConfig", f, r)
                _check_range("RandomizationConfig", f"{f}[0]", r[0], lo)
                _check_range("RandomizationConfig", f"{f}[1]", r[1], hi=hi)

    def randomizes(self, term: str) -> bool:
        """Whether the field `term` (a (low, high) range or None) varies: enabled, a range, low < high."""
        r = getattr(self, term)
        return self.enabled and r is not None and r[0] < r[1]

    @classmethod
    def paper(cls) -> "RandomizationConfig":
        return cls()

    @classmethod
    def released(cls) -> "RandomizationConfig":
        """The authors' released code: friction [0.1, 3.0], mass [−1, 3] kg, gravity ±1 m/s²,
        restitution [0, 0.4], motor offset ±0.02 rad, 6-substep action lag. The friction range
        is the foot's coefficient as the released code writes it; with `friction_combine`
        "contact" (this constructor's) MJX uses it as the contact's, where the authors' Isaac
        Gym averaged it with the ground's 1.0 ("average_with_ground")."""
        return cls(friction=(0.1, 3.0), added_mass=(-1.0, 3.0), gravity_offset=(-1.0, 1.0),
                   restitution=(0.0, 0.4), action_lag=(6, 6), motor_offset=(-0.02, 0.02))

    @classmethod
    def hardware(cls) -> "RandomizationConfig":
        """For a policy meant for a real Go1: the paper's friction and mass, the released code's
        restitution, motor offset and gravity, a lag of 0–30 ms, and joint dynamics and foot
        contacts ranging over egait's, Playground's and Menagerie's Go1 models."""
        return cls(restitution=(0.0, 0.4), gravity_offset=(-1.0, 1.0), action_lag=(0, 6),
                   motor_offset=(-0.02, 0.02), joint_damping=(0.0, 2.0), joint_friction=(0.0, 1.0),
                   joint_armature=(0.005, 0.015), foot_solref_timeconst=(0.015, 0.03),
                   foot_solref_dampratio=(0.8, 1.2), foot_solimp_dmin=(0.015, 0.9),
                   foot_solimp_dmax=(0.95, 0.999), foot_solimp_width=(0.02, 0.035))

    @classmethod
    def off(cls) -> "RandomizationConfig":
        """Nominal robot: friction 1, no added mass, strength 1 (for evaluation)."""
        return cls(enabled=False)


# walk-these-ways' Go1 URDF effort limit on every joint, N·m: the torque clip the authors
# trained with (`EnvConfig.torque_clip`; anchors §2, §8)
RELEASED_TORQUE_CLIP = 33.5

# The released code's Kp / Kd factor ranges (walk-these-ways `Kp_factor_range`,
# `Kd_factor_range`), for `RandomizationConfig.kp_factor` / `kd_factor`.
KP_FACTOR_RELEASED = (0.8, 1.3)
KD_FACTOR_RELEASED = (0.5, 1.5)

# Randomized scalars an estimator may be trained to recover from the observation history
# (`EstimatorConfig.terms`): each is a RandomizationConfig field of the same name.
PRIVILEGED_TERMS = ("friction", "restitution", "added_mass", "motor_strength", "kp_factor", "kd_factor",
                    "joint_damping", "joint_friction", "joint_armature", "foot_solref_timeconst",
                    "foot_solref_dampratio", "foot_solimp_dmin", "foot_solimp_dmax", "foot_solimp_width")


# The auxiliary penalties (R_aux) by the names of `egait.rewards.TERMS`, at the scales of the
# released flat-ground configuration, before dt (≤ 0): RewardConfig.aux_scales' default. Kept
# here, not beside the term functions, so that a config is built and checked without JAX.
RELEASED_AUX_SCALES: dict[str, float] = {
    "lin_vel_z": -0.02,
    "ang_vel_xy": -0.001,
    "orientation": -5.0,
    "torques": -1e-4,
    "dof_vel": -1e-4,
    "dof_acc": -2.5e-7,
    "action_rate": -0.01,
    "action_smoothness_1": -0.1,
    "action_smoothness_2": -0.1,
    "collision": -5.0,
    "dof_pos_limits": -10.0,
    "feet_slip": -0.04,
}
# how the terms combine (RewardConfig.composition)
COMPOSITIONS = ("multiplicative", "additive")
# The paper's four auxiliary terms (Section III): collision, action rate, orientation, joint limits.
PAPER_AUX_TERMS = ("collision", "action_rate", "orientation", "dof_pos_limits")


@dataclasses.dataclass(frozen=True)
class RewardConfig(_Config):
    """The paper's reward, R = dt · (Σ_pos s_k f_k) · exp(Σ_neg s_k f_k), or legged_gym's
    additive one, R = max(0, dt · Σ_k s_k f_k) (`composition`; `egait.rewards.compute_reward`).

    `aux_scales` holds the negative terms (name → scale ≤ 0); a scale of 0 removes a term.
    Every name is a term of `egait.rewards.TERMS`, the registry; a positive term's scale is
    the field of its name here (0 removes it, except the energy term of the multiplicative
    composition: `egait.rewards.positive_terms`).
    The energy weight α_en is `alpha` here (one name from the command line's `--alpha` to the
    policy file's metadata) as the default; it is carried as a traced value
    in `EnvParams` so that one program can train several α (see `egait.env.make_params`).
    Named rewards are `REWARD_PRESETS`.
    """

    tracking_lin_vel: float = 1.0
    tracking_ang_vel: float = 0.5
    tracking_sigma: float = 0.25
    alpha: float = 1.0  # α_en, the energy term's scale
    energy_sigma_lin: float = 1000.0
    energy_sigma_ang: float = 500.0
    energy_clip_lin: float = 0.2
    energy_clip_ang: float = 0.2
    aux_scales: tuple[tuple[str, float], ...] = tuple(RELEASED_AUX_SCALES.items())
    soft_dof_pos_limit: float = 0.9
    foot_contact_force: float = 1.0  # N, "in contact" for feet_slip (geometric proxy, see env)
    feet_air_time: float = 0.0  # legged_gym's gait prior; 0 in the paper's reward
    composition: str = "multiplicative"  # or "additive" (legged_gym)
    # the scales of the reward terms of EnvConfig.extensions' modules, name → scale (≥ 0 for a
    # positive term, ≤ 0 for a penalty; 0 turns a term off); a term not named here enters at
    # the scale its module registers (egait.extensions)
    term_scales: tuple[tuple[str, float], ...] = ()

    def __post_init__(self):
        for f in ("tracking_lin_vel", "tracking_ang_vel", "alpha", "feet_air_time"):
            _check_range("RewardConfig", f, getattr(self, f), 0.0)
        if self.composition not in COMPOSITIONS:
            raise ValueError(f"RewardConfig.composition must be one of {list(COMPOSITIONS)}, got {self.composition!r}")
        for f in ("tracking_sigma", "energy_sigma_lin", "energy_sigma_ang", "energy_clip_lin", "energy_clip_ang"):
            _check_range("RewardConfig", f, getattr(self, f), 0.0, lo_open=True)
        _check_range("RewardConfig", "soft_dof_pos_limit", self.soft_dof_pos_limit, 0.0, 1.0, lo_open=True)
        for name, scale in self.aux_scales:
            if name not in RELEASED_AUX_SCALES:
                raise ValueError(f"RewardConfig.aux_scales: unknown term {name!r}; allowed {sorted(RELEASED_AUX_SCALES)} "
                                 "(a term of an EnvConfig.extensions module is scaled by RewardConfig.term_scales)")
            _check_range("RewardConfig", f"aux_scales[{name!r}]", scale, hi=0.0)

    @property
    def aux(self) -> dict[str, float]:
        return dict(self.aux_scales)

    @classmethod
    def paper_aux(cls, **kw) -> "RewardConfig":
        """Only the paper's four auxiliary terms, at the released scales."""
        return cls(aux_scales=tuple((k, RELEASED_AUX_SCALES[k]) for k in PAPER_AUX_TERMS), **kw)


# legged_gym's penalties of its flat ANYmal-C task (LeggedRobotCfg.rewards.scales with
# AnymalCFlatCfg's orientation and torques), before dt; every other term is 0 there
LEGGED_GYM_ANYMAL_FLAT_AUX = (("lin_vel_z", -2.0), ("ang_vel_xy", -0.05), ("orientation", -5.0),
                              ("torques", -2.5e-5), ("dof_acc", -2.5e-7), ("collision", -1.0),
                              ("action_rate", -0.01))

# Named rewards, one entry each (`get_reward_preset`):
#   paper: the authors' released Go1 reward (RewardConfig's defaults).
#   legged_gym_anymal_flat: legged_gym's own flat ANYmal-C reward, the paper's ANYmal-C
#     baseline: additive, clipped at 0, tracking + feet_air_time 2.0 + the penalties above.
#   paper_anymal: the paper's energy reward on ANYmal-C, (R_motion + α_en R_en) · exp(−R_aux)
#     with σ_en,x 1000, σ_en,z 500, α_en 1.0, and R_aux legged_gym's flat ANYmal-C penalties
#     (the task the paper put its reward into). Not feet_air_time: it is a gait prior (it pays
#     for steps of more than 0.5 s), and the paper's reward has no gait term.
REWARD_PRESETS = {
    "paper": RewardConfig(),
    "legged_gym_anymal_flat": RewardConfig(alpha=0.0, feet_air_time=2.0, aux_scales=LEGGED_GYM_ANYMAL_FLAT_AUX,
                                           composition="additive"),
    "paper_anymal": RewardConfig(alpha=1.0, energy_sigma_lin=1000.0, energy_sigma_ang=500.0,
                                 aux_scales=LEGGED_GYM_ANYMAL_FLAT_AUX),
}


def get_reward_preset(name: str) -> RewardConfig:
    """The named reward of REWARD_PRESETS."""
    try:
        return REWARD_PRESETS[name]
    except KeyError:
        raise ValueError(f"reward preset must be one of {sorted(REWARD_PRESETS)}, got {name!r}") from None


PERIOD_MEANS = ("own_length", "full_period")


@dataclasses.dataclass(frozen=True)
class CommandConfig(_Config):
    """Velocity commands and walk-these-ways' grid curriculum over (v_x, ω_z).

    `curriculum=False` samples uniformly in `fixed_vx` × `vy` × `fixed_wz` (evaluation).
    """

    curriculum: bool = True
    num_bins_vx: int = 21
    num_bins_wz: int = 21
    limit_vx: tuple[float, float] = (-5.0, 5.0)
    limit_wz: tuple[float, float] = (-5.0, 5.0)
    init_vx: tuple[float, float] = (-1.0, 1.0)
    init_wz: tuple[float, float] = (-1.0, 1.0)
    vy: tuple[float, float] = (-0.6, 0.6)
    resample_s: float = 10.0
    zero_below: float = 0.2  # |(v_x, v_y)| below this → (v_x, v_y) zeroed
    success_lin: float = 0.8  # fraction of the maximal tracking reward
    success_ang: float = 0.7
    weight_step: float = 0.2
    local_range: tuple[float, float] = (0.55, 0.55)  # neighbours activated, in (v_x, ω_z) units
    fixed_vx: tuple[float, float] = (-1.0, 1.0)
    fixed_wz: tuple[float, float] = (-1.0, 1.0)
    # what a command period's tracking is averaged over for the curriculum (PERIOD_MEANS):
    # "own_length", egait's: the steps the period ran, so a period cut short by a fall (or by
    # the episode's end) can count as a success; "full_period", walk-these-ways': its summed
    # tracking over min(episode, resample) steps (`_resample_commands`' ep_len), so a period
    # cut short counts only as far as it went. Per policy (traced)
    period_mean: str = "own_length"

    def __post_init__(self):
        if self.period_mean not in PERIOD_MEANS:
            raise ValueError(f"CommandConfig.period_mean must be one of {list(PERIOD_MEANS)}, got {self.period_mean!r}")
        for f in ("num_bins_vx", "num_bins_wz"):
            _check_range("CommandConfig", f, getattr(self, f), 1)
        for f in ("limit_vx", "limit_wz", "init_vx", "init_wz", "vy", "fixed_vx", "fixed_wz"):
            _check_interval("CommandConfig", f, getattr(self, f))
        _check_range("CommandConfig", "resample_s", self.resample_s, 0.0, lo_open=True)
        _check_range("CommandConfig", "zero_below", self.zero_below, 0.0)
        for f in ("success_lin", "success_ang"):
            _check_range("CommandConfig", f, getattr(self, f), 0.0, 1.0)
        _check_range("CommandConfig", "weight_step", self.weight_step, 0.0, 1.0, lo_open=True)


# The near-nominal reset pose, (reset_joint_scale, reset_joint_noise): q₀ ± 0.1 rad. What
# egait reset to before the fields existed, what evaluation starts from, and the `*_nominal`
# training variants.
NOMINAL_RESET = ((1.0, 1.0), 0.1)


@dataclasses.dataclass(frozen=True)
class EnvConfig(_Config):
    """The environment: robot, control timing, episode, and the sub-configs."""

    robot: str = "go1"
    sim_dt: float = 0.005
    decimation: int = 4
    episode_steps: int = 1000
    action_clip: float = 10.0
    history_len: int = 30
    min_trunk_height: float = 0.05  # m, termination
    contact_margin: float = 0.0  # m, a geom this close to the floor counts as touching it
    # rad/s and m/s: a state with any |q̇| above this is diverged physics and is reset like a
    # NaN (Go1's joints are rated to 28–50 rad/s; a diverging step reaches 1e6 and more)
    divergence_qvel: float = 1000.0
    # reset pose: each joint at q₀ · U(reset_joint_scale) + U(±reset_joint_noise) rad, clipped
    # to its range, the trunk lifted so that no foot starts lower than in the default pose.
    # The released code (walk-these-ways) draws q₀ · U(0.5, 1.5); (1, 1) with 0.1 rad is a
    # near-nominal start
    reset_joint_scale: tuple[float, float] = (0.5, 1.5)
    reset_joint_noise: float = 0.0
    # the joint actuator model (egait.actuator): "pd", the explicit PD law with the robot's
    # gains, or "go1_net", the learned Go1 actuator network the released Go1 configuration
    # trains with (walk-these-ways' `control_type = "actuator_net"`), or "anydrive_lstm",
    # legged_gym's learned ANYdrive network of ANYmal-C (`use_actuator_network = True`)
    actuator: str = "pd"
    # the policy's observation set, by name (egait.obs.OBSERVATIONS): "go1_released", the
    # authors' Go1 layout, or "legged_gym", legged_gym's 48 values with the base velocities
    observation: str = "go1_released"
    # N·m, the torque clip on every joint; None: the robot's own limits (Go1: Menagerie's
    # 23.7 / 23.7 / 35.55, the motors' rating). The authors trained with walk-these-ways' URDF
    # effort, 33.5 on every joint (anchors §2, §8). Per policy (traced)
    torque_clip: float | None = None
    # start the first episode of every env at a random step in [0, episode_steps), as
    # walk-these-ways' `runner.learn(init_at_random_ep_len=True)`: the envs' time-outs (and
    # command periods) are spread out from the start. Later episodes start at step 0.
    # Per policy (traced)
    start_at_random_step: bool = False
    noise: NoiseConfig = NoiseConfig()
    randomization: RandomizationConfig = RandomizationConfig()
    reward: RewardConfig = RewardConfig()
    command: CommandConfig = CommandConfig()
    # the ground (egait.terrain.TERRAINS): "flat" is the scene's floor plane; any other name
    # is a legged_gym height-field map, generated from `terrain_seed`
    terrain: str = "flat"
    terrain_seed: int = 0
    # import paths of research code's modules that add reward terms, observation terms or an
    # env class (egait.extensions): each command that rebuilds the run imports them again
    extensions: tuple[str, ...] = ()

    def __post_init__(self):
        from egait.robots import ROBOTS

        if self.robot not in ROBOTS:
            raise ValueError(f"EnvConfig.robot must be one of {sorted(ROBOTS)}, got {self.robot!r}")
        _check_range("EnvConfig", "sim_dt", self.sim_dt, 0.0, 0.05, lo_open=True)
        _check_range("EnvConfig", "decimation", self.decimation, 1, 50)
        _check_range("EnvConfig", "episode_steps", self.episode_steps, 1)
        _check_range("EnvConfig", "action_clip", self.action_clip, 0.0, lo_open=True)
        _check_range("EnvConfig", "history_len", self.history_len, 1, 200)
        _check_range("EnvConfig", "min_trunk_height", self.min_trunk_height, 0.0)
        _check_range("EnvConfig", "divergence_qvel", self.divergence_qvel, 0.0, lo_open=True)
        _check_interval("EnvConfig", "reset_joint_scale", self.reset_joint_scale)
        _check_range("EnvConfig", "reset_joint_scale[0]", self.reset_joint_scale[0], 0.0)
        _check_range("EnvConfig", "reset_joint_noise", self.reset_joint_noise, 0.0, 1.0)
        if self.torque_clip is not None:
            _check_range("EnvConfig", "torque_clip", self.torque_clip, 0.0, 1000.0, lo_open=True)
        from egait.actuator import check_actuator_robot

        check_actuator_robot(self.actuator, self.robot, "EnvConfig.actuator")
        from egait.obs import OBSERVATIONS

        if self.observation not in OBSERVATIONS:
            raise ValueError(f"EnvConfig.observation must be one of {sorted(OBSERVATIONS)}, got {self.observation!r}")
        from egait.terrain import TERRAINS

        if self.terrain not in TERRAINS:
            raise ValueError(f"EnvConfig.terrain must be one of {sorted(TERRAINS)}, got {self.terrain!r}")
        _check_range("EnvConfig", "terrain_seed", self.terrain_seed, 0)
        from egait.extensions import check_env_config

        check_env_config(self)

    @property
    def control_dt(self) -> float:
        return self.sim_dt * self.decimation

    @property
    def resample_steps(self) -> int:
        return max(1, int(round(self.command.resample_s / self.control_dt)))


@dataclasses.dataclass(frozen=True)
class EstimatorConfig(_Config):
    """The privileged-term estimator (the released code's adaptation module): an MLP from the
    policy's observation history to randomized terms of the episode, trained by regression
    beside PPO with its own optimizer; the actor reads its estimate after the history.

    terms: names from PRIVILEGED_TERMS, each randomized in the training config; () means no
      estimator. The released code estimates ("friction", "restitution").
    hidden: hidden layer sizes (released [256, 128]).
    learning_rate: Adam's (released 1e-3).
    """

    terms: tuple[str, ...] = ()
    hidden: tuple[int, ...] = (256, 128)
    learning_rate: float = 1e-3

    def __post_init__(self):
        for t in self.terms:
            if t not in PRIVILEGED_TERMS:
                raise ValueError(f"EstimatorConfig.terms: unknown term {t!r}; allowed {list(PRIVILEGED_TERMS)}")
        if len(set(self.terms)) != len(self.terms):
            raise ValueError(f"EstimatorConfig.terms must not repeat a term, got {self.terms}")
        if not self.hidden or any(h <= 0 for h in self.hidden):
            raise ValueError(f"EstimatorConfig.hidden must be a non-empty tuple of positive sizes, got {self.hidden}")
        _check_range("EstimatorConfig", "learning_rate", self.learning_rate, 0.0, lo_open=True)


@dataclasses.dataclass(frozen=True)
class NetworkConfig(_Config):
    """Actor and critic MLPs, and the observation normalizer."""

    actor_hidden: tuple[int, ...] = (512, 256, 128)
    critic_hidden: tuple[int, ...] = (512, 256, 128)
    init_std: float = 1.0
    # fold every rollout into the running observation normalizers; False keeps them at the
    # identity (mean 0, std 1), as the released code (rsl_rl / walk-these-ways) has none
    normalize_obs: bool = True
    normalizer_freeze_after: int = 0  # updates; 0 = never freeze
    obs_clip: float = 10.0
    estimator: EstimatorConfig = EstimatorConfig()

    def __post_init__(self):
        for f in ("actor_hidden", "critic_hidden"):
            if not getattr(self, f) or any(h <= 0 for h in getattr(self, f)):
                raise ValueError(f"NetworkConfig.{f} must be a non-empty tuple of positive sizes, got {getattr(self, f)}")
        _check_range("NetworkConfig", "init_std", self.init_std, 0.0, lo_open=True)
        _check_range("NetworkConfig", "normalizer_freeze_after", self.normalizer_freeze_after, 0)
        _check_range("NetworkConfig", "obs_clip", self.obs_clip, 0.0, lo_open=True)


@dataclasses.dataclass(frozen=True)
class PPOConfig(_Config):
    """PPO; defaults from the authors' released code (walk-these-ways' ppo_cse / rsl_rl)."""

    num_envs: int = 4096
    horizon: int = 24
    gamma: float = 0.99
    lam: float = 0.95
    clip: float = 0.2
    value_clip: float = 0.2
    value_coef: float = 1.0
    entropy_coef: float = 0.01
    epochs: int = 5
    minibatches: int = 4
    learning_rate: float = 1e-3
    adaptive_lr: bool = True
    desired_kl: float = 0.01
    lr_bounds: tuple[float, float] = (1e-5, 1e-2)
    # ε in the KL's log(σ_new/σ_old + ε): 0 gives the exact KL, so the first minibatch of an
    # update (KL = 0) leaves the learning rate alone; the released code's 1e-5 makes that KL
    # 12·log(1 + 1e-5) > 0, which raises the rate ×1.5 at the start of every update
    kl_log_eps: float = 0.0
    max_grad_norm: float = 1.0
    normalize_advantages: bool = True

    def __post_init__(self):
        _check_range("PPOConfig", "num_envs", self.num_envs, 1)
        _check_range("PPOConfig", "horizon", self.horizon, 1)
        for f in ("gamma", "lam"):
            _check_range("PPOConfig", f, getattr(self, f), 0.0, 1.0)
        for f in ("clip", "value_clip", "learning_rate", "desired_kl", "max_grad_norm"):
            _check_range("PPOConfig", f, getattr(self, f), 0.0, lo_open=True)
        for f in ("value_coef", "entropy_coef", "kl_log_eps"):
            _check_range("PPOConfig", f, getattr(self, f), 0.0)
        _check_range("PPOConfig", "epochs", self.epochs, 1)
        _check_range("PPOConfig", "minibatches", self.minibatches, 1)
        _check_interval("PPOConfig", "lr_bounds", self.lr_bounds)
        if (self.num_envs * self.horizon) % self.minibatches:
            raise ValueError(f"PPOConfig.minibatches must divide num_envs*horizon={self.num_envs * self.horizon}, "
                             f"got {self.minibatches}")


@dataclasses.dataclass(frozen=True)
class TrainConfig(_Config):
    """A whole training run."""

    env: EnvConfig = EnvConfig()
    ppo: PPOConfig = PPOConfig()
    network: NetworkConfig = NetworkConfig()
    seed: int = 0
    total_steps: int = 200_000_000  # env steps
    steps_per_call: int = 1  # train steps per host call at most (between time checks; see trainer.train)
    log_every: int = 10  # host calls
    checkpoint_every: int = 100  # host calls

    def __post_init__(self):
        _check_range("TrainConfig", "total_steps", self.total_steps, 1)
        _check_range("TrainConfig", "steps_per_call", self.steps_per_call, 1)
        _check_range("TrainConfig", "log_every", self.log_every, 1)
        _check_range("TrainConfig", "checkpoint_every", self.checkpoint_every, 1)
        rc = self.env.randomization
        for t in self.network.estimator.terms:
            if not rc.randomizes(t):
                raise ValueError(f"network.estimator.terms: {t!r} is not randomized (env.randomization.{t} = "
                                 f"{getattr(rc, t)}); estimate only terms with a range")

    @property
    def steps_per_iteration(self) -> int:
        return self.ppo.num_envs * self.ppo.horizon

    @property
    def num_iterations(self) -> int:
        return max(1, -(-self.total_steps // self.steps_per_iteration))

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)

    @classmethod
    def from_dict(cls, d: dict) -> "TrainConfig":
        """Rebuilds a TrainConfig from `to_dict()` output. A saved config that predates a
        field of LEGACY_VALUES gets that field's legacy value, not today's default: what the
        run it describes was trained with; one that names a field by its old name (RENAMED_FIELDS)
        gets it under its new name."""
        d = _renamed(d)
        cfg = from_dict(cls, d)
        flat = _flatten(d)
        for path, value in LEGACY_VALUES.items():
            if path not in flat:
                cfg = _replace_path(cfg, path, value)
        return cfg


# Fields renamed after configs were first saved: old dotted path → new name of the field.
RENAMED_FIELDS = {
    "env.reward.energy": "alpha",  # α_en: `alpha` from the command line to the policy file
}


def _renamed(d: dict) -> dict:
    """A copy of a saved TrainConfig dict with RENAMED_FIELDS under their new names."""
    d = copy.deepcopy(d)
    for path, new in RENAMED_FIELDS.items():
        *parents, old = path.split(".")
        node = d
        for part in parents:
            node = node.get(part) if isinstance(node, dict) else None
        if isinstance(node, dict) and old in node:
            if new in node:
                raise ValueError(f"config: {path} and its new name {new!r} are both given; keep {new!r}")
            node[new] = node.pop(old)
    return d


# Fields added after configs were first saved, with the behaviour a config saved without
# them had. Before these fields existed, the reset pose was q₀ ± 0.1 rad, and the
# learning-rate rule raised the rate on a zero KL, as kl_log_eps = 1e-5 does (the two differ
# by 12·log(1 + 1e-5) ≈ 1.2e-4 in the KL the rule compares).
LEGACY_VALUES = {
    "env.reset_joint_scale": NOMINAL_RESET[0],
    "env.reset_joint_noise": NOMINAL_RESET[1],
    "ppo.kl_log_eps": 1e-5,
}


def _replace_path(cfg, path: str, value):
    head, _, rest = path.partition(".")
    if not rest:
        return dataclasses.replace(cfg, **{head: value})
    return dataclasses.replace(cfg, **{head: _replace_path(getattr(cfg, head), rest, value)})


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def from_dict(cls, d: Any):
    """Rebuilds a (nested) config dataclass from `to_dict()` output (lists become tuples)."""
    if not dataclasses.is_dataclass(cls):
        return d
    kwargs = {}
    hints = {f.name: f for f in dataclasses.fields(cls)}
    for name, value in d.items():
        if name not in hints:
            raise ValueError(f"{cls.__name__} has no field {name!r}")
        default = getattr(cls(), name) if name in hints else None
        if dataclasses.is_dataclass(default):
            kwargs[name] = from_dict(type(default), value)
        else:
            kwargs[name] = _tuplify(value)
    return cls(**kwargs)


def _tuplify(v):
    if isinstance(v, list):
        return tuple(_tuplify(x) for x in v)
    return v
