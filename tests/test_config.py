"""Configs: validation messages name the field and its range, JSON round trips, presets and
the released/paper defaults."""

import dataclasses
import json
import pathlib
import re

import pytest

from egait import presets
from egait.config import (
    RELEASED_AUX_SCALES,
    CommandConfig,
    EnvConfig,
    NetworkConfig,
    NoiseConfig,
    PPOConfig,
    RandomizationConfig,
    RewardConfig,
    TrainConfig,
    from_dict,
)

# (config class, bad keyword arguments, regex the message must match: field and range)
BAD = [
    (NoiseConfig, {"joint_pos": -0.1}, r"NoiseConfig\.joint_pos must be in \[0\.0, inf\], got -0\.1"),
    (NoiseConfig, {"joint_vel": -1.0}, r"NoiseConfig\.joint_vel must be in \[0\.0, inf\]"),
    (NoiseConfig, {"gravity": -0.5}, r"NoiseConfig\.gravity must be in \[0\.0, inf\]"),
    (RandomizationConfig, {"friction": (1.0, 0.5)}, r"RandomizationConfig\.friction must be a \(low, high\) pair"),
    (RandomizationConfig, {"friction": (0.0, 1.0)}, r"RandomizationConfig\.friction\[0\] must be in \(0\.0, inf\]"),
    (RandomizationConfig, {"added_mass": (3.0, -1.0)}, r"RandomizationConfig\.added_mass must be a \(low, high\)"),
    (RandomizationConfig, {"motor_strength": (0.0, 1.0)},
     r"RandomizationConfig\.motor_strength\[0\] must be in \(0\.0, inf\]"),
    (RandomizationConfig, {"gravity_offset": (1.0, -1.0)}, r"RandomizationConfig\.gravity_offset must be a"),
    (RandomizationConfig, {"restitution": (-0.1, 0.2)},
     r"RandomizationConfig\.restitution\[0\] must be in \[0\.0, inf\]"),
    (RandomizationConfig, {"restitution": (0.0, 1.0)},
     r"RandomizationConfig\.restitution\[1\] must be in \[0\.0, 0\.99\]"),
    (RandomizationConfig, {"action_lag": (-1, 2)}, r"RandomizationConfig\.action_lag\[0\] must be in \[0, inf\]"),
    (RandomizationConfig, {"action_lag": (0, 7)}, r"RandomizationConfig\.action_lag\[1\] must be in \[0, 6\], got 7"),
    (RandomizationConfig, {"action_lag": (1, 2, 3)}, r"RandomizationConfig\.action_lag must be a \(low, high\) pair"),
    (RewardConfig, {"tracking_lin_vel": -1.0}, r"RewardConfig\.tracking_lin_vel must be in \[0\.0, inf\]"),
    (RewardConfig, {"tracking_ang_vel": -0.5}, r"RewardConfig\.tracking_ang_vel must be in \[0\.0, inf\]"),
    (RewardConfig, {"alpha": -0.1}, r"RewardConfig\.alpha must be in \[0\.0, inf\]"),
    (RewardConfig, {"tracking_sigma": 0.0}, r"RewardConfig\.tracking_sigma must be in \(0\.0, inf\]"),
    (RewardConfig, {"energy_sigma_lin": 0.0}, r"RewardConfig\.energy_sigma_lin must be in \(0\.0, inf\]"),
    (RewardConfig, {"energy_sigma_ang": -5.0}, r"RewardConfig\.energy_sigma_ang must be in \(0\.0, inf\]"),
    (RewardConfig, {"energy_clip_lin": 0.0}, r"RewardConfig\.energy_clip_lin must be in \(0\.0, inf\]"),
    (RewardConfig, {"energy_clip_ang": 0.0}, r"RewardConfig\.energy_clip_ang must be in \(0\.0, inf\]"),
    (RewardConfig, {"soft_dof_pos_limit": 0.0}, r"RewardConfig\.soft_dof_pos_limit must be in \(0\.0, 1\.0\]"),
    (RewardConfig, {"soft_dof_pos_limit": 1.1}, r"RewardConfig\.soft_dof_pos_limit must be in \(0\.0, 1\.0\]"),
    (RewardConfig, {"aux_scales": (("foo", -1.0),)}, r"RewardConfig\.aux_scales: unknown term 'foo'"),
    (RewardConfig, {"aux_scales": (("collision", 1.0),)},
     r"RewardConfig\.aux_scales\['collision'\] must be in \[-inf, 0\.0\], got 1\.0"),
    (CommandConfig, {"num_bins_vx": 0}, r"CommandConfig\.num_bins_vx must be in \[1, inf\], got 0"),
    (CommandConfig, {"num_bins_wz": 0}, r"CommandConfig\.num_bins_wz must be in \[1, inf\]"),
    (CommandConfig, {"limit_vx": (5.0, -5.0)}, r"CommandConfig\.limit_vx must be a \(low, high\) pair"),
    (CommandConfig, {"init_wz": (1.0, -1.0)}, r"CommandConfig\.init_wz must be a \(low, high\) pair"),
    (CommandConfig, {"vy": (0.6, -0.6)}, r"CommandConfig\.vy must be a \(low, high\) pair"),
    (CommandConfig, {"resample_s": 0.0}, r"CommandConfig\.resample_s must be in \(0\.0, inf\]"),
    (CommandConfig, {"zero_below": -0.1}, r"CommandConfig\.zero_below must be in \[0\.0, inf\]"),
    (CommandConfig, {"success_lin": 1.5}, r"CommandConfig\.success_lin must be in \[0\.0, 1\.0\]"),
    (CommandConfig, {"success_ang": -0.1}, r"CommandConfig\.success_ang must be in \[0\.0, 1\.0\]"),
    (CommandConfig, {"weight_step": 0.0}, r"CommandConfig\.weight_step must be in \(0\.0, 1\.0\]"),
    (CommandConfig, {"weight_step": 1.5}, r"CommandConfig\.weight_step must be in \(0\.0, 1\.0\]"),
    (EnvConfig, {"robot": "spot"}, r"EnvConfig\.robot must be one of \['anymal_c', 'go1'\], got 'spot'"),
    (EnvConfig, {"sim_dt": 0.0}, r"EnvConfig\.sim_dt must be in \(0\.0, 0\.05\]"),
    (EnvConfig, {"sim_dt": 0.1}, r"EnvConfig\.sim_dt must be in \(0\.0, 0\.05\], got 0\.1"),
    (EnvConfig, {"decimation": 0}, r"EnvConfig\.decimation must be in \[1, 50\]"),
    (EnvConfig, {"decimation": 51}, r"EnvConfig\.decimation must be in \[1, 50\]"),
    (EnvConfig, {"episode_steps": 0}, r"EnvConfig\.episode_steps must be in \[1, inf\]"),
    (EnvConfig, {"action_clip": 0.0}, r"EnvConfig\.action_clip must be in \(0\.0, inf\]"),
    (EnvConfig, {"history_len": 0}, r"EnvConfig\.history_len must be in \[1, 200\]"),
    (EnvConfig, {"history_len": 201}, r"EnvConfig\.history_len must be in \[1, 200\]"),
    (EnvConfig, {"min_trunk_height": -0.1}, r"EnvConfig\.min_trunk_height must be in \[0\.0, inf\]"),
    (NetworkConfig, {"actor_hidden": ()}, r"NetworkConfig\.actor_hidden must be a non-empty tuple of positive"),
    (NetworkConfig, {"critic_hidden": (64, 0)}, r"NetworkConfig\.critic_hidden must be a non-empty tuple of positive"),
    (NetworkConfig, {"init_std": 0.0}, r"NetworkConfig\.init_std must be in \(0\.0, inf\]"),
    (NetworkConfig, {"normalizer_freeze_after": -1}, r"NetworkConfig\.normalizer_freeze_after must be in \[0, inf\]"),
    (NetworkConfig, {"obs_clip": 0.0}, r"NetworkConfig\.obs_clip must be in \(0\.0, inf\]"),
    (PPOConfig, {"num_envs": 0}, r"PPOConfig\.num_envs must be in \[1, inf\]"),
    (PPOConfig, {"horizon": 0}, r"PPOConfig\.horizon must be in \[1, inf\]"),
    (PPOConfig, {"gamma": 1.5}, r"PPOConfig\.gamma must be in \[0\.0, 1\.0\]"),
    (PPOConfig, {"lam": -0.1}, r"PPOConfig\.lam must be in \[0\.0, 1\.0\]"),
    (PPOConfig, {"clip": 0.0}, r"PPOConfig\.clip must be in \(0\.0, inf\]"),
    (PPOConfig, {"value_clip": -0.2}, r"PPOConfig\.value_clip must be in \(0\.0, inf\]"),
    (PPOConfig, {"learning_rate": 0.0}, r"PPOConfig\.learning_rate must be in \(0\.0, inf\]"),
    (PPOConfig, {"desired_kl": 0.0}, r"PPOConfig\.desired_kl must be in \(0\.0, inf\]"),
    (PPOConfig, {"max_grad_norm": 0.0}, r"PPOConfig\.max_grad_norm must be in \(0\.0, inf\]"),
    (PPOConfig, {"value_coef": -1.0}, r"PPOConfig\.value_coef must be in \[0\.0, inf\]"),
    (PPOConfig, {"entropy_coef": -0.01}, r"PPOConfig\.entropy_coef must be in \[0\.0, inf\]"),
    (PPOConfig, {"epochs": 0}, r"PPOConfig\.epochs must be in \[1, inf\]"),
    (PPOConfig, {"minibatches": 0}, r"PPOConfig\.minibatches must be in \[1, inf\]"),
    (PPOConfig, {"lr_bounds": (1e-2, 1e-5)}, r"PPOConfig\.lr_bounds must be a \(low, high\) pair"),
    (PPOConfig, {"minibatches": 5}, r"PPOConfig\.minibatches must divide num_envs\*horizon=98304, got 5"),
    (TrainConfig, {"total_steps": 0}, r"TrainConfig\.total_steps must be in \[1, inf\]"),
    (TrainConfig, {"steps_per_call": 0}, r"TrainConfig\.steps_per_call must be in \[1, inf\]"),
    (TrainConfig, {"log_every": 0}, r"TrainConfig\.log_every must be in \[1, inf\]"),
    (TrainConfig, {"checkpoint_every": 0}, r"TrainConfig\.checkpoint_every must be in \[1, inf\]"),
]


