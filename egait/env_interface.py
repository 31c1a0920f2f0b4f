"""The interface between an environment and the PPO loop, declared once.

`egait.ppo` and `egait.trainer` use an environment through `Environment` alone, as gymnax's
`Environment` and rsl_rl's `VecEnv` declare theirs: one env, pure functions of explicit
parameters, state and PRNG keys; PPO vmaps them over the env batch. `egait.env.Env` (the Go1)
is one; the tiny point-mass task of the PPO tests is another. A run builds its env from its
env config with an `EnvFactory` (default `mjx_env`).

Two pytrees pass through the loop: the env *params* (traced values that change during a run,
such as the curriculum and α_en; one per policy) and the env *state* (one per env). The
loop reads the state only through the fields of `EnvState`; the rest of both is the env's
own.

Metrics: `metrics` returns per-step scalars of a batched state. PPO averages floating ones
over the rollout's steps and sums integer ones (counts of events, such as resets after a
diverged simulation).

This module imports nothing but the standard library and `jax` for annotations.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Callable, Protocol, runtime_checkable

import jax

if TYPE_CHECKING:  # annotations only: egait.config is not imported at run time
    from egait.config import EnvConfig

EnvParams = Any  # a pytree: the env's traced parameters (one policy's)


class EnvStateMismatch(ValueError):
    """An env whose `step` returns a state of another structure than its `reset` (a field or
    reward term that only one of them sets); found while the train step is traced, before it
    compiles. The message is one line naming the fields."""


@runtime_checkable
class EnvState(Protocol):
    """The fields of an env state that the PPO loop reads (one env; batched: a leading [B]).

    After `Environment.step` they describe the step just taken; after an auto-reset the
    observation fields already belong to the new episode.
    """

    critic_obs: jax.Array  # [critic_obs_size] the value function's input
    final_critic_obs: jax.Array  # [critic_obs_size] the critic input the episode ended in
    # (equal to critic_obs unless it ended this step): what a time-out is bootstrapped from
    reward: jax.Array  # [] the step's reward
    terminated: jax.Array  # [] bool, the episode ended in a terminal state this step
    truncated: jax.Array  # [] bool, the episode was cut by the time limit this step
    done_return: jax.Array  # [] the return of the episode that ended this step (else 0)
    done_length: jax.Array  # [] int, its length in steps (else 0)


@runtime_checkable
class Environment(Protocol):
    """What PPO and the trainer need from an environment (one env; PPO vmaps it).

    Attributes:
      obs_size: size of the policy observation `observation(state)`.
      critic_obs_size: size of `state.critic_obs`.
      action_size: size of the action `step` takes (its raw, unclipped policy output).
    """

    obs_size: int
    critic_obs_size: int
    action_size: int

    def default_params(self, config: Any = None) -> EnvParams:
        """The params one policy starts with, from the per-policy fields of its env config
        (an `egait.config.EnvConfig` for the Go1; None: the env's own), with a fresh
        curriculum."""
        ...

    def reset(self, params: EnvParams, key: jax.Array) -> EnvState:
        """A new episode of one env, drawn with `key`."""
        ...

    def step(self, params: EnvParams, state: EnvState, action: jax.Array) -> EnvState:
        """One control step of one env with action [action_size], auto-resetting an episode
        that ends (the state's `terminated`/`truncated` say so)."""
        ...

    def observation(self, state: EnvState) -> jax.Array:
        """The policy input of one env, [obs_size]."""
        ...

    def update_params(self, params: EnvParams, states: EnvState) -> EnvParams:
        """The params after a batched step of all envs (e.g. the curriculum grown); PPO calls
        it after every step of the rollout."""
        ...

    def metrics(self, states: EnvState) -> dict[str, jax.Array]:
        """Scalars of a batched state, per step: floats are averaged over a rollout, integers
        (counts) summed."""
        ...

    def params_metrics(self, params: EnvParams) -> dict[str, jax.Array]:
        """Scalars describing the params (logged once per train step)."""
        ...

    def privileged(self, state: EnvState, terms: tuple[str, ...]) -> jax.Array:
        """The estimator's targets for one env, [len(terms)]: the named hidden quantities,
        each scaled to about [−1, 1]. Called only when the networks have an estimator."""
        ...


# builds the env of a run from its `egait.config.EnvConfig`
EnvFactory = Callable[["EnvConfig"], Environment]


def mjx_env(config: EnvConfig) -> Environment:
    """The default EnvFactory: `egait.env.make_env`, the MJX env of whichever robot the
    EnvConfig `config` names (Go1, ANYmal-C), of the env class its extension modules name
    if one does (`egait.extensions`), built from it (MJX imported here, not before)."""
    from egait.env import make_env

    return make_env(config)
