"""Command sampling and walk-these-ways' grid curriculum over (v_x, ω_z), as pure functions.

The curriculum state is a weight per bin of a `num_bins_vx × num_bins_wz` grid of bin
centres spanning `limit_vx × limit_wz` (21 × 21 over [−5, 5]² by default). Bins whose centres
lie in `init_vx × init_wz` start with weight 1, the rest 0. A command is drawn by picking a
bin with probability ∝ weight, then uniformly within ± half a bin width; v_y is uniform in
`vy`; (v_x, v_y) is zeroed when its norm is below `zero_below`.

When an env ends a command period (resample or episode end), it reports the mean of its
tracking terms f_lin, f_ang ∈ [0, 1] over that period. If both clear `success_lin` and
`success_ang`, its bin gains `weight_step`, and then every bin within `local_range` of it in
both coordinates — its 8 neighbours on the default grid *and the bin itself*, as in
walk-these-ways, so a successful bin gains 2 × `weight_step` — gains `weight_step`, clipped
to [0, 1]: the active region grows where the policy already tracks well.

The state is shared by all envs of one policy; `update` reduces over the env batch. Each env's
command period (`CommandPeriod`, `next_command`) is its own.

Two details are walk-these-ways' only where selected (`CommandConfig.period_mean`,
`EnvConfig.start_at_random_step`): the period's tracking summed over the full period length
(`full_period_steps`) rather than averaged over the steps it ran, so that a period cut short
by a fall is no success on a few good steps; and the first episodes starting at random steps
(`random_start_steps`), which also shortens their first command period.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from egait.config import CommandConfig


@struct.dataclass
class CurriculumState:
    """weights: [num_bins_vx * num_bins_wz], row-major over (v_x, ω_z)."""

    weights: jax.Array


def bin_centres(cfg: CommandConfig) -> np.ndarray:
    """[num_bins, 2] (v_x, ω_z) bin centres, row-major (v_x outer)."""
    vx = np.linspace(cfg.limit_vx[0], cfg.limit_vx[1], cfg.num_bins_vx)
    wz = np.linspace(cfg.limit_wz[0], cfg.limit_wz[1], cfg.num_bins_wz)
    g = np.stack(np.meshgrid(vx, wz, indexing="ij"), axis=-1)
    return g.reshape(-1, 2).astype(np.float32)


def bin_width(cfg: CommandConfig) -> np.ndarray:
    """(Δv_x, Δω_z) spacing of the grid."""
    def spacing(lim, n):
        return (lim[1] - lim[0]) / (n - 1) if n > 1 else (lim[1] - lim[0])
    return np.array([spacing(cfg.limit_vx, cfg.num_bins_vx), spacing(cfg.limit_wz, cfg.num_bins_wz)], np.float32)


def init(cfg: CommandConfig) -> CurriculumState:
    """Weight 1 on the bins inside the initial ranges, 0 elsewhere."""
    c = bin_centres(cfg)
    eps = 1e-6
    inside = ((c[:, 0] >= cfg.init_vx[0] - eps) & (c[:, 0] <= cfg.init_vx[1] + eps)
              & (c[:, 1] >= cfg.init_wz[0] - eps) & (c[:, 1] <= cfg.init_wz[1] + eps))
    return CurriculumState(weights=jnp.asarray(inside, jnp.float32))


def sample(state: CurriculumState, key: jax.Array, cfg: CommandConfig) -> tuple[jax.Array, jax.Array]:
    """Draws one command.

    Args:
      state: curriculum weights (ignored when `cfg.curriculum` is False).
      key: PRNG key.
    Returns:
      (command [3] = (v_x m/s, v_y m/s, ω_z rad/s), bin index [] int32).
    """
    k_bin, k_in, k_vy = jax.random.split(key, 3)
    centres = jnp.asarray(bin_centres(cfg))
    if cfg.curriculum:
        logits = jnp.where(state.weights > 0, jnp.log(jnp.maximum(state.weights, 1e-12)), -jnp.inf)
        idx = jax.random.categorical(k_bin, logits)
        half = jnp.asarray(bin_width(cfg)) / 2
        vx_wz = centres[idx] + jax.random.uniform(k_in, (2,), minval=-half, maxval=half)
    else:
        lo = jnp.array([cfg.fixed_vx[0], cfg.fixed_wz[0]])
        hi = jnp.array([cfg.fixed_vx[1], cfg.fixed_wz[1]])
        vx_wz = jax.random.uniform(k_in, (2,), minval=lo, maxval=hi)
        idx = nearest_bin(vx_wz, cfg)
    vy = jax.random.uniform(k_vy, (), minval=cfg.vy[0], maxval=cfg.vy[1])
    command = jnp.stack([vx_wz[0], vy, vx_wz[1]])
    small = jnp.linalg.norm(command[:2]) < cfg.zero_below
    command = command.at[:2].set(jnp.where(small, 0.0, command[:2]))
    return command, idx.astype(jnp.int32)


def nearest_bin(vx_wz: jax.Array, cfg: CommandConfig) -> jax.Array:
    """Index of the bin whose centre is nearest to (v_x, ω_z)."""
    d = jnp.sum(jnp.square(jnp.asarray(bin_centres(cfg)) - vx_wz), axis=-1)
    return jnp.argmin(d).astype(jnp.int32)


def update(state: CurriculumState, bins: jax.Array, ended: jax.Array, mean_lin: jax.Array, mean_ang: jax.Array,
           cfg: CommandConfig) -> CurriculumState:
    """Grows the curriculum from the envs that ended a command period this step.

    Args:
      bins: [B] int bin of each env's command.
      ended: [B] bool, the env finished a command period (resample or episode end).
      mean_lin, mean_ang: [B] mean tracking terms f_lin, f_ang ∈ [0, 1] over the period.
    Returns:
      the new state.
    """
    if not cfg.curriculum:
        return state
    n = cfg.num_bins_vx * cfg.num_bins_wz
    success = ended & (mean_lin > cfg.success_lin) & (mean_ang > cfg.success_ang)
    hit = jax.ops.segment_sum(success.astype(jnp.float32), bins, num_segments=n) > 0
    c = bin_centres(cfg)
    near = np.all(np.abs(c[:, None, :] - c[None, :, :]) < np.asarray(cfg.local_range, np.float32), axis=-1)
    neighbours = jnp.asarray(near, jnp.float32) @ hit.astype(jnp.float32)  # successful bins near each bin
    w = jnp.clip(state.weights + cfg.weight_step * hit, 0.0, 1.0)
    w = jnp.clip(w + cfg.weight_step * neighbours, 0.0, 1.0)
    return CurriculumState(weights=w)


def extent(state: CurriculumState, cfg: CommandConfig) -> dict[str, jax.Array]:
    """Reach of the active region: max |v_x| and |ω_z| over bins with weight > 0, and the
    active fraction. For logging."""
    c = jnp.asarray(bin_centres(cfg))
    active = state.weights > 0
    return {
        "curriculum/max_vx": jnp.max(jnp.where(active, c[:, 0], -jnp.inf)),
        "curriculum/min_vx": jnp.min(jnp.where(active, c[:, 0], jnp.inf)),
        "curriculum/max_wz": jnp.max(jnp.where(active, jnp.abs(c[:, 1]), 0.0)),
        "curriculum/active_fraction": jnp.mean(active.astype(jnp.float32)),
    }


# ---------------------------------------------------------------------------------------------
# the command period: an env holds its command `resample_steps` control steps (or to the end of
# its episode), then draws the next; the period's tracking is what `update` grows from


@struct.dataclass
class CommandPeriod:
    """The current command period: the curriculum's bookkeeping of how well it is tracked."""

    bin: jax.Array  # [] int, the curriculum bin of the current command
    lin_sum: jax.Array  # [] Σ f_lin (linear tracking, unscaled) over the period so far
    ang_sum: jax.Array  # [] Σ f_ang
    length: jax.Array  # [] steps in the period so far


