"""A reward term of one's own: legged_gym's trunk-height penalty, as an egait extension module.

    python examples/train.py --smoke --set env.extensions=examples.trunk_height
    python examples/train.py --smoke --set env.extensions=examples.trunk_height \
        --set env.reward.term_scales.trunk_height=-20      # another scale (0 turns it off)

The run's config.json records `env.extensions`, so export, play, reproduce, sweep and a
resume import this module again and compute the same reward. A module of your own works the
same way under its own import path (`my_lab.terms`, or `my_terms` for a my_terms.py in the
directory the commands run from).
"""

import jax.numpy as jnp

from egait.rewards import RewardInputs, RewardTerm

TARGET_HEIGHT = 0.30  # m, the Go1's trunk when it walks (it starts at 0.34, feet just clear)


def trunk_height(x: RewardInputs, cfg) -> jnp.ndarray:
    """(h − 0.30 m)² (m²), h the trunk's height above the ground below it: legged_gym's
    `_reward_base_height`. [...] one value per env."""
    return jnp.square(x.base_height - TARGET_HEIGHT)


# one registration: name, function, a penalty (R_aux, in the exponent), its default scale
REWARD_TERMS = (RewardTerm("trunk_height", trunk_height, positive=False, scale=-10.0),)
