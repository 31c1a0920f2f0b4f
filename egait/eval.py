"""Batched, deterministic evaluation in MJX: many commands at once, one env per command.

Every env runs the deterministic policy (the actor's mean) with domain randomization and
observation noise off, the command held fixed (or following a schedule), no command
resampling and no time limit. A settling time (default 2 s) precedes the measuring window.
Per env and step the rollout records trunk-frame velocities, the mean mechanical power over
the control step Σ|τ||q̇| (W), foot contacts and the planar pose; `CommandResult` reduces
them over the window. Analysis of the records (CoT, gaits, circle error) is numpy-only
(`egait.metrics`, `egait.gait`).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
from operator import itemgetter
from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from egait import gait as gait_lib
from egait import metrics as mt
from egait import networks as nw
from egait.config import NOMINAL_RESET, EnvConfig, NoiseConfig, RandomizationConfig
from egait.env import Env, EnvState, make_env
from egait.obs import quat_to_rpy


def eval_config(cfg: EnvConfig, seconds: float) -> EnvConfig:
    """The evaluation variant of a training env config: nominal robot, no noise, fixed
    commands, no time limit within `seconds`."""
    steps = int(math.ceil(seconds / cfg.control_dt)) + 2
    # a near-nominal start (± 0.1 rad), whatever reset distribution the policy trained with
    return dataclasses.replace(
        cfg, reset_joint_scale=NOMINAL_RESET[0], reset_joint_noise=NOMINAL_RESET[1],
        randomization=RandomizationConfig.off(), noise=dataclasses.replace(NoiseConfig(), enabled=False),
        command=dataclasses.replace(cfg.command, curriculum=False, resample_s=2 * steps * cfg.control_dt),
        episode_steps=steps)


@dataclasses.dataclass
class Rollout:
    """Per-step records of a batched evaluation, numpy, [N, T, ...] (N commands, T steps)."""

    dt: float
    command: np.ndarray  # [N, T, 3]
    lin_vel: np.ndarray  # [N, T, 3] trunk frame, m/s
    ang_vel: np.ndarray  # [N, T, 3] trunk frame, rad/s
    position: np.ndarray  # [N, T, 3] world, m
    yaw: np.ndarray  # [N, T] rad
    power: np.ndarray  # [N, T] W
    contacts: np.ndarray  # [N, T, 4] bool, FR FL RR RL
    fallen: np.ndarray  # [N, T] bool, the env has fallen at or before this step

    @property
    def time(self) -> np.ndarray:
        return np.arange(self.power.shape[1]) * self.dt


def _with_command(env: Env, state: EnvState, command: jax.Array) -> EnvState:
    """Sets the command of one env and rewrites it in the observation history."""
    spec = env.obs_spec
    sl = spec.slices()["command"]
    scaled = command * jnp.asarray(spec.terms[spec.names.index("command")].scale)
    hist = state.obs_history.at[:, sl].set(scaled)
    return state.replace(command=command, obs_history=hist)


def _rollout_fn(env: Env, nets: nw.Networks, alpha: float | None, tile: tuple[int, int] | None = None,
                deterministic: bool = True):
    """fn(params, key, commands [N, T, 3]) → per-step records, for one set of params; on a
    terrain map every env starts on `tile` (row, column), or where `Env.reset` puts it. The
    policy acts with its mean action, or (not `deterministic`) samples its action
    distribution as in training."""
    ep = env.default_params(alpha)

    def start(k):
        return env.reset(ep, k) if tile is None else env.reset_on_tile(ep, k, *tile)

    def run(params, key, commands):
        policy = nw.make_policy(nets, params, deterministic=deterministic)

        def one_env(k, c):
            s0 = _with_command(env, start(k), c[0])  # the same start, whichever way the policy acts
            act_keys = jax.random.split(jax.random.fold_in(k, 1), c.shape[0])

            def body(carry, step_in):
                s, fallen = carry
                c_t, k_t = step_in
                s = _with_command(env, s, c_t)
                obs = env.observation(s)
                s = env.step(ep, s, policy(obs) if deterministic else policy(obs, k_t))
                # fell: the env terminated at or before this step (the training definition,
                # `Env.terminal`: the rollout runs the training env and its contact geometry;
                # sim-to-sim judges a fall from the trunk pose, `metrics.fell_by_pose`)
                fallen = fallen | s.terminated
                lin, ang, _ = env.base_velocity(s)
                rec = (c_t, lin, ang, s.data.qpos[:3], _yaw(s.data.qpos[3:7]), s.power, s.foot_contact, fallen)
                return (s, fallen), rec

            _, recs = jax.lax.scan(body, (s0, jnp.zeros((), bool)), (c, act_keys))
            return recs

        return jax.vmap(one_env)(jax.random.split(key, commands.shape[0]), commands)

    return run


def _to_rollout(env: Env, recs) -> Rollout:
    c, lin, ang, pos, yaw, power, contacts, fallen = recs
    return Rollout(dt=env.config.control_dt, command=c, lin_vel=lin, ang_vel=ang, position=pos, yaw=yaw,
                   power=power, contacts=contacts.astype(bool), fallen=fallen.astype(bool))


def rollout(env: Env, nets: nw.Networks, params: nw.PolicyParams, commands, key: jax.Array,
            alpha: float | None = None, tile: tuple[int, int] | None = None, deterministic: bool = True) -> Rollout:
    """Runs N envs for T steps with commands [N, T, 3] (the command of step t is applied to
    the observation before the policy acts). The env config must come from `eval_config`;
    α_en (`alpha`, which only the reward reads) is its `reward.alpha` unless given.
    On a terrain map, `tile` (row, column) is where every env starts (`Env.reset_on_tile`).
    `deterministic`: the policy's mean action (the default, as deployed), else sampled from
    its action distribution (as in training).

    Returns:
      a Rollout of numpy arrays.
    """
    run = jax.jit(_rollout_fn(env, nets, alpha, tile, deterministic))
    return _to_rollout(env, jax.device_get(run(params, key, jnp.asarray(commands, jnp.float32))))


def stack_params(policies: Sequence) -> nw.PolicyParams:
    """The PolicyParams of P policies (`egait.policy_io.Policy`, one network layout) stacked on
    a leading axis P, as numpy arrays: what `rollout_many` runs in one program."""
    return jax.tree.map(lambda *xs: np.stack([np.asarray(x) for x in xs]), *[p.params for p in policies])


def rollout_many(env: Env, nets: nw.Networks, stacked_params: nw.PolicyParams, commands, key: jax.Array,
                 alpha: float | None = None, tile: tuple[int, int] | None = None) -> list[Rollout]:
    """`rollout` for P parameter sets at once (leading axis P of `stacked_params`), one
    compiled program: e.g. every snapshot of a run, to find when it first tracks."""
    run = jax.jit(jax.vmap(_rollout_fn(env, nets, alpha, tile), in_axes=(0, None, None)))
    recs = jax.device_get(run(stacked_params, key, jnp.asarray(commands, jnp.float32)))
    n = jax.tree.leaves(recs)[0].shape[0]
    return [_to_rollout(env, jax.tree.map(itemgetter(i), recs)) for i in range(n)]


def _yaw(q):
    return quat_to_rpy(jnp, q)[2]


# ---------------------------------------------------------------------------------------------
# per-command summaries


@dataclasses.dataclass(frozen=True)
class CommandResult:
    """One command's evaluation over the measuring window.

    CoT: `cot_j_per_m` = mean power / mean speed (J/m), with speed = |v_x| for straight
    commands and the paper's generalized speed |v_x| + (σ_z/σ_x)|ω_z| (0.5 m per rad) for
    spinning; `cot` = that divided by m·g (dimensionless).
    """

    command: tuple[float, float, float]
    mean_vx: float
    mean_vy: float
    mean_wz: float
    tracking_error_vx: float  # |mean v_x − command v_x| / max(|command v_x|, 0.1)
    tracking_error_wz: float
    fell: bool
    mean_power_w: float
    cot_j_per_m: float
    cot: float
    gait: str
    duty_factor: tuple[float, ...]
    stride_period_s: float

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def summarize(ro: Rollout, mass: float, settle_s: float = 2.0, spin: bool = False) -> list[CommandResult]:
    """Reduces a Rollout with constant commands to one CommandResult per env."""
    start = int(round(settle_s / ro.dt))
    out = []
    for i in range(ro.power.shape[0]):
        cmd = ro.command[i, -1]
        vx, vy, wz = (float(np.mean(ro.lin_vel[i, start:, 0])), float(np.mean(ro.lin_vel[i, start:, 1])),
                      float(np.mean(ro.ang_vel[i, start:, 2])))
        p = ro.power[i, start:]
        if spin:
            cot_jm = mt.generalized_cot(p, vx, wz)
        else:
            # energy over the net forward distance covered in the window
            cot_jm = mt.cost_of_transport(p, abs(vx))
        g = gait_lib.classify(ro.contacts[i, start:], ro.dt)
        out.append(CommandResult(
            command=tuple(float(x) for x in cmd), mean_vx=vx, mean_vy=vy, mean_wz=wz,
            tracking_error_vx=float(abs(vx - cmd[0]) / max(abs(cmd[0]), 0.1)),
            tracking_error_wz=float(abs(wz - cmd[2]) / max(abs(cmd[2]), 0.1)),
            fell=bool(ro.fallen[i, -1]), mean_power_w=float(np.mean(p)), cot_j_per_m=float(cot_jm),
            cot=float(cot_jm / (mass * mt.GRAVITY)), gait=g.label, duty_factor=tuple(float(d) for d in g.duty_factor),
            stride_period_s=float(g.stride_period)))
    return out


# ---------------------------------------------------------------------------------------------
# the paper's experiments


@dataclasses.dataclass
class Evaluator:
    """Evaluates one trained policy (see `egait.policy_io.load_policy`)."""

    policy: object  # egait.policy_io.Policy
    seconds: float = 10.0
    settle_s: float = 2.0
    seed: int = 0

    def _env(self, seconds: float) -> Env:
        return make_env(eval_config(self.policy.config.env, seconds))

    def _run(self, commands: np.ndarray, seconds: float) -> tuple[Env, Rollout]:
        env = self._env(seconds)
        # the policy's own α_en (its config is the one it trained with, per policy of a sweep)
        ro = rollout(env, self.policy.nets, self.policy.params, commands, jax.random.PRNGKey(self.seed),
                     self.policy.config.env.reward.alpha)
        return env, ro

    def constant(self, commands: Sequence[Sequence[float]], spin: bool = False) -> list[CommandResult]:
        """Holds each command [vx, vy, wz] for `seconds`, one env each."""
        steps = int(round(self.seconds / self.policy.config.env.control_dt))
        c = np.repeat(np.asarray(commands, np.float32)[:, None, :], steps, axis=1)
        env, ro = self._run(c, self.seconds)
        return summarize(ro, env.robot.nominal_mass, self.settle_s, spin=spin)

    def speed_sweep(self, speeds: Sequence[float]) -> list[CommandResult]:
        """CoT and tracking against commanded v_x (Fig. 4a)."""
        return self.constant([[v, 0.0, 0.0] for v in speeds])

    def yaw_sweep(self, rates: Sequence[float]) -> list[CommandResult]:
        """CoT (generalized distance) and tracking against commanded ω_z (Fig. 4b)."""
        return self.constant([[0.0, 0.0, w] for w in rates], spin=True)

    def ramp(self, v_max: float = 2.5, accel: float = 0.5, hold_s: float = 2.0) -> Rollout:
        """v_x ramp 0 → v_max at `accel` m/s² after `settle_s` at rest, then `hold_s` (Fig. 2, 5)."""
        c = ramp_commands(self.policy.config.env.control_dt, self.settle_s, v_max, accel, hold_s)
        return self._run(c, c.shape[1] * self.policy.config.env.control_dt)[1]

    def circle(self, vx: float = 1.0, wz: float = 0.5) -> "CircleResult":
        """Semicircle of radius vx/wz after settling at rest (Fig. 7)."""
        c = circle_commands(self.policy.config.env.control_dt, self.settle_s, vx, wz)
        env, ro = self._run(c, c.shape[1] * self.policy.config.env.control_dt)
        xy, yaw = spawn_pose(env)
        return circle_result(ro, self.settle_s, vx, wz, spawn_xy=xy, spawn_yaw=yaw)


def ramp_commands(dt: float, settle_s: float, v_max: float = 2.5, accel: float = 0.5, hold_s: float = 2.0
                  ) -> np.ndarray:
    """[1, T, 3] commands: rest for `settle_s`, v_x ramp to `v_max` at `accel` m/s², hold."""
    t = np.arange(int(round((settle_s + v_max / accel + hold_s) / dt))) * dt
    vx = np.clip((t - settle_s) * accel, 0.0, v_max)
    return np.stack([vx, np.zeros_like(vx), np.zeros_like(vx)], -1)[None].astype(np.float32)


def circle_commands(dt: float, settle_s: float, vx: float = 1.0, wz: float = 0.5) -> np.ndarray:
    """[1, T, 3] commands: rest for `settle_s`, then (vx, 0, wz) for half a turn (π / |wz| s)."""
    t = np.arange(int(round((settle_s + math.pi / abs(wz)) / dt))) * dt
    on = (t >= settle_s).astype(np.float32)
    return np.stack([vx * on, 0 * on, wz * on], -1)[None].astype(np.float32)


def circle_centre(vx: float, wz: float, spawn_xy=(0.0, 0.0), spawn_yaw: float = 0.0) -> np.ndarray:
    """The paper's predefined circle centre (Sec. IV-C), [2] world m: |vx/wz| to the left
    (wz > 0; right for wz < 0) of the robot's spawn pose, so that a robot starting there and
    tracking (vx, wz) exactly would stay on the circle. It is fixed before the run and is the
    same for every policy; `Env.reset` spawns at `env.layout.qpos0` (the origin, heading +x)."""
    radius = mt.circle_radius(vx, wz)
    left = np.array([-math.sin(spawn_yaw), math.cos(spawn_yaw)])
    return np.asarray(spawn_xy, float)[:2] + radius * float(np.sign(wz)) * left


def spawn_pose(env: Env) -> tuple[np.ndarray, float]:
    """(xy [2] m, yaw rad) where `Env.reset` puts the trunk on flat ground."""
    q = np.asarray(env.layout.qpos0, float)
    return q[:2], float(quat_to_rpy(np, q[3:7])[2])


def circle_result(ro: Rollout, settle_s: float, vx: float = 1.0, wz: float = 0.5, env_index: int = 0,
                  spawn_xy=(0.0, 0.0), spawn_yaw: float = 0.0) -> "CircleResult":
    """The circle experiment (Sec. IV-C, Fig. 7) of one env of a `circle_commands` rollout:
    the records of the turn (from `settle_s` on) against the predefined circle
    (`circle_centre` of the spawn pose, R = |vx/wz|)."""
    start = int(round(settle_s / ro.dt))
    return CircleResult(
        trajectory=ro.position[env_index, start:, :2].astype(np.float64),
        heading=np.unwrap(ro.yaw[env_index, start:].astype(np.float64)),
        vx=ro.lin_vel[env_index, start:, 0].astype(np.float64), wz=ro.ang_vel[env_index, start:, 2].astype(np.float64),
        centre=circle_centre(vx, wz, spawn_xy, spawn_yaw), command=(float(vx), float(wz)), dt=ro.dt,
        fell=bool(ro.fallen[env_index, -1]))


def circle_many(policies: Sequence, settle_s: float = 2.0, vx: float = 1.0, wz: float = 0.5, seed: int = 0,
                starts: int = 1) -> list[list["CircleResult"]]:
    """The circle experiment for P policies (`egait.policy_io.Policy`, one network layout, one
    env config: the first's) in one compiled program, each from `starts` random resets (the
    keys of `rollout` from PRNGKey(seed), the same for every policy).

    Returns:
      [P][starts] CircleResults.
    """
    if starts < 1:
        raise ValueError(f"starts must be >= 1, got {starts}")
    first = policies[0]
    c = circle_commands(first.config.env.control_dt, settle_s, vx, wz)
    env = make_env(eval_config(first.config.env, c.shape[1] * first.config.env.control_dt))
    ros = rollout_many(env, first.nets, stack_params(policies), np.repeat(c, starts, axis=0), jax.random.PRNGKey(seed))
    xy, yaw = spawn_pose(env)
    return [[circle_result(ro, settle_s, vx, wz, i, xy, yaw) for i in range(starts)] for ro in ros]


@dataclasses.dataclass(frozen=True)
class CircleResult:
    """One policy's circle tracking (Sec. IV-C) over the T control steps of the turn: its
    records, and everything derived from them against the predefined circle.

    The paper's error e(t) = |d(t) − R|, d(t) the trunk's distance from the predefined centre
    (whatever the robot drifted while settling counts), is `error`; the table's `accumulated`
    is the last entry of `cumulative_error`, the figure's curve (`plots.plot_circle`).
    """

    trajectory: np.ndarray  # [T, 2] trunk position in the world, m
    heading: np.ndarray  # [T] trunk yaw in the world, unwrapped, rad
    vx: np.ndarray  # [T] trunk-frame forward velocity, m/s
    wz: np.ndarray  # [T] trunk-frame yaw rate, rad/s
    centre: np.ndarray  # [2] the predefined centre (`circle_centre`), m
    command: tuple[float, float]  # (v̂_x m/s, ω̂_z rad/s)
    dt: float  # control step, s
    fell: bool

    @property
    def radius(self) -> float:
        """R = |v̂_x / ω̂_z|, m: the commanded circle."""
        return mt.circle_radius(*self.command)

    @functools.cached_property
    def error(self) -> np.ndarray:
        """[T] e(t) = |d(t) − R|, m."""
        return mt.circle_error(self.trajectory, self.centre, self.radius)

    @property
    def cumulative_error(self) -> np.ndarray:
        """[T] Σ_{i=1}^{t} e(i), m·step (`metrics.accumulated_error`)."""
        return mt.accumulated_error(self.error)

    @property
    def accumulated(self) -> float:
        """The paper's accumulated error Σ_{t=1}^{T} e(t) over the turn, m·step."""
        return float(self.cumulative_error[-1])

    @property
    def swept(self) -> float:
        """Angle (rad) turned about the predefined centre in the commanded direction; π: the semicircle."""
        return mt.swept_angle(self.trajectory, self.centre) * float(np.sign(self.command[1]))

    @functools.cached_property
    def fit(self) -> tuple[np.ndarray, float]:
        """(centre [2] m, radius m) of the circle the trajectory traced (`metrics.fit_circle`)."""
        return mt.fit_circle(self.trajectory)

    @property
    def fit_radius(self) -> float:
        return self.fit[1]

    @property
    def mean_vx(self) -> float:
        return float(np.mean(self.vx))

    @property
    def mean_wz(self) -> float:
        return float(np.mean(self.wz))

    def to_dict(self) -> dict:
        finite = lambda x: float(x) if np.isfinite(x) else None  # JSON has no inf
        centre, radius = self.fit
        return {"command": {"vx": self.command[0], "wz": self.command[1]}, "radius": self.radius,
                "centre": self.centre.tolist(), "accumulated_error": self.accumulated,
                "mean_error_m": float(np.mean(self.error)), "start_error_m": float(self.error[0]),
                "end_error_m": float(self.error[-1]), "start_xy": self.trajectory[0].tolist(),
                "end_xy": self.trajectory[-1].tolist(), "fell": self.fell, "steps": int(len(self.error)),
                "swept_rad": self.swept, "swept_deg": float(np.degrees(self.swept)),
                "start_heading_deg": float(np.degrees(self.heading[0])),
                "turned_deg": float(np.degrees(self.heading[-1] - self.heading[0])),
                "fit_radius_m": finite(radius), "fit_centre": [finite(x) for x in centre],
                "fit_centre_offset_m": finite(np.linalg.norm(centre - self.centre)),
                "mean_vx": self.mean_vx, "mean_wz": self.mean_wz,
                "vx_over_wz_m": self.mean_vx / self.mean_wz if self.mean_wz else None}


