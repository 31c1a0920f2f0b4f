"""Named training presets (what `examples/train.py --preset NAME` runs)."""

from __future__ import annotations

from egait.config import EnvConfig, NetworkConfig, PPOConfig, RandomizationConfig, TrainConfig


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


PRESETS = {"cpu-smoke": cpu_smoke, "go1-flat": go1_flat}


def get_preset(name: str) -> TrainConfig:
    try:
        return PRESETS[name]()
    except KeyError:
        raise ValueError(f"preset must be one of {sorted(PRESETS)}, got {name!r}") from None
