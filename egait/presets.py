"""Named training presets (what `examples/train.py --preset NAME` runs)."""

from __future__ import annotations

import dataclasses

from egait.config import (NOMINAL_RESET, EnvConfig, EstimatorConfig, NetworkConfig, PPOConfig, RandomizationConfig,
                          TrainConfig)


def cpu_smoke() -> TrainConfig:
    """Finishes in a few minutes on a 2-core CPU: the full pipeline, tiny budget."""
    return TrainConfig(
        env=EnvConfig(),
        ppo=PPOConfig(num_envs=32, horizon=24, minibatches=4, epochs=5),
        network=NetworkConfig(actor_hidden=(128, 64, 32), critic_hidden=(128, 64, 32)),
        total_steps=32 * 24 * 30,
        log_every=1,
        checkpoint_every=10,
    )


def go1_flat() -> TrainConfig:
    """The paper's flat-ground setup: 4096 envs, the released reward and PPO settings, the
    paper's randomization ranges."""
    return TrainConfig(
        env=EnvConfig(randomization=RandomizationConfig.paper()),
        ppo=PPOConfig(num_envs=4096),
        total_steps=500_000_000,
        steps_per_call=10,
        log_every=1,
        checkpoint_every=10,
    )


# what the estimator of `go1-hardware` recovers: the released code's two terms and the joint and
# contact terms in which egait's and Menagerie's Go1 models differ most
HARDWARE_ESTIMATED = ("friction", "restitution", "joint_damping", "joint_friction", "foot_solimp_dmin")


def go1_hardware() -> TrainConfig:
    """For a real Go1: go1-flat on the learned Go1 actuator network (the released
    configuration's actuator), with `RandomizationConfig.hardware()` (joint dynamics, foot
    contact, motor offsets, lag) and an estimator of HARDWARE_ESTIMATED inside the policy."""
    base = go1_flat()
    return dataclasses.replace(
        base, env=dataclasses.replace(base.env, actuator="go1_net", randomization=RandomizationConfig.hardware()),
        network=dataclasses.replace(base.network, estimator=EstimatorConfig(terms=HARDWARE_ESTIMATED)))


def go1_rough() -> TrainConfig:
    """The paper's rough-slope experiment: go1-flat on legged_gym's rough-slope curriculum map
    (`egait.terrain.TERRAINS["rough_slope"]`), commands v_x within ±1.5 m/s, and no orientation
    penalty (the released terrain configuration sets it to 0, anchors §1c); the rest as flat."""
    base = go1_flat()
    env = base.env
    aux = tuple((k, 0.0 if k == "orientation" else v) for k, v in env.reward.aux_scales)
    return dataclasses.replace(base, env=dataclasses.replace(
        env, terrain="rough_slope", command=dataclasses.replace(env.command, limit_vx=(-1.5, 1.5)),
        reward=dataclasses.replace(env.reward, aux_scales=aux)))


PRESETS = {"cpu-smoke": cpu_smoke, "go1-flat": go1_flat, "go1-hardware": go1_hardware}
PRESETS["go1-rough"] = go1_rough


def _training_variant(normalize_obs: bool, reset_scale: tuple[float, float], reset_noise: float):
    def apply(cfg: TrainConfig) -> TrainConfig:
        return dataclasses.replace(
            cfg, network=dataclasses.replace(cfg.network, normalize_obs=normalize_obs),
            env=dataclasses.replace(cfg.env, reset_joint_scale=reset_scale, reset_joint_noise=reset_noise))

    return apply


# Named training variants: functions TrainConfig → TrainConfig that change only per-policy
# fields (`egait.config.PER_POLICY_FIELDS`), so that several train side by side in one
# program (`trainer.train(..., variants=...)`, `benchmarks/time_to_target.py --variants`).
# Each is spelled out rather than relative to the defaults, so that a measured result keeps
# its meaning when the defaults change:
#   norm_*: running observation normalizers (as Brax / Playground); raw_*: none (as the
#     released code, rsl_rl / walk-these-ways)
#   *_nominal: reset at q₀ ± 0.1 rad; *_released: reset at q₀ · U(0.5, 1.5) (walk-these-ways)
VARIANTS = {
    "norm_nominal": _training_variant(True, *NOMINAL_RESET),
    "norm_released": _training_variant(True, (0.5, 1.5), 0.0),
    "raw_nominal": _training_variant(False, *NOMINAL_RESET),
    "raw_released": _training_variant(False, (0.5, 1.5), 0.0),
}


def get_variant(name: str):
    """The training variant called `name` (see VARIANTS)."""
    try:
        return VARIANTS[name]
    except KeyError:
        raise ValueError(f"variant must be one of {sorted(VARIANTS)}, got {name!r}") from None


def get_preset(name: str) -> TrainConfig:
    try:
        return PRESETS[name]()
    except KeyError:
        raise ValueError(f"preset must be one of {sorted(PRESETS)}, got {name!r}") from None


def with_overrides(cfg: TrainConfig, *, alpha: float | None = None, seed: int | None = None,
                   num_envs: int | None = None, total_steps: float | None = None) -> TrainConfig:
    """The command-line knobs of the examples: α_en, seed, envs (per policy) and total env
    steps replace the preset's where given (None keeps it). Validated like any config."""
    if alpha is not None:
        cfg = dataclasses.replace(cfg, env=dataclasses.replace(
            cfg.env, reward=dataclasses.replace(cfg.env.reward, energy=alpha)))
    if seed is not None:
        cfg = dataclasses.replace(cfg, seed=seed)
    if num_envs is not None:
        cfg = dataclasses.replace(cfg, ppo=dataclasses.replace(cfg.ppo, num_envs=num_envs))
    if total_steps is not None:
        cfg = dataclasses.replace(cfg, total_steps=int(total_steps))
    return cfg