@pytest.mark.parametrize("cls, kwargs, message", BAD, ids=[f"{c.__name__}-{next(iter(k))}-{i}"
                                                          for i, (c, k, _) in enumerate(BAD)])
def test_bad_values_raise_naming_field_and_range(cls, kwargs, message):
    with pytest.raises(ValueError, match=message):
        cls(**kwargs)


def test_every_field_with_a_range_is_covered():
    # each validated field of each config appears at least once in BAD
    covered = {(c.__name__, next(iter(k))) for c, k, _ in BAD}
    expected = {
        ("NoiseConfig", f) for f in ("joint_pos", "joint_vel", "gravity")
    } | {
        ("RandomizationConfig", f) for f in ("friction", "added_mass", "motor_strength", "gravity_offset",
                                             "restitution", "action_lag")
    } | {
        ("RewardConfig", f) for f in ("tracking_lin_vel", "tracking_ang_vel", "alpha", "tracking_sigma",
                                      "energy_sigma_lin", "energy_sigma_ang", "energy_clip_lin", "energy_clip_ang",
                                      "soft_dof_pos_limit", "aux_scales")
    } | {
        ("CommandConfig", f) for f in ("num_bins_vx", "num_bins_wz", "limit_vx", "init_wz", "vy", "resample_s",
                                       "zero_below", "success_lin", "success_ang", "weight_step")
    } | {
        ("EnvConfig", f) for f in ("robot", "sim_dt", "decimation", "episode_steps", "action_clip", "history_len",
                                   "min_trunk_height")
    } | {
        ("NetworkConfig", f) for f in ("actor_hidden", "critic_hidden", "init_std", "normalizer_freeze_after",
                                       "obs_clip")
    } | {
        ("PPOConfig", f) for f in ("num_envs", "horizon", "gamma", "lam", "clip", "value_clip", "learning_rate",
                                   "desired_kl", "max_grad_norm", "value_coef", "entropy_coef", "epochs",
                                   "minibatches", "lr_bounds")
    } | {
        ("TrainConfig", f) for f in ("total_steps", "steps_per_call", "log_every", "checkpoint_every")
    }
    assert expected <= covered