@struct.dataclass
class PeriodEnd:
    """The command period that ended on this step, if one did: what the curriculum grows
    from (`update`)."""

    ended: jax.Array  # [] bool, a command period ended on this step
    mean_lin: jax.Array  # [] its mean f_lin
    mean_ang: jax.Array  # [] its mean f_ang
    bin: jax.Array  # [] int, its command bin


def first_period(command_bin: jax.Array) -> tuple[CommandPeriod, PeriodEnd]:
    """The period of an episode's first command (of curriculum bin `command_bin`, [] int32),
    and the PeriodEnd of a step that ended none."""
    zero = jnp.zeros(())
    return (CommandPeriod(bin=command_bin, lin_sum=zero, ang_sum=zero, length=zero),
            PeriodEnd(ended=jnp.zeros((), bool), mean_lin=zero, mean_ang=zero, bin=jnp.zeros((), jnp.int32)))


def advance_period(period: CommandPeriod, f_lin, f_ang, ends, full_steps=0) -> tuple[CommandPeriod, PeriodEnd]:
    """The command period after one more step with tracking f_lin, f_ang ([] each): its sums
    (restarted where it `ends`, [] bool), and the PeriodEnd it reports (the bin stays the
    period's; `next_command` sets the next period's).

    The reported means divide the sums by the steps the period ran, or, where `full_steps`
    ([] int) is above 0, by that many (walk-these-ways' `command_sums / ep_len`): a period
    cut short then counts only as far as it went (`CommandConfig.period_mean`)."""
    lin, ang, n = period.lin_sum + f_lin, period.ang_sum + f_ang, period.length + 1
    full_steps = 0 if full_steps is None else full_steps
    n_mean = jnp.where(jnp.asarray(full_steps) > 0, jnp.asarray(full_steps, jnp.float32), n)
    zero = jnp.zeros(())
    restarted = CommandPeriod(bin=period.bin, lin_sum=jnp.where(ends, zero, lin), ang_sum=jnp.where(ends, zero, ang),
                              length=jnp.where(ends, zero, n))
    return restarted, PeriodEnd(ended=ends, mean_lin=lin / n_mean, mean_ang=ang / n_mean, bin=period.bin)


