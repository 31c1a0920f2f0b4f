"""`--set PATH=VALUE`: every field of a TrainConfig can be set from text, the result is the
config Python would build, and every wrong path or value is one line naming it."""

import dataclasses
import json
import os
import re

import pytest

from egait import overrides, presets
from egait.config import RandomizationConfig, RewardConfig, TrainConfig, get_reward_preset

CFG = presets.cpu_smoke()


def _text(value) -> str:
    """A value as a user would type it after `=`."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "none"
    if isinstance(value, tuple):
        return ",".join(_text(v) for v in value)
    return repr(value) if isinstance(value, float) else str(value)


def _current(cfg, path):
    *head, last = path.split(".")
    node = cfg
    for part in head:
        if isinstance(node, tuple):  # a named-scale field: its entries are not attributes
            break
        node = getattr(node, part)
    if isinstance(node, tuple):
        return dict(node)[last]
    return getattr(node, last)


def _settable(path):
    value = _current(CFG, path)
    return not (isinstance(value, tuple) and value and isinstance(value[0], tuple))  # whole aux_scales: by entry


@pytest.mark.parametrize("preset", ["cpu-smoke", "go1-hardware", "anymal-flat"])
def test_every_field_set_to_its_own_value_gives_the_same_config(preset):
    cfg = presets.get_preset(preset)
    paths = [p for p in overrides.all_paths() if _settable(p)]
    assert len(paths) > 100 and "env.reward.aux_scales.orientation" in paths
    for path in paths:
        try:
            value = _current(cfg, path)
        except KeyError:  # a named scale the default config has and this preset does not
            continue
        same = overrides.apply(cfg, [overrides.Override(path, _text(value))])
        assert same == cfg, path


def test_the_issue_example_changes_exactly_those_fields():
    new = overrides.apply(CFG, [overrides.parse(t) for t in (
        "env.terrain=rough_slope", "ppo.learning_rate=3e-4", "env.reward.aux_scales.orientation=0")])
    want = CFG.replace(env=CFG.env.replace(terrain="rough_slope", reward=CFG.env.reward.replace(
        aux_scales=tuple((k, 0.0 if k == "orientation" else v) for k, v in CFG.env.reward.aux_scales))),
        ppo=CFG.ppo.replace(learning_rate=3e-4))
    assert new == want
    assert [p for p, _, _ in overrides.changed_paths(CFG, new)] == ["env.reward.aux_scales", "env.terrain",
                                                                     "ppo.learning_rate"]


@pytest.mark.parametrize("text, want", [
    ("env.randomization=off", lambda c: c.replace(env=c.env.replace(randomization=RandomizationConfig.off()))),
    ("env.randomization=hardware",
     lambda c: c.replace(env=c.env.replace(randomization=RandomizationConfig.hardware()))),
    ("env.reward=paper_anymal", lambda c: c.replace(env=c.env.replace(reward=get_reward_preset("paper_anymal")))),
    ("env.reward=paper_aux", lambda c: c.replace(env=c.env.replace(reward=RewardConfig.paper_aux()))),
    ("env.reset_joint_scale=[0.8, 1.2]", lambda c: c.replace(env=c.env.replace(reset_joint_scale=(0.8, 1.2)))),
    ("env.randomization.joint_damping=0,2",
     lambda c: c.replace(env=c.env.replace(randomization=c.env.randomization.replace(joint_damping=(0.0, 2.0))))),
    ("network.actor_hidden=(64, 32)", lambda c: c.replace(network=c.network.replace(actor_hidden=(64, 32)))),
    ("total_steps=2e8", lambda c: c.replace(total_steps=200_000_000)),
    ("env.noise.enabled=false", lambda c: c.replace(env=c.env.replace(noise=c.env.noise.replace(enabled=False)))),
    ("ppo.adaptive_lr=No", lambda c: c.replace(ppo=c.ppo.replace(adaptive_lr=False))),
])
def test_values_are_read_as_their_annotation_says(text, want):
    assert overrides.apply(CFG, [overrides.parse(text)]) == want(CFG)


def test_overrides_are_validated_together():
    # 32 × 24 = 768 steps do not split into 5 minibatches; 30 × 24 = 720 do
    with pytest.raises(overrides.OverrideError, match=r"^ppo.minibatches=5: PPOConfig.minibatches must divide "
                                                      r"num_envs\*horizon=768, got 5$"):
        overrides.apply(CFG, [overrides.parse("ppo.minibatches=5")])
    both = overrides.apply(CFG, [overrides.parse("ppo.num_envs=30"), overrides.parse("ppo.minibatches=5")])
    assert (both.ppo.num_envs, both.ppo.minibatches) == (30, 5)
    # a config-level check names the override that breaks it: an estimated term must be randomized
    with pytest.raises(overrides.OverrideError, match=r"^network.estimator.terms=joint_damping: network.estimator."
                                                      r"terms: 'joint_damping' is not randomized"):
        overrides.apply(CFG, [overrides.parse("network.estimator.terms=joint_damping")])


ERRORS = [
    ("ppo.learning_rate", r"^'ppo.learning_rate': must be PATH=VALUE with PATH a config field, e.g. "),
    ("=3", r"must be PATH=VALUE"),
    ("reward.scales.orientation=0", r"^reward.scales.orientation: TrainConfig has no field 'reward'; allowed "
                                    r"\['checkpoint_every', 'env', .*\]; did you mean "
                                    r"env.reward.aux_scales.orientation\?$"),
    ("ppo.lr=1e-3", r"^ppo.lr: TrainConfig.ppo has no field 'lr'; allowed \['adaptive_lr', 'clip', .*'value_coef'\]$"),
    ("ppo.learning_rate.x=1", r"^ppo.learning_rate.x: TrainConfig.ppo.learning_rate is a value, it has no field 'x'$"),
    ("env.terrain=moon", r"^env.terrain=moon: EnvConfig.terrain must be one of \['flat', 'mixed', 'rough_slope'\], "
                         r"got 'moon'$"),
    ("ppo.learning_rate=fast", r"^ppo.learning_rate=fast \(PPOConfig.learning_rate\): must be a finite number, "
                               r"got 'fast'$"),
    ("ppo.learning_rate=nan", r"must be a finite number, got 'nan'$"),
    ("ppo.learning_rate=-1", r"^ppo.learning_rate=-1: PPOConfig.learning_rate must be in \(0.0, inf\], got -1.0$"),
    ("env.decimation=4.5", r"^env.decimation=4.5 \(EnvConfig.decimation\): must be a whole number, got '4.5'$"),
    ("env.noise.enabled=maybe", r"must be true or false, got 'maybe'$"),
    ("env.reset_joint_scale=0.8", r"must be 2 comma-separated values \(pair of finite numbers\), got '0.8'$"),
    ("env.randomization=hardwar", r"a whole RandomizationConfig is set by name, one of \['hardware', 'off', "
                                  r"'paper', 'released'\]; or set one of its fields"),
    ("env.reward=legged", r"one of \['legged_gym_anymal_flat', 'paper', 'paper_anymal', 'paper_aux'\]"),
    ("env.reward.aux_scales.wind=0", r"^env.reward.aux_scales.wind=0: RewardConfig.aux_scales: unknown term 'wind'; "
                                     r"allowed \['action_rate', "),
    ("env.reward.aux_scales.orientation=2", r"RewardConfig.aux_scales\['orientation'\] must be in \[-inf, 0.0\], "
                                            r"got 2.0$"),
    ("env.robot=go2", r"EnvConfig.robot must be one of \['anymal_c', 'go1'\], got 'go2'$"),
]


@pytest.mark.parametrize("text, message", ERRORS, ids=[t for t, _ in ERRORS])
def test_a_bad_override_is_one_line_naming_it(text, message):
    with pytest.raises(overrides.OverrideError) as e:
        overrides.apply(CFG, [overrides.parse(text)])
    assert "\n" not in str(e.value)
    assert re.search(message, str(e.value)), str(e.value)


def test_a_path_given_twice_is_refused():
    with pytest.raises(overrides.OverrideError, match=r"^seed: set twice \(seed=1 and seed=2\); give it once$"):
        overrides.apply(CFG, [overrides.parse("seed=1"), overrides.parse("seed=2")])


def test_train_records_the_overridden_config(tmp_path, monkeypatch, capsys):
    """examples/train.py --set: config.json holds the config with the overrides, written by
    the trainer itself (only the loop, which would compile, is left out)."""
    from test_cli_errors import EXAMPLES

    from egait import trainer

    def no_loop(record, run_dir, *a, **k):
        return trainer.TrainResult(run_dir=run_dir, policy_dirs=[run_dir], iterations=0, env_steps=0.0, wall_s=0.0,
                                   compile_s=0.0, steps_per_s=0.0, last_metrics=[{}], finished=False,
                                   total_steps=record.config.total_steps)

    monkeypatch.setattr(trainer, "_run", no_loop)
    run = tmp_path / "run"
    assert EXAMPLES["train"].main(["--preset", "cpu-smoke", "--run-dir", str(run), "--set", "ppo.clip=0.3",
                                   "--set", "env.reward.aux_scales.collision=-1", "--alpha", "0.5"]) == 0
    saved = TrainConfig.from_dict(json.loads((run / "config.json").read_text())["config"])
    assert saved.ppo.clip == 0.3 and saved.env.reward.aux["collision"] == -1.0 and saved.env.reward.alpha == 0.5
    assert [p for p, _, _ in overrides.changed_paths(CFG, saved)] == ["env.reward.alpha", "env.reward.aux_scales",
                                                                       "ppo.clip"]
    assert "note: cpu-smoke is a pipeline check" in capsys.readouterr().out
    assert dataclasses.is_dataclass(saved) and os.listdir(run) == ["config.json"]


def test_a_resumed_pipeline_check_is_known_by_its_config():
    assert presets.pipeline_check_of(CFG.replace(total_steps=46080)) == "cpu-smoke"
    assert presets.pipeline_check_of(presets.smoke_form(presets.go1_rough())) == "go1-rough --smoke"
    assert presets.smoke_form(presets.go1_rough()).total_steps == 32 * 24 * 10
    assert presets.pipeline_check_of(presets.go1_flat()) is None
    changed = overrides.apply(presets.smoke_form(presets.go1_flat()), [overrides.parse("ppo.num_envs=4096")])
    assert presets.pipeline_check_of(changed) is None  # 4096 envs: no longer the small form