@pytest.mark.parametrize("cls, kwargs", [
    (NoiseConfig, {"joint_pos": 0.0, "joint_vel": 0.0, "gravity": 0.0}),
    (RandomizationConfig, {"friction": (1.0, 1.0), "action_lag": (0, 6), "restitution": (0.0, 0.99)}),
    (RewardConfig, {"soft_dof_pos_limit": 1.0, "alpha": 0.0, "aux_scales": ()}),
    (CommandConfig, {"num_bins_vx": 1, "success_lin": 1.0, "success_ang": 0.0, "weight_step": 1.0}),
    (EnvConfig, {"sim_dt": 0.05, "decimation": 50, "history_len": 200, "min_trunk_height": 0.0, "robot": "anymal_c"}),
    (PPOConfig, {"gamma": 1.0, "lam": 0.0, "value_coef": 0.0, "entropy_coef": 0.0, "num_envs": 3, "horizon": 5,
                 "minibatches": 15}),
    (TrainConfig, {"total_steps": 1, "steps_per_call": 1}),
])
def test_boundary_values_are_accepted(cls, kwargs):
    cls(**kwargs)


def test_configs_are_frozen_and_hashable():
    cfg = TrainConfig()
    assert hash(cfg) == hash(TrainConfig())
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.seed = 3
    assert cfg.replace(seed=3).seed == 3
    # replace re-validates
    with pytest.raises(ValueError, match="TrainConfig.total_steps"):
        cfg.replace(total_steps=0)


