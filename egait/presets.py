"""Named training presets (what `examples/train.py --preset NAME` runs). The named training
variants, which several policies of one program may differ by, are `egait.policy_axis.VARIANTS`.

Settings where egait and the authors' training differ, each selectable (`--set`, or a named
variant to train both side by side), each at egait's value in every preset until a measured
A/B says otherwise (`egait.config` has the details; anchors are the reference notes):

  env.randomization.friction_combine  "contact" (egait): the sampled friction is the contact's;
      "average_with_ground" (the authors: Isaac Gym averages it with the ground's 1.0, so the
      released [0.1, 3.0] acts as [0.55, 2.0]). Variants friction_contact / friction_average.
  env.torque_clip  None (egait): the robot's motor ratings, Go1 23.7 / 23.7 / 35.55 N·m
      (Menagerie); 33.5 (the authors: walk-these-ways' URDF, every joint). Variants
      torque_menagerie / torque_released.
  env.command.period_mean, env.start_at_random_step  "own_length", False (egait): a command
      period's tracking averaged over the steps it ran, so a period cut short by a fall can
      count as a success, every episode from step 0; "full_period", True (the authors,
      walk-these-ways): averaged over the full period, first episodes at random steps.
      Variants curriculum_egait / curriculum_wtw.

`settings_egait` / `settings_released` set all three at once.
"""

from __future__ import annotations

import dataclasses

from egait.config import (
    CommandConfig,
    EnvConfig,
    EstimatorConfig,
    NetworkConfig,
    PPOConfig,
    RandomizationConfig,
    TrainConfig,
    get_reward_preset,
)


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


# the authors' training budget per policy (anchors §1: 4.8 × 10⁸ env steps)
PAPER_TOTAL_STEPS = 480_000_000


def go1_flat() -> TrainConfig:
    """The paper's flat-ground setup: 4096 envs, the released reward and PPO settings, the
    paper's randomization ranges, and the learned Go1 actuator network (`go1_net`: the
    released configuration's `control_type = "actuator_net"`, the Kp 20 / Kd 0.5 motor
    driver of a real Go1), to the authors' 4.8 × 10⁸ env steps. `go1-flat-pd` is the same
    with the ideal PD law."""
    return TrainConfig(
        env=EnvConfig(actuator="go1_net", randomization=RandomizationConfig.paper()),
        ppo=PPOConfig(num_envs=4096),
        total_steps=PAPER_TOTAL_STEPS,
        steps_per_call=10,
        log_every=1,
        checkpoint_every=10,
    )


def go1_flat_pd() -> TrainConfig:
    """go1-flat with the ideal PD law (τ = Kp (q* − q) − Kd q̇ at the robot's gains) instead
    of the actuator network: the actuator MuJoCo Playground's Go1 joystick trains with, for
    comparisons with it; a policy of it needs `--allow-actuator-mismatch` on a real Go1."""
    base = go1_flat()
    return dataclasses.replace(base, env=dataclasses.replace(base.env, actuator="pd"))


# what the estimator of `go1-hardware` recovers: the released code's two terms and the joint and
# contact terms in which egait's and Menagerie's Go1 models differ most
HARDWARE_ESTIMATED = ("friction", "restitution", "joint_damping", "joint_friction", "foot_solimp_dmin")


def go1_hardware() -> TrainConfig:
    """For a real Go1: go1-flat (on the Go1 actuator network) with
    `RandomizationConfig.hardware()` (joint dynamics, foot contact, motor offsets, lag) and an
    estimator of HARDWARE_ESTIMATED inside the policy."""
    base = go1_flat()
    return dataclasses.replace(
        base, env=dataclasses.replace(base.env, randomization=RandomizationConfig.hardware()),
        network=dataclasses.replace(base.network, estimator=EstimatorConfig(terms=HARDWARE_ESTIMATED)))


# legged_gym's flat ANYmal-C run (AnymalCFlatCfgPPO): 300 iterations of 24 steps of 4096 envs
ANYMAL_FLAT_ITERATIONS = 300


