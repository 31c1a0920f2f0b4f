"""The policies of one program: several policies trained vmapped side by side.

A run trains P ≥ 1 policies on a leading policy axis of one compiled program: the product
of named variants, α_en values and seeds. They may differ only in the fields that are
traced values (PER_POLICY_FIELDS: `egait.env.EnvParams` and `egait.ppo.Knobs`); any other
difference needs its own program. Here: those fields and the check, the named training
variants, the per-policy configs of a run (`policy_specs`) and their directory names.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

from egait import config as C
from egait.config import NOMINAL_RESET, TrainConfig

# Fields that may differ between the policies of one program (they are traced values:
# `egait.env.EnvParams` and `egait.ppo.Knobs`); any other difference needs its own program.
PER_POLICY_FIELDS = (
    "seed",
    "env.reward.alpha",
    "env.reset_joint_scale",
    "env.reset_joint_noise",
    "network.normalize_obs",
    # EnvParams.friction_rule, .torque_limits, .full_period_steps; the initial env states
    "env.randomization.friction_combine",
    "env.randomization.ground_friction",
    "env.torque_clip",
    "env.command.period_mean",
    "env.start_at_random_step",
)


def _get_path(cfg, path: str):
    for part in path.split("."):
        cfg = getattr(cfg, part)
    return cfg


def check_same_program(base: TrainConfig, other: TrainConfig, name: str = "variant") -> None:
    """Raises ValueError unless `other` differs from `base` only in PER_POLICY_FIELDS (so
    that both can train vmapped in one program)."""
    aligned = other
    for path in PER_POLICY_FIELDS:
        aligned = C._replace_path(aligned, path, _get_path(base, path))
    if aligned != base:
        a, b = C._flatten(base.to_dict()), C._flatten(aligned.to_dict())
        diff = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
        raise ValueError(f"{name} differs from the base config in {', '.join(diff)}; only "
                         f"{', '.join(PER_POLICY_FIELDS)} may differ between policies of one run")
    rb, ro = base.env.reward, other.env.reward
    if rb.composition == "additive" and (rb.alpha == 0.0) != (ro.alpha == 0.0):
        # the additive composition leaves the energy term out of the program when the base's α_en is 0
        raise ValueError(f"{name}: env.reward.alpha must be 0 in every policy or in none under the additive "
                         f"reward (base {rb.alpha}, {name} {ro.alpha})")


# ---------------------------------------------------------------------------------------------
# named training variants


def _training_variant(normalize_obs: bool, reset_scale: tuple[float, float], reset_noise: float):
    def apply(cfg: TrainConfig) -> TrainConfig:
        return dataclasses.replace(
            cfg, network=dataclasses.replace(cfg.network, normalize_obs=normalize_obs),
            env=dataclasses.replace(cfg.env, reset_joint_scale=reset_scale, reset_joint_noise=reset_noise))

    return apply


def _simulator_variant(friction_combine: str | None = None, torque_clip: tuple[float | None] | None = None,
                       wtw_curriculum: bool | None = None):
    """A variant setting the given simulator / curriculum settings (None: left as they are):
    the friction combination rule (`RandomizationConfig.friction_combine`, on a ground of 1.0),
    the torque clip (`EnvConfig.torque_clip`, given as a 1-tuple since None is a value), and
    walk-these-ways' curriculum details (`CommandConfig.period_mean` "full_period" and
    `EnvConfig.start_at_random_step`) or egait's."""
    def apply(cfg: TrainConfig) -> TrainConfig:
        env = cfg.env
        if friction_combine is not None:
            env = dataclasses.replace(env, randomization=dataclasses.replace(
                env.randomization, friction_combine=friction_combine, ground_friction=1.0))
        if torque_clip is not None:
            env = dataclasses.replace(env, torque_clip=torque_clip[0])
        if wtw_curriculum is not None:
            env = dataclasses.replace(env, start_at_random_step=wtw_curriculum, command=dataclasses.replace(
                env.command, period_mean="full_period" if wtw_curriculum else "own_length"))
        return dataclasses.replace(cfg, env=env)

    return apply


# Named training variants: functions TrainConfig → TrainConfig that change only per-policy
# fields (PER_POLICY_FIELDS), so that several train side by side in one program
# (`trainer.train(..., variants=...)`, `benchmarks/time_to_target.py --variants`).
# Each is spelled out rather than relative to the defaults, so that a measured result keeps
# its meaning when the defaults change:
#   norm_*: running observation normalizers (as Brax / Playground); raw_*: none (as the
#     released code, rsl_rl / walk-these-ways)
#   *_nominal: reset at q₀ ± 0.1 rad; *_released: reset at q₀ · U(0.5, 1.5) (walk-these-ways)
#   friction_contact / friction_average: the sampled friction is the contact's (egait) / is
#     averaged with the ground's 1.0 (Isaac Gym, as the authors trained)
#   torque_menagerie / torque_released: the robot's own torque limits (Go1 23.7 / 23.7 / 35.55
#     N·m) / walk-these-ways' URDF 33.5 N·m on every joint (as the authors trained)
#   curriculum_egait / curriculum_wtw: a command period's own mean, first episodes at step 0
#     (egait) / the mean over the full period and first episodes at random steps (walk-these-ways)
#   settings_egait / settings_released: all three of egait's / of the authors'
VARIANTS = {
    "norm_nominal": _training_variant(True, *NOMINAL_RESET),
    "norm_released": _training_variant(True, (0.5, 1.5), 0.0),
    "raw_nominal": _training_variant(False, *NOMINAL_RESET),
    "raw_released": _training_variant(False, (0.5, 1.5), 0.0),
    "friction_contact": _simulator_variant(friction_combine="contact"),
    "friction_average": _simulator_variant(friction_combine="average_with_ground"),
    "torque_menagerie": _simulator_variant(torque_clip=(None,)),
    "torque_released": _simulator_variant(torque_clip=(C.RELEASED_TORQUE_CLIP,)),
    "curriculum_egait": _simulator_variant(wtw_curriculum=False),
    "curriculum_wtw": _simulator_variant(wtw_curriculum=True),
    "settings_egait": _simulator_variant("contact", (None,), False),
    "settings_released": _simulator_variant("average_with_ground", (C.RELEASED_TORQUE_CLIP,), True),
}