def tracks(results: Sequence[CommandResult], tolerance: float = 0.1) -> bool:
    """True when every command is tracked in v_x within `tolerance` (relative) without falling."""
    return all((not r.fell) and r.tracking_error_vx <= tolerance for r in results)


def results_to_json(results: Sequence[CommandResult]) -> str:
    return json.dumps([r.to_dict() for r in results], indent=1)


# ---------------------------------------------------------------------------------------------
# the estimator on held-out episodes


@dataclasses.dataclass(frozen=True)
class EstimatorError:
    """How well a policy's estimator recovers one randomized term on held-out episodes.

    term: its name (egait.config.PRIVILEGED_TERMS); low, high: its training range;
    rmse: root-mean-square error of the estimate, in the term's own units; baseline_rmse:
    that of always guessing the range's middle (what an estimator that learned nothing
    scores on uniform samples: (high − low) / √12); r2: 1 − mse / variance of the true values.
    """

    term: str
    low: float
    high: float
    rmse: float
    baseline_rmse: float
    r2: float


def estimator_errors(estimates: np.ndarray, targets: np.ndarray, terms: Sequence[str],
                     ranges: Sequence[Sequence[float]]) -> list[EstimatorError]:
    """Per-term errors from scaled estimates and targets [N, P] (each in [−1, 1] over its
    range, as `egait.env.Env.privileged` scales them), reported in the terms' own units."""
    estimates, targets = np.asarray(estimates, np.float64), np.asarray(targets, np.float64)
    out = []
    for i, (term, (lo, hi)) in enumerate(zip(terms, ranges)):
        half, mid = 0.5 * (hi - lo), 0.5 * (hi + lo)
        est, true = mid + half * estimates[:, i], mid + half * targets[:, i]
        mse = float(np.mean(np.square(est - true)))
        out.append(EstimatorError(term=term, low=float(lo), high=float(hi), rmse=math.sqrt(mse),
                                  baseline_rmse=float(np.sqrt(np.mean(np.square(true - mid)))),
                                  r2=1.0 - mse / max(float(np.var(true)), 1e-12)))
    return out