def nondefault_config() -> TrainConfig:
    return TrainConfig(
        env=EnvConfig(
            episode_steps=123, history_len=7, contact_margin=0.01,
            noise=NoiseConfig(enabled=False, joint_vel=0.3),
            randomization=RandomizationConfig.released(),
            reward=RewardConfig.paper_aux(alpha=0.8, energy_sigma_ang=321.0),
            command=CommandConfig(curriculum=False, fixed_vx=(0.0, 2.0), local_range=(0.3, 0.6), num_bins_wz=11),
        ),
        ppo=PPOConfig(num_envs=8, horizon=6, minibatches=3, lr_bounds=(1e-4, 1e-3), adaptive_lr=False),
        network=NetworkConfig(actor_hidden=(16, 8), critic_hidden=(32,), normalizer_freeze_after=5),
        seed=42, total_steps=999, steps_per_call=2, log_every=3, checkpoint_every=4,
    )


@pytest.mark.parametrize("make", [TrainConfig, nondefault_config, presets.cpu_smoke, presets.go1_flat])
def test_to_dict_from_dict_round_trip(make):
    cfg = make()
    d = cfg.to_dict()
    assert TrainConfig.from_dict(d) == cfg
    # through JSON: tuples become lists and must come back as tuples
    back = TrainConfig.from_dict(json.loads(cfg.to_json()))
    assert back == cfg
    assert isinstance(back.env.reward.aux_scales, tuple)
    assert all(isinstance(t, tuple) for t in back.env.reward.aux_scales)
    assert isinstance(back.network.actor_hidden, tuple)
    assert hash(back) == hash(cfg)


def test_from_dict_partial_and_unknown_fields():
    cfg = TrainConfig.from_dict({"seed": 7, "ppo": {"num_envs": 16}})
    assert cfg.seed == 7 and cfg.ppo.num_envs == 16 and cfg.ppo.horizon == 24
    with pytest.raises(ValueError, match="TrainConfig has no field 'bogus'"):
        TrainConfig.from_dict({"bogus": 1})
    with pytest.raises(ValueError, match="PPOConfig has no field 'lr'"):
        TrainConfig.from_dict({"ppo": {"lr": 1.0}})
    # values are validated on the way in
    with pytest.raises(ValueError, match=re.escape("PPOConfig.gamma must be in [0.0, 1.0]")):
        from_dict(PPOConfig, {"gamma": 2.0})