def _anymal_flat(reward: str) -> TrainConfig:
    """legged_gym's flat ANYmal-C task (AnymalCFlatCfg) with the named reward
    (`egait.config.REWARD_PRESETS`), where egait has the knob.

    What egait does not model of it: the pushes (±1 m/s every 15 s), terminating on base
    contact only (egait also ends an episode on hip contact and below 5 cm of trunk height),
    a random base angular velocity at reset (egait: planar linear velocity only), and
    self-collisions (egait's legs collide with the floor only). The plain PD law at legged_gym's
    Kp 80 / Kd 2 instead of the ANYdrive network: `env.actuator = "pd"`.
    """
    env = EnvConfig(
        robot="anymal_c",
        actuator="anydrive_lstm",  # use_actuator_network = True
        observation="legged_gym",
        history_len=1,
        action_clip=100.0,  # clip_actions
        reset_joint_scale=(0.5, 1.5),  # q₀ · U(0.5, 1.5), as egait's default
        reset_joint_noise=0.0,
        # legged_gym's noise_scales are NoiseConfig's defaults (lin_vel 0.1, ang_vel 0.2, ...)
        # friction [0.5, 1.25], legged_gym's base range: the flat config's [0, 1.5] is the foot's
        # coefficient, which PhysX averages with the plane's 1.0 into the same [0.5, 1.25]; the feet
        # have contact priority here, so their coefficient is the contact's, and MJX diverges at
        # near-zero friction. Added trunk mass ±5 kg (AnymalCRoughCfg); no motor-strength range
        randomization=RandomizationConfig(friction=(0.5, 1.25), added_mass=(-5.0, 5.0), motor_strength=(1.0, 1.0)),
        reward=get_reward_preset(reward),
        # fixed ranges, no curriculum (commands.curriculum = False, heading_command = False),
        # resampled every 4 s; planar commands below 0.2 m/s zeroed
        command=CommandConfig(curriculum=False, fixed_vx=(-1.0, 1.0), vy=(-1.0, 1.0), fixed_wz=(-1.5, 1.5),
                              resample_s=4.0, zero_below=0.2),
    )
    ppo = PPOConfig(num_envs=4096)  # rsl_rl's settings, PPOConfig's defaults
    return TrainConfig(
        env=env,
        ppo=ppo,
        # rsl_rl has no observation normalizer
        network=NetworkConfig(actor_hidden=(128, 64, 32), critic_hidden=(128, 64, 32), normalize_obs=False),
        total_steps=ANYMAL_FLAT_ITERATIONS * ppo.horizon * ppo.num_envs,
        steps_per_call=10,
        log_every=1,
        checkpoint_every=10,
    )


def anymal_flat() -> TrainConfig:
    """ANYmal-C on flat ground with legged_gym's own reward (`legged_gym_anymal_flat`): the
    baseline of the paper's Fig. 3d / Fig. 5."""
    return _anymal_flat("legged_gym_anymal_flat")


def anymal_flat_energy() -> TrainConfig:
    """`anymal-flat` with the paper's energy reward instead (`paper_anymal`, α_en 1.0). A
    separate program from `anymal-flat`: the two rewards differ in static fields (composition
    and scales), not only in the traced α_en."""
    return _anymal_flat("paper_anymal")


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


PRESETS = {"cpu-smoke": cpu_smoke, "go1-flat": go1_flat, "go1-flat-pd": go1_flat_pd, "go1-hardware": go1_hardware,
           "go1-rough": go1_rough, "anymal-flat": anymal_flat, "anymal-flat-energy": anymal_flat_energy}


def get_preset(name: str) -> TrainConfig:
    """The TrainConfig of the preset called `name` (see PRESETS)."""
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
            cfg.env, reward=dataclasses.replace(cfg.env.reward, alpha=alpha)))
    if seed is not None:
        cfg = dataclasses.replace(cfg, seed=seed)
    if num_envs is not None:
        cfg = dataclasses.replace(cfg, ppo=dataclasses.replace(cfg.ppo, num_envs=num_envs))
    if total_steps is not None:
        cfg = dataclasses.replace(cfg, total_steps=int(total_steps))
    return cfg


# The small form of any preset for a CPU (`examples/train.py --preset NAME --smoke`): the
# preset's env, reward, network and PPO settings, on 32 envs for 10 iterations (7,680 env steps
# at a horizon of 24), logged and timed every iteration. On a CPU it takes about as long as
# cpu-smoke, most of it the compile: a check that the preset's whole pipeline runs (train,
# checkpoint, export, play), not a policy that walks.
SMOKE_ENVS = 32
SMOKE_ITERATIONS = 10


def smoke_form(cfg: TrainConfig) -> TrainConfig:
    """`cfg` at the size of SMOKE_ENVS envs × SMOKE_ITERATIONS iterations (see above)."""
    return dataclasses.replace(cfg, ppo=dataclasses.replace(cfg.ppo, num_envs=SMOKE_ENVS),
                               total_steps=SMOKE_ENVS * cfg.ppo.horizon * SMOKE_ITERATIONS, steps_per_call=1,
                               log_every=1, checkpoint_every=5)


# the presets that train a policy meant to walk; the others (cpu-smoke) and every smoke form
# are pipeline checks
PIPELINE_CHECKS = ("cpu-smoke",)


def pipeline_check_of(cfg: TrainConfig) -> str | None:
    """The pipeline check a run's config is, total steps aside ("cpu-smoke", "go1-rough
    --smoke", ...), or None for a config meant to walk (or changed from those)."""
    forms = {name: get_preset(name) for name in PIPELINE_CHECKS}
    forms.update({f"{name} --smoke": smoke_form(get_preset(name)) for name in PRESETS})
    return next((name for name, form in forms.items() if form.replace(total_steps=cfg.total_steps) == cfg), None)