def held_out_estimates(policy, episodes: int = 256, seconds: float = 5.0, skip_s: float = 1.0,
                       key: jax.Array | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Runs `policy` (an egait Policy with an estimator) on fresh episodes of its training
    distribution (its randomization and noise, commands uniform in the curriculum's initial
    range, a key the training never used) and records the estimate and the true scaled terms
    after `skip_s` (the history must fill first).

    Returns:
      (estimates, targets), each [episodes · steps, P].
    """
    cfg = policy.config.env
    terms = policy.config.network.estimator.terms
    if not terms:
        raise ValueError("held_out_estimates: the policy has no estimator (network.estimator.terms is empty)")
    steps = int(round(seconds / cfg.control_dt))
    held_out = dataclasses.replace(cfg, episode_steps=steps + 2, command=dataclasses.replace(
        cfg.command, curriculum=False, fixed_vx=cfg.command.init_vx, fixed_wz=cfg.command.init_wz))
    env = make_env(held_out)
    ep = env.default_params()
    nets, params = policy.nets, policy.params
    key = jax.random.PRNGKey(2**31 - 1) if key is None else key

    def one_env(k):
        def body(s, _):
            obs = env.observation(s)
            rec = (nw.estimate(nets, params, obs), env.privileged(s, terms))
            return env.step(ep, s, nw.action_mean(nets, params, obs)), rec

        _, recs = jax.lax.scan(body, env.reset(ep, k), None, length=steps)
        return recs

    est, true = jax.device_get(jax.jit(jax.vmap(one_env))(jax.random.split(key, episodes)))
    skip = int(round(skip_s / cfg.control_dt))
    flat = lambda x: np.asarray(x[:, skip:]).reshape(-1, len(terms))
    return flat(est), flat(true)