def get_variant(name: str):
    """The training variant called `name` (see VARIANTS): a function TrainConfig → TrainConfig."""
    try:
        return VARIANTS[name]
    except KeyError:
        raise ValueError(f"variant must be one of {sorted(VARIANTS)}, got {name!r}") from None


# ---------------------------------------------------------------------------------------------
# the policies of a run


def policy_names(alphas: Sequence[float], seeds: Sequence[int], variants: Sequence[str] | None = None) -> list[str]:
    """Directory names of a run's policies, in the order of its policy axis (variant-major,
    then α, then seed)."""
    per_variant = ["."] if len(alphas) * len(seeds) == 1 else [f"alpha_{a:g}_seed_{s}" for a in alphas
                                                                  for s in seeds]
    if not variants:
        return per_variant
    return [v if n == "." else f"{v}_{n}" for v in variants for n in per_variant]


@dataclasses.dataclass(frozen=True)
class PolicySpec:
    """One policy of a run: its directory name, its own config, α_en and seed."""

    name: str
    config: TrainConfig
    alpha: float
    seed: int


def with_alpha_seed(cfg: TrainConfig, alpha: float, seed: int) -> TrainConfig:
    """`cfg` with α_en and the seed of one policy written into it."""
    return dataclasses.replace(cfg, seed=seed, env=dataclasses.replace(
        cfg.env, reward=dataclasses.replace(cfg.env.reward, alpha=alpha)))


def policy_specs(cfg: TrainConfig, alphas: Sequence[float] | None = None, seeds: Sequence[int] | None = None,
                 variants: dict[str, TrainConfig] | None = None) -> list[PolicySpec]:
    """The policies of a run: variants × α × seeds (see `egait.trainer.train`), each with its
    own config (α_en and seed written into it). Raises ValueError for a variant that cannot
    share the base config's program, or for bad names."""
    variant_cfgs = {None: cfg} if not variants else dict(variants)
    for vname, vcfg in variant_cfgs.items():
        if vname is not None:
            if not isinstance(vname, str) or not vname or "/" in vname or vname.startswith("."):
                raise ValueError(f"train: variant names must be non-empty directory names, got {vname!r}")
            if not isinstance(vcfg, TrainConfig):
                raise ValueError(f"train: variant {vname!r} must be a TrainConfig, got {type(vcfg).__name__}")
            check_same_program(cfg, vcfg, f"variant {vname!r}")
    specs = []
    for vname, vcfg in variant_cfgs.items():
        v_alphas = [vcfg.env.reward.alpha] if alphas is None else [float(a) for a in alphas]
        v_seeds = [vcfg.seed] if seeds is None else [int(s) for s in seeds]
        names = policy_names(v_alphas, v_seeds, None if vname is None else [vname])
        pairs = [(a, s) for a in v_alphas for s in v_seeds]
        for n, (a, sd) in zip(names, pairs):
            specs.append(PolicySpec(name=n, config=with_alpha_seed(vcfg, a, sd), alpha=a, seed=sd))
    if len({s.name for s in specs}) != len(specs):
        raise ValueError(f"train: policy names repeat: {[s.name for s in specs]} (repeated α or seeds?)")
    return specs


# ---------------------------------------------------------------------------------------------
# a sweep with comparisons (`examples/sweep.py --compare`)


def compared_variants(cfg: TrainConfig, alphas: Sequence[float], seeds: Sequence[int], compare: Sequence[str],
                      compare_alpha: float) -> dict[str, TrainConfig]:
    """Every policy of a sweep with comparisons as a named variant of its own: the sweep's
    α × seeds of `cfg` (named alpha_<α>_seed_<s>), then each named variant in `compare`
    (VARIANTS) applied to `cfg`, at α_en `compare_alpha` and the first seed (named
    <variant>_alpha_<α>_seed_<s>)."""
    variants = {f"alpha_{a:g}_seed_{s}": with_alpha_seed(cfg, a, s) for a in alphas for s in seeds}
    variants.update({f"{v}_alpha_{compare_alpha:g}_seed_{seeds[0]}": with_alpha_seed(get_variant(v)(cfg),
                                                                                      compare_alpha, seeds[0])
                     for v in compare})
    return variants


def split_comparison(variants: dict[str, TrainConfig] | None) -> tuple[dict, dict]:
    """The two parts of `compared_variants`' output: (the sweep's policies, name → config;
    the compared variants, variant name → config). Empty dicts for None."""
    sweep = {n: v for n, v in (variants or {}).items() if n.startswith("alpha_")}
    compared = {n.split("_alpha_")[0]: v for n, v in (variants or {}).items() if n not in sweep}
    return sweep, compared
