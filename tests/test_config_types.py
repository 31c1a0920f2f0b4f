"""Configs reject values of the wrong type and non-finite numbers on construction, naming the
field: an int field given a float fails later inside JAX without the field's name, and
energy=inf silently gives one-step episodes. Every field of every config class is tried."""

import dataclasses
import math
import re
import typing

import numpy as np
import pytest

from egait import config, presets
from egait.config import CommandConfig, PPOConfig, RandomizationConfig, RewardConfig, TrainConfig

CLASSES = [c for c in vars(config).values()
           if isinstance(c, type) and issubclass(c, config._Config) and c is not config._Config]


def _wrong_values(hint, default):
    """Values that do not fit `hint`."""
    if hint is bool:
        return [1, "yes"]
    if hint is int:
        return [1.5, 2.0, True, math.nan]
    if hint is float:
        return [math.inf, -math.inf, math.nan, True, "1.0"]
    if hint is str:
        return [3, None]
    if typing.get_origin(hint) is tuple:
        return [list(default), "ab"]
    args = typing.get_args(hint)
    if type(None) in args:  # an optional range: None is allowed, a malformed one is not
        return ["ab", (0.0, math.nan), [0.0, 1.0]]
    return [None, 3]  # a nested config


def _cases():
    for cls in CLASSES:
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            for value in _wrong_values(hints[f.name], getattr(cls(), f.name)):
                yield cls, f.name, value


def test_every_field_rejects_wrong_types_by_name():
    # every (class, field, wrong value) in one test: a few hundred constructions, each a
    # ValueError naming its field; the failures are reported all together
    failures, cases = [], list(_cases())
    assert len(cases) > 300 and {c for c, _, _ in cases} == set(CLASSES)
    for cls, field, value in cases:
        try:
            cls(**{field: value})
        except ValueError as e:
            if not re.match(rf"{cls.__name__}\.{field} must be an? ", str(e)):
                failures.append(f"{cls.__name__}.{field}={value!r}: {e}")
        else:
            failures.append(f"{cls.__name__}.{field}={value!r}: accepted")
    assert not failures, "\n".join(failures)


@pytest.mark.parametrize("cls, kwargs, message", [
    (PPOConfig, {"num_envs": 32.5}, r"PPOConfig\.num_envs must be an int, got 32\.5"),
    (RewardConfig, {"alpha": math.inf}, r"RewardConfig\.alpha must be a finite number, got inf"),
    (TrainConfig, {"total_steps": math.nan}, r"TrainConfig\.total_steps must be an int, got nan"),
    (RandomizationConfig, {"friction": (0.1, math.nan)}, r"RandomizationConfig\.friction must be a pair of finite "
                                                         r"numbers, got \(0\.1, nan\)"),
    (RandomizationConfig, {"action_lag": (0.5, 2)}, r"RandomizationConfig\.action_lag must be a pair of ints"),
    (RewardConfig, {"aux_scales": (("collision", math.inf),)},
     r"RewardConfig\.aux_scales must be a tuple of \(string, finite number\) pairs"),
    (CommandConfig, {"curriculum": 0}, r"CommandConfig\.curriculum must be a bool, got 0"),
])
def test_messages_say_what_is_allowed(cls, kwargs, message):
    with pytest.raises(ValueError, match=message):
        cls(**kwargs)


def test_numpy_numbers_and_ints_for_floats_are_accepted():
    PPOConfig(num_envs=np.int64(8), minibatches=2, gamma=np.float32(0.9), learning_rate=1)
    RewardConfig(alpha=0)
    for name in presets.PRESETS:
        cfg = presets.get_preset(name)
        assert TrainConfig.from_dict(cfg.to_dict()) == cfg