def test_randomization_presets():
    rel = RandomizationConfig.released()
    assert rel.enabled
    assert rel.friction == (0.1, 3.0)
    assert rel.added_mass == (-1.0, 3.0)
    assert rel.gravity_offset == (-1.0, 1.0)
    assert rel.restitution == (0.0, 0.4)
    assert rel.action_lag == (6, 6)
    assert rel.motor_strength == (0.9, 1.1)
    paper = RandomizationConfig.paper()
    assert paper == RandomizationConfig()
    assert paper.friction == (0.05, 1.5) and paper.added_mass == (-0.1, 3.0)
    assert paper.gravity_offset == (0.0, 0.0) and paper.action_lag == (0, 0)
    assert not RandomizationConfig.off().enabled


def test_released_defaults():
    r = RewardConfig()
    assert (r.tracking_lin_vel, r.tracking_ang_vel, r.tracking_sigma) == (1.0, 0.5, 0.25)
    assert (r.energy_sigma_lin, r.energy_sigma_ang, r.energy_clip_lin, r.energy_clip_ang) == (1000.0, 500.0, 0.2, 0.2)
    assert r.soft_dof_pos_limit == 0.9
    assert r.aux == RELEASED_AUX_SCALES
    assert RELEASED_AUX_SCALES == {
        "lin_vel_z": -0.02, "ang_vel_xy": -0.001, "orientation": -5.0, "torques": -1e-4, "dof_vel": -1e-4,
        "dof_acc": -2.5e-7, "action_rate": -0.01, "action_smoothness_1": -0.1, "action_smoothness_2": -0.1,
        "collision": -5.0, "dof_pos_limits": -10.0, "feet_slip": -0.04,
    }
    c = CommandConfig()
    assert (c.num_bins_vx, c.num_bins_wz, c.limit_vx, c.limit_wz) == (21, 21, (-5.0, 5.0), (-5.0, 5.0))
    assert (c.init_vx, c.init_wz, c.vy) == ((-1.0, 1.0), (-1.0, 1.0), (-0.6, 0.6))
    assert (c.resample_s, c.zero_below, c.success_lin, c.success_ang) == (10.0, 0.2, 0.8, 0.7)
    assert (c.weight_step, c.local_range) == (0.2, (0.55, 0.55))
    e = EnvConfig()
    assert (e.sim_dt, e.decimation, e.episode_steps, e.action_clip, e.history_len) == (0.005, 4, 1000, 10.0, 30)
    assert e.control_dt == pytest.approx(0.02)
    assert e.resample_steps == 500
    assert e.min_trunk_height == 0.05
    n = NoiseConfig()
    assert (n.enabled, n.joint_pos, n.joint_vel, n.gravity) == (True, 0.01, 1.5, 0.05)
    p = PPOConfig()
    assert (p.horizon, p.gamma, p.lam, p.clip, p.value_coef, p.entropy_coef) == (24, 0.99, 0.95, 0.2, 1.0, 0.01)
    assert (p.epochs, p.minibatches, p.learning_rate, p.desired_kl, p.max_grad_norm) == (5, 4, 1e-3, 0.01, 1.0)
    assert p.adaptive_lr
    net = NetworkConfig()
    assert net.actor_hidden == (512, 256, 128) and net.critic_hidden == (512, 256, 128) and net.init_std == 1.0


def test_derived_quantities():
    cfg = TrainConfig(ppo=PPOConfig(num_envs=32, horizon=24), total_steps=32 * 24 * 2 + 1)
    assert cfg.steps_per_iteration == 768
    assert cfg.num_iterations == 3  # rounded up
    assert TrainConfig(ppo=PPOConfig(num_envs=32), total_steps=5).num_iterations == 1
    assert EnvConfig(sim_dt=0.002, decimation=10).resample_steps == 500
    assert EnvConfig(command=CommandConfig(resample_s=0.001)).resample_steps == 1
    smoke = presets.cpu_smoke()
    assert smoke.num_iterations == 30
    with pytest.raises(ValueError, match="preset must be one of"):
        presets.get_preset("nope")