def full_period_steps(cfg: CommandConfig, episode_steps: int, resample_steps: int) -> int:
    """The divisor of a period's summed tracking under `cfg.period_mean` (`advance_period`'s
    `full_steps`): 0 for "own_length" (each period's own length), min(episode_steps,
    resample_steps) for "full_period" (walk-these-ways' ep_len)."""
    return min(episode_steps, resample_steps) if cfg.period_mean == "full_period" else 0


def random_start_steps(key: jax.Array, num_envs: int, episode_steps: int) -> jax.Array:
    """[num_envs] int32, each env's first episode step drawn uniformly from [0, episode_steps):
    walk-these-ways' `init_at_random_ep_len` (`EnvConfig.start_at_random_step`)."""
    return jax.random.randint(key, (num_envs,), 0, episode_steps, jnp.int32)


def next_command(state: CurriculumState, command: jax.Array, period: CommandPeriod, f_lin, f_ang,
                 step: jax.Array, done: jax.Array, resample_steps: int, key: jax.Array,
                 cfg: CommandConfig, full_steps=0) -> tuple[jax.Array, CommandPeriod, PeriodEnd]:
    """One control step of an env's command: the period advances by tracking f_lin, f_ang
    ([] each, ∈ [0, 1]); it ends when the episode does (`done`, [] bool) or every
    `resample_steps` steps (`step`, [] int, steps into the episode after this one), and then a
    new command is drawn (`sample`, from `key`). `full_steps`: as for `advance_period`.

    Returns:
      (command [3] for the next step, its CommandPeriod, the PeriodEnd of this step).
    """
    advanced, end = advance_period(period, f_lin, f_ang, done | (step % resample_steps == 0), full_steps)
    new_cmd, new_bin = sample(state, key, cfg)
    command = jnp.where(end.ended, new_cmd, command)
    return command, advanced.replace(bin=jnp.where(end.ended, new_bin, period.bin)), end