def test_preset_overrides_replace_only_what_is_given():
    base = presets.go1_flat()
    assert presets.with_overrides(base) == base
    cfg = presets.with_overrides(base, alpha=0.5, seed=3, num_envs=256, total_steps=1e6)
    assert (cfg.env.reward.alpha, cfg.seed, cfg.ppo.num_envs, cfg.total_steps) == (0.5, 3, 256, 1_000_000)
    assert cfg.env.randomization == base.env.randomization and cfg.ppo.horizon == base.ppo.horizon
    with pytest.raises(ValueError, match="num_envs"):
        presets.with_overrides(base, num_envs=0)


def test_configs_saved_before_a_field_existed_load_with_its_legacy_value():
    from egait.config import LEGACY_VALUES

    d = TrainConfig().to_dict()
    assert TrainConfig.from_dict(d) == TrainConfig()  # a current config round-trips
    del d["env"]["reset_joint_scale"], d["env"]["reset_joint_noise"], d["ppo"]["kl_log_eps"]
    old = TrainConfig.from_dict(d)
    assert old.env.reset_joint_scale == (1.0, 1.0) and old.env.reset_joint_noise == 0.1
    assert old.ppo.kl_log_eps == 1e-5
    assert set(LEGACY_VALUES) == {"env.reset_joint_scale", "env.reset_joint_noise", "ppo.kl_log_eps"}
    # today's defaults for new configs
    assert TrainConfig().env.reset_joint_scale == (0.5, 1.5) and TrainConfig().ppo.kl_log_eps == 0.0



def test_configs_saved_under_an_old_field_name_load_under_the_new_one():
    # α_en was RewardConfig.energy: config.json of runs and shipped policies saved then still load
    d = TrainConfig().replace(env=EnvConfig(reward=RewardConfig(alpha=0.5))).to_dict()
    d["env"]["reward"]["energy"] = d["env"]["reward"].pop("alpha")
    assert TrainConfig.from_dict(d).env.reward.alpha == 0.5
    assert d["env"]["reward"]["energy"] == 0.5  # the caller's dict is left as it was
    d["env"]["reward"]["alpha"] = 1.0
    with pytest.raises(ValueError, match=r"^config: env.reward.energy and its new name 'alpha' are both given"):
        TrainConfig.from_dict(d)

def test_per_policy_fields_and_same_program_check():
    from egait.policy_axis import check_same_program

    base = TrainConfig()
    check_same_program(base, base.replace(seed=3, env=base.env.replace(reset_joint_noise=0.2)))
    with pytest.raises(ValueError, match=r"differs from the base config in ppo\.num_envs; only seed, "):
        check_same_program(base, base.replace(ppo=base.ppo.replace(num_envs=64)))
    for bad in ({"reset_joint_scale": (1.5, 0.5)}, {"reset_joint_scale": (-0.1, 1.0)}, {"reset_joint_noise": -0.1}):
        with pytest.raises(ValueError, match=r"EnvConfig\.reset_joint_"):
            EnvConfig(**bad)
    with pytest.raises(ValueError, match=r"PPOConfig\.kl_log_eps"):
        PPOConfig(kl_log_eps=-1.0)


def test_configs_are_built_and_checked_without_jax():
    # the robot's computer and a config-only script carry no JAX: importing egait.config and
    # building (so validating) every config must not pull it in
    import subprocess
    import sys
    import textwrap

    code = textwrap.dedent("""
        import importlib.abc, sys
        class NoJax(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] in ("jax", "jaxlib", "flax", "optax"):
                    raise ImportError("blocked in this test: " + name)
        sys.meta_path.insert(0, NoJax())
        sys.path.insert(0, {repo!r})
        from egait import config
        config.EnvConfig(robot="go1", actuator="go1_net", terrain="rough_slope")
        config.RewardConfig.paper_aux()
        config.TrainConfig()
        print(sorted(config.RELEASED_AUX_SCALES) == sorted(dict(config.RewardConfig().aux_scales)))
    """).format(repo=str(pathlib.Path(__file__).resolve().parents[1]))
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "True"
